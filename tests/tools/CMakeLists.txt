fullslam_add_test(optimize_cli_test optimize_cli_test.cc)
target_compile_definitions(optimize_cli_test PRIVATE FULLSLAM_CLI="$<TARGET_FILE:fullslam_cli>")
target_link_libraries(optimize_cli_test PRIVATE nlohmann_json::nlohmann_json)
add_dependencies(optimize_cli_test fullslam_cli)

# The installed package works for an outside project (find_package).
add_test(NAME consumer_find_package
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/consumer_test.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(consumer_find_package PROPERTIES TIMEOUT 300)

# data/demo_manhattan.g2o is exactly what its generator writes.
add_test(NAME demo_data_is_reproducible
         COMMAND ${CMAKE_COMMAND} -DGENERATOR=$<TARGET_FILE:fullslam_make_demo_graph>
                 -DEXPECTED=${PROJECT_SOURCE_DIR}/data/demo_manhattan.g2o
                 -DOUTPUT=${CMAKE_CURRENT_BINARY_DIR}/demo_manhattan.regenerated.g2o
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/compare_generated.cmake)
