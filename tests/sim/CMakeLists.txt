kinetrack_test(sim_test SOURCES trajectory_test.cpp skeleton_mapping_test.cpp motion_truth_test.cpp path_test.cpp
  session_truth_test.cpp lowpass_test.cpp DEPS kinetrack_sim)
kinetrack_test(simulation_test SOURCES simulation_test.cpp DEPS kinetrack_simulation)
