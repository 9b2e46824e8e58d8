# sonomap_proto: the wire and storage schema, generated once.
set(SONOMAP_PROTOS
  sonomap/v1/geometry.proto
  sonomap/v1/map.proto
  sonomap/v1/sensors.proto
  sonomap/v1/agent.proto
  sonomap/v1/viewer.proto
)
set(generated)
foreach(proto ${SONOMAP_PROTOS})
  get_filename_component(stem ${proto} NAME_WE)
  get_filename_component(dir ${proto} DIRECTORY)
  set(out ${CMAKE_CURRENT_BINARY_DIR}/${dir}/${stem})
  add_custom_command(
    OUTPUT ${out}.pb.cc ${out}.pb.h
    COMMAND protobuf::protoc --cpp_out=${CMAKE_CURRENT_BINARY_DIR} -I ${CMAKE_CURRENT_SOURCE_DIR} ${proto}
    DEPENDS ${proto} protobuf::protoc
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
    COMMENT "protoc ${proto}")
  list(APPEND generated ${out}.pb.cc)
endforeach()
add_library(sonomap_proto STATIC ${generated})
# Generated code is not ours to warn about.
target_compile_options(sonomap_proto PRIVATE -Wno-error -w)
target_include_directories(sonomap_proto PUBLIC ${PROJECT_BINARY_DIR} ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(sonomap_proto PUBLIC protobuf::libprotobuf)
