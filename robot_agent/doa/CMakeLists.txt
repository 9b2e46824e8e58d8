# sonomap_doa: STFT, steering, SRP, SRP-PHAT, MUSIC, peaks. Pure math:
# Eigen and FFTW, and the sensor types for its options and peaks; no I/O,
# no threads, no allocation per frame.
add_library(sonomap_doa STATIC stft.cpp steering.cpp peaks.cpp doa_pipeline.cpp)
sonomap_expose(sonomap_doa robot_agent/doa)
target_link_libraries(sonomap_doa PUBLIC sonomap_sensor Eigen3::Eigen PkgConfig::FFTW3)
