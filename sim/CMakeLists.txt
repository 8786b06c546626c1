# sim/: the virtual suit. This step: the truth kinematics of every model segment from a motion-capture clip (a
# skeleton mapping to the model, continuous-time quintic splines on R^3 and SO(3)); docs/motion_truth.md.
kinetrack_library(kinetrack_sim
  SOURCES trajectory.cpp lowpass.cpp skeleton_mapping.cpp motion_truth.cpp path.cpp session_truth.cpp
  DEPS kinetrack_models kinetrack_io kinetrack_math kinetrack_time kinetrack_config yaml-cpp fmt::fmt)
# default_mapping_path("cmu_to_human23") -> <source>/models/mappings/cmu_to_human23.yaml
target_compile_definitions(kinetrack_sim PRIVATE KINETRACK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# The simulate job: a scene (origin, gravity, magnetic environment, path), the session, the suit and the aiding
# devices, written into a native recording and its truth file (docs/simulation.md).
kinetrack_library(kinetrack_simulation
  SOURCES scene.cpp simulation.cpp
  DEPS kinetrack_sim kinetrack_sim_suit kinetrack_sim_aiding kinetrack_io kinetrack_config fmt::fmt)
target_compile_definitions(kinetrack_simulation PRIVATE KINETRACK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
