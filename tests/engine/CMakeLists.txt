kinetrack_test(math_test SOURCES math/so3_test.cpp math/frames_test.cpp math/euler_test.cpp DEPS kinetrack_math)
kinetrack_test(core_test SOURCES core/state_test.cpp core/eskf_test.cpp core/chi2_test.cpp DEPS kinetrack_core)
kinetrack_test(ahrs_test SOURCES ahrs/ahrs_test.cpp ahrs/ahrs_broad_test.cpp ahrs/ahrs_measurements_test.cpp DEPS kinetrack_ahrs kinetrack_io kinetrack_eval)
add_subdirectory(time)
