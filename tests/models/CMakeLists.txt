kinetrack_test(model_test SOURCES model_test.cpp DEPS kinetrack_models)
kinetrack_test(joint_angles_test SOURCES joint_angles_test.cpp DEPS kinetrack_models)
