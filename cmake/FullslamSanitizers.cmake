# fullslam_set_sanitizers(target): applies FULLSLAM_SANITIZERS (e.g. "address;undefined").
function(fullslam_set_sanitizers target)
  if(FULLSLAM_SANITIZERS)
    list(JOIN FULLSLAM_SANITIZERS "," sanitizers)
    target_compile_options(${target} PRIVATE -fsanitize=${sanitizers} -fno-omit-frame-pointer
                                             -fno-sanitize-recover=all)
    target_link_options(${target} PUBLIC -fsanitize=${sanitizers})
  endif()
  if(FULLSLAM_FUZZ)
    # Coverage feedback for libFuzzer in every library the targets use.
    target_compile_options(${target} PRIVATE -fsanitize=fuzzer-no-link)
  endif()
endfunction()
