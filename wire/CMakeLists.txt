# sonomap_wire: the native types' wire form (ToProto/FromProto of the grid,
# poses and sensor types), the checks of what arrives on the wire (a Hello,
# and a Frame against its session) and the frames file (frame_file.h). The
# only folder besides proto/ whose headers include generated protobuf code;
# the mapping engines cannot see it.
add_library(sonomap_wire STATIC frame_file.cpp map_conversions.cpp sensor_conversions.cpp validation.cpp)
sonomap_expose(sonomap_wire wire)
target_link_libraries(sonomap_wire PUBLIC sonomap_common sonomap_sensor sonomap_proto PRIVATE PkgConfig::ZSTD)
