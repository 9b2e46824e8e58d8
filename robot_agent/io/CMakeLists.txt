# sonomap_agent_io: recording directories (WAV via libsndfile, CSV, map).
add_library(sonomap_agent_io STATIC recording.cpp frame_file.cpp)
target_link_libraries(sonomap_agent_io
  PUBLIC sonomap_common sonomap_sim PkgConfig::SNDFILE
  PRIVATE Boost::json)
