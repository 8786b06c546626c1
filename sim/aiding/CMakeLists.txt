# sim/aiding/: aiding-sensor synthesis with truth (GNSS, UWB, LPM, barometer, pressure insoles, optical markers) and
# the contact truth of the contact-candidate landmarks (docs/aiding_synthesis.md). Presets in presets/.
kinetrack_library(kinetrack_sim_aiding
  SOURCES aiding_config.cpp contact_truth.cpp aiding_common.cpp gnss_synthesis.cpp uwb_synthesis.cpp
          lpm_synthesis.cpp baro_synthesis.cpp insole_synthesis.cpp marker_synthesis.cpp
  DEPS kinetrack_sim kinetrack_sim_errors kinetrack_config kinetrack_io kinetrack_math GeographicLib::GeographicLib
       nlohmann_json::nlohmann_json fmt::fmt)
# aiding_preset_dir() -> <source>/sim/aiding/presets
target_compile_definitions(kinetrack_sim_aiding PRIVATE KINETRACK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
