# sonomap_api: REST handlers and metrics, transport-free. The OpenAPI
# document (openapi.json) is embedded at build time.
set(openapi ${CMAKE_CURRENT_BINARY_DIR}/openapi_embedded.cpp)
add_custom_command(
  OUTPUT ${openapi}
  COMMAND ${CMAKE_COMMAND} -DIN=${CMAKE_CURRENT_SOURCE_DIR}/openapi.json -DOUT=${openapi} -DNAME=kOpenApiJson
          -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_file.cmake
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/openapi.json ${CMAKE_CURRENT_SOURCE_DIR}/embed_file.cmake
  COMMENT "Embedding openapi.json")
add_library(sonomap_api STATIC rest.cpp rest_sites.cpp rest_sources.cpp rest_layers.cpp rest_jobs.cpp rest_timeline.cpp rest_session_frames.cpp rest_util.cpp metrics.cpp
  zip.cpp ${openapi})
sonomap_expose(sonomap_api server/api)
target_link_libraries(sonomap_api PUBLIC sonomap_storage sonomap_mapping sonomap_wire PRIVATE Boost::json)
