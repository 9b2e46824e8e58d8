# sonomap_net: the Beast listener and sessions, auth.
add_library(sonomap_net STATIC server.cpp auth.cpp)
target_link_libraries(sonomap_net PUBLIC sonomap_api sonomap_beast sonomap_common)
