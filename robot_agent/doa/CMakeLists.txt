# sonomap_doa: STFT, steering, SRP, SRP-PHAT, MUSIC, peaks. Pure math:
# Eigen and FFTW, and the sensor types for its options and peaks; no I/O,
# no threads, no allocation per frame.
add_library(sonomap_doa STATIC stft.cpp steering.cpp harmonic_steering.cpp hermitian_tridiagonal.cpp peaks.cpp
                               doa_pipeline.cpp)
sonomap_expose(sonomap_doa robot_agent/doa)
target_link_libraries(sonomap_doa PUBLIC sonomap_sensor Eigen3::Eigen PkgConfig::FFTW3)
# At -O2 GCC 12 vectorises a loop only where its trip count is a known
# multiple of the vector width ("very cheap"): the per-bin loops here (a
# band's bin count, a window's samples) stayed scalar. The dynamic model
# vectorises them with a remainder loop; element-wise, so the same numbers.
# sonomap-bench-doa: SRP 6.8 -> 5.0 ms per second of audio on its own.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  target_compile_options(sonomap_doa PRIVATE -fvect-cost-model=dynamic)
endif()
