# fullslam_set_sanitizers(target [NO_FUZZ_COVERAGE]): applies FULLSLAM_SANITIZERS
# (e.g. "address;undefined"), and with FULLSLAM_FUZZ libFuzzer's coverage
# instrumentation — wanted in the libraries the fuzz targets link, not in the
# tests (NO_FUZZ_COVERAGE), where it only slows the sanitizer build and suite.
function(fullslam_set_sanitizers target)
  cmake_parse_arguments(ARG "NO_FUZZ_COVERAGE" "" "" ${ARGN})
  if(FULLSLAM_SANITIZERS)
    list(JOIN FULLSLAM_SANITIZERS "," sanitizers)
    target_compile_options(${target} PRIVATE -fsanitize=${sanitizers} -fno-omit-frame-pointer
                                             -fno-sanitize-recover=all)
    target_link_options(${target} PUBLIC -fsanitize=${sanitizers})
  endif()
  if(FULLSLAM_FUZZ AND NOT ARG_NO_FUZZ_COVERAGE)
    # Coverage feedback for libFuzzer in every library the targets use.
    target_compile_options(${target} PRIVATE -fsanitize=fuzzer-no-link)
  endif()
endfunction()
