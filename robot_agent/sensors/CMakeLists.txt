# sonomap_sensors: the SensorSource seam. The simulator (robot_agent/sim), a
# recording (robot_agent/io) and live drivers implement it; nothing here
# depends on any of them.
add_library(sonomap_sensors STATIC sensor_source.cpp)
sonomap_expose(sonomap_sensors robot_agent/sensors)
target_link_libraries(sonomap_sensors PUBLIC sonomap_common sonomap_sensor)
