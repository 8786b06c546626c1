#pragma once
// The kinetrack subcommands. Each returns the process exit code; user errors throw and are reported by main().
#include <cstdint>
#include <string>
#include <vector>

#include "apps/app_config.h"
#include "engine/math/frames.h"
#include "eval/orientation_metrics.h"

namespace kt::app {

// kinetrack orient: IMU CSV -> orientation CSV.
struct OrientOptions {
  std::string imu_path;
  std::string out_path;
  math::GlobalFrame frame = math::GlobalFrame::kNwu;
  std::string config_path;
  bool quiet = false;
};
int run_orient(const OrientOptions& o);

// kinetrack evaluate orientation: BROAD metrics of an estimate against a reference.
struct EvaluateOptions {
  std::string ref_path;
  std::string est_path;
  math::GlobalFrame ref_frame = math::GlobalFrame::kEnu;
  math::GlobalFrame est_frame = math::GlobalFrame::kNwu;
};
int run_evaluate_orientation(const EvaluateOptions& o);

// kinetrack evaluate body: full-body metrics of an estimate (.ktr with body kinematics) against a truth file
// (docs/body_kinematics.md): a table on stdout, the same numbers as JSON when json_path is set.
struct EvaluateBodyOptions {
  std::string truth_path;
  std::string est_path;
  std::string json_path;        // "" = no JSON
  std::string series_path;      // "" = no per-sample error CSV
  std::string phase = "motion";  // a truth phase label, or "all"
  std::string model_path;       // "" = the truth's model (suit.model) from models/
};
int run_evaluate_body(const EvaluateBodyOptions& o);

// kinetrack simulate: the virtual suit on a BVH clip -> recording + truth (docs/simulation.md).
struct SimulateOptions {
  std::vector<std::string> motion_paths;  // the first, then the chained ones
  int repeat = 1;
  double duration_s = 0.0;
  std::string suit = "full_body";
  std::string aiding;  // "" = none
  std::string scene;   // --path: a scene or path file, or a scene preset; "" = the default scene
  std::string mapping = "cmu_to_human23";
  std::uint64_t seed = 1;
  std::string calibration_pose = "npose";
  double calibration_s = 3.0;
  double transition_s = 2.0;
  double ramp_s = 1.0;
  std::string until = "clip";
  double hand_touch_s = 0.0;         // s of palms together after the calibration pose (0: off)
  bool foot_lock = true;             // clean up the clips' foot skate (session.foot_lock; --no-foot-lock: off)
  bool foot_lock_legs = true;        // and each leg's own share (session.foot_lock_legs; --no-leg-lock: off)
  double declared_height_m = 0.0;    // m, the height the recording's header declares (0: the clip's)
  double declared_arm_span_m = 0.0;  // m, the arm span the header declares (0: the clip's)
  double truth_rate_hz = 0.0;
  bool no_sensor_truth = false;
  double mass_kg = 75.0;
  std::string sex;
  std::string out_path;
  std::string truth_path;  // "" = <out>_truth.ktr
  std::string created;     // "" = now
  std::string progress = "auto";
  bool json = false;
};
int run_simulate(const SimulateOptions& o);

// kinetrack process REC -o DIR: the full-body engine on a recording.
struct ProcessCliOptions {
  std::string recording;
  std::string out_dir;
  std::string config_path;  // YAML with sections body, calibration, contacts
  std::string model_path;
  std::string covariance;   // "" = the config's
  double declination_deg = 0.0;
  std::string aiding;   // YAML with an aiding: list; "" = none
  bool smooth = false;  // forward-backward smoothing (offline); results_forward.ktr keeps the real-time filter's
  bool quiet = false;
  bool csv = true;      // --no-csv: results.ktr, summary.json and calibration.txt only (long sessions: the CSVs of
                        // 30 minutes of 23 segments are about 2.7 GB)
};
int run_process(const ProcessCliOptions& o);

// kinetrack demo / evaluate broad: orient every *_imu.csv of a folder that has a matching *_ref.csv and print the
// accuracy table. Writes the estimates to out_dir when it is not empty.
struct BroadOptions {
  std::string dir;
  std::string out_dir;
  std::string config_path;
};
int run_broad_table(const BroadOptions& o);

// kinetrack config --dump
int run_config_dump(const std::string& config_path);

// kinetrack info FILE [--json]: header, streams, events, calibration phases and recovery report of a recording
// (.ktr); --json prints the same as one JSON object.
int run_info(const std::string& path, bool json);

// kinetrack import csv-folder DIR -o REC.ktr [--session FILE]: a folder of sensor files described by a session YAML
// (docs/import_formats.md) -> one recording.
struct ImportCsvFolderOptions {
  std::string dir;
  std::string session_file;  // "" = DIR/session.yaml
  std::string out_path;
};
int run_import_csv_folder(const ImportCsvFolderOptions& o);

// kinetrack import mtmanager FILE... [--segment NAME...] -o REC.ktr: Xsens MT Manager ASCII exports, one per device
// -> one recording.
struct ImportMtManagerOptions {
  std::vector<std::string> files;
  std::vector<std::string> segments;  // one per file, or none
  std::vector<std::string> names;     // stream names, one per file, or none
  std::string out_path;
  std::string model = "human23";
  std::string frame;             // frame of Quat_q0..q3: nwu|enu|ned; "" = the file's Coordinate system, else enu
  std::string gyr_unit = "auto";  // auto|rad/s|deg/s
  std::string mag_unit;          // "" = a.u.
  double rate_hz = 0.0;          // 0 = the file's Update Rate
};
int run_import_mtmanager(const ImportMtManagerOptions& o);

}  // namespace kt::app
