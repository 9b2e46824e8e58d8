# sonomap_mapping: the engine interface, cell keys and change sets, and the
# engines: intensity (paper 1); raytrace, raytrace_plain and triangulation (paper 2). Pure: no networking, no storage, no threads.
add_library(sonomap_mapping STATIC mapping_engine.cpp engines.cpp layer_render.cpp colour_policy.cpp offline_site.cpp intensity_engine.cpp array_response.cpp map_source_json.cpp scan_peaks.cpp
            source_changes.cpp source_fusion.cpp audio_rays.cpp source_clustering.cpp raytrace_engine.cpp triangulation_engine.cpp)
sonomap_expose(sonomap_mapping mapping)
target_link_libraries(sonomap_mapping PUBLIC sonomap_common sonomap_sensor)
