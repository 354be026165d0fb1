# Fuzz targets. With FULLSLAM_FUZZ=ON (clang) they link libFuzzer; always they
# are also built with replay_main.cc and replay their seeds and every past
# crash (tests/fuzz/regressions/<target>/) under ctest.
set(FULLSLAM_FUZZ_SEEDS ${PROJECT_SOURCE_DIR}/tests/data ${PROJECT_SOURCE_DIR}/data)

function(fullslam_add_fuzzer name source)
  cmake_parse_arguments(ARG "" "LIBRARY" "SEEDS" ${ARGN})
  if(NOT ARG_LIBRARY)
    set(ARG_LIBRARY fullslam::io)
  endif()
  set(seeds ${FULLSLAM_FUZZ_SEEDS} ${ARG_SEEDS})
  add_executable(${name}_replay ${source} replay_main.cc)
  target_link_libraries(${name}_replay PRIVATE ${ARG_LIBRARY})
  fullslam_set_warnings(${name}_replay)
  fullslam_set_sanitizers(${name}_replay NO_FUZZ_COVERAGE)
  add_test(NAME ${name}_replays_seeds_and_regressions
           COMMAND ${name}_replay ${seeds}
                   ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
  if(FULLSLAM_FUZZ)
    add_executable(${name} ${source})
    target_link_libraries(${name} PRIVATE ${ARG_LIBRARY})
    target_compile_options(${name} PRIVATE -fsanitize=fuzzer)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
    fullslam_set_sanitizers(${name})
  endif()
endfunction()

fullslam_add_fuzzer(graph_reader_fuzzer graph_reader_fuzzer.cc)
# The TORO dialects (VERTEX2/EDGE2 in both information orders, EQUIV,
# VERTEX3/EDGE3) go through the same reader: the same target, seeded with
# TORO files only, so the fuzzer explores those tags.
fullslam_add_fuzzer(toro_reader_fuzzer graph_reader_fuzzer.cc SEEDS ${CMAKE_CURRENT_SOURCE_DIR}/toro_seeds)
fullslam_add_fuzzer(sensor_log_fuzzer sensor_log_fuzzer.cc)
# The CARMEN importer, fed as text (ImportCarmen's stream overload), seeded
# with small CARMEN logs.
fullslam_add_fuzzer(carmen_import_fuzzer carmen_import_fuzzer.cc SEEDS ${CMAKE_CURRENT_SOURCE_DIR}/carmen_seeds)
# The option parser of every subcommand (needs the tools' command library).
if(TARGET fullslam_commands)
  fullslam_add_fuzzer(cli_options_fuzzer cli_options_fuzzer.cc LIBRARY fullslam_commands
                      SEEDS ${CMAKE_CURRENT_SOURCE_DIR}/cli_seeds)
endif()
