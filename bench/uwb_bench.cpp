// Google Benchmark (not a test): the UWB module's cost per epoch (aiding/uwb.h), ranges and TDoA, on a rigid-body
// host (nav::rigid_point, the navigator's mount model) with 9 readers of a 20 x 20 m hall 2.5 m up, the tag walking
// a circle; each epoch is one AidingSet::process (the module's own work plus its scalar filter updates on the
// 16-dimensional state). Counters: allocs_per_epoch (heap allocations inside the timed loop: malloc, calloc and
// realloc are interposed by bench/alloc_count.cpp; Eigen allocates through std::malloc). Before the benchmarks a
// fixed 600-epoch pass of each scene prints its final state in hexadecimal ("fingerprint"): two builds with equal
// lines gave bit-identical results. Run:
//   build/bench/kinetrack_uwb_bench --benchmark_min_time=1
#include <benchmark/benchmark.h>
#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "aiding/aiding_set.h"
#include "bench/alloc_count.h"
#include "aiding/registry.h"
#include "engine/math/so3.h"
#include "engine/nav/navigator.h"

namespace {

using kt::Timestamp;
using kt::aiding::Vec3;

// One rigid segment (q, p, v, b_g, b_a) in an ESKF, its heading known: the smallest honest host.
class RigidHost final : public kt::aiding::Host {
 public:
  RigidHost() : filter_(make_state()) {}
  std::string host_name() const override { return "bench rigid body"; }
  kt::aiding::MountHandle resolve_mount(const kt::aiding::MountSpec& m, std::string&) override {
    lever_ = m.lever_arm_B;
    return kt::aiding::MountHandle{0};
  }
  kt::aiding::PointState point(kt::aiding::MountHandle) const override {
    return kt::nav::rigid_point(filter_.state(), b_, lever_, Eigen::Quaterniond::Identity(), Vec3::Zero());
  }
  Vec3 gravity_G() const override { return {0.0, 0.0, -9.81}; }
  kt::eskf::Filter& filter() override { return filter_; }
  const kt::eskf::Filter& filter() const override { return filter_; }
  bool heading_known() const override { return true; }
  void rotate_heading(double, double, const Vec3&) override {}
  // Puts the nominal position back on the path and adds a prediction's worth of position and velocity noise (the
  // bench measures the update, not a navigation; without it the covariance would collapse and the gate refuse).
  void step(const Vec3& p) {
    filter_.state().vec(b_.p) = p;
    F_.clear();
    F_.add_noise(b_.p, 1e-3);
    F_.add_noise(b_.v, 1e-2);
    filter_.predict(F_);
  }

 private:
  kt::eskf::State make_state() {
    kt::eskf::State s;
    b_.q = s.add_so3("q", Eigen::Quaterniond::Identity(), 0.01);
    b_.p = s.add_vector<3>("p", Vec3(5.0, 0.0, 1.2), 0.3);
    b_.v = s.add_vector<3>("v", Vec3::Zero(), 0.5);
    b_.bg = s.add_vector<3>("bg", Vec3::Zero(), 0.01);
    b_.ba = s.add_vector<3>("ba", Vec3::Zero(), 0.1);
    return s;
  }
  kt::nav::NavBlocks b_;
  kt::eskf::Filter filter_;
  kt::eskf::Transition F_;
  Vec3 lever_ = Vec3::Zero();
};

struct Scene {
  kt::aiding::StreamDescription stream;
  std::vector<Timestamp> t;
  std::vector<std::vector<double>> values;
  std::vector<Vec3> tag;
};

// 10 Hz epochs over 60 s, the tag on a 5 m circle at 1.2 m, ranges (or differences to R1) with 0.1 m noise and
// every fifth range of reader R5 0.4 m long (NLOS).
Scene make_scene(bool tdoa) {
  Scene sc;
  std::vector<Vec3> readers;
  for (const double x : {-10.0, 0.0, 10.0})
    for (const double y : {-10.0, 0.0, 10.0}) readers.emplace_back(x, y, 2.5);
  sc.stream.name = "uwb";
  sc.stream.type = tdoa ? "uwb_tdoa" : "uwb_range";
  sc.stream.device = {{"readers", nlohmann::json::array()}};
  if (tdoa) sc.stream.device["reference_p_G"] = {readers[0].x(), readers[0].y(), readers[0].z()};
  for (std::size_t i = tdoa ? 1 : 0; i < readers.size(); ++i) {
    const std::string name = fmt::format("R{}", i + 1);  // (operator+ on a temporary: a false GCC 12 -Wrestrict)
    sc.stream.channel_names.push_back((tdoa ? "tdoa_" : "range_") + name);
    sc.stream.channel_units.push_back("m");
    sc.stream.device["readers"].push_back({{"name", name}, {"p_G", {readers[i].x(), readers[i].y(), readers[i].z()}}});
  }
  std::mt19937 rng(11);
  std::normal_distribution<double> n01(0.0, 1.0);
  for (int k = 0; k < 600; ++k) {
    const double a = 0.1 * k * 0.3;
    const Vec3 tag(5.0 * std::cos(a), 5.0 * std::sin(a), 1.2);
    std::vector<double> v;
    const double ref = (readers[0] - tag).norm();
    for (std::size_t i = tdoa ? 1 : 0; i < readers.size(); ++i) {
      double z = (readers[i] - tag).norm() + 0.1 * n01(rng) + (i == 4 && k % 5 == 0 ? 0.4 : 0.0);
      if (tdoa) z -= ref;
      v.push_back(z);
    }
    sc.t.push_back(Timestamp::from_seconds(0.1 * k));
    sc.values.push_back(std::move(v));
    sc.tag.push_back(tag);
  }
  return sc;
}

// The module on the host, bound to the scene's stream (the registry must outlive the set).
void set_up(kt::aiding::AidingSet& set, RigidHost& host, const Scene& sc) {
  set.load(YAML::Load("- type: uwb\n  min_readers: 3\n"), "bench.yaml");
  set.bind(0, sc.stream);
  set.setup(host);
}

void run(benchmark::State& state, bool tdoa) {
  const Scene sc = make_scene(tdoa);
  kt::aiding::Registry registry = kt::aiding::Registry::with_builtins();
  kt::aiding::AidingSet set(registry);
  RigidHost host;
  set_up(set, host, sc);
  // Warm up: the initial fix and the scratch sizes of the first epochs.
  std::size_t k = 0;
  std::uint64_t epoch = 0;
  const auto sample = [&] {  // the scene's values again and again, at times that keep increasing
    return kt::aiding::Sample{Timestamp::from_seconds(0.1 * static_cast<double>(epoch)), sc.values[k], 0};
  };
  for (; k < 20; ++k, ++epoch) {
    host.step(sc.tag[k]);
    set.process(0, sample(), false);
  }
  std::uint64_t epochs = 0, untimed = 0;
  const std::uint64_t a0 = kt::bench::alloc_count();
  for (auto _ : state) {
    if (k == sc.t.size()) k = 20;
    state.PauseTiming();
    const std::uint64_t p0 = kt::bench::alloc_count();
    host.step(sc.tag[k]);
    untimed += kt::bench::alloc_count() - p0;
    state.ResumeTiming();
    set.process(0, sample(), false);
    ++k;
    ++epoch;
    ++epochs;
  }
  state.counters["allocs_per_epoch"] =
      benchmark::Counter(static_cast<double>(kt::bench::alloc_count() - a0 - untimed) / static_cast<double>(epochs));
}

void BM_UwbRangesEpoch(benchmark::State& state) { run(state, false); }
void BM_UwbTdoaEpoch(benchmark::State& state) { run(state, true); }
BENCHMARK(BM_UwbRangesEpoch);
BENCHMARK(BM_UwbTdoaEpoch);

// A fixed pass of the scene's 600 epochs, printing the final nominal state and covariance trace in hexadecimal
// floating point: two builds whose lines are equal gave bit-identical results.
void fingerprint(bool tdoa) {
  const Scene sc = make_scene(tdoa);
  kt::aiding::Registry registry = kt::aiding::Registry::with_builtins();
  kt::aiding::AidingSet set(registry);
  RigidHost host;
  set_up(set, host, sc);
  for (std::size_t k = 0; k < sc.t.size(); ++k) {
    host.step(sc.tag[k]);
    set.process(0, kt::aiding::Sample{sc.t[k], sc.values[k], 0}, false);
  }
  const kt::eskf::State& st = host.filter().state();
  std::printf("fingerprint %s:", tdoa ? "tdoa" : "ranges");
  for (int i = 0; i < static_cast<int>(st.nominal().size()); ++i) std::printf(" %a", st.nominal()[i]);
  std::printf(" trace(P) %a\n", st.covariance().trace());
}

}  // namespace

int main(int argc, char** argv) {
  fingerprint(false);
  fingerprint(true);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
