# The `fullslam` Python module (docs/python.md): the pybind11 extension
# fullslam._fullslam plus the pure-Python package around it, laid out in
# ${CMAKE_BINARY_DIR}/python/fullslam so that PYTHONPATH=build/python imports it
# from the build tree, and installed by `cmake --install` to
# ${CMAKE_INSTALL_PREFIX}/${FULLSLAM_PYTHON_INSTALL_DIR}.

# The interpreter: Debian's /usr/bin/python3 where it exists (its numpy, pytest and
# matplotlib are the Debian packages the quick start installs), else whatever
# FindPython finds first; -DPython3_EXECUTABLE=... overrides either.
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "Python interpreter for the bindings")
endif()
find_package(Python3 COMPONENTS Interpreter Development.Module)
if(NOT Python3_FOUND)
  message(STATUS "fullslam Python bindings: off (no Python 3 interpreter with its development "
                 "headers; Debian: apt-get install python3-dev)")
  return()
endif()
# pybind11's config sees Python3_FOUND and uses FindPython's targets (pybind11NewTools).
find_package(pybind11 2.6 CONFIG QUIET)
if(NOT pybind11_FOUND)
  message(STATUS "fullslam Python bindings: off (pybind11 not found; Debian: apt-get install "
                 "pybind11-dev python3-pybind11, or -DFULLSLAM_PYTHON=OFF to silence this)")
  return()
endif()

# NO_EXTRAS: no link-time optimisation (minutes of linking on two cores for nothing measurable).
pybind11_add_module(fullslam_python MODULE NO_EXTRAS
  src/module.cc src/common.cc src/geometry.cc src/graph.cc src/graph_class.cc
  src/custom_factor.cc src/io.cc src/optimizer.cc src/optimizer_class.cc src/mapper.cc
  src/simulation.cc src/estimators.cc src/eval.cc)
target_link_libraries(fullslam_python PRIVATE fullslam::fullslam)
fullslam_set_warnings(fullslam_python)
# Two unity batches (one per core): every binding file parses pybind11, Eigen
# and the library's headers, so compiling them in two translation units
# instead of thirteen saves minutes of a cold build on two cores.
set_target_properties(fullslam_python PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 7)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  # GCC 12 reports pybind11's Eigen type casters of fixed-size matrices (moved from
  # a value it builds in every branch) as maybe-uninitialized: a false positive.
  target_compile_options(fullslam_python PRIVATE -Wno-maybe-uninitialized)
endif()
set(FULLSLAM_PYTHON_PACKAGE_DIR ${CMAKE_BINARY_DIR}/python/fullslam)
set_target_properties(fullslam_python PROPERTIES
  OUTPUT_NAME _fullslam
  LIBRARY_OUTPUT_DIRECTORY ${FULLSLAM_PYTHON_PACKAGE_DIR})

# The pure-Python files, copied beside the extension at build time.
set(FULLSLAM_PYTHON_FILES fullslam/__init__.py fullslam/__init__.pyi fullslam/py.typed)
set(copied)
foreach(file ${FULLSLAM_PYTHON_FILES})
  add_custom_command(OUTPUT ${CMAKE_BINARY_DIR}/python/${file}
    COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_SOURCE_DIR}/${file}
            ${CMAKE_BINARY_DIR}/python/${file}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${file})
  list(APPEND copied ${CMAKE_BINARY_DIR}/python/${file})
endforeach()
add_custom_target(fullslam_python_files ALL DEPENDS ${copied})
add_dependencies(fullslam_python fullslam_python_files)

# Installed to lib/pythonX.Y/dist-packages under the prefix when the interpreter's
# own packages live in dist-packages (Debian: /usr/local/lib/python3.11/dist-packages
# is on its sys.path), else lib/pythonX.Y/site-packages.
execute_process(
  COMMAND ${Python3_EXECUTABLE} -c "import sysconfig; print(sysconfig.get_path('platlib'))"
  OUTPUT_VARIABLE python_platlib OUTPUT_STRIP_TRAILING_WHITESPACE)
get_filename_component(python_packages_name "${python_platlib}" NAME)
if(NOT python_packages_name STREQUAL "dist-packages")
  set(python_packages_name site-packages)
endif()
set(FULLSLAM_PYTHON_INSTALL_DIR
  "lib/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/${python_packages_name}"
  CACHE STRING "Where `cmake --install` puts the fullslam package (relative to the prefix)")
install(TARGETS fullslam_python LIBRARY DESTINATION ${FULLSLAM_PYTHON_INSTALL_DIR}/fullslam)
install(FILES ${FULLSLAM_PYTHON_FILES} DESTINATION ${FULLSLAM_PYTHON_INSTALL_DIR}/fullslam)
message(STATUS "fullslam Python bindings: ${Python3_EXECUTABLE} (${Python3_VERSION}), pybind11 "
               "${pybind11_VERSION}; import with PYTHONPATH=${CMAKE_BINARY_DIR}/python; installs "
               "to ${CMAKE_INSTALL_PREFIX}/${FULLSLAM_PYTHON_INSTALL_DIR}/fullslam")

# The marginals reference for the tests: the C++ Optimizer and Mapper on a graph.
if(FULLSLAM_BUILD_TESTS)
  add_executable(fullslam_python_marginals_reference tests/marginals_reference.cc)
  target_link_libraries(fullslam_python_marginals_reference PRIVATE fullslam::fullslam)
  fullslam_set_warnings(fullslam_python_marginals_reference)
  add_subdirectory(tests)
endif()
