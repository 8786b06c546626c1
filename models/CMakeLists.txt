# Skeleton models as data (human23, rigid body, ...): the YAML model reader, the anthropometric regression that
# scales a model to a subject, forward kinematics / centre of mass and ISB joint angles as free functions.
kinetrack_library(kinetrack_models
  SOURCES skeleton_model.cpp anthropometry.cpp joint_angles.cpp
  DEPS kinetrack_math kinetrack_config yaml-cpp fmt::fmt)
# default_model_path("human23") -> <source>/models/human23.yaml
target_compile_definitions(kinetrack_models PRIVATE KINETRACK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
