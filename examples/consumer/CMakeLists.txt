# A project outside fullslam that finds the installed package and links it.
cmake_minimum_required(VERSION 3.16)
project(fullslam_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(fullslam 0.1 REQUIRED)
add_executable(consumer main.cc)
target_link_libraries(consumer PRIVATE fullslam::fullslam)
