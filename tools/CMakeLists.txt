find_package(CLI11 REQUIRED)

# The subcommands as a library: the program below is its main(), and the
# CLI option fuzzer (tests/fuzz) parses with the very same flags.
add_library(fullslam_commands STATIC
  fullslam/commands.cc
  fullslam/cli.cc
  fullslam/optimize_command.cc
  fullslam/simulate_command.cc
  fullslam/import_command.cc
  fullslam/extract_command.cc
  fullslam/ekf_command.cc
  fullslam/eval_command.cc
  fullslam/plot_command.cc
  fullslam/run_command.cc
  fullslam/consistency_command.cc
  fullslam/campaign_command.cc
  fullslam/corrupt_command.cc
  fullslam/run_outputs.cc
  fullslam/run_calibration.cc
  fullslam/laser_run.cc
  fullslam/interrupt.cc)
target_link_libraries(fullslam_commands PUBLIC fullslam::fullslam CLI11::CLI11 nlohmann_json::nlohmann_json)
target_include_directories(fullslam_commands PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
fullslam_set_warnings(fullslam_commands TIDY_SOURCES)
fullslam_set_sanitizers(fullslam_commands)
# Extra compile options for the commands (flags → library → print; the
# work is in the libraries): CI's sanitizer build gives -O0, as for the tests.
set(FULLSLAM_COMMAND_COMPILE_OPTIONS "" CACHE STRING "Extra compile options for the command sources")
target_compile_options(fullslam_commands PRIVATE ${FULLSLAM_COMMAND_COMPILE_OPTIONS})

add_executable(fullslam_cli fullslam/main.cc)
set_target_properties(fullslam_cli PROPERTIES OUTPUT_NAME fullslam)
target_link_libraries(fullslam_cli PRIVATE fullslam_commands)
fullslam_set_warnings(fullslam_cli TIDY_SOURCES)
fullslam_set_sanitizers(fullslam_cli)
install(TARGETS fullslam_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
