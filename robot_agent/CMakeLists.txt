# The agent that runs on the robot. One library target per folder:
#   sim/   sonomap_sim        scenario, world, acoustic/laser/odometry simulation
#   io/    sonomap_agent_io   recording directories
#   doa/   sonomap_doa        STFT, SRP, SRP-PHAT, MUSIC, peaks (pure math)
# localization/ and uplink/ arrive with their issues.
add_subdirectory(sim)
add_subdirectory(io)
add_subdirectory(doa)

add_executable(sonomap-agent main.cpp commands.cpp)
target_compile_definitions(sonomap-agent PRIVATE SONOMAP_SCENARIO_DIR="${CMAKE_CURRENT_SOURCE_DIR}/scenarios")
target_link_libraries(sonomap-agent PRIVATE sonomap_common sonomap_sim sonomap_agent_io sonomap_doa
  OpenCV::core OpenCV::imgproc OpenCV::imgcodecs)
