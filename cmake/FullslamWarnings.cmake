# fullslam_set_warnings(target [TIDY_SOURCES]): the project's warning set, per
# target (KISS-ICP style). TIDY_SOURCES marks the targets built from the
# sources clang-tidy checks (src/, tools/): they also get the warnings that
# stand in for clang-tidy checks that are off (.clang-tidy); a reserved
# identifier is an error under clang whatever FULLSLAM_WERROR says.
function(fullslam_set_warnings target)
  cmake_parse_arguments(ARG "TIDY_SOURCES" "" "" ${ARGN})
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wconversion)
    if(ARG_TIDY_SOURCES)
      target_compile_options(${target} PRIVATE -Wzero-as-null-pointer-constant -Wredundant-decls)
      if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
        target_compile_options(${target} PRIVATE -Werror=reserved-identifier)
      endif()
    endif()
    if(FULLSLAM_WERROR)
      target_compile_options(${target} PRIVATE -Werror)
    endif()
  endif()
endfunction()
