# fullslam_benchmarks: Google Benchmark figures (built by default, not run by ctest).
find_package(benchmark REQUIRED)
add_executable(fullslam_benchmarks ekf_benchmark.cc estimators_benchmark.cc extraction_benchmark.cc marginals_benchmark.cc
                                  scan_matching_benchmark.cc occupancy_grid_benchmark.cc)
target_link_libraries(fullslam_benchmarks PRIVATE fullslam::fullslam benchmark::benchmark)
target_compile_definitions(fullslam_benchmarks PRIVATE FULLSLAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# Shares the dataset lookup of the tests (tests/testing/datasets.h).
target_include_directories(fullslam_benchmarks PRIVATE ${PROJECT_SOURCE_DIR}/tests)
fullslam_set_warnings(fullslam_benchmarks)

# fullslam_replay_benchmark: incremental solving against the batch solve
# (a plain program: one row per graph file, figures printed).
add_executable(fullslam_replay_benchmark replay_benchmark.cc)
target_link_libraries(fullslam_replay_benchmark PRIVATE fullslam::fullslam)
fullslam_set_warnings(fullslam_replay_benchmark)
