# sonomap_localization: Monte Carlo localisation on the prior map.
add_library(sonomap_localization STATIC particle_filter.cpp)
sonomap_expose(sonomap_localization robot_agent/localization)
target_link_libraries(sonomap_localization PUBLIC sonomap_common PRIVATE OpenCV::core OpenCV::imgproc)
