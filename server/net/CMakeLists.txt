# sonomap_net: the Beast listener, HTTP, agent and viewer WebSocket sessions,
# the shared state with the registry of live sessions, auth. Only Beast
# sessions: the viewers' publisher is server/live.
add_library(sonomap_net STATIC server.cpp listener.cpp http_session.cpp agent_session.cpp static_files.cpp auth.cpp
  request_checks.cpp viewer_session.cpp peer_directory.cpp)
sonomap_expose(sonomap_net server/net)
target_link_libraries(sonomap_net PUBLIC sonomap_api sonomap_ingest sonomap_live sonomap_beast sonomap_common PRIVATE Boost::json)
