fullslam_add_test(optimize_cli_test optimize_cli_test.cc)
target_compile_definitions(optimize_cli_test PRIVATE FULLSLAM_CLI="$<TARGET_FILE:fullslam_cli>")
target_link_libraries(optimize_cli_test PRIVATE nlohmann_json::nlohmann_json)
add_dependencies(optimize_cli_test fullslam_cli)

# The installed package works for an outside project (find_package).
add_test(NAME consumer_find_package
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/consumer_test.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(consumer_find_package PROPERTIES TIMEOUT 300 COST 500)

# data/ is exactly what data/make_data.sh writes (the simulator is seeded).
add_test(NAME data_is_reproducible
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/data_reproducible_test.sh $<TARGET_FILE:fullslam_cli>
                 ${PROJECT_SOURCE_DIR}/data)

# Every subcommand over a corpus of hostile invocations (cli_property_test.cc).
fullslam_add_test(cli_property_test cli_property_test.cc COST 1000)
target_compile_definitions(cli_property_test PRIVATE FULLSLAM_CLI="$<TARGET_FILE:fullslam_cli>")
target_link_libraries(cli_property_test PRIVATE nlohmann_json::nlohmann_json)
add_dependencies(cli_property_test fullslam_cli)
