# The server, one library target per folder:
#   storage/   sonomap_storage   SQLite repository, migrations (embedded from migrations/)
# net/ and api/ (Beast) come with the rest of the Ingest issue, mapping/ with
# the mapping engines.
add_subdirectory(storage)

add_executable(sonomap-server main.cpp)
target_link_libraries(sonomap-server PRIVATE sonomap_common)
