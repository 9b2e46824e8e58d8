# sonomap_sim: scenario loader, world, acoustic image-source simulation,
# lasers, odometry, path following. Links libsndfile only to read
# {"wav": ...} source signals, FFTW for the late reverberant tail.
add_library(sonomap_sim STATIC
  scenario.cpp world.cpp signals.cpp image_sources.cpp acoustic_simulator.cpp motion.cpp simulator.cpp
  simulated_source.cpp world_generator.cpp late_reverberation.cpp)
sonomap_expose(sonomap_sim robot_agent/sim)
target_link_libraries(sonomap_sim
  PUBLIC sonomap_common sonomap_sensor sonomap_seams Eigen3::Eigen
  PRIVATE PkgConfig::SNDFILE PkgConfig::FFTW3)
# The renderer's inner loops are written to vectorise; -O3 lets GCC do it.
set_source_files_properties(acoustic_simulator.cpp late_reverberation.cpp PROPERTIES COMPILE_OPTIONS -O3)
