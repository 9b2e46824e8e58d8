# A forbidden include fails to build: each case is an object library that is
# never part of the normal build; the test builds it and expects the compiler
# to report the header as missing (not any other failure).
function(sonomap_forbidden_include name source library header)
  add_library(${name} OBJECT EXCLUDE_FROM_ALL ${source})
  target_link_libraries(${name} PRIVATE ${library})
  add_test(NAME layout.${name}
    COMMAND ${CMAKE_COMMAND} --build ${CMAKE_BINARY_DIR} --target ${name})
  set_tests_properties(layout.${name} PROPERTIES LABELS "layout"
    PASS_REGULAR_EXPRESSION "${header}: No such file or directory")
endfunction()

sonomap_forbidden_include(doa_cannot_include_storage doa_includes_storage.cpp sonomap_doa "server/storage/database.h")
sonomap_forbidden_include(io_cannot_include_sim io_includes_sim.cpp sonomap_agent_io "robot_agent/sim/simulator.h")
