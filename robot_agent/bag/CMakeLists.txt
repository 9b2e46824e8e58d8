# sonomap_bag: ROS 1 bags read without ROS (format 2.0, plain, bz2 or lz4
# chunks), their messages decoded from the definitions they carry, and a
# bag imported to a recording directory. Never the simulator.
add_library(sonomap_bag STATIC ros_message.cpp bag_file.cpp ros_sensors.cpp bag_import.cpp ros_stream.cpp)
sonomap_expose(sonomap_bag robot_agent/bag)
target_link_libraries(sonomap_bag PUBLIC sonomap_common sonomap_sensor sonomap_seams sonomap_agent_io sonomap_capture
  PRIVATE BZip2::BZip2 PkgConfig::LZ4)
