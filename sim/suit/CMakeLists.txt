# sim/suit/: the virtual suit hardware (docs/virtual_suit.md): sensor placements and mounting errors on the model
# (suit.h, presets/*.yaml), the magnetic environment (magnetic_environment.h, presets/magnetic/*.yaml) and the IMU
# synthesis from truth kinematics (imu_synthesis.h).
kinetrack_library(kinetrack_sim_suit
  SOURCES yaml_read.cpp suit.cpp magnetic_environment.cpp imu_synthesis.cpp
  DEPS kinetrack_sim kinetrack_sim_errors kinetrack_models kinetrack_config kinetrack_math kinetrack_time
       yaml-cpp fmt::fmt nlohmann_json::nlohmann_json)
# suit_preset_dir(), magnetic_preset_dir() -> <source>/sim/suit/presets[/magnetic]
target_compile_definitions(kinetrack_sim_suit PRIVATE KINETRACK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
