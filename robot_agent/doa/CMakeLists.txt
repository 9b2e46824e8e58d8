# sonomap_doa: STFT, steering, SRP, SRP-PHAT, MUSIC, peaks. Pure math:
# Eigen and FFTW only, no I/O, no threads, no allocation per frame.
add_library(sonomap_doa STATIC doa_options.cpp stft.cpp steering.cpp peaks.cpp doa_pipeline.cpp)
target_link_libraries(sonomap_doa PUBLIC Eigen3::Eigen PkgConfig::FFTW3)
# Only status.h from common (header-only): no link to sonomap_common.
