# sonomap_sensor: the native sensor types shared by the agent and the server
# (audio and laser scans, mountings, array geometry, timed poses, frames, the
# processing options) and their ToProto/FromProto. No I/O.
add_library(sonomap_sensor STATIC sensor.cpp processing_options.cpp proto_conversions.cpp
  wire_validation.cpp)
sonomap_expose(sonomap_sensor sensor)
target_link_libraries(sonomap_sensor PUBLIC sonomap_common sonomap_proto Eigen3::Eigen)
