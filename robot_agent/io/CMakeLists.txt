# sonomap_agent_io: recording directories (WAV via libsndfile, CSV, meta.json,
# map) and the recording as a SensorSource; the frames file as a frame sink
# (the file itself: wire/frame_file.h). Never the simulator.
add_library(sonomap_agent_io STATIC recording.cpp recording_source.cpp frame_file_sink.cpp)
sonomap_expose(sonomap_agent_io robot_agent/io)
target_link_libraries(sonomap_agent_io PUBLIC sonomap_common sonomap_sensor sonomap_seams sonomap_wire PkgConfig::SNDFILE)
