# Benchmarks (Google Benchmark): speed targets are shown here, as ratios in
# one run, never in timed unit tests. Run with `make bench`.
add_executable(sonomap-bench-sim sim_bench.cpp)
target_compile_definitions(sonomap-bench-sim PRIVATE SONOMAP_SOURCE_DIR_DEFAULT="${PROJECT_SOURCE_DIR}")
target_link_libraries(sonomap-bench-sim PRIVATE sonomap_sim benchmark::benchmark)

add_executable(sonomap-bench-doa doa_bench.cpp)
target_link_libraries(sonomap-bench-doa PRIVATE sonomap_doa benchmark::benchmark)

add_executable(sonomap-bench-localization localization_bench.cpp)
target_compile_definitions(sonomap-bench-localization PRIVATE SONOMAP_SOURCE_DIR_DEFAULT="${PROJECT_SOURCE_DIR}")
target_link_libraries(sonomap-bench-localization PRIVATE sonomap_frames sonomap_sim benchmark::benchmark)

add_executable(sonomap-bench-ingest ingest_bench.cpp socket_bytes.cpp)
target_link_libraries(sonomap-bench-ingest PRIVATE sonomap_wire sonomap_beast sonomap_sqlite)
target_compile_definitions(sonomap-bench-ingest PRIVATE SONOMAP_SERVER="$<TARGET_FILE:sonomap-server>")
add_dependencies(sonomap-bench-ingest sonomap-server)

add_executable(sonomap-bench-mapping mapping_bench.cpp)
target_link_libraries(sonomap-bench-mapping PRIVATE sonomap_mapping benchmark::benchmark)

foreach(bench sonomap-bench-sim sonomap-bench-doa sonomap-bench-localization sonomap-bench-ingest sonomap-bench-mapping)
  target_include_directories(${bench} PRIVATE ${PROJECT_SOURCE_DIR})
endforeach()
