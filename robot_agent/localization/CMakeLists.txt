# sonomap_localization: Monte Carlo localisation on the prior map.
add_library(sonomap_localization STATIC particle_filter.cpp)
target_link_libraries(sonomap_localization PUBLIC sonomap_common PRIVATE OpenCV::core OpenCV::imgproc)
