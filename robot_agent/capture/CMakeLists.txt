# sonomap_capture: live audio as a SensorSource: the capture device
# seam, its ALSA implementation (alsa-lib), the sample clock. Never the
# simulator or the recording reader.
add_library(sonomap_capture STATIC array_file.cpp sample_clock.cpp live_source.cpp alsa_device.cpp)
sonomap_expose(sonomap_capture robot_agent/capture)
target_link_libraries(sonomap_capture PUBLIC sonomap_common sonomap_sensor sonomap_seams PRIVATE PkgConfig::ALSA)
