// kinetrack simulate: the virtual suit on a motion-capture clip -> a native recording and its truth file.
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <filesystem>
#include <fstream>

#include "apps/commands.h"
#include "apps/progress_bar.h"
#include "apps/version.h"
#include "sim/simulation.h"

namespace kt::app {

int run_simulate(const SimulateOptions& o) {
  sim::SimulationSpec spec;
  spec.motion_path = o.motion_paths.at(0);
  spec.more_motions.assign(o.motion_paths.begin() + 1, o.motion_paths.end());
  spec.session.repeat = o.repeat;
  spec.session.duration_s = o.duration_s;
  spec.mapping = o.mapping;
  spec.suit = o.suit;
  spec.aiding = o.aiding;
  spec.scene = o.scene;
  spec.seed = o.seed;
  spec.session.calibration_pose = o.calibration_pose;
  spec.session.calibration_s = o.calibration_s;
  spec.session.transition_s = o.transition_s;
  spec.session.ramp_s = o.ramp_s;
  spec.session.until = o.until;
  spec.session.hand_touch_s = o.hand_touch_s;
  spec.session.declared_height_m = o.declared_height_m;
  spec.session.declared_arm_span_m = o.declared_arm_span_m;
  spec.session.foot_lock = o.foot_lock;
  spec.session.foot_lock_legs = o.foot_lock_legs;
  if (const std::string problem = sim::validate(spec.session); !problem.empty()) {
    throw std::invalid_argument("simulate: session." + problem);
  }
  spec.truth_rate_hz = o.truth_rate_hz;
  spec.sensor_truth = !o.no_sensor_truth;
  spec.mass_kg = o.mass_kg;
  spec.sex = o.sex;
  spec.creator = std::string("kinetrack ") + kVersion;
  spec.created = o.created;
  const std::string truth_path = o.truth_path.empty()
                                     ? (std::filesystem::path(o.out_path).replace_extension("").string() + "_truth.ktr")
                                     : o.truth_path;
  for (const std::string& p : {o.out_path, truth_path}) {
    const std::filesystem::path parent = std::filesystem::path(p).parent_path();
    if (!parent.empty()) std::filesystem::create_directories(parent);
  }

  ProgressBar::Options po;
  po.mode = o.progress == "on" ? ProgressBar::Mode::kTerminal
            : o.progress == "off" ? ProgressBar::Mode::kOff
            : o.progress == "log" ? ProgressBar::Mode::kLog
                                  : ProgressBar::Mode::kAuto;
  std::unique_ptr<ProgressBar> bar;
  const sim::SimulationSummary s = sim::simulate(spec, o.out_path, truth_path, [&](double done, double total) {
    if (!bar) bar = std::make_unique<ProgressBar>("simulate", total, "s", po);
    bar->update(done);
    const double wall = bar->elapsed_s();
    if (wall > 0.05) bar->set_suffix(fmt::format("{:.0f} x real time", done / wall));
  });
  if (bar) bar->finish();

  for (const std::string& w : s.warnings) spdlog::warn("{}: {}", s.motion, w);
  std::uint64_t imu = 0, imu_lost = 0, aiding = 0;
  for (const sim::SimulationStream& st : s.streams) {
    (st.type == "imu" ? imu : aiding) += st.samples;
    if (st.type == "imu") imu_lost += st.lost;
  }
  if (o.json) {
    nlohmann::json j = {
        {"motion", s.motion},
        {"recording", o.out_path},
        {"truth", truth_path},
        {"seed", o.seed},
        {"duration_s", s.duration_s},
        {"clip_s", s.clip_s},
        {"wall_s", s.wall_s},
        {"realtime_factor", s.realtime_factor},
        {"stages_s", {{"load", s.load_s}, {"aiding", s.aiding_s}, {"loop", s.loop_s}, {"close", s.close_s}}},
        {"sensors", s.sensors},
        {"rate_hz", s.rate_hz},
        {"truth_rate_hz", s.truth_rate_hz},
        {"truth_samples", s.truth_samples},
        {"imu_samples", imu},
        {"imu_dropped", imu_lost},
        {"imu_mag_disturbed", s.imu_disturbed},
        {"imu_saturated", s.imu_saturated},
        {"aiding_samples", aiding}};
    for (const sim::SimulationStream& st : s.streams) {
      j["streams"].push_back({{"name", st.name}, {"type", st.type}, {"samples", st.samples}, {"lost", st.lost}});
    }
    for (const sim::SessionPhase& p : s.phases) {
      j["phases"].push_back({{"label", p.label}, {"t_start_s", p.t_start_s}, {"t_end_s", p.t_end_s}});
    }
    const sim::FootSkate& f = s.skate.motion;
    j["foot_skate"] = {{"contact_s", f.contact_s},           {"stances", f.stances},
                       {"speed_rms_mps", f.speed_rms_mps},   {"speed_p95_mps", f.speed_p95_mps},
                       {"speed_max_mps", f.speed_max_mps},   {"slide_median_m", f.slide_median_m},
                       {"slide_p95_m", f.slide_p95_m},       {"slide_max_m", f.slide_max_m},
                       {"clip_stance_s", f.clip_stance_s},   {"stance_speed_rms_mps", f.stance_speed_rms_mps},
                       {"stance_speed_p95_mps", f.stance_speed_p95_mps},
                       {"stance_speed_max_mps", f.stance_speed_max_mps},
                       {"foot_lock", s.foot_lock}};
    j["junctions"] = nlohmann::json::array();
    for (const sim::JunctionReport& r : s.skate.junctions) {
      j["junctions"].push_back({{"instance", r.instance},
                                {"t_start_s", r.t_start_s},
                                {"t_end_s", r.t_end_s},
                                {"anchor", r.anchor},
                                {"cost_m", r.cost_m},
                                {"stance_speed_max_mps", r.stance_speed_max_mps},
                                {"stance_slide_max_m", r.stance_slide_max_m},
                                {"root_accel_max_mps2", r.root_accel_max_mps2},
                                {"root_speed_max_mps", r.root_speed_max_mps},
                                {"root_accel_transition_max_mps2", r.root_accel_transition_max_mps2}});
    }
    fmt::print("{}\n", j.dump(2));
    return 0;
  }
  fmt::print("simulated {} ({:.2f} s clip) as a {:.2f} s session:", s.motion, s.clip_s, s.duration_s);
  for (const sim::SessionPhase& p : s.phases) fmt::print(" {} {:.2f}-{:.2f} s", p.label, p.t_start_s, p.t_end_s);
  fmt::print("\n");
  fmt::print("  {} IMUs at {:g} Hz: {} samples written, {} dropped, {} magnetically disturbed, {} saturated\n",
             s.sensors, s.rate_hz, imu, imu_lost, s.imu_disturbed, s.imu_saturated);
  std::size_t aiding_streams = 0;
  for (const sim::SimulationStream& st : s.streams) {
    if (st.type == "imu") continue;
    if (aiding_streams++ < 12)
      fmt::print("  {:<24} {:<12} {:>8} samples {:>7} lost\n", st.name, st.type, st.samples, st.lost);
  }
  if (aiding_streams > 12) fmt::print("  ... {} aiding streams in all, {} samples\n", aiding_streams, aiding);
  fmt::print("  truth: {} samples at {:g} Hz of {} segments, centre of mass, contacts{}\n", s.truth_samples,
             s.truth_rate_hz, 23, spec.sensor_truth ? ", per-sensor truth" : "");
  const sim::FootSkate& f = s.skate.motion;
  fmt::print("  foot skate in contact{}: {:.1f} s, {} stances, horizontal speed RMS {:.3f} m/s (p95 {:.3f}), slide per "
             "stance median {:.1f} cm (p95 {:.1f}, max {:.1f})\n",
             s.foot_lock ? " (foot-locked)" : "", f.contact_s, f.stances, f.speed_rms_mps, f.speed_p95_mps,
             100.0 * f.slide_median_m, 100.0 * f.slide_p95_m, 100.0 * f.slide_max_m);
  if (!s.skate.junctions.empty()) {
    double speed = 0.0, slide = 0.0, accel = 0.0, blend = 0.0;
    int anchored = 0;
    for (const sim::JunctionReport& r : s.skate.junctions) {
      speed = std::max(speed, r.stance_speed_max_mps);
      slide = std::max(slide, r.stance_slide_max_m);
      accel = std::max(accel, r.root_accel_max_mps2);
      blend = std::max(blend, r.root_accel_transition_max_mps2);
      anchored += r.anchor.empty() ? 0 : 1;
    }
    fmt::print("  {} junctions ({} foot-locked): stance-foot speed max {:.3f} m/s, slide max {:.1f} cm, root "
               "acceleration max {:.2f} m/s^2 (ramps and blend), {:.2f} m/s^2 (blend)\n",
               s.skate.junctions.size(), anchored, speed, 100.0 * slide, accel, blend);
  }
  fmt::print("  recording {}\n  truth     {}\n", o.out_path, truth_path);
  fmt::print("  {:.2f} s wall time: {:.0f} x real time\n", s.wall_s, s.realtime_factor);
  return 0;
}

}  // namespace kt::app
