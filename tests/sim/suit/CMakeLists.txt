# Tests of sim/suit/: the suit file and mounting, the magnetic environment, and the IMU synthesis self-consistency
# (strapdown of the synthesised signals over the bundled CMU walk reproduces the truth).
kinetrack_test(sim_suit_test SOURCES suit_test.cpp magnetic_environment_test.cpp imu_synthesis_test.cpp
  DEPS kinetrack_sim_suit)
