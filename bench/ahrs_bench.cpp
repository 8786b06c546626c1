// Benchmarks of the orientation engine (kt::ahrs::Ahrs): ns per IMU sample, on the filter alone.
//
// The samples are loaded once, before any timing, from (in order)
//   0. the file named by the environment variable KINETRACK_BENCH_IMU, when set (any IMU CSV);
//   1. the bundled excerpt: the first *_imu.csv (by name) in KINETRACK_SOURCE_DIR/data/broad/;
//   2. KINETRACK_SOURCE_DIR/../shared/data/broad/01_undisturbed_slow_rotation_A_imu.csv;
//   3. 60 s of synthetic 285.7 Hz samples (fixed seed) of a slowly rotating sensor with gravity and a 9D field.
// The chosen source is printed as benchmark context ("ahrs_data").
//
// Counters: ns_per_sample (thread CPU time of the timed loop / samples) and, when built with
// KINETRACK_BENCH_COUNT_ALLOCS (default ON), allocs_per_sample: heap allocations (malloc/calloc/realloc calls inside
// the timed region, Eigen's included) per sample.
//
// Target (issue): <= 300 ns per 9D sample on one core.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include <time.h>

#include "bench/alloc_count.h"
#include "engine/ahrs/ahrs.h"
#include "engine/ahrs/ahrs_params.h"
#include "engine/math/so3.h"
#include "engine/time/samples.h"
#include "io/imu_csv.h"


namespace {

using kt::ImuSample;
using kt::Timestamp;

struct Dataset {
  std::vector<ImuSample> samples;
  bool has_mag = false;
  std::string source;
  kt::Duration dt{3'500'000};  // nominal sample interval (median), for the cyclic steady-state benchmark
};

// 60 s at 285.7 Hz of a sensor rotating slowly about a wandering axis, with gravity, a 9D field, a small gyro bias
// and white noise on every channel. Fixed seed: every run sees the same data.
Dataset synthesize() {
  Dataset d;
  d.has_mag = true;
  d.source = "synthetic (60 s, 285.7 Hz, seed 42)";
  const double rate = 285.7;
  const int n = static_cast<int>(60.0 * rate);
  const double dt = 1.0 / rate;
  d.dt = kt::duration_from_seconds(dt);
  std::mt19937_64 rng(42);
  std::normal_distribution<double> gauss(0.0, 1.0);
  // Returns a Vector3d, not the expression (which would refer to a destroyed temporary).
  auto noise3 = [&](double sigma) -> Eigen::Vector3d {
    return Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng)) * sigma;
  };
  const Eigen::Vector3d g_G(0.0, 0.0, 9.81);             // specific force at rest in NWU (up)
  const Eigen::Vector3d m_G(20.0, 0.0, -45.0);           // uT, north and down (NWU: z up)
  const Eigen::Vector3d bias(0.004, -0.003, 0.002);      // rad/s
  kt::math::Quat q_GS = kt::math::Quat::Identity();
  d.samples.reserve(n);
  for (int k = 0; k < n; ++k) {
    const double t = k * dt;
    // About 0.5 rad/s, axis wandering slowly.
    const Eigen::Vector3d w(0.4 * std::sin(0.21 * t), 0.3 * std::cos(0.17 * t), 0.25 * std::sin(0.11 * t + 1.0));
    ImuSample s;
    s.t = Timestamp::from_seconds(t);
    s.w_S = w + bias + noise3(0.002);
    s.f_S = q_GS.conjugate() * g_G + noise3(0.02);
    s.m_S = q_GS.conjugate() * m_G + noise3(0.3);
    s.has_mag = true;
    d.samples.push_back(s);
    q_GS = kt::math::boxplus(q_GS, w * dt);
  }
  return d;
}

Dataset load_csv(const std::string& path) {
  kt::io::ImuRecording rec = kt::io::read_imu_csv(path);
  Dataset d;
  d.samples = std::move(rec.samples);
  d.has_mag = rec.has_mag;
  d.source = path + " (" + rec.report.summary() + ")";
  if (std::isfinite(rec.report.median_dt_s) && rec.report.median_dt_s > 0.0)
    d.dt = kt::duration_from_seconds(rec.report.median_dt_s);
  return d;
}

std::string find_bundled_excerpt() {
  namespace fs = std::filesystem;
  const fs::path dir = fs::path(KINETRACK_SOURCE_DIR) / "data" / "broad";
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return {};
  std::vector<std::string> found;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    if (e.is_regular_file(ec) && name.size() > 8 && name.ends_with("_imu.csv")) found.push_back(e.path().string());
  }
  std::sort(found.begin(), found.end());
  return found.empty() ? std::string() : found.front();
}

const Dataset& dataset() {
  static const Dataset d = [] {
    const char* env = std::getenv("KINETRACK_BENCH_IMU");
    const std::string bundled = (env && *env) ? std::string(env) : find_bundled_excerpt();
    const std::string shared = KINETRACK_SOURCE_DIR "/../shared/data/broad/01_undisturbed_slow_rotation_A_imu.csv";
    std::error_code ec;
    Dataset out;
    try {
      if (!bundled.empty()) out = load_csv(bundled);
      else if (std::filesystem::is_regular_file(shared, ec)) out = load_csv(shared);
    } catch (const std::exception& e) {
      out = Dataset{};
      out.source = std::string("(CSV unreadable: ") + e.what() + ") ";
    }
    if (out.samples.size() < 2) {
      const std::string why = out.source;
      out = synthesize();
      out.source = why + out.source;
    }
    benchmark::AddCustomContext("ahrs_data", out.source);
    return out;
  }();
  return d;
}
// Load before main(), so that the data source appears in the context header and no file I/O happens while a
// benchmark runs.
[[maybe_unused]] const bool g_dataset_loaded = (dataset(), true);

kt::ahrs::AhrsParams params_for(const char* mode) {
  kt::ahrs::AhrsParams p;
  p.mode = mode;
  return p;
}

// CPU time of this thread, ns (what the library's "CPU" column measures; robust against a loaded machine).
std::int64_t thread_cpu_ns() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

// ns_per_sample: thread CPU time of the whole timed loop (the benchmark's own loop overhead included, a few ns per
// iteration at most) over the samples processed, as a plain number in ns. (Counter::kInvert would give the same as
// a time in s, printed with an SI prefix and an "s" suffix.)
void set_counters(benchmark::State& state, double samples_per_iteration, std::int64_t cpu_ns, std::uint64_t allocs) {
  const double items = static_cast<double>(state.iterations()) * samples_per_iteration;
  state.SetItemsProcessed(static_cast<int64_t>(items));
  state.counters["ns_per_sample"] = benchmark::Counter(static_cast<double>(cpu_ns) / items);
  if (kt::bench::alloc_counting())
    state.counters["allocs_per_sample"] = benchmark::Counter(static_cast<double>(allocs) / items);
}

// The whole recording through a fresh engine per iteration (construction included: see BM_AhrsConstruct for what
// it costs, microseconds against milliseconds for a recording).
void run_recording(benchmark::State& state, const char* mode) {
  const Dataset& d = dataset();
  const kt::ahrs::AhrsParams params = params_for(mode);
  if (std::string(mode) == "9d" && !d.has_mag) {
    state.SkipWithError("9D benchmark needs magnetometer data");
    return;
  }
  std::uint64_t allocs = 0;
  bool initialised = true;
  const std::int64_t t0 = thread_cpu_ns();
  for (auto _ : state) {
    const std::uint64_t a0 = kt::bench::alloc_count();
    kt::ahrs::Ahrs ahrs(params, d.has_mag);
    for (const ImuSample& s : d.samples) {
      kt::ahrs::AhrsOutput out = ahrs.update(s);
      benchmark::DoNotOptimize(out);
    }
    initialised &= ahrs.counters().samples == d.samples.size();
    benchmark::DoNotOptimize(ahrs);
    allocs += kt::bench::alloc_count() - a0;
  }
  const std::int64_t elapsed = thread_cpu_ns() - t0;
  if (!initialised) state.SkipWithError("engine did not count every sample");
  set_counters(state, static_cast<double>(d.samples.size()), elapsed, allocs);
  state.SetLabel(std::to_string(d.samples.size()) + " samples");
}

void BM_Ahrs9D(benchmark::State& state) { run_recording(state, "9d"); }
void BM_Ahrs6D(benchmark::State& state) { run_recording(state, "6d"); }

// Construction of one engine (what BM_Ahrs9D/6D include once per recording).
void BM_AhrsConstruct(benchmark::State& state) {
  const Dataset& d = dataset();
  const kt::ahrs::AhrsParams params = params_for("auto");
  for (auto _ : state) {
    kt::ahrs::Ahrs ahrs(params, d.has_mag);
    benchmark::DoNotOptimize(ahrs);
  }
}

// One engine, one update per benchmark iteration, the recording replayed cyclically with timestamps shifted by
// one recording length (+ one sample interval) per lap so that time stays monotonic and no gap is flagged.
void steady_state(benchmark::State& state, const char* mode) {
  const Dataset& d = dataset();
  const kt::ahrs::AhrsParams params = params_for(mode);
  kt::ahrs::Ahrs ahrs(params, d.has_mag);
  const std::size_t n = d.samples.size();
  const kt::Duration lap = (d.samples.back().t - d.samples.front().t) + d.dt;
  // Warm up over one lap so the timed updates see an initialised, converged engine.
  for (const ImuSample& s : d.samples) benchmark::DoNotOptimize(ahrs.update(s));
  kt::Duration offset = lap;
  std::size_t i = 0;
  const std::uint64_t a0 = kt::bench::alloc_count();
  const std::int64_t t0 = thread_cpu_ns();
  for (auto _ : state) {
    ImuSample s = d.samples[i];
    s.t += offset;
    kt::ahrs::AhrsOutput out = ahrs.update(s);
    benchmark::DoNotOptimize(out);
    if (++i == n) {
      i = 0;
      offset += lap;
    }
  }
  const std::int64_t elapsed = thread_cpu_ns() - t0;
  const std::uint64_t allocs = kt::bench::alloc_count() - a0;
  if (ahrs.counters().time_backwards > 0 || ahrs.counters().gaps > 0)
    state.SkipWithError("replay produced backward times or gaps");
  set_counters(state, 1.0, elapsed, allocs);
  state.SetLabel(ahrs.uses_mag() ? "9d" : "6d");
}

void BM_AhrsPerSampleSteadyState(benchmark::State& state) { steady_state(state, "auto"); }
void BM_AhrsPerSampleSteadyState6D(benchmark::State& state) { steady_state(state, "6d"); }

BENCHMARK(BM_Ahrs9D)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Ahrs6D)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_AhrsConstruct)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_AhrsPerSampleSteadyState);
BENCHMARK(BM_AhrsPerSampleSteadyState6D);

}  // namespace
