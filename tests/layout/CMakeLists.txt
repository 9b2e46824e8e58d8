# A forbidden include fails to build: each case is an object library that is
# never part of the normal build; the test builds it and expects the compiler
# to report the header as missing (not any other failure).
function(sonomap_forbidden_include name source library header)
  add_library(${name} OBJECT EXCLUDE_FROM_ALL ${source})
  target_link_libraries(${name} PRIVATE ${library})
  add_test(NAME layout.${name}
    COMMAND ${CMAKE_COMMAND} --build ${CMAKE_BINARY_DIR} --target ${name})
  # One build of the tree at a time: two at once may both re-run CMake.
  set_tests_properties(layout.${name} PROPERTIES LABELS "layout" RESOURCE_LOCK build_tree
    PASS_REGULAR_EXPRESSION "${header}: No such file or directory")
endfunction()

sonomap_forbidden_include(doa_cannot_include_storage doa_includes_storage.cpp sonomap_doa "server/storage/database.h")
sonomap_forbidden_include(io_cannot_include_sim io_includes_sim.cpp sonomap_agent_io "robot_agent/sim/simulator.h")
# The engines run offline and in the server: no storage, no networking, no
# generated protobuf (system headers such as Boost.Beast's cannot be hidden this
# way; the engines link neither sonomap_beast nor sonomap_proto).
sonomap_forbidden_include(mapping_cannot_include_proto mapping_includes_proto.cpp sonomap_mapping "proto/sonomap/v1/agent.pb.h")
sonomap_forbidden_include(mapping_cannot_include_wire mapping_includes_wire.cpp sonomap_mapping "wire/validation.h")
sonomap_forbidden_include(mapping_cannot_include_storage mapping_includes_storage.cpp sonomap_mapping "server/storage/database.h")
sonomap_forbidden_include(mapping_cannot_include_networking mapping_includes_networking.cpp sonomap_mapping "server/net/server.h")
sonomap_forbidden_include(sensor_cannot_include_proto sensor_includes_proto.cpp sonomap_sensor "proto/sonomap/v1/sensors.pb.h")

# The default build is optimised: every compile of a RelWithAsserts tree has
# an -O level (a fresh configure once left the type's flags empty, and CI's
# "release" tests ran at -O0, up to 190 times slower).
if(CMAKE_BUILD_TYPE STREQUAL "RelWithAsserts")
  add_test(NAME layout.release_is_optimised
    COMMAND ${CMAKE_COMMAND} -DCOMMANDS=${CMAKE_BINARY_DIR}/compile_commands.json -P ${CMAKE_CURRENT_SOURCE_DIR}/optimised_test.cmake)
  set_tests_properties(layout.release_is_optimised PROPERTIES LABELS "layout")
endif()
