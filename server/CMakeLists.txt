# The server: mapping/ (pure math), storage/ (SQLite), net/ and api/ (Beast)
# arrive with the Ingest and mapping issues, one library target each.
add_executable(sonomap-server main.cpp)
target_link_libraries(sonomap-server PRIVATE sonomap_common)
