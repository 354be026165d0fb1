# A project outside fullslam that finds the installed package and links it:
# the smallest program, a loop-closing pipeline that survives a false loop
# closure (every outlier method), and a custom factor written here.
cmake_minimum_required(VERSION 3.16)
project(fullslam_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(fullslam 0.1 REQUIRED)
foreach(program consumer robust_mapper range_only)
  if(program STREQUAL consumer)
    add_executable(consumer main.cc)
  else()
    add_executable(${program} ${program}.cc)
  endif()
  target_link_libraries(${program} PRIVATE fullslam::fullslam)
  # examples/custom_factors: a factor written outside the library, shared
  # with examples/loop_closing.
  target_include_directories(${program} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/..)
endforeach()
