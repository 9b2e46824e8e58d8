# The server, one library target per folder:
#   storage/   sonomap_storage   SQLite repository, migrations (embedded from migrations/)
#   ingest/    sonomap_ingest    validation of agent messages, the writer thread (group commit)
# net/ and api/ (Beast) come with the rest of the Ingest issue, mapping/ with
# the mapping engines.
add_subdirectory(storage)
add_subdirectory(ingest)

add_executable(sonomap-server main.cpp)
target_link_libraries(sonomap-server PRIVATE sonomap_common)
