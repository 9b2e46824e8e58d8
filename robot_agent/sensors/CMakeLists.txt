# sonomap_sensors: the SensorSource seam (simulator, recording, live driver).
add_library(sonomap_sensors STATIC sensor_source.cpp)
target_link_libraries(sonomap_sensors PUBLIC sonomap_common sonomap_sim sonomap_agent_io)
