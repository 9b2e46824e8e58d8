# The agent that runs on the robot. One library target per folder:
#   sim/   sonomap_sim        scenario, world, acoustic/laser/odometry simulation
#   io/    sonomap_agent_io   recording directories
#   doa/            sonomap_doa           STFT, SRP, SRP-PHAT, MUSIC, peaks (pure math)
#   localization/   sonomap_localization  particle filter on the prior map
#   seams/          sonomap_seams         the SensorSource and FrameSink seams (sources: simulator, recording, live ALSA, the ROS stream)
#   frames/         sonomap_frames        the frame pipeline: DoA + pose + lasers -> v1::Frame
#   uplink/         sonomap_uplink        spool + WebSocket client to sonomap-server
#   capture/        sonomap_capture       live audio (ALSA) as a SensorSource
#   bag/            sonomap_bag           ROS 1 bags read without ROS, imported to recordings
# and the engines of mapping/ (sonomap_mapping) for `sources`, offline.
add_subdirectory(sim)
add_subdirectory(io)
add_subdirectory(doa)
add_subdirectory(localization)
add_subdirectory(seams)
add_subdirectory(frames)
add_subdirectory(uplink)
add_subdirectory(capture)
add_subdirectory(bag)

add_executable(sonomap-agent main.cpp commands.cpp commands/command_common.cpp commands/agent_run.cpp commands/doa.cpp
  commands/frames.cpp commands/import.cpp commands/inspect.cpp commands/map.cpp commands/record.cpp commands/send.cpp commands/sources.cpp commands/world.cpp outputs.cpp)
sonomap_expose(sonomap-agent robot_agent)  # the program links every folder of the agent
target_compile_definitions(sonomap-agent PRIVATE SONOMAP_SCENARIO_DIR="${CMAKE_CURRENT_SOURCE_DIR}/scenarios")
target_link_libraries(sonomap-agent PRIVATE sonomap_common sonomap_sim sonomap_agent_io sonomap_doa sonomap_frames sonomap_uplink sonomap_capture sonomap_bag sonomap_mapping
  OpenCV::core OpenCV::imgproc OpenCV::imgcodecs)
