#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <stdexcept>

#include <fstream>

#include "apps/commands.h"
#include "apps/orient_pipeline.h"
#include "eval/body_metrics.h"
#include "io/body_kinematics.h"
#include "io/csv.h"
#include "io/orientation_csv.h"
#include "io/recording.h"
#include "models/skeleton_model.h"
#ifdef KINETRACK_HAS_ZUPT  // evaluate zupt / evaluate nav (end of this file)
#include <map>
#include <memory>
#include <sstream>

#include "apps/subcommands.h"
#include "config/config.h"
#include "engine/nav/nav_run.h"
#include "engine/zupt/zupt_evaluation.h"
#include "sim/simulation.h"
#endif

namespace kt::app {

namespace fs = std::filesystem;

int run_evaluate_orientation(const EvaluateOptions& o) {
  const io::ReferenceOrientation ref = io::read_reference_csv(o.ref_path, o.ref_frame);
  const io::ReferenceOrientation est = io::read_orientation_csv(o.est_path, o.est_frame);
  const eval::OrientationErrors e = eval::score_orientation(ref, est);
  fmt::print("{:<12} {:>10} {:>12} {:>16} {:>8}\n", "", "total_deg", "heading_deg", "inclination_deg", "scored");
  fmt::print("{:<12} {:>10.3f} {:>12.3f} {:>16.3f} {:>8}\n", "rmse", e.total_rmse_deg, e.heading_rmse_deg,
             e.inclination_rmse_deg, e.n_scored);
  if (e.n_skipped_invalid_ref > 0)
    spdlog::info("{} movement rows skipped: the reference is NaN there", e.n_skipped_invalid_ref);
  return 0;
}

namespace {

io::BodyKinematics read_body(const std::string& path, const char* what) {
  io::BodyKinematicsReadReport rep;
  io::BodyKinematics b = io::read_body_kinematics(path, &rep);
  for (const std::string& w : rep.warnings) spdlog::warn("{}: {}", what, w);
  return b;
}

// A number for the table: "-" when it is not defined.
std::string cell(double x, int decimals, int width) {
  return std::isfinite(x) ? fmt::format("{:>{}.{}f}", x, width, decimals) : fmt::format("{:>{}}", "-", width);
}

}  // namespace

int run_evaluate_body(const EvaluateBodyOptions& o) {
  const io::BodyKinematics truth = read_body(o.truth_path, "truth");
  const io::BodyKinematics est = read_body(o.est_path, "estimate");
  std::string model_path = o.model_path;
  if (model_path.empty()) {
    const std::string name = !truth.model.empty() ? truth.model : est.model;
    if (name.empty())
      throw io::FormatError(o.truth_path, 0, "the file names no model (suit.model): give one with --model");
    model_path = model::default_model_path(name);
    if (!fs::exists(model_path)) {
      throw io::FormatError(o.truth_path, 0,
                            fmt::format("model '{}': no bundled model file {} (give one with --model)", name,
                                        model_path));
    }
  }
  const model::SkeletonModel m = model::SkeletonModel::load(model_path, truth.body);
  eval::BodyMetricsOptions opt;
  opt.phase = o.phase;
  opt.keep_series = !o.series_path.empty();
  eval::BodyMetrics r;
  try {
    r = eval::evaluate_body(truth, est, m, opt);
  } catch (const std::invalid_argument& e) {  // nothing in common: bad input, named by the files
    throw io::FormatError(o.est_path, 0, fmt::format("against {}: {}", o.truth_path, e.what()));
  }
  for (const std::string& n : r.notes) spdlog::info("{}", n);

  fmt::print("Body kinematics accuracy: {} against {} (phase {}, {} of {} estimate samples, {:.3f} .. {:.3f} s)\n",
             o.est_path, o.truth_path, r.phase, r.scored_samples, r.estimate_samples, r.window_start_s,
             r.window_end_s);
  fmt::print("{:<16} {:>9} {:>9} {:>9} {:>10} {:>10} {:>10} {:>10}\n", "segment", "total", "heading", "incl",
             "pos_rmse", "pos_max", "rel_rmse", "rel_max");
  fmt::print("{:<16} {:>9} {:>9} {:>9} {:>10} {:>10} {:>10} {:>10}\n", "", "deg", "deg", "deg", "m", "m", "m", "m");
  for (const eval::SegmentMetrics& s : r.segments) {
    fmt::print("{:<16} {} {} {} {} {} {} {}\n", s.name, cell(s.orientation_total_rmse_deg, 3, 9),
               cell(s.orientation_heading_rmse_deg, 3, 9), cell(s.orientation_inclination_rmse_deg, 3, 9),
               cell(s.position_rmse_m, 4, 10), cell(s.position_max_m, 4, 10), cell(s.relative_position_rmse_m, 4, 10),
               cell(s.relative_position_max_m, 4, 10));
  }
  if (!r.joints.empty()) {
    fmt::print("\n{:<18} {:<4} {}\n", "joint", "seq", "angle RMSE per DOF (deg)");
    for (const eval::JointMetrics& j : r.joints) {
      std::string dofs;
      for (std::size_t d = 0; d < 3; ++d) {
        dofs += fmt::format("  {}:{}={}", j.axis[d], j.dof_names[d].empty() ? "-" : j.dof_names[d],
                            cell(j.rmse_deg[d], 3, 0));
      }
      fmt::print("{:<18} {:<4}{}\n", j.name, j.sequence, dofs);
    }
  }
  if (!r.contacts.empty()) {
    fmt::print("\n{:<16} {:>7} {:>7} {:>7} {:>7} {:>10} {:>8}\n", "contact", "tp", "fp", "fn", "tn", "precision",
               "recall");
    std::vector<eval::ContactCounts> rows = r.contacts;
    rows.push_back(r.contacts_overall);
    for (const eval::ContactCounts& c : rows) {
      fmt::print("{:<16} {:>7} {:>7} {:>7} {:>7} {} {}\n", c.name, c.tp, c.fp, c.fn, c.tn, cell(c.precision(), 3, 10),
                 cell(c.recall(), 3, 8));
    }
  }
  fmt::print("\nSUMMARY orientation {} deg (heading {}, inclination {}), position {} m (relative {} m), joint angles "
             "{} deg, drift {} % at the end / {} % mean over {} m, CoM {} m ({}), vertical drift {} cm/min\n",
             cell(r.orientation_total_rmse_deg, 3, 0), cell(r.orientation_heading_rmse_deg, 3, 0),
             cell(r.orientation_inclination_rmse_deg, 3, 0), cell(r.position_rmse_m, 4, 0),
             cell(r.relative_position_rmse_m, 4, 0), cell(r.joint_angle_rmse_deg, 3, 0),
             cell(r.drift_end_percent, 3, 0), cell(r.drift_mean_percent, 3, 0), cell(r.root_path_length_m, 2, 0),
             cell(r.com_rmse_m, 4, 0), r.com_source.empty() ? "not scored" : r.com_source,
             cell(r.vertical_drift_cm_per_min, 2, 0));
  // The segments that carry a sensor (the truth's suit): what the engine measures, as against what the model infers
  // (spine, neck, toes).
  nlohmann::json sensored = nullptr;
  {
    const io::RecordingReader reader(o.truth_path);
    std::vector<std::string> names;
    if (reader.header().suit.contains("sensors") && reader.header().suit["sensors"].is_array()) {
      for (const auto& s : reader.header().suit["sensors"]) {
        if (s.contains("segment") && s["segment"].is_string()) names.push_back(s["segment"].get<std::string>());
      }
    }
    double sum_t = 0.0, sum_h = 0.0, sum_i = 0.0, sum_h0 = 0.0;
    std::size_t count = 0;
    for (const eval::SegmentMetrics& s : r.segments) {
      if (std::find(names.begin(), names.end(), s.name) == names.end() || !std::isfinite(s.orientation_total_rmse_deg))
        continue;
      const double w = static_cast<double>(s.samples);
      sum_t += w * s.orientation_total_rmse_deg * s.orientation_total_rmse_deg;
      sum_h += w * s.orientation_heading_rmse_deg * s.orientation_heading_rmse_deg;
      sum_i += w * s.orientation_inclination_rmse_deg * s.orientation_inclination_rmse_deg;
      sum_h0 += w * s.orientation_heading_from_start_rmse_deg * s.orientation_heading_from_start_rmse_deg;
      count += s.samples;
    }
    if (count > 0) {
      const double n = static_cast<double>(count);
      sensored = {{"segments", names.size()},
                  {"orientation_total_rmse_deg", std::sqrt(sum_t / n)},
                  {"orientation_heading_rmse_deg", std::sqrt(sum_h / n)},
                  {"orientation_inclination_rmse_deg", std::sqrt(sum_i / n)},
                  {"orientation_heading_from_start_rmse_deg", std::sqrt(sum_h0 / n)}};
      fmt::print("SENSORED {} segments: orientation {:.3f} deg (heading {:.3f}, inclination {:.3f}); heading from "
                 "the start {:.3f} deg (the body's start offset {:+.2f} deg removed)\n",
                 names.size(), std::sqrt(sum_t / n), std::sqrt(sum_h / n), std::sqrt(sum_i / n), std::sqrt(sum_h0 / n),
                 r.start_heading_offset_deg);
    }
  }
  if (!o.json_path.empty()) {
    nlohmann::json j = eval::to_json(r);
    j["summary"]["sensored"] = sensored;
    j["truth"] = o.truth_path;
    j["estimate"] = o.est_path;
    j["model"] = m.name();
    std::ofstream f(o.json_path);
    if (!f) throw io::FileError(o.json_path, "cannot open for writing");
    f << j.dump(2) << "\n";
    if (!f) throw io::FileError(o.json_path, "write failed");
    spdlog::info("metrics written to {}", o.json_path);
  }
  if (!o.series_path.empty()) {
    eval::write_series_csv(o.series_path, r);
    spdlog::info("error series written to {}", o.series_path);
  }
  return 0;
}

int run_broad_table(const BroadOptions& o) {
  const AppConfig cfg = load_app_config(o.config_path);
  if (!fs::is_directory(o.dir)) throw std::runtime_error(fmt::format("{}: not a directory", o.dir));
  std::vector<fs::path> trials;
  for (const auto& entry : fs::directory_iterator(o.dir)) {
    const std::string name = entry.path().filename().string();
    if (name.size() > 8 && name.ends_with("_imu.csv")) trials.push_back(entry.path());
  }
  std::sort(trials.begin(), trials.end());
  if (trials.empty()) throw std::runtime_error(fmt::format("{}: no *_imu.csv files", o.dir));
  if (!o.out_dir.empty()) fs::create_directories(o.out_dir);

  fmt::print("Orientation accuracy (BROAD metrics, RMSE over the movement phase, degrees)\n");
  fmt::print("{:<40} {:>8} {:>9} {:>12} {:>5} {:>9}\n", "trial", "total", "heading", "inclination", "mode",
             "ns/sample");
  double sum = 0.0;
  int n = 0;
  for (const fs::path& imu_path : trials) {
    std::string stem = imu_path.filename().string();
    stem.resize(stem.size() - std::string("_imu.csv").size());
    const fs::path ref_path = imu_path.parent_path() / (stem + "_ref.csv");
    if (!fs::exists(ref_path)) {
      spdlog::warn("{}: no {} beside it, skipped", imu_path.string(), ref_path.filename().string());
      continue;
    }
    const io::ImuRecording rec = io::read_imu_csv(imu_path.string());
    const auto t0 = std::chrono::steady_clock::now();
    const OrientResult res = orient_recording(rec, cfg);
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    report_warnings(rec, res, cfg.ahrs.gravity);
    io::ReferenceOrientation est;
    for (size_t i = 0; i < res.outputs.size(); ++i) {
      est.t.push_back(rec.samples[i].t.seconds());
      est.q.push_back(res.outputs[i].q_GS);
      est.valid.push_back(res.outputs[i].q_GS.coeffs().allFinite());
      est.movement.push_back(true);
    }
    const io::ReferenceOrientation ref = io::read_reference_csv(ref_path.string(), math::GlobalFrame::kEnu);
    const eval::OrientationErrors e = eval::score_orientation(ref, est);
    fmt::print("{:<40} {:>8.3f} {:>9.3f} {:>12.3f} {:>5} {:>9.0f}\n", stem, e.total_rmse_deg, e.heading_rmse_deg,
               e.inclination_rmse_deg, res.used_mag ? "9D" : "6D",
               secs * 1e9 / static_cast<double>(std::max<size_t>(1, rec.samples.size())));
    if (!o.out_dir.empty())
      write_orientation((fs::path(o.out_dir) / (stem + "_est.csv")).string(), rec, res, math::GlobalFrame::kEnu);
    sum += e.total_rmse_deg;
    ++n;
  }
  if (n == 0) throw std::runtime_error(fmt::format("{}: no trial with both *_imu.csv and *_ref.csv", o.dir));
  fmt::print("{:<40} {:>8.3f}   (mean total RMSE over {} trial{})\n", "MEAN", sum / n, n, n == 1 ? "" : "s");
  if (!o.out_dir.empty()) spdlog::info("estimates (sensor to ENU) written to {}", o.out_dir);
  return 0;
}

}  // namespace kt::app

// ---- evaluate zupt, evaluate nav (engine/zupt, engine/nav: docs/zero_velocity.md, docs/navigation.md) ----------
// Registered as sub-subcommands of `evaluate` (created in main.cpp before the registered factories run): the
// registrar's name is "evaluate", the factory adds `zupt` and `nav` under it and returns the dispatcher, which main()
// calls only when neither orientation, body nor broad was chosen.
#ifdef KINETRACK_HAS_ZUPT
namespace kt::app {
namespace {

struct EvaluateZuptOptions {
  std::vector<std::string> motions, clip_dirs, recordings, truths;
  std::string config_path, detectors = "shoe,ared,mv,mag,adaptive", work_dir;
  zupt::SimulateForEval sim;
  bool fit_noise = false;
};

int run_evaluate_zupt(const EvaluateZuptOptions& o) {
  zupt::ZuptParams base;
  if (!o.config_path.empty()) base = zupt::load_zupt_params(config::load_file(o.config_path)["zupt"], o.config_path);
  std::vector<std::string> detectors;
  std::stringstream ss(o.detectors);
  for (std::string name; std::getline(ss, name, ',');) {
    if (!zupt::parse_detector(name))
      throw CLI::ValidationError("--detectors", "unknown detector '" + name + "'" +
                                                    config::did_you_mean(name, zupt::detector_names()));
    detectors.push_back(name);
  }
  if (o.recordings.size() != o.truths.size())
    throw CLI::ValidationError("--truth", "--recording and --truth must come in pairs");
  std::vector<std::string> motions = o.motions;
  for (const std::string& dir : o.clip_dirs) {
    if (!fs::is_directory(dir)) throw io::FileError(dir, "not a directory");
    std::vector<std::string> found;
    for (const auto& e : fs::directory_iterator(dir))
      if (e.path().extension() == ".bvh") found.push_back(e.path().string());
    std::sort(found.begin(), found.end());
    motions.insert(motions.end(), found.begin(), found.end());
  }
  if (motions.empty() && o.recordings.empty())
    motions.push_back((fs::path(KINETRACK_SOURCE_DIR) / "data/mocap/cmu_02_01_walk.bvh").string());
  const std::string work =
      !o.work_dir.empty() ? o.work_dir : (fs::temp_directory_path() / "kinetrack_zupt_eval").string();
  std::vector<zupt::EvalRow> rows;
  const auto score = [&](const zupt::EvalRecording& rec) {
    for (const std::string& name : detectors) {
      zupt::ZuptParams p = base;
      p.detector = name;
      rows.push_back({rec.name, zupt::score_detector(rec, p)});
    }
  };
  for (const std::string& m : motions) score(zupt::simulate_for_eval(m, work, o.sim));
  for (std::size_t i = 0; i < o.recordings.size(); ++i) score(zupt::load_eval_recording(o.recordings[i], o.truths[i]));
  fmt::print("Zero-velocity detectors against the virtual suit's contact truth (docs/zero_velocity.md)\n{}",
             zupt::format_table(rows));
  if (o.fit_noise) {
    fmt::print("\nnoise fit over the detected stance: |v|^2/3 = sigma0^2 + slope^2 rho (m/s), the same for |w|\n");
    for (const zupt::EvalRow& r : rows)
      fmt::print("  {:<38} {:<8} velocity sigma0 {:.4f} slope {:.4f}; rate sigma0 {:.4f} slope {:.4f}\n", r.recording,
                 r.score.detector, r.score.fit_velocity_sigma_mps, r.score.fit_velocity_slope_mps,
                 r.score.fit_rate_sigma_radps, r.score.fit_rate_slope_radps);
  }
  return 0;
}

// The `scenario:` section of a navigation YAML (docs/navigation.md, "Foot-mounted evaluation").
struct NavScenario {
  std::string motion = "data/mocap/cmu_02_01_walk.bvh";  // relative paths: to the source tree, then the YAML
  std::string path;                                     // scene or path YAML (sim/paths/...)
  std::string suits = "full_body_mtx,full_body";        // comma-separated suit presets or YAMLs
  std::string imu_stream = "imu_RightFoot";
  double duration_s = 0.0;  // s, the clip repeats until the session is this long (then `until: path` holds)
  int seed = 1;
  bool zupt = true;
  bool foot_lock = true;  // simulate --foot-lock (the default): the clips' planted feet do not slide
};
const config::Schema<NavScenario>& nav_scenario_schema() {
  static const auto s =
      config::Schema<NavScenario>("navigation scenario (kinetrack evaluate nav)")
          .add("motion", &NavScenario::motion, "BVH clip (relative: to the source tree, else to the YAML)")
          .add("path", &NavScenario::path, "scene or path YAML for kinetrack simulate --path")
          .add("suits", &NavScenario::suits, "comma-separated suit presets or YAMLs; one run each")
          .add("imu_stream", &NavScenario::imu_stream, "the navigated IMU stream")
          .add("duration_s", &NavScenario::duration_s, "s", "session length (the clip repeats)", {0.0, 86400.0})
          .add("seed", &NavScenario::seed, "1", "simulation seed", {0, 1000000000})
          .add("zupt", &NavScenario::zupt, "foot-mounted mode (navigate --zupt)")
          .add("foot_lock", &NavScenario::foot_lock,
               "simulate with the foot-skate cleanup (simulate --foot-lock; the default)");
  return s;
}

struct EvaluateNavOptions {
  std::string scenario, work_dir, suits;
  bool quiet = false;
};

std::string resolve_input(const std::string& p, const std::string& yaml) {
  if (p.empty() || fs::path(p).is_absolute()) return p;
  const fs::path in_tree = fs::path(KINETRACK_SOURCE_DIR) / p;
  if (fs::exists(in_tree)) return in_tree.string();
  return (fs::path(yaml).parent_path() / p).string();
}

std::string pct(double a, double b) { return b > 0.0 && std::isfinite(a) ? fmt::format("{:.2f} %", 100.0 * a / b) : "-"; }

int run_evaluate_nav(const EvaluateNavOptions& o) {
  NavScenario sc;
  const YAML::Node root = config::load_file(o.scenario);
  nav_scenario_schema().load(root["scenario"], sc, o.scenario, "scenario");
  if (!o.suits.empty()) sc.suits = o.suits;
  const std::string work = !o.work_dir.empty() ? o.work_dir : (fs::temp_directory_path() / "kinetrack_nav_eval").string();
  fs::create_directories(work);
  std::vector<std::string> suits;
  std::stringstream ss(sc.suits);
  for (std::string s; std::getline(ss, s, ',');)
    if (!s.empty()) suits.push_back(s);
  fmt::print("Navigation scenario {} ({} on {}, IMU {}, seed {}{})\n", o.scenario,
             fs::path(sc.motion).filename().string(), sc.path.empty() ? "no path" : sc.path, sc.imu_stream, sc.seed,
             sc.foot_lock ? ", feet locked" : "");
  fmt::print("{:<16} {:>9} {:>10} {:>9} {:>10} {:>9} {:>9} {:>10} {:>9} {:>10} {:>11} {:>8} {:>8} {:>8} {:>6} {:>6} {:>8}\n",
             "suit", "dist_m", "final_m", "final_%", "ref_dist", "ref_m", "ref_%", "head_rms", "head_max", "stance_v",
             "zupt_nis", "zaru_nis", "mag_upd", "mag_rej", "still", "hdr", "stride_%");
  for (const std::string& suit : suits) {
    sim::SimulationSpec spec;
    spec.motion_path = resolve_input(sc.motion, o.scenario);
    spec.scene = resolve_input(sc.path, o.scenario);
    spec.suit = suit;
    spec.seed = static_cast<std::uint64_t>(sc.seed);
    spec.session.duration_s = sc.duration_s;
    spec.session.until = "path";
    spec.session.foot_lock = sc.foot_lock;
    spec.created = "2026-01-01T00:00:00Z";
    const std::string stem = fs::path(suit).stem().string();
    const std::string rec = (fs::path(work) / (stem + ".ktr")).string();
    const std::string truth = (fs::path(work) / (stem + "_truth.ktr")).string();
    sim::simulate(spec, rec, truth);
    nav::NavRunOptions no;
    no.recording = rec;
    no.imu_stream = sc.imu_stream;
    no.config_path = o.scenario;
    no.truth = truth;
    no.zupt = sc.zupt;
    no.output = (fs::path(work) / (stem + "_nav.csv")).string();
    no.log = [&](const std::string& s) {
      if (!o.quiet) spdlog::info("{}: {}", stem, s);
    };
    const nav::NavRunResult r = nav::run_navigation(no);
    const nav::NavMetrics& m = r.metrics;
    double nis_v = std::nan(""), nis_w = std::nan("");
    // The heading aids' counts (engine/nav/zupt_aiding.h): "-" where an aid is off.
    std::map<std::string, std::uint64_t> k;
    for (const auto& inst : r.aiding) {
      for (const auto& ch : inst.channels) {
        if (ch.name.ends_with(".velocity")) nis_v = ch.mean_nis();
        if (ch.name.ends_with(".rate")) nis_w = ch.mean_nis();
      }
      for (const auto& c : inst.counters) k[c.name] += c.value;
    }
    const auto count = [&](std::initializer_list<const char*> names) -> std::string {
      std::uint64_t sum = 0;
      bool any = false;
      for (const char* n : names)
        if (const auto it = k.find(n); it != k.end()) {
          sum += it->second;
          any = true;
        }
      return any ? std::to_string(sum) : "-";
    };
    const std::string stride_pct =
        m.strides && m.strides->strides > 0 && m.strides->stride_length_m > 0.0
            ? fmt::format("{:+.2f}", 100.0 * m.strides->nav_along_sum_m / m.strides->stride_length_m)
            : "-";
    fmt::print("{:<16} {} {} {:>9} {} {} {:>9} {} {} {} {} {} {:>8} {:>8} {:>6} {:>6} {:>8}\n", stem, cell(m.distance_m, 1, 9),
               cell(m.final_err_h, 3, 10), pct(m.final_err_h, m.distance_m), cell(m.distance_ref_m, 1, 10),
               cell(m.final_err_ref_h, 3, 9), pct(m.final_err_ref_h, m.distance_ref_m),
               cell(m.heading_rms_after_10s_deg, 2, 10), cell(m.heading_max_after_10s_deg, 2, 9),
               cell(m.stance_speed_mean_mps, 3, 10), cell(nis_v, 2, 11), cell(nis_w, 2, 8), count({"mag_updates"}),
               count({"mag_norm_rejected", "mag_dip_rejected", "mag_gated", "mag_unstable"}),
               count({"still_updates"}), count({"hdr_updates"}), stride_pct);
  }
  fmt::print("final: horizontal error at the end against the truth; ref: against the stance reference (the truth "
             "less its own displacement during the detected stances: docs/navigation.md); head: heading error (deg) "
             "from motion + 10 s; stance_v: mean truth speed (m/s) during the ZUPTs; nis: mean NIS per update (3 "
             "dof); mag_upd / mag_rej: stance magnetometer heading updates applied / refused (norm, dip, unstable, "
             "gate); still: gyro-bias updates of the still detector; hdr: heuristic drift reduction updates "
             "(docs/zero_velocity.md, \"Heading aids\"); stride_%: the navigator's along-track stride-length error, summed "
             "over the strides, in % of their true length (a final error cancels on a closed path; this does not: "
             "docs/navigation.md, \"Where the stride error comes from\"). Files in {}\n",
             work);
  return 0;
}

struct EvaluateExtras {
  EvaluateZuptOptions zupt;
  EvaluateNavOptions nav;
  CLI::App* c_zupt = nullptr;
  CLI::App* c_nav = nullptr;
};

const SubcommandRegistrar kEvaluateExtras{"evaluate", [](CLI::App& app) {
  auto x = std::make_shared<EvaluateExtras>();
  CLI::App* ev = app.get_subcommand("evaluate");
  auto* z = ev->add_subcommand("zupt", "Zero-velocity detectors (SHOE, ARED, MV, MAG, adaptive) on the virtual suit's "
                                       "foot IMUs against its truth (docs/zero_velocity.md)");
  z->add_option("--motion", x->zupt.motions, "BVH clip(s) to simulate (default: data/mocap/cmu_02_01_walk.bvh)")
      ->check(CLI::ExistingFile);
  z->add_option("--clips", x->zupt.clip_dirs, "a folder: every *.bvh in it");
  z->add_option("--recording", x->zupt.recordings, "an existing recording (with --truth, in the same order)")
      ->check(CLI::ExistingFile);
  z->add_option("--truth", x->zupt.truths, "its truth file")->check(CLI::ExistingFile);
  z->add_option("--config", x->zupt.config_path, "YAML with a zupt: section")->check(CLI::ExistingFile);
  z->add_option("--detectors", x->zupt.detectors, "comma-separated: shoe,ared,mv,mag,adaptive")->capture_default_str();
  z->add_option("--suit", x->zupt.sim.suit, "suit preset or YAML for the simulation")->capture_default_str();
  z->add_option("--seed", x->zupt.sim.seed, "simulation seed")->capture_default_str();
  z->add_option("--duration", x->zupt.sim.duration_s, "s: repeat each clip until the session is this long (0: once)");
  z->add_option("--work-dir", x->zupt.work_dir, "where the simulated files go (default: the temp folder)");
  z->add_flag("--fit-noise", x->zupt.fit_noise, "print the fitted ZUPT/ZARU noise model per row");
  auto* n = ev->add_subcommand("nav", "A navigation scenario: simulate, navigate and score it per suit (e.g. "
                                      "examples/scenarios/foot_walk_500m.yaml; docs/navigation.md)");
  n->add_option("scenario", x->nav.scenario, "YAML with scenario:, nav:, zupt: sections")
      ->required()
      ->check(CLI::ExistingFile);
  n->add_option("--suits", x->nav.suits, "override scenario.suits (comma-separated)");
  n->add_option("--work-dir", x->nav.work_dir, "where the simulated files and nav.csv go (default: the temp folder)");
  n->add_flag("-q,--quiet", x->nav.quiet, "no progress messages");
  x->c_zupt = z;
  x->c_nav = n;
  return [x]() -> int {
    if (x->c_zupt->parsed()) return run_evaluate_zupt(x->zupt);
    if (x->c_nav->parsed()) return run_evaluate_nav(x->nav);
    return 0;
  };
}};

}  // namespace
}  // namespace kt::app
#endif
