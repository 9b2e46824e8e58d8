sonomap_test(sim_test
  SOURCES scenario_test.cpp world_test.cpp acoustics_test.cpp motion_test.cpp world_generator_test.cpp
    late_reverberation_test.cpp
  LIBS sonomap_sim Boost::json PkgConfig::SNDFILE)
