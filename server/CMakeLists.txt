# The server, one library target per folder:
#   storage/   sonomap_storage   SQLite repository, migrations (embedded from migrations/)
#   ingest/    sonomap_ingest    validation of agent messages, the writer thread (group commit)
#   api/       sonomap_api       REST handlers and metrics (transport-free)
#   live/      sonomap_live      the viewers' publisher (ViewerHub), transport-free
#   net/       sonomap_net       Beast listener, HTTP, agent and viewer sessions, auth
# The engines are mapping/ (sonomap_mapping), shared with the agent's tools.
add_subdirectory(storage)
add_subdirectory(ingest)
add_subdirectory(api)
add_subdirectory(live)
add_subdirectory(net)

add_executable(sonomap-server main.cpp server_settings.cpp)
sonomap_expose(sonomap-server server)  # the program links every folder of the server
target_link_libraries(sonomap-server PRIVATE sonomap_common sonomap_net sonomap_live sonomap_ingest sonomap_api)
