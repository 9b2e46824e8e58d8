# End-to-end tests: the binaries run as a user runs them.
add_executable(agent_integration_test agent_test.cpp)
target_link_libraries(agent_integration_test PRIVATE sonomap_agent_io GTest::gtest GTest::gtest_main)
target_compile_definitions(agent_integration_test PRIVATE
  SONOMAP_AGENT="$<TARGET_FILE:sonomap-agent>" SONOMAP_SERVER="$<TARGET_FILE:sonomap-server>")
add_dependencies(agent_integration_test sonomap-agent sonomap-server)
gtest_discover_tests(agent_integration_test WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
  PROPERTIES LABELS "integration" DISCOVERY_TIMEOUT 60)

add_executable(server_integration_test server_test.cpp)
target_link_libraries(server_integration_test PRIVATE sonomap_storage sonomap_proto sonomap_beast Boost::json GTest::gtest GTest::gtest_main)
target_compile_definitions(server_integration_test PRIVATE SONOMAP_SERVER="$<TARGET_FILE:sonomap-server>")
add_dependencies(server_integration_test sonomap-server)
gtest_discover_tests(server_integration_test WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
  PROPERTIES LABELS "integration" DISCOVERY_TIMEOUT 60)

add_executable(uplink_integration_test uplink_test.cpp)
target_link_libraries(uplink_integration_test PRIVATE sonomap_storage GTest::gtest GTest::gtest_main)
target_compile_definitions(uplink_integration_test PRIVATE
  SONOMAP_AGENT="$<TARGET_FILE:sonomap-agent>" SONOMAP_SERVER="$<TARGET_FILE:sonomap-server>")
add_dependencies(uplink_integration_test sonomap-agent sonomap-server)
gtest_discover_tests(uplink_integration_test WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
  PROPERTIES LABELS "integration" DISCOVERY_TIMEOUT 60)
