# sonomap_seams: the SensorSource seam. The simulator (robot_agent/sim), a
# recording (robot_agent/io), live ALSA (robot_agent/capture) and the ROS
# stream (robot_agent/bag) implement it; nothing here
# depends on any of them.
add_library(sonomap_seams STATIC sensor_source.cpp)
sonomap_expose(sonomap_seams robot_agent/seams)
target_link_libraries(sonomap_seams PUBLIC sonomap_common sonomap_sensor)
