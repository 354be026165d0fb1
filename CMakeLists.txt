cmake_minimum_required(VERSION 3.16)
project(fullslam VERSION 0.1.0 LANGUAGES CXX)

# Release only when no build type was given; never force it (docs/design.md, "Code style
# and checks").
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(FULLSLAM_WERROR "Treat compiler warnings as errors" OFF)
option(FULLSLAM_BUILD_TESTS "Build the GoogleTest suite" ON)
option(FULLSLAM_BUILD_TOOLS "Build the fullslam command-line program" ON)
set(FULLSLAM_SANITIZERS "" CACHE STRING "Semicolon list of sanitizers, e.g. address;undefined")
option(FULLSLAM_FUZZ "Build libFuzzer targets (needs clang)" OFF)
option(FULLSLAM_PYTHON "Build the fullslam Python module (python/, needs pybind11)" ON)

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(FullslamWarnings)
include(FullslamSanitizers)
include(GNUInstallDirs)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Ceres 2.1 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(Boost 1.71 REQUIRED)
find_package(Threads REQUIRED)  # OnlineSlam::Run's front-end thread.
find_package(ZLIB REQUIRED)  # Gzipped CARMEN logs; the PNG map preview.  # Boost.Math (header-only): chi-square quantiles.

# One small target per module (docs/design.md, "Modules"); each links only what it may use.
function(fullslam_add_module name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(fullslam_${name} ${ARG_SOURCES})
  add_library(fullslam::${name} ALIAS fullslam_${name})
  target_include_directories(fullslam_${name} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
    PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
  target_link_libraries(fullslam_${name} PUBLIC ${ARG_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  set_target_properties(fullslam_${name} PROPERTIES EXPORT_NAME ${name})
  fullslam_set_warnings(fullslam_${name} TIDY_SOURCES)
  fullslam_set_sanitizers(fullslam_${name})
  install(TARGETS fullslam_${name} EXPORT fullslamTargets
    ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
    LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
endfunction()

fullslam_add_module(common SOURCES src/common/status.cc src/common/check.cc)
fullslam_add_module(geometry
  SOURCES src/geometry/pose2.cc src/geometry/pose3.cc src/geometry/range_bearing.cc
  DEPS fullslam::common Eigen3::Eigen)
fullslam_add_module(graph
  SOURCES src/graph/graph.cc src/graph/factor.cc src/graph/custom_factor.cc
  DEPS fullslam::geometry)
fullslam_add_module(io
  SOURCES src/io/graph_reader.cc src/io/graph_writer.cc src/io/atomic_file.cc
          src/io/sensor_log.cc src/io/log_graph.cc src/io/dataset_import.cc src/io/data_lines.cc
  DEPS fullslam::graph
  PRIVATE_DEPS ZLIB::ZLIB)
# The online filters (EKF and estimators/: one interface, the models, UKF, EIF, SEIF, FastSLAM 2.0).
fullslam_add_module(ekf
  SOURCES src/ekf/ekf_slam.cc src/estimators/online_estimator.cc src/estimators/slam_model.cc
          src/estimators/dense_gaussian.cc src/estimators/unscented.cc src/estimators/ukf_slam.cc
          src/estimators/eif_slam.cc src/estimators/seif_slam.cc src/estimators/fastslam2.cc
          src/estimators/estimator_factory.cc
  DEPS fullslam::geometry)
fullslam_add_module(frontend
  SOURCES src/frontend/association.cc src/frontend/ekf_frontend.cc src/frontend/extraction.cc
          src/frontend/scan_matching.cc
  DEPS fullslam::ekf fullslam::io
  PRIVATE_DEPS Boost::headers)
# Evaluation sits above what it evaluates: run_metrics scores a front end's run.
fullslam_add_module(eval
  SOURCES src/eval/metrics.cc src/eval/trajectory_file.cc src/eval/outlier_eval.cc
          src/eval/run_metrics.cc src/eval/trajectory_eval.cc src/eval/association_score.cc
          src/eval/scan_consistency.cc
  DEPS fullslam::common Eigen3::Eigen fullslam::graph fullslam::io fullslam::frontend
  PRIVATE_DEPS Boost::headers nlohmann_json::nlohmann_json)
fullslam_add_module(report
  SOURCES src/report/svg_plot.cc src/report/html_report.cc src/report/occupancy_grid.cc
          src/report/map_files.cc
  DEPS fullslam::eval fullslam::io
  PRIVATE_DEPS nlohmann_json::nlohmann_json ZLIB::ZLIB)
fullslam_add_module(sim
  SOURCES src/sim/simulator.cc src/sim/raycast.cc
  DEPS fullslam::io)
fullslam_add_module(backend
  SOURCES src/backend/optimizer.cc src/backend/initialization.cc src/backend/mapper.cc
          src/backend/solve.cc src/backend/outliers.cc src/backend/chordal.cc src/backend/cost_functions.cc
          src/backend/manifolds.cc src/backend/selected_inverse.cc src/backend/problem.cc
          src/backend/landmark_merge.cc src/backend/noise_calibration.cc
          src/backend/variance_components.cc src/backend/replay.cc
  DEPS fullslam::graph
  PRIVATE_DEPS Ceres::ceres nlohmann_json::nlohmann_json Boost::headers)

fullslam_add_module(slam
  SOURCES src/slam/online_slam.cc src/slam/run_evaluation.cc src/slam/consistency.cc
          src/slam/graph_association.cc src/slam/motion_accumulator.cc src/slam/laser_slam.cc
          src/slam/log_noise.cc
  DEPS fullslam::frontend fullslam::backend fullslam::eval fullslam::sim
  PRIVATE_DEPS nlohmann_json::nlohmann_json Threads::Threads)

# Campaigns: a consistency study's shards, their store, merge and executors (local, Slurm).
fullslam_add_module(campaign
  SOURCES src/campaign/campaign_spec.cc src/campaign/campaign_folder.cc
          src/campaign/campaign_merge.cc src/campaign/campaign_report.cc src/campaign/executors.cc
          src/campaign/sweep.cc src/campaign/json_text.cc
          src/campaign/files.cc
  DEPS fullslam::slam fullslam::report
  PRIVATE_DEPS nlohmann_json::nlohmann_json ZLIB::ZLIB)

add_library(fullslam INTERFACE)
add_library(fullslam::fullslam ALIAS fullslam)
target_link_libraries(fullslam INTERFACE
  fullslam::common fullslam::geometry fullslam::graph fullslam::io fullslam::sim fullslam::ekf fullslam::frontend fullslam::eval fullslam::report fullslam::backend fullslam::slam fullslam::campaign)
set_target_properties(fullslam PROPERTIES EXPORT_NAME fullslam)
install(TARGETS fullslam EXPORT fullslamTargets)
install(DIRECTORY include/fullslam DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})

include(CMakePackageConfigHelpers)
set(FULLSLAM_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/fullslam)
install(EXPORT fullslamTargets NAMESPACE fullslam:: DESTINATION ${FULLSLAM_CMAKE_DIR})
configure_package_config_file(cmake/fullslamConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/fullslamConfig.cmake
  INSTALL_DESTINATION ${FULLSLAM_CMAKE_DIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/fullslamConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/fullslamConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/fullslamConfigVersion.cmake
        DESTINATION ${FULLSLAM_CMAKE_DIR})

if(FULLSLAM_BUILD_TOOLS)
  add_subdirectory(tools)
endif()
option(FULLSLAM_BUILD_EXAMPLES "Build the example programs in examples/" ON)
if(FULLSLAM_BUILD_EXAMPLES)
  add_executable(fullslam_loop_closing examples/loop_closing/loop_closing.cc)
  target_link_libraries(fullslam_loop_closing PRIVATE fullslam::fullslam)
  target_include_directories(fullslam_loop_closing PRIVATE ${PROJECT_SOURCE_DIR}/examples)
  fullslam_set_warnings(fullslam_loop_closing)
  fullslam_set_sanitizers(fullslam_loop_closing NO_FUZZ_COVERAGE)
  set_target_properties(fullslam_loop_closing PROPERTIES RUNTIME_OUTPUT_DIRECTORY
                        ${CMAKE_BINARY_DIR}/examples/loop_closing)
endif()
option(FULLSLAM_BUILD_BENCHMARKS "Build the Google Benchmark target fullslam_benchmarks" ON)
if(FULLSLAM_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
if(FULLSLAM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(FULLSLAM_PYTHON)
  add_subdirectory(python)
endif()
