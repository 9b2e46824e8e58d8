# sonomap_net: the Beast listener and sessions, auth.
add_library(sonomap_net STATIC server.cpp auth.cpp)
sonomap_expose(sonomap_net server/net)
target_link_libraries(sonomap_net PUBLIC sonomap_api sonomap_ingest sonomap_beast sonomap_common)
