# sonomap_frames: the frame pipeline (DoA + localisation + time alignment -> v1::Frame).
add_library(sonomap_frames STATIC frame_builder.cpp)
target_link_libraries(sonomap_frames PUBLIC sonomap_common sonomap_sensors sonomap_doa sonomap_localization sonomap_proto)
