# sonomap_frames: the frame pipeline (DoA + localisation + time alignment ->
# sensor::Frame) and the agent's frame sinks.
add_library(sonomap_frames STATIC frame_builder.cpp agent_loop.cpp)
sonomap_expose(sonomap_frames robot_agent/frames)
target_link_libraries(sonomap_frames PUBLIC sonomap_common sonomap_sensor sonomap_seams sonomap_doa sonomap_localization sonomap_wire)
