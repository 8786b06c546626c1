// kinetrack: the command-line interface. Parsing and error reporting only; the work is in the libraries.
#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <filesystem>

#include "apps/commands.h"
#include "apps/subcommands.h"
#include "apps/version.h"
#include "config/config.h"
#include "io/csv.h"

namespace {

const auto kFrameNames = CLI::IsMember({"nwu", "enu", "ned"}, CLI::ignore_case);

kt::math::GlobalFrame frame_of(const std::string& name) { return *kt::math::parse_global_frame(name); }


}  // namespace

int main(int argc, char** argv) {
  auto logger = spdlog::stderr_color_mt("kinetrack");
  spdlog::set_default_logger(logger);
  spdlog::set_pattern("[%^%l%$] %v");

  CLI::App app{"Kinetrack: inertial motion capture and aided navigation engine"};
  app.set_version_flag("--version", std::string("kinetrack ") + kt::kVersion);
  app.require_subcommand(1);
  std::string log_level = "info";
  app.add_option("--log-level", log_level, "trace|debug|info|warn|error|off")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "off"}));

  // orient
  kt::app::OrientOptions orient;
  auto* c_orient = app.add_subcommand("orient", "Orientation of one IMU (AHRS) from a CSV recording");
  c_orient->add_option("--imu", orient.imu_path, "input CSV: t,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z[,mag_x,mag_y,mag_z]")
      ->required()
      ->check(CLI::ExistingFile);
  c_orient->add_option("-o,--out", orient.out_path, "output CSV: t,qw,qx,qy,qz,mag_disturbed,gyr_bias_*,...")
      ->required();
  std::string orient_frame = "nwu";
  c_orient->add_option("--frame", orient_frame, "global frame of the output quaternions: nwu|enu|ned")
      ->transform(kFrameNames)
      ->capture_default_str();
  c_orient->add_option("--config", orient.config_path, "YAML configuration (see `kinetrack config --dump`)")
      ->check(CLI::ExistingFile);
  c_orient->add_flag("-q,--quiet", orient.quiet, "print warnings only");

  // evaluate
  auto* c_eval = app.add_subcommand("evaluate", "Accuracy against ground truth");
  c_eval->require_subcommand(1);
  kt::app::EvaluateOptions ev;
  auto* c_eval_o = c_eval->add_subcommand("orientation", "BROAD metrics (total, heading, inclination RMSE)");
  c_eval_o->add_option("--ref", ev.ref_path, "reference CSV: t,qw,qx,qy,qz,movement")
      ->required()
      ->check(CLI::ExistingFile);
  c_eval_o->add_option("--est", ev.est_path, "estimate CSV: t,qw,qx,qy,qz[,...] (as written by orient)")
      ->required()
      ->check(CLI::ExistingFile);
  std::string ref_frame = "enu", est_frame = "nwu";
  c_eval_o->add_option("--ref-frame", ref_frame, "global frame of the reference: nwu|enu|ned")
      ->transform(kFrameNames)
      ->capture_default_str();
  c_eval_o->add_option("--est-frame", est_frame, "global frame of the estimate (orient --frame): nwu|enu|ned")
      ->transform(kFrameNames)
      ->capture_default_str();
  kt::app::EvaluateBodyOptions evb;
  auto* c_eval_body = c_eval->add_subcommand("body", "Full-body metrics: segments, joint angles, drift, CoM, contacts");
  c_eval_body->add_option("--truth", evb.truth_path, "truth body kinematics (.ktr)")->required();
  c_eval_body->add_option("--est", evb.est_path, "estimated body kinematics (.ktr)")->required();
  c_eval_body->add_option("--json", evb.json_path, "write the metrics as JSON to this file");
  c_eval_body->add_option("--series", evb.series_path,
                          "write per-sample errors as CSV (root position/velocity error, orientation per segment)");
  c_eval_body->add_option("--phase", evb.phase, "truth phase to score (motion, ...) or all")->capture_default_str();
  c_eval_body->add_option("--model", evb.model_path, "model YAML (default: the truth's model, scaled to its body)");
  kt::app::BroadOptions broad;
  auto* c_eval_b =
      c_eval->add_subcommand("broad", "Orient and score every NN_*_imu.csv / NN_*_ref.csv pair of a folder");
  c_eval_b->add_option("--dir", broad.dir, "folder with BROAD-style trials")->required();
  c_eval_b->add_option("--out", broad.out_dir, "write the estimates (sensor to ENU) here");
  c_eval_b->add_option("--config", broad.config_path, "YAML configuration")->check(CLI::ExistingFile);

  // config
  auto* c_config = app.add_subcommand("config", "Configuration: print the effective parameters");
  std::string config_path;
  bool dump = false;
  c_config->add_flag("--dump", dump, "print every parameter with its unit, default and range (valid YAML)");
  c_config->add_option("--config", config_path, "YAML file to apply over the defaults")->check(CLI::ExistingFile);

  // info
  std::string info_path;
  bool info_json = false;
  auto* c_info = app.add_subcommand("info", "Summarise a recording (.ktr): streams, events, damage report");
  c_info->add_option("file", info_path, "recording or truth file (.ktr)")->required()->check(CLI::ExistingFile);
  c_info->add_flag("--json", info_json, "print the summary as JSON");

  // simulate
  kt::app::SimulateOptions simo;
  auto* c_sim = app.add_subcommand("simulate", "Virtual suit: synthesise a recording and its truth from a BVH clip");
  c_sim->add_option("--motion", simo.motion_paths,
                    "motion-capture clip (BVH); several: played in order, each continuing where the previous ended")
      ->required()
      ->check(CLI::ExistingFile);
  c_sim->add_option("--repeat", simo.repeat, "play the clip sequence this many times")->capture_default_str();
  c_sim->add_option("--duration", simo.duration_s,
                    "s: keep repeating the sequence until the session lasts this long (0: off)")
      ->capture_default_str();
  c_sim->add_option("--suit", simo.suit,
                    "suit preset (full_body, full_body_mtx, lower_body, upper_body, mixed_sparse) or YAML")
      ->capture_default_str();
  c_sim->add_option("--aiding", simo.aiding, "aiding preset (all, gnss_ski, uwb_hall, lpm_ice_rink, lab_markers, "
                    "insoles) or YAML; default none");
  c_sim->add_option("--path", simo.scene, "scene: preset (lab, office, ski_slope, ice_rink, running_track) or a YAML "
                    "with origin, gravity, magnetic, path; default: the lab without disturbances");
  c_sim->add_option("--mapping", simo.mapping, "skeleton mapping name or YAML")->capture_default_str();
  c_sim->add_option("--seed", simo.seed, "random seed: the same seed gives the same files")->capture_default_str();
  c_sim->add_option("--calibration", simo.calibration_pose, "calibration pose at the start: npose|tpose|none")
      ->check(CLI::IsMember({"npose", "tpose", "none"}))
      ->capture_default_str();
  c_sim->add_option("--calibration-s", simo.calibration_s, "s static in the calibration pose")->capture_default_str();
  c_sim->add_option("--transition-s", simo.transition_s, "s from the pose into the clip")->capture_default_str();
  c_sim->add_option("--ramp-s", simo.ramp_s, "s the clip takes to reach its own speed")->capture_default_str();
  c_sim->add_option("--until", simo.until, "clip: end with the clip; path: hold the last pose to the path's end")
      ->check(CLI::IsMember({"clip", "path"}))
      ->capture_default_str();
  c_sim->add_option("--hand-touch", simo.hand_touch_s,
                    "s: after the calibration pose, the palms together while the arms move (phase hand_touch; 0: off)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  c_sim->add_flag("--foot-lock,!--no-foot-lock", simo.foot_lock,
                  "clean up the clips' foot skate (the default): move each clip's root horizontally so that feet in "
                  "stance do not slide; --no-foot-lock: the clips as captured (session.foot_lock; "
                  "docs/session_truth.md, \"Foot lock\")");
  c_sim->add_flag("--leg-lock,!--no-leg-lock", simo.foot_lock_legs,
                  "with the foot lock, also move each foot by its own share through its knee and hip, so that both "
                  "feet stay planted in double support, and step out of the calibration pose instead of sliding (the "
                  "default); --no-leg-lock: the root translation alone (session.foot_lock_legs; "
                  "docs/session_truth.md, \"Leg lock\", \"Stepping transition\")");
  c_sim->add_option("--declared-height", simo.declared_height_m,
                    "m: the height the recording's header declares (default: the clip's)")
      ->check(CLI::NonNegativeNumber);
  c_sim->add_option("--declared-arm-span", simo.declared_arm_span_m,
                    "m: the arm span the recording's header declares (default: the clip's)")
      ->check(CLI::NonNegativeNumber);
  c_sim->add_option("--truth-rate", simo.truth_rate_hz, "Hz of the body truth (0: the suit's rate)")
      ->capture_default_str();
  c_sim->add_flag("--no-sensor-truth", simo.no_sensor_truth, "leave the per-sensor truth out of the truth file");
  c_sim->add_option("--mass", simo.mass_kg, "subject mass, kg")->capture_default_str();
  c_sim->add_option("--sex", simo.sex, "inertia table: male|female (default: the model's)");
  c_sim->add_option("-o,--out", simo.out_path, "recording to write (.ktr)")->required();
  c_sim->add_option("--truth", simo.truth_path, "truth file to write (.ktr; default <out>_truth.ktr)");
  c_sim->add_option("--created", simo.created, "ISO 8601 creation time to store (default now; fix it for "
                    "byte-identical reruns)");
  c_sim->add_option("--progress", simo.progress, "progress bar: auto|on|log|off")
      ->check(CLI::IsMember({"auto", "on", "log", "off"}))
      ->capture_default_str();
  c_sim->add_flag("--json", simo.json, "print the summary as JSON");

  // process
  kt::app::ProcessCliOptions proc;
  auto* c_proc = app.add_subcommand("process", "Full-body engine: calibrate and track every segment of a recording");
  c_proc->add_option("recording", proc.recording, "recording (.ktr: native, simulated or imported)")
      ->required()
      ->check(CLI::ExistingFile);
  c_proc->add_option("-o,--out", proc.out_dir, "output folder")->required();
  c_proc->add_option("--config", proc.config_path, "YAML with sections body, calibration, contacts")
      ->check(CLI::ExistingFile);
  c_proc->add_option("--model", proc.model_path, "model YAML (default: the recording's, scaled to its body)");
  c_proc->add_option("--covariance", proc.covariance, "dense (default) or per_sensor (fast, block-diagonal)")
      ->check(CLI::IsMember({"per_sensor", "dense"}));
  c_proc->add_option("--declination", proc.declination_deg,
                     "deg, magnetic declination east of true north: outputs with X at true north (0: magnetic north)")
      ->capture_default_str();
  c_proc->add_option("--aiding", proc.aiding, "YAML with an aiding: list (GNSS, barometer, LPM, UWB, insoles)")
      ->check(CLI::ExistingFile);
  c_proc->add_flag("--smooth", proc.smooth,
                  "offline forward-backward smoothing (more accurate; results_forward.ktr keeps the real-time pass)");
  c_proc->add_flag("-q,--quiet", proc.quiet, "no progress bar");
  c_proc->add_flag("!--no-csv", proc.csv,
                   "write results.ktr, summary.json and calibration.txt only (no per-quantity CSV files)");

  // import
  auto* c_import = app.add_subcommand("import", "Import real recordings into the native format (.ktr)");
  c_import->require_subcommand(1);
  kt::app::ImportCsvFolderOptions imp_csv;
  auto* c_import_csv = c_import->add_subcommand(
      "csv-folder", "A folder of sensor CSVs (IMU CSV columns, optionally qw,qx,qy,qz) and a session YAML");
  c_import_csv->add_option("dir", imp_csv.dir, "folder with the sensor files and session.yaml")
      ->required()
      ->check(CLI::ExistingDirectory);
  c_import_csv->add_option("--session", imp_csv.session_file, "session YAML (default DIR/session.yaml)")
      ->check(CLI::ExistingFile);
  c_import_csv->add_option("-o,--out", imp_csv.out_path, "output recording (.ktr)")->required();
  kt::app::ImportMtManagerOptions imp_mt;
  auto* c_import_mt = c_import->add_subcommand("mtmanager", "Xsens MT Manager ASCII exports, one file per device");
  c_import_mt->add_option("files", imp_mt.files, "MT Manager .txt exports")->required()->check(CLI::ExistingFile);
  c_import_mt->add_option("--segment", imp_mt.segments, "segment of each file, in order (e.g. Pelvis RightFoot)");
  c_import_mt->add_option("--name", imp_mt.names, "stream name of each file, in order (default imu_<segment>)");
  c_import_mt->add_option("-o,--out", imp_mt.out_path, "output recording (.ktr)")->required();
  c_import_mt->add_option("--model", imp_mt.model, "skeleton model of the segment names (name or YAML path)")
      ->capture_default_str();
  c_import_mt->add_option("--frame", imp_mt.frame,
                          "global frame of Quat_q0..q3: nwu|enu|ned (default: the file's Coordinate system, else enu)")
      ->transform(kFrameNames);
  c_import_mt->add_option("--gyr-unit", imp_mt.gyr_unit, "unit of Gyr_X..Z: auto (from the column names)|rad/s|deg/s")
      ->check(CLI::IsMember({"auto", "rad/s", "deg/s"}))
      ->capture_default_str();
  c_import_mt->add_option("--rate", imp_mt.rate_hz, "update rate, Hz (default: the file's Update Rate line)")
      ->check(CLI::PositiveNumber);
  c_import_mt->add_option("--mag-unit", imp_mt.mag_unit, "unit recorded for Mag_X..Z (default a.u.)");

  // Subcommands that register themselves (apps/subcommands.h): export, listen, emulate, navigate, ...
  const auto registered = kt::app::add_registered_subcommands(app);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  spdlog::set_level(spdlog::level::from_str(log_level));
  orient.frame = frame_of(orient_frame);
  ev.ref_frame = frame_of(ref_frame);
  ev.est_frame = frame_of(est_frame);

  try {
    if (*c_orient) return kt::app::run_orient(orient);
    if (*c_eval_o) return kt::app::run_evaluate_orientation(ev);
    if (*c_eval_b) return kt::app::run_broad_table(broad);
    if (*c_eval_body) return kt::app::run_evaluate_body(evb);
    if (*c_config) {
      if (!dump) {
        fmt::print("{}", c_config->help());
        return 2;
      }
      return kt::app::run_config_dump(config_path);
    }
    if (*c_info) return kt::app::run_info(info_path, info_json);
    if (*c_sim) return kt::app::run_simulate(simo);
    if (*c_proc) return kt::app::run_process(proc);
    if (*c_import_csv) return kt::app::run_import_csv_folder(imp_csv);
    if (*c_import_mt) return kt::app::run_import_mtmanager(imp_mt);
    for (const auto& r : registered) {
      if (*r.command) return r.run();
    }
  } catch (const kt::config::ConfigError& e) {
    spdlog::error("configuration: {}", e.what());
    return 2;
  } catch (const kt::io::FormatError& e) {
    spdlog::error("input: {}", e.what());
    return 2;
  } catch (const kt::io::FileError& e) {  // a missing or unreadable input file is bad input too
    spdlog::error("input: {}", e.what());
    return 2;
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return 1;
  }
  return 0;
}
