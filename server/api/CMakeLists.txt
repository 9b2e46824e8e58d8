# sonomap_api: REST handlers and metrics, transport-free.
add_library(sonomap_api STATIC rest.cpp metrics.cpp)
sonomap_expose(sonomap_api server/api)
target_link_libraries(sonomap_api PUBLIC sonomap_storage sonomap_mapping PRIVATE Boost::json)
