# eval/: accuracy metrics against ground truth (BROAD orientation metrics; full-body kinematics metrics).
kinetrack_library(kinetrack_eval
  SOURCES orientation_metrics.cpp body_metrics.cpp
  DEPS kinetrack_math kinetrack_io kinetrack_models fmt::fmt nlohmann_json::nlohmann_json)
