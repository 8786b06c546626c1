// Throughput of the full-body engine (issue 4's speed target: >= 100 x real time for 17 sensors at 120 Hz on one
// core, i.e. >= 12,000 body frames per second), and how its cost grows with the number of sensors.
//
// Each suit (full_body 17, upper_body 11, lower_body 7, mixed_sparse 6 sensors, every one at 120 Hz with the
// preset's own error model) is simulated once from the bundled CMU walk (data/mocap/cmu_02_01_walk.bvh, the
// virtual suit of docs/simulation.md, seed 1), calibrated from its N-pose and framed as `kinetrack process` frames
// it; one benchmark iteration is then one pass of BodyTracker::step (filter -> outputs -> contacts) over every
// frame of the walk, from a fresh tracker (construction not timed). Counters:
//   frames_per_s   body frames per second of CPU time (the benchmark's own time is CPU time: the machine is shared)
//   realtime       frames_per_s / 120 Hz
//   ns_per_frame, ns_per_sensor_frame
// BM_BodyStages splits a frame of the full suit into the filter step (propagation every frame, corrections every
// other frame at 60 Hz), the segment outputs (23 segments: orientations, FK, CoM, joint angles) and the contact
// detector, with a thread-CPU clock around each stage.
//
// Run: build/bench/kinetrack_body_bench [--benchmark_min_time=2]   (Release build; docs/performance.md)
#include <benchmark/benchmark.h>
#include <fmt/format.h>
#include <time.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <regex>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "engine/body/body_tracker.h"
#include "engine/body/calibration.h"
#include "io/recording.h"
#include "models/skeleton_model.h"
#include "sim/simulation.h"
#include "sim/suit/suit.h"

namespace {

namespace fs = std::filesystem;
using kt::body::FrameSample;

constexpr double kRateHz = 120.0;

// One simulated, calibrated recording, framed: everything a tracker needs, built once per suit.
struct Workload {
  std::string suit;
  std::unique_ptr<kt::model::SkeletonModel> model;
  kt::body::TrackerStart start;
  std::vector<kt::Timestamp> t;           // frame times
  std::vector<std::vector<FrameSample>> frames;  // per frame, one sample per tracked sensor
  int sensors = 0;
};

// The preset's YAML with its rate set to kRateHz (the presets run at 60 to 240 Hz).
std::string suit_at_rate(const std::string& preset, const fs::path& dir) {
  std::ifstream in(fs::path(kt::sim::suit_preset_dir()) / (preset + ".yaml"));
  if (!in) throw std::runtime_error("body_bench: no suit preset " + preset);
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string text =
      std::regex_replace(ss.str(), std::regex("\nrate_hz:[^\n]*"), fmt::format("\nrate_hz: {}", kRateHz));
  const fs::path out = dir / (preset + "_120hz.yaml");
  std::ofstream(out) << text;
  return out.string();
}

Workload make_workload(const std::string& preset) {
  const fs::path dir = fs::temp_directory_path() / "kinetrack_body_bench";
  fs::create_directories(dir);
  kt::sim::SimulationSpec spec;
  spec.motion_path = std::string(KINETRACK_SOURCE_DIR) + "/data/mocap/cmu_02_01_walk.bvh";
  spec.suit = suit_at_rate(preset, dir);
  spec.created = "2026-01-01T00:00:00Z";
  spec.sensor_truth = false;
  const std::string rec_path = (dir / (preset + ".ktr")).string();
  kt::sim::simulate(spec, rec_path, (dir / (preset + "_truth.ktr")).string());

  Workload w;
  w.suit = preset;
  const kt::io::RecordingContents rec = kt::io::read_all_imu(rec_path);
  w.model = std::make_unique<kt::model::SkeletonModel>(
      kt::body::model_for_recording(rec.header, kt::model::default_model_path("human23")));
  const kt::body::CalibrationResult cal = kt::body::calibrate_recording(*w.model, rec);
  // The calibrated sensors' streams in cal.sensors order (make_tracker_start keeps it), as process_recording.
  std::vector<const kt::io::ImuStreamSamples*> streams;
  std::vector<std::span<const kt::ImuSample>> pose;
  kt::body::CalibrationResult tracked = cal;
  tracked.sensors.clear();
  for (const kt::body::SensorCalibration& sc : cal.sensors) {
    if (!sc.calibrated) continue;
    for (const kt::io::ImuStreamSamples& s : rec.imu) {
      if (s.stream.name != sc.alignment.name) continue;
      streams.push_back(&s);
      pose.emplace_back(s.samples);
      tracked.sensors.push_back(sc);
    }
  }
  w.start = kt::body::make_tracker_start(*w.model, tracked, 3.0, pose);
  w.sensors = static_cast<int>(streams.size());
  // Frames from the end of the calibration window, each sample within half a period of the frame time.
  kt::Timestamp t_last = cal.window.end;
  for (const auto* s : streams) {
    if (!s->samples.empty()) t_last = std::max(t_last, s->samples.back().t);
  }
  const double dt = 1.0 / kRateHz;
  const auto n_frames = static_cast<std::int64_t>(std::floor((t_last - cal.window.end).count() * 1e-9 * kRateHz)) + 1;
  const std::int64_t half_ns = static_cast<std::int64_t>(0.5e9 * dt);
  std::vector<std::size_t> cursor(streams.size(), 0);
  for (std::int64_t k = 0; k < n_frames; ++k) {
    const kt::Timestamp t =
        cal.window.end + kt::Duration(static_cast<std::int64_t>(std::llround(static_cast<double>(k) * dt * 1e9)));
    std::vector<FrameSample> frame(streams.size());
    for (std::size_t i = 0; i < streams.size(); ++i) {
      const std::vector<kt::ImuSample>& xs = streams[i]->samples;
      std::size_t& c = cursor[i];
      while (c < xs.size() && xs[c].t.ns < t.ns - half_ns) ++c;
      FrameSample& f = frame[i];
      f.valid = c < xs.size() && xs[c].t.ns <= t.ns + half_ns;
      if (f.valid) {
        f.w_S = xs[c].w_S;
        f.f_S = xs[c].f_S;
        f.m_S = xs[c].has_mag ? xs[c].m_S : Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
        ++c;
      }
    }
    w.t.push_back(t);
    w.frames.push_back(std::move(frame));
  }
  return w;
}

const Workload& workload(const std::string& preset) {
  static std::map<std::string, Workload> cache;
  auto it = cache.find(preset);
  if (it == cache.end()) it = cache.emplace(preset, make_workload(preset)).first;
  return it->second;
}

// The covariance modes compared in one run (docs/performance.md): "" the default; "per_sensor"; "dense" with its
// defaults (local magnetometer updates, thresholded resets); "dense_full" the dense reference of before (every
// update over the whole covariance, every orientation reset); a suffix "@HZ" sets the correction rate, then
// "/gHZ" the gravity rate and "/lHZ" the link rate (BodyFilterParams::gravity_rate_hz, link_rate_hz).
kt::body::TrackerOptions tracker_options(const std::string& mode = "") {
  kt::body::TrackerOptions o;
  o.declination_deg = 3.0;
  std::string name = mode;
  for (auto slash = name.rfind('/'); slash != std::string::npos; slash = name.rfind('/')) {
    const std::string opt = name.substr(slash + 1);
    if (opt.size() > 1 && opt[0] == 'g') o.filter.gravity_rate_hz = std::stod(opt.substr(1));
    if (opt.size() > 1 && opt[0] == 'l') o.filter.link_rate_hz = std::stod(opt.substr(1));
    name = name.substr(0, slash);
  }
  if (const auto at = name.find('@'); at != std::string::npos) {
    o.filter.correction_rate_hz = std::stod(name.substr(at + 1));
    name = name.substr(0, at);
  }
  if (name == "per_sensor" || name == "dense") o.filter.covariance = name;
  if (name == "dense_full") {
    o.filter.covariance = "dense";
    o.filter.dense_local_updates = false;
    o.filter.dense_reset_min_angle = 0.0;
  }
  return o;
}

void set_counters(benchmark::State& state, const Workload& w, double frames) {
  state.counters["sensors"] = w.sensors;
  state.counters["frames_per_s"] = benchmark::Counter(frames, benchmark::Counter::kIsRate);
  state.counters["realtime"] = benchmark::Counter(frames / kRateHz, benchmark::Counter::kIsRate);
  state.counters["ns_per_frame"] =
      benchmark::Counter(frames * 1e-9, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.counters["ns_per_sensor_frame"] = benchmark::Counter(
      frames * w.sensors * 1e-9, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

// One pass of BodyTracker::step over the walk per iteration.
void BM_BodyTracker(benchmark::State& state, const std::string& preset, const std::string& mode = "") {
  const Workload& w = workload(preset);
  const kt::body::TrackerOptions options = tracker_options(mode);
  double frames = 0.0;
  for (auto _ : state) {
    state.PauseTiming();
    auto tracker = std::make_unique<kt::body::BodyTracker>(*w.model, w.start, options, kRateHz);
    state.ResumeTiming();
    for (std::size_t k = 0; k < w.frames.size(); ++k) tracker->step(w.t[k], w.frames[k]);
    benchmark::DoNotOptimize(tracker->outputs().centre_of_mass().p_G);
    frames += static_cast<double>(w.frames.size());
    state.PauseTiming();
    tracker.reset();
    state.ResumeTiming();
  }
  set_counters(state, w, frames);
}

double thread_cpu_s() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// The stages of BodyTracker::step, run by hand as the tracker runs them, each on its own clock.
void BM_BodyStages(benchmark::State& state, const std::string& preset) {
  const Workload& w = workload(preset);
  const kt::body::TrackerOptions options = tracker_options();
  double frames = 0.0, filter_s = 0.0, outputs_s = 0.0, contacts_s = 0.0;
  for (auto _ : state) {
    state.PauseTiming();
    const kt::body::BodyLayout layout(*w.model, w.start.alignments);
    kt::body::BodyFilterParams fp = options.filter;
    if (!w.start.magnetometer) fp.use_magnetometer = false;
    auto filter = std::make_unique<kt::body::BodyFilter>(layout, fp, kRateHz);
    filter->initialise(w.start.q_GS, w.start.p_G, w.start.mag, w.start.gyr_bias_S);
    auto outputs = std::make_unique<kt::body::BodyOutputs>(layout, 1.0 / kRateHz);
    auto detector = std::make_unique<kt::body::ContactDetector>(*w.model, options.contacts);
    std::vector<kt::body::ContactConstraint> constraints;
    state.ResumeTiming();
    for (std::size_t k = 0; k < w.frames.size(); ++k) {
      const double t0 = thread_cpu_s();
      filter->step(w.frames[k], constraints);
      const double t1 = thread_cpu_s();
      outputs->update(filter->sensors());
      const double t2 = thread_cpu_s();
      const kt::body::ContactFrame& cf = detector->update(w.t[k], outputs->segments());
      const double t3 = thread_cpu_s();
      filter_s += t1 - t0;
      outputs_s += t2 - t1;
      contacts_s += t3 - t2;
      constraints.clear();
      for (std::size_t s = 0; s < cf.sites.size(); ++s) {
        const kt::body::ContactSite& site = detector->sites()[s];
        if (cf.sites[s].in_contact && site.landmark.valid()) {
          constraints.push_back({site.landmark, true, cf.sites[s].p_contact_G});
        }
      }
    }
    frames += static_cast<double>(w.frames.size());
  }
  set_counters(state, w, frames);
  state.counters["filter_us_per_frame"] = 1e6 * filter_s / frames;
  state.counters["outputs_us_per_frame"] = 1e6 * outputs_s / frames;
  state.counters["contacts_us_per_frame"] = 1e6 * contacts_s / frames;
}

BENCHMARK_CAPTURE(BM_BodyTracker, full_body_17, std::string("full_body_mtx"))->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_BodyTracker, upper_body_11, std::string("upper_body"))->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_BodyTracker, lower_body_7, std::string("lower_body"))->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_BodyTracker, mixed_sparse_6, std::string("mixed_sparse"))->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_BodyStages, full_body_17, std::string("full_body_mtx"))->Unit(benchmark::kMillisecond);
// The covariance modes on the full suit, in the same run (the speed ratios of docs/performance.md): the default
// (dense, 30 Hz), per_sensor at 30 and at 60 Hz (the old default), dense at 60 Hz, and the old dense reference
// (every update full, every orientation reset) at 60 Hz.
BENCHMARK_CAPTURE(BM_BodyTracker, full_body_17_per_sensor, std::string("full_body_mtx"), std::string("per_sensor"))
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_BodyTracker, full_body_17_per_sensor_60hz, std::string("full_body_mtx"),
                  std::string("per_sensor@60"))
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_BodyTracker, full_body_17_dense_60hz, std::string("full_body_mtx"), std::string("dense@60"))
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_BodyTracker, full_body_17_dense_full_60hz, std::string("full_body_mtx"),
                  std::string("dense_full@60"))
    ->Unit(benchmark::kMillisecond);
// The link and gravity rates (BodyFilterParams::link_rate_hz, gravity_rate_hz) and a slower correction rate.
BENCHMARK_CAPTURE(BM_BodyTracker, full_body_17_gravity10, std::string("full_body_mtx"), std::string("dense/g10"))
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_BodyTracker, full_body_17_gravity10_links15, std::string("full_body_mtx"),
                  std::string("dense/g10/l15"))
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_BodyTracker, full_body_17_dense_20hz, std::string("full_body_mtx"), std::string("dense@20"))
    ->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
