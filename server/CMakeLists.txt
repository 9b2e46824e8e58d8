# The server, one library target per folder:
#   storage/   sonomap_storage   SQLite repository, migrations (embedded from migrations/)
#   ingest/    sonomap_ingest    validation of agent messages, the writer thread (group commit)
#   api/       sonomap_api       REST handlers and metrics (transport-free)
#   net/       sonomap_net       Beast listener and HTTP sessions, auth
# The agent WebSocket endpoint comes with the rest of the Ingest issue,
# mapping/ with the mapping engines.
add_subdirectory(storage)
add_subdirectory(ingest)
add_subdirectory(api)
add_subdirectory(net)

add_executable(sonomap-server main.cpp)
sonomap_expose(sonomap-server server)  # the program links every folder of the server
target_link_libraries(sonomap-server PRIVATE sonomap_common sonomap_net sonomap_ingest sonomap_api)
