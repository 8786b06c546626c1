# Tests of sim/aiding/: every aiding stream against its truth, the contact truth, the configuration errors.
kinetrack_test(sim_aiding_test
  SOURCES aiding_config_test.cpp contact_truth_test.cpp aiding_synthesis_test.cpp
  DEPS kinetrack_sim_aiding)
