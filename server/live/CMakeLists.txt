# sonomap_live: the publisher behind /ws/viewer (ViewerHub), transport-free:
# it reads the mapping feed and the database, and sends through ViewerSink,
# which the WebSocket sessions of server/net implement.
add_library(sonomap_live STATIC viewer_hub.cpp)
sonomap_expose(sonomap_live server/live)
target_link_libraries(sonomap_live PUBLIC sonomap_ingest sonomap_storage sonomap_mapping sonomap_common)
