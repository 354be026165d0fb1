find_package(GTest REQUIRED)
include(GoogleTest)

add_library(fullslam_testing INTERFACE)
target_include_directories(fullslam_testing INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(fullslam_testing INTERFACE fullslam::fullslam GTest::gmock GTest::gtest GTest::gtest_main)

# Extra compile options for the test executables' own sources (not the
# libraries they test, which keep the configuration's level): the tests' own
# code is assertions and set-up, so in optimised configurations it is built
# at -O1 (a Release build of the tests took 588 CPU-s at -O3, most of the
# build), and CI's sanitizer build gives -O0.
set(fullslam_test_default_options "")
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  set(fullslam_test_default_options "$<$<CONFIG:Release,RelWithDebInfo,MinSizeRel>:-O1>")
endif()
set(FULLSLAM_TEST_COMPILE_OPTIONS "${fullslam_test_default_options}" CACHE STRING
    "Extra compile options for the test sources")

# fullslam_add_test(name SOURCES... [COST C]): COST puts the executable's tests
# first in a parallel ctest run (ctest starts the dearest first), so a long
# test does not start last and run alone at the end.
function(fullslam_add_test name)
  cmake_parse_arguments(ARG "" "COST" "" ${ARGN})
  add_executable(${name} ${ARG_UNPARSED_ARGUMENTS})
  target_link_libraries(${name} PRIVATE fullslam_testing)
  fullslam_set_warnings(${name})
  fullslam_set_sanitizers(${name} NO_FUZZ_COVERAGE)
  target_compile_options(${name} PRIVATE ${FULLSLAM_TEST_COMPILE_OPTIONS})
  target_compile_definitions(${name} PRIVATE
    FULLSLAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    FULLSLAM_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data")
  if(ARG_COST)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES COST ${ARG_COST})
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
  endif()
endfunction()

fullslam_add_test(geometry_test geometry/pose2_test.cc geometry/pose3_test.cc geometry/range_bearing_test.cc)
fullslam_add_test(ekf_test ekf/ekf_slam_test.cc)
fullslam_add_test(estimators_test estimators/exactness_test.cc estimators/models_test.cc
                  estimators/seif_fastslam_test.cc)
fullslam_add_test(frontend_test frontend/frontend_test.cc frontend/extraction_test.cc
                  frontend/scan_matching_test.cc)
fullslam_add_test(eval_test eval/metrics_test.cc eval/outlier_eval_test.cc eval/pairing_test.cc
                  eval/run_metrics_test.cc eval/trajectory_eval_test.cc
                  eval/scan_consistency_test.cc)
target_link_libraries(eval_test PRIVATE nlohmann_json::nlohmann_json)
fullslam_add_test(report_test report/svg_plot_test.cc report/html_report_test.cc
                  report/occupancy_grid_test.cc)
target_include_directories(report_test PRIVATE ${PROJECT_SOURCE_DIR}/src)
target_link_libraries(report_test PRIVATE nlohmann_json::nlohmann_json ZLIB::ZLIB)
fullslam_add_test(graph_test graph/graph_test.cc graph/factor_errors_test.cc)
fullslam_add_test(io_test io/graph_io_test.cc io/sensor_log_test.cc io/dataset_import_test.cc
                  io/atomic_file_test.cc)
fullslam_add_test(sim_test sim/simulator_test.cc)
fullslam_add_test(slam_test slam/online_slam_test.cc slam/graph_association_test.cc
                  slam/noise_calibration_test.cc slam/laser_slam_test.cc)
fullslam_add_test(consistency_test slam/consistency_test.cc)
target_link_libraries(consistency_test PRIVATE nlohmann_json::nlohmann_json)
if(TARGET fullslam_cli)
  # The campaign function against what `fullslam consistency` writes.
  target_compile_definitions(consistency_test PRIVATE FULLSLAM_CLI="$<TARGET_FILE:fullslam_cli>")
  add_dependencies(consistency_test fullslam_cli)
endif()
fullslam_add_test(campaign_test campaign/campaign_test.cc)
target_link_libraries(campaign_test PRIVATE nlohmann_json::nlohmann_json)
if(TARGET fullslam_cli)
  target_compile_definitions(campaign_test PRIVATE FULLSLAM_CLI="$<TARGET_FILE:fullslam_cli>")
  add_dependencies(campaign_test fullslam_cli)
  # Through a real Slurm cluster (skipped without one: tools/start_slurm.sh).
  add_test(NAME campaign_slurm
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/campaign/slurm_campaign_test.sh $<TARGET_FILE:fullslam_cli>)
  set_tests_properties(campaign_slurm PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600 COST 800)
endif()
fullslam_add_test(backend_test backend/optimizer_test.cc backend/manifolds_test.cc
                  backend/mapper_test.cc backend/robust_test.cc backend/selected_inverse_test.cc
                  backend/engine_test.cc backend/landmark_merge_test.cc backend/incremental_test.cc)
target_include_directories(backend_test PRIVATE ${PROJECT_SOURCE_DIR}/src)
target_link_libraries(backend_test PRIVATE Ceres::ceres)
fullslam_add_test(datasets_test backend/datasets_test.cc)

if(FULLSLAM_BUILD_TOOLS)
  add_subdirectory(tools)
endif()

add_subdirectory(fuzz)

if(TARGET fullslam_loop_closing)
  # The example must run and close its loop (it exits 1 otherwise).
  add_test(NAME example_loop_closing COMMAND fullslam_loop_closing)
endif()
