# pytest suites of the Python module, one ctest test per file (so `ctest -j`
# runs them side by side), and the Python examples (headless: Agg backend,
# plots to files). Each sees the build tree's package through PYTHONPATH; the
# shared datasets are found as the C++ tests find them (FULLSLAM_DATASETS, else
# ../shared/datasets beside the source tree) and skipped when absent.
set(python_env
  "PYTHONPATH=${CMAKE_BINARY_DIR}/python"
  "PYTHONDONTWRITEBYTECODE=1"
  "MPLBACKEND=Agg"
  "FULLSLAM_SOURCE_DIR=${PROJECT_SOURCE_DIR}"
  "FULLSLAM_MARGINALS_REFERENCE=$<TARGET_FILE:fullslam_python_marginals_reference>")
if(TARGET fullslam_cli)
  list(APPEND python_env "FULLSLAM_CLI=$<TARGET_FILE:fullslam_cli>")
endif()

file(GLOB python_test_files CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.py)
foreach(file ${python_test_files})
  get_filename_component(name ${file} NAME_WE)
  add_test(NAME python_${name}
    COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${file})
  set_tests_properties(python_${name} PROPERTIES ENVIRONMENT "${python_env}" TIMEOUT 120)
endforeach()

file(GLOB python_examples CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/examples/python/*.py)
foreach(file ${python_examples})
  get_filename_component(name ${file} NAME_WE)
  set(out ${CMAKE_BINARY_DIR}/examples/python/${name})
  add_test(NAME python_example_${name}
    COMMAND ${CMAKE_COMMAND} -E env ${python_env} ${Python3_EXECUTABLE} ${file} --out ${out})
  set_tests_properties(python_example_${name} PROPERTIES TIMEOUT 120)
endforeach()
