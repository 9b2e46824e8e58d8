# The agent that runs on the robot; one library target per folder
# (sim/, doa/, localization/, io/, uplink/) as they arrive.
add_executable(sonomap-agent main.cpp)
target_link_libraries(sonomap-agent PRIVATE sonomap_common)
