# io/: file formats at the boundary (CSV readers/writers); frame conventions convert here.
kinetrack_library(kinetrack_io
  SOURCES csv.cpp imu_csv.cpp orientation_csv.cpp bvh.cpp
          recording_metadata.cpp recording_writer.cpp recording_reader.cpp
          import_csv_folder.cpp import_mtmanager.cpp body_kinematics.cpp
  DEPS kinetrack_math kinetrack_time kinetrack_config kinetrack_models fmt::fmt nlohmann_json::nlohmann_json ZLIB::ZLIB)
