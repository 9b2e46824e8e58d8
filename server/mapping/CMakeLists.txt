# sonomap_mapping: the engine interface, cell keys and change sets; the
# mapping engines and their source detection arrive with their issues. Pure:
# no networking, no storage, no threads.
add_library(sonomap_mapping INTERFACE)
sonomap_expose(sonomap_mapping server/mapping)
target_link_libraries(sonomap_mapping INTERFACE sonomap_common sonomap_sensor)
