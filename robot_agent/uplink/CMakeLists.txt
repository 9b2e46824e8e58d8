# sonomap_uplink: the spool and the WebSocket client to sonomap-server.
add_library(sonomap_uplink STATIC spool.cpp uplink.cpp)
sonomap_expose(sonomap_uplink robot_agent/uplink)
target_link_libraries(sonomap_uplink PUBLIC sonomap_common sonomap_sensor sonomap_seams sonomap_wire sonomap_beast sonomap_sqlite)
