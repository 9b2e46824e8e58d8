# End-to-end tests: the binaries run as a user runs them.
function(sonomap_integration_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE
    SONOMAP_AGENT="$<TARGET_FILE:sonomap-agent>" SONOMAP_SERVER="$<TARGET_FILE:sonomap-server>")
  add_dependencies(${name} sonomap-agent sonomap-server)
  gtest_discover_tests(${name} WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
    PROPERTIES LABELS "integration" DISCOVERY_TIMEOUT 60)
endfunction()

sonomap_integration_test(agent_integration_test SOURCES agent_test.cpp LIBS sonomap_agent_io)
sonomap_integration_test(live_capture_test SOURCES live_capture_test.cpp LIBS sonomap_agent_io)
sonomap_integration_test(bag_import_test SOURCES bag_import_test.cpp LIBS sonomap_agent_io Boost::json)
sonomap_integration_test(server_integration_test SOURCES server_test.cpp
  LIBS sonomap_storage sonomap_wire sonomap_beast Boost::json)
sonomap_integration_test(uplink_integration_test SOURCES uplink_test.cpp LIBS sonomap_storage sonomap_wire sonomap_beast)
# The bad-input table: tests/bad_input/cases.json, one test per case.
sonomap_integration_test(bad_input_test SOURCES ../bad_input/bad_input_test.cpp LIBS sonomap_agent_io Boost::json)
# A new case is a new test: editing the table rebuilds the test, which
# lists its cases again (gtest_discover_tests runs after each build).
set_property(SOURCE ../bad_input/bad_input_test.cpp APPEND PROPERTY OBJECT_DEPENDS ${PROJECT_SOURCE_DIR}/tests/bad_input/cases.json)
