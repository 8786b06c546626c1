// Benchmarks of the generic ESKF core (kt::eskf::Filter) at full-body sizes: S segments of 15 error states each
// (position, velocity, orientation, gyro bias, accelerometer bias), S = 17 (255 states) and S = 23 (345 states).
//
// Per iteration:
//   predict: one Transition touching every segment, the usual strapdown INS error model (right/local SO(3) error)
//       dp' = dp + dv dt
//       dv' = dv - R [f]x dtheta dt - R dba dt
//       dtheta' = Exp(w dt)^T dtheta - dbg dt
//     with process noise on v, theta, bg, ba; the Transition is rebuilt from the nominal state each step (what a
//     model does; BM_TransitionBuild shows that this part is negligible);
//   update: one 3D joint constraint between two adjacent segments a, b (cycling through the chain),
//       r = z - (p_a + R_a l_a - p_b - R_b l_b), z a noise sample of R,
//       H = [I, -R_a [l_a]x, -I, R_b [l_b]x] on (p_a, theta_a, p_b, theta_b).
// Counters: error_dim, mean_nis of the joint channel (about 3 = dof for the update-only case: the seeded state is
// consistent with P), and allocs_per_iter (heap allocations per iteration, with KINETRACK_BENCH_COUNT_ALLOCS).
// The channel does not gate (gate_probability 0) and every decision is checked at the end: a benchmark in which
// any update was rejected, or the covariance needed a repair, reports an error instead of a time. The state (nominal
// and P) is restored from its seeded initial value every kResetEvery iterations, outside the timed region, so the
// covariance stays well conditioned however many iterations the benchmark library chooses.
#include <benchmark/benchmark.h>

#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "bench/alloc_count.h"
#include "engine/core/eskf.h"
#include "engine/core/state.h"
#include "engine/math/so3.h"


namespace {

using kt::eskf::BlockRef;
using kt::eskf::Rn;
using kt::eskf::So3;
using Eigen::Matrix3d;
using Eigen::Vector3d;

constexpr int kResetEvery = 256;
constexpr double kDt = 0.01;  // s, a 100 Hz body filter

struct Segment {
  BlockRef<Rn<3>> p, v;
  BlockRef<So3> q;
  BlockRef<Rn<3>> bg, ba;
  Vector3d f_S;    // specific force, m/s^2 (sensor frame)
  Vector3d w_S;    // angular rate, rad/s
  Vector3d l_prox; // joint position in this segment's frame (towards the previous segment), m
  Vector3d l_dist; // joint position towards the next segment, m
};

struct Body {
  kt::eskf::Filter filter{kt::eskf::State{}};
  std::vector<Segment> segments;
  kt::eskf::ChannelId joint;
  kt::eskf::State initial;  // restored every kResetEvery iterations
  kt::eskf::Transition transition;
  std::vector<Vector3d> z_noise;  // measurement noise samples, N(0, R), cycled (no RNG in the timed loop)
  int next_pair = 0;
  std::size_t next_noise = 0;
};

constexpr double kJointSigma = 0.01;  // m

// S segments, a random (seeded) chain of nominal states and a random SPD covariance with realistic scales per block
// kind.
Body make_body(int n_segments) {
  std::mt19937_64 rng(1234 + n_segments);
  std::normal_distribution<double> gauss(0.0, 1.0);
  // Returns a Vector3d, not the expression (which would refer to a destroyed temporary).
  auto rand3 = [&](double sigma) -> Vector3d { return Vector3d(gauss(rng), gauss(rng), gauss(rng)) * sigma; };
  kt::eskf::State st;
  std::vector<Segment> segs(n_segments);
  // A chain: segment i+1 starts where segment i's distal joint is, each position then off by about its error sigma,
  // so that residuals are of the size the covariance expects (a zero residual would skip the SO(3) reset in
  // inject_and_reset and time a cheaper update than a real one).
  Vector3d p_next = Vector3d::Zero();
  for (int i = 0; i < n_segments; ++i) {
    Segment& s = segs[i];
    const std::string k = "seg" + std::to_string(i) + ".";
    const kt::math::Quat q = kt::math::exp_quat(rand3(1.0));
    s.l_prox = rand3(0.1);
    s.l_dist = rand3(0.1) + Vector3d(0, 0, -0.3);
    const Vector3d p = p_next - q * s.l_prox;
    p_next = p + q * s.l_dist;
    s.p = st.add_vector<3>(k + "p", p + rand3(0.02), 0.05);  // off the chain by about the error sigma
    s.v = st.add_vector<3>(k + "v", rand3(0.2), 0.05);
    s.q = st.add_so3(k + "q", q, 0.05);
    s.bg = st.add_vector<3>(k + "bg", rand3(0.002), 0.005, kt::eskf::BlockRole::kBias);
    s.ba = st.add_vector<3>(k + "ba", rand3(0.02), 0.05, kt::eskf::BlockRole::kBias);
    s.f_S = q.conjugate() * Vector3d(0, 0, 9.81) + rand3(0.5);
    s.w_S = rand3(1.0);
  }
  // P = D (C + eps I) D with C a random correlation-like SPD matrix and D the per-state sigmas set above: dense
  // correlations everywhere (as joint constraints create), well conditioned.
  const int n = st.error_dim();
  const Eigen::VectorXd sigma = st.covariance().diagonal().cwiseSqrt();
  Eigen::MatrixXd A(n, n);
  for (int r = 0; r < n; ++r)
    for (int c = 0; c < n; ++c) A(r, c) = gauss(rng);
  Eigen::MatrixXd C = (A * A.transpose()) / (2.0 * n);
  C.diagonal().array() += 0.5;
  st.covariance() = sigma.asDiagonal() * C * sigma.asDiagonal();
  Body b;
  b.initial = st;
  b.filter = kt::eskf::Filter(st);
  b.segments = std::move(segs);
  b.joint = b.filter.add_channel("joint", 3, 0.0);
  b.z_noise.resize(4096);
  for (Vector3d& z : b.z_noise) z = rand3(kJointSigma);
  return b;
}

void build_transition(Body& b) {
  kt::eskf::Transition& F = b.transition;
  const kt::eskf::State& st = b.filter.state();
  F.clear();
  const Matrix3d I = Matrix3d::Identity();
  for (const Segment& s : b.segments) {
    const Matrix3d R = st.quat(s.q).toRotationMatrix();
    F.set(s.p, s.v, Matrix3d(I * kDt));
    F.set(s.v, s.q, Matrix3d(-R * kt::math::skew(s.f_S) * kDt));
    F.set(s.v, s.ba, Matrix3d(-R * kDt));
    F.set(s.q, s.q, kt::math::exp_mat(s.w_S * kDt).transpose());
    F.set(s.q, s.bg, Matrix3d(-I * kDt));
    F.add_noise(s.v, 0.02 * 0.02 * kDt);     // (m/s^2/sqrt(Hz))^2 s
    F.add_noise(s.q, 0.0015 * 0.0015 * kDt);  // (rad/s/sqrt(Hz))^2 s
    F.add_noise(s.bg, 2e-5 * 2e-5 * kDt);
    F.add_noise(s.ba, 1e-3 * 1e-3 * kDt);
  }
}

// The joint between segments a = next_pair and b = a + 1: r = z - (p_a + R_a l_a - p_b - R_b l_b), z ~ N(0, R).
kt::eskf::UpdateResult joint_update(Body& b, kt::eskf::Measurement<3>& m) {
  const int ia = b.next_pair;
  b.next_pair = (b.next_pair + 1) % (static_cast<int>(b.segments.size()) - 1);
  const Segment& sa = b.segments[ia];
  const Segment& sb = b.segments[ia + 1];
  const kt::eskf::State& st = b.filter.state();
  const Matrix3d Ra = st.quat(sa.q).toRotationMatrix();
  const Matrix3d Rb = st.quat(sb.q).toRotationMatrix();
  m.clear_jacobians();
  const Vector3d& z = b.z_noise[b.next_noise];
  b.next_noise = (b.next_noise + 1) % b.z_noise.size();
  m.residual = z - (st.vec(sa.p) + Ra * sa.l_dist - st.vec(sb.p) - Rb * sb.l_prox);
  m.noise = Matrix3d::Identity() * (kJointSigma * kJointSigma);
  m.add_jacobian(sa.p, Matrix3d::Identity());
  m.add_jacobian(sa.q, Matrix3d(-Ra * kt::math::skew(sa.l_dist)));
  m.add_jacobian(sb.p, Matrix3d(-Matrix3d::Identity()));
  m.add_jacobian(sb.q, Matrix3d(Rb * kt::math::skew(sb.l_prox)));
  return b.filter.update(b.joint, m);
}

enum class Mode { kPredict, kUpdate, kPredictUpdate, kTransitionBuild };

void run(benchmark::State& state, Mode mode) {
  const int n_segments = static_cast<int>(state.range(0));
  Body b = make_body(n_segments);
  kt::eskf::Measurement<3> m;
  // One untimed step of each kind: sizes the filter's scratch buffers and the Transition's storage, as in a
  // running filter.
  build_transition(b);
  b.filter.predict(b.transition);
  joint_update(b, m);
  b.filter.state() = b.initial;
  b.next_pair = 0;
  b.next_noise = 0;

  std::uint64_t allocs = 0, rejected_results = 0;
  int since_reset = 0;
  std::uint64_t a0 = kt::bench::alloc_count();
  for (auto _ : state) {
    if (mode == Mode::kTransitionBuild) {
      build_transition(b);
      benchmark::DoNotOptimize(b.transition);
      continue;
    }
    if (mode != Mode::kUpdate) {
      build_transition(b);
      b.filter.predict(b.transition);
    }
    if (mode != Mode::kPredict) {
      const kt::eskf::UpdateResult r = joint_update(b, m);
      rejected_results += !r.accepted();
      benchmark::DoNotOptimize(r);
    }
    benchmark::DoNotOptimize(b.filter.state().covariance().data());
    benchmark::ClobberMemory();
    if (++since_reset == kResetEvery) {
      state.PauseTiming();
      allocs += kt::bench::alloc_count() - a0;
      b.filter.state() = b.initial;  // same sizes: no reallocation
      b.next_pair = 0;
      b.next_noise = 0;
      since_reset = 0;
      a0 = kt::bench::alloc_count();
      state.ResumeTiming();
    }
  }
  allocs += kt::bench::alloc_count() - a0;

  const kt::eskf::ChannelStats& cs = b.filter.stats(b.joint);
  if (mode == Mode::kUpdate || mode == Mode::kPredictUpdate) {
    if (cs.total() != cs.accepted || rejected_results > 0 || cs.accepted < static_cast<uint64_t>(state.iterations())) {
      state.SkipWithError(("rejected updates were timed: " + b.filter.summary()).c_str());
      return;
    }
  }
  if (b.filter.covariance_repairs() > 0) {
    state.SkipWithError(("covariance repairs during the benchmark: " + b.filter.summary()).c_str());
    return;
  }
  state.counters["error_dim"] = b.filter.state().error_dim();
  if (mode == Mode::kUpdate || mode == Mode::kPredictUpdate) state.counters["mean_nis"] = cs.mean_nis();
  if (kt::bench::alloc_counting())
    state.counters["allocs_per_iter"] =
        benchmark::Counter(static_cast<double>(allocs) / static_cast<double>(state.iterations()));
}

void BM_Predict(benchmark::State& state) { run(state, Mode::kPredict); }
void BM_Update(benchmark::State& state) { run(state, Mode::kUpdate); }
void BM_PredictUpdate(benchmark::State& state) { run(state, Mode::kPredictUpdate); }
void BM_TransitionBuild(benchmark::State& state) { run(state, Mode::kTransitionBuild); }

BENCHMARK(BM_Predict)->Arg(17)->Arg(23)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Update)->Arg(17)->Arg(23)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_PredictUpdate)->Arg(17)->Arg(23)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_TransitionBuild)->Arg(17)->Arg(23)->Unit(benchmark::kMicrosecond);

}  // namespace
