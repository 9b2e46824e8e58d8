# sonomap_sensor: the native sensor types shared by the agent and the server
# (audio and laser scans, mountings, array geometry, timed poses, frames, the
# processing options, a session's shape). No I/O and no protobuf: their wire
# form is in wire/.
add_library(sonomap_sensor STATIC sensor.cpp processing_options.cpp)
sonomap_expose(sonomap_sensor sensor)
target_link_libraries(sonomap_sensor PUBLIC sonomap_common Eigen3::Eigen)
