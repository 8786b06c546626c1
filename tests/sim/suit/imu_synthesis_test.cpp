#include "sim/suit/imu_synthesis.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>
#include <vector>

#include "config/config.h"
#include "engine/math/so3.h"
#include "sim/motion_truth.h"

namespace kt::sim {
namespace {

using Eigen::Matrix3d;
using Eigen::Quaterniond;
using Eigen::Vector3d;
using Eigen::Vector4d;

constexpr double kDeg = std::numbers::pi / 180.0;
const std::string kCmuClip = std::string(KINETRACK_SOURCE_DIR) + "/data/mocap/cmu_02_01_walk.bvh";

const MotionTruth& cmu_truth() {
  static const MotionTruth t =
      MotionTruth::from_file(kCmuClip, load_skeleton_mapping(default_mapping_path("cmu_to_human23")));
  return t;
}

Suit suit_from(const std::string& yaml, const model::SkeletonModel& model, std::uint64_t seed) {
  return resolve_suit(load_suit(config::load_string(yaml, "suit.yaml"), "suit.yaml", model), model, seed);
}

// A body standing still in the reference pose facing `heading`: every segment at rest.
class StaticSource : public KinematicSource {
 public:
  StaticSource(const model::SkeletonModel& m, double heading) : model_(m) {
    const model::ReferencePose ref = model::reference_pose(m, heading, Vector3d(1.0, -2.0, 0.0));
    model::PoseData pose(m);
    model::forward_kinematics(m, ref.p_G_root, ref.q_parent_child, pose);
    states_.resize(static_cast<std::size_t>(m.segment_count()));
    for (std::size_t i = 0; i < states_.size(); ++i) {
      states_[i].q_GB = pose.q_GB[i];
      states_[i].p_G = pose.p_G[i];
    }
  }
  const model::SkeletonModel& model() const override { return model_; }
  double t_end_s() const override { return 10.0; }
  void evaluate(double, std::vector<SegmentState>& out) const override { out = states_; }

 private:
  const model::SkeletonModel& model_;
  std::vector<SegmentState> states_;
};

struct StrapdownResult {
  double worst_rotation_rad = 0.0;
  double worst_position_m = 0.0;
  double worst_velocity_mps = 0.0;
  int sensors = 0;
};

// Integrates every sensor's synthesised w_S and f_S with classic RK4 on (q_GS, v_G, p_G):
//   dq/dt = q (0, w_S) / 2,  dv/dt = R_GS f_S + g_G,  dp/dt = v,
// one RK4 step of h = 2 / rate over the ticks k, k+1 (the midpoint), k+2, from the truth at t = 0, and compares
// with the truth sensor pose at every step.
StrapdownResult strapdown(const std::string& suit_yaml, double rate_hz) {
  const MotionTruth& truth = cmu_truth();
  const Suit suit = suit_from(suit_yaml, truth.model(), 11);
  EXPECT_EQ(suit.rate_hz, rate_hz);
  ImuSynthesizer synth(suit, truth.model(), MagneticEnvironment{}, 5);
  const int n = synth.sensor_count();
  std::vector<SegmentState> states;
  std::vector<std::vector<SensorSample>> ticks(3);
  const auto tick = [&](std::int64_t k, std::vector<SensorSample>& out) {
    const Timestamp t = synth.tick_time(k);
    truth.evaluate(t.seconds(), states);
    synth.synthesize(t, states, out);
  };
  tick(0, ticks[0]);
  std::vector<Quaterniond> q(static_cast<std::size_t>(n));
  std::vector<Vector3d> v(q.size()), p(q.size());
  for (std::size_t i = 0; i < q.size(); ++i) {
    q[i] = ticks[0][i].q_GS;
    v[i] = ticks[0][i].v_G;
    p[i] = ticks[0][i].p_G;
  }
  const Vector3d g = synth.g_G();
  const double h = 2.0 / rate_hz;
  const auto qdot = [](const Quaterniond& qa, const Vector3d& w) {
    return Vector4d(0.5 * (qa * Quaterniond(0, w.x(), w.y(), w.z())).coeffs());
  };
  const auto add = [](const Quaterniond& qa, double s, const Vector4d& d) {
    return Quaterniond(Vector4d(qa.coeffs() + s * d));
  };
  StrapdownResult r;
  r.sensors = n;
  for (std::int64_t k = 0; synth.tick_time(k + 2).seconds() <= truth.t_end_s(); k += 2) {
    tick(k + 1, ticks[1]);
    tick(k + 2, ticks[2]);
    for (std::size_t i = 0; i < q.size(); ++i) {
      const SensorSample& s0 = ticks[0][i];
      const SensorSample& s1 = ticks[1][i];
      const SensorSample& s2 = ticks[2][i];
      EXPECT_FALSE(s0.dropped);
      // Stage derivatives; the rotation in dv/dt uses the stage's own orientation.
      const Vector4d kq1 = qdot(q[i], s0.measured.w_S);
      const Vector3d kv1 = q[i].normalized() * s0.measured.f_S + g;
      const Vector3d kp1 = v[i];
      const Quaterniond q2 = add(q[i], h / 2, kq1);
      const Vector4d kq2 = qdot(q2, s1.measured.w_S);
      const Vector3d kv2 = q2.normalized() * s1.measured.f_S + g;
      const Vector3d kp2 = v[i] + h / 2 * kv1;
      const Quaterniond q3 = add(q[i], h / 2, kq2);
      const Vector4d kq3 = qdot(q3, s1.measured.w_S);
      const Vector3d kv3 = q3.normalized() * s1.measured.f_S + g;
      const Vector3d kp3 = v[i] + h / 2 * kv2;
      const Quaterniond q4 = add(q[i], h, kq3);
      const Vector4d kq4 = qdot(q4, s2.measured.w_S);
      const Vector3d kv4 = q4.normalized() * s2.measured.f_S + g;
      const Vector3d kp4 = v[i] + h * kv3;
      q[i] = add(q[i], h / 6, kq1 + 2 * kq2 + 2 * kq3 + kq4).normalized();
      v[i] += h / 6 * (kv1 + 2 * kv2 + 2 * kv3 + kv4);
      p[i] += h / 6 * (kp1 + 2 * kp2 + 2 * kp3 + kp4);
      r.worst_rotation_rad = std::max(r.worst_rotation_rad, math::angle(q[i].conjugate() * s2.q_GS));
      r.worst_velocity_mps = std::max(r.worst_velocity_mps, (v[i] - s2.v_G).norm());
      r.worst_position_m = std::max(r.worst_position_m, (p[i] - s2.p_G).norm());
    }
    std::swap(ticks[0], ticks[2]);
  }
  return r;
}

// The acceptance test of the synthesis: with ideal sensors, dead reckoning of the synthesised gyroscope and
// accelerometer over the whole bundled walk (2.85 s) reproduces every sensor's true orientation and position.
// RK4 at h = 1 ms has a global error O(h^4): for the truth's segment rates the orientation error is ~1e-8 rad
// (motion_truth_test: < 1e-6 rad at 1 kHz for every segment). A rotation error dtheta tilts gravity into a
// position error of about g dtheta t^2 / 2 = 4e-7 m for 1e-8 rad over 2.85 s; the RK4 error of the lever-arm
// accelerations adds a similar O(h^4) term. Guards: 1e-6 rad and 1e-4 m (100x and more above what is reached),
// far below what any frame, sign or lever-arm mistake gives (> 1e-2 rad, > 1 cm).
TEST(ImuSynthesis, StrapdownOfIdealSignalsReproducesTheTruth) {
  const StrapdownResult r = strapdown("sensors: full_body\nrate_hz: 2000\nerror_preset: ideal\n", 2000.0);
  std::printf("strapdown of 17 ideal sensors, RK4 h = 1 ms over %.2f s: worst rotation %.3g rad, velocity %.3g m/s, "
              "position %.3g m\n", cmu_truth().t_end_s(), r.worst_rotation_rad, r.worst_velocity_mps,
              r.worst_position_m);
  EXPECT_EQ(r.sensors, 17);
  EXPECT_LT(r.worst_rotation_rad, 1e-6);
  EXPECT_LT(r.worst_velocity_mps, 1e-4);
  EXPECT_LT(r.worst_position_m, 1e-4);
}

// The same with the soft-tissue artefact on: q_GS, p_G of the truth include the artefact, and the synthesised
// w_S = q_delta^-1 R_SB w_B + w_delta_S, f_S with the artefact's lever-arm terms (2 w x v_delta + a_delta) must
// integrate to them. The artefact (5 Hz band, 0.03 rad, 5 mm RMS) raises the signal derivatives that RK4 errs on;
// the guards are 10x those of the rigid case.
TEST(ImuSynthesis, StrapdownWithSoftTissueReproducesTheTruth) {
  const StrapdownResult r = strapdown(
      "sensors: [Pelvis, RightForeArm, LeftFoot, Head]\nrate_hz: 2000\nerror_preset: ideal\n"
      "errors:\n  soft_tissue: {enabled: true, rotation_rms: 0.03, translation_rms: 0.005, bandwidth: 5.0}\n",
      2000.0);
  std::printf("strapdown with soft tissue: worst rotation %.3g rad, velocity %.3g m/s, position %.3g m\n",
              r.worst_rotation_rad, r.worst_velocity_mps, r.worst_position_m);
  EXPECT_LT(r.worst_rotation_rad, 1e-5);
  EXPECT_LT(r.worst_velocity_mps, 1e-3);
  EXPECT_LT(r.worst_position_m, 1e-3);
}

// An ideal magnetometer in the clean lab reads R_SG B_earth: its norm is |B|, rotated back to G by the truth q_GS it
// dips by the inclination and points at -declination (NWU heading); a hard-iron magnet adds its constant field in S.
TEST(ImuSynthesis, MagnetometerInACleanLab) {
  const MotionTruth& truth = cmu_truth();
  const Suit suit = suit_from(
      "sensors: full_body\nerror_preset: ideal\nmounting:\n  overrides:\n    Head: {magnet_uT: [30, -10, 5]}\n",
      truth.model(), 3);
  const MagneticEnvironment env = load_magnetic_environment_file("clean_lab", 1);
  ImuSynthesizer synth(suit, truth.model(), env, 9);
  std::vector<SegmentState> states;
  std::vector<SensorSample> out;
  const int head = 2;
  ASSERT_EQ(suit.sensors[head].name, "Head");
  for (std::int64_t k = 0; synth.tick_time(k).seconds() <= truth.t_end_s(); k += 7) {
    truth.evaluate(synth.tick_time(k).seconds(), states);
    synth.synthesize(synth.tick_time(k), states, out);
    for (int i = 0; i < synth.sensor_count(); ++i) {
      const SensorSample& s = out[static_cast<std::size_t>(i)];
      ASSERT_TRUE(s.measured.has_mag);
      const Vector3d magnet = i == head ? Vector3d(30, -10, 5) : Vector3d::Zero();
      const Vector3d m = s.measured.m_S - magnet;  // the magnet is exactly additive
      // Rounding: a rotation of a 48.5 uT vector, ~1e-14 uT.
      EXPECT_LT((m - s.q_GS.conjugate() * env.earth_G()).norm(), 1e-12);
      EXPECT_NEAR(m.norm(), 48.5, 1e-12);
      const Vector3d m_G = s.q_GS * m;
      EXPECT_NEAR(std::atan2(-m_G.z(), m_G.head<2>().norm()), 64.0 * kDeg, 1e-12);
      EXPECT_NEAR(std::atan2(m_G.y(), m_G.x()), -3.0 * kDeg, 1e-12);
      EXPECT_FALSE(s.mag_disturbed);
      EXPECT_EQ(s.B_G, env.earth_G());
    }
  }
}

// At rest the accelerometer reads the reaction to gravity: f_S = R_SG (0, 0, +g), |f| = g; the gyroscope reads 0.
TEST(ImuSynthesis, AtRestTheAccelerometerReadsGravity) {
  const model::SkeletonModel m = model::SkeletonModel::load(model::default_model_path("human23"), {});
  for (const double g : {9.81, 9.80665}) {
    const StaticSource source(m, 0.7);
    SynthesisOptions options;
    options.gravity_mps2 = g;
    ImuSynthesizer synth(suit_from("sensors: full_body\nerror_preset: ideal\n", m, 1), m, MagneticEnvironment{}, 2,
                         options);
    std::vector<SegmentState> states;
    std::vector<SensorSample> out;
    source.evaluate(0.0, states);
    synth.synthesize(synth.tick_time(0), states, out);
    ASSERT_EQ(out.size(), 17u);
    for (const SensorSample& s : out) {
      EXPECT_LT((s.measured.f_S - s.q_GS.conjugate() * Vector3d(0, 0, g)).norm(), 1e-13);
      EXPECT_NEAR(s.measured.f_S.norm(), g, 1e-13);
      EXPECT_EQ(s.measured.w_S, Vector3d::Zero());
      EXPECT_EQ(s.v_G, Vector3d::Zero());
    }
  }
}

// Noise streams are seeded by the site's index in the model: removing sensors from the suit leaves the remaining
// sensors' outputs bit-identical, sample after sample, with a noisy preset and a disturbed environment.
TEST(ImuSynthesis, RemovingASensorLeavesTheOthersIdentical) {
  const MotionTruth& truth = cmu_truth();
  const MagneticEnvironment env = load_magnetic_environment_file("office_floor", 4);
  const Suit full = suit_from("sensors: full_body\nerror_preset: xsens_mtw\n", truth.model(), 8);
  const Suit sparse = suit_from("sensors: [LeftFoot, Head, Pelvis]\nerror_preset: xsens_mtw\n", truth.model(), 8);
  ImuSynthesizer a(full, truth.model(), env, 21);
  ImuSynthesizer b(sparse, truth.model(), env, 21);
  std::vector<SegmentState> states;
  std::vector<SensorSample> oa, ob;
  const int map[3] = {16, 2, 0};  // full_body positions of LeftFoot, Head, Pelvis
  for (std::int64_t k = 0; k < 300; ++k) {
    const Timestamp t = a.tick_time(k);
    truth.evaluate(t.seconds(), states);
    a.synthesize(t, states, oa);
    b.synthesize(t, states, ob);
    for (int i = 0; i < 3; ++i) {
      const SensorSample& x = oa[static_cast<std::size_t>(map[i])];
      const SensorSample& y = ob[static_cast<std::size_t>(i)];
      ASSERT_EQ(x.measured.w_S, y.measured.w_S);
      ASSERT_EQ(x.measured.f_S, y.measured.f_S);
      ASSERT_EQ(x.measured.m_S, y.measured.m_S);
      ASSERT_EQ(x.measured.t, y.measured.t);
    }
  }
  // ... and the noise is really there.
  EXPECT_NE(oa[0].measured.w_S, oa[0].w_S);
}

TEST(ImuSynthesis, TickTimesAndInputChecks) {
  const model::SkeletonModel m = model::SkeletonModel::load(model::default_model_path("human23"), {});
  ImuSynthesizer synth(suit_from("sensors: [Pelvis]\nerror_preset: ideal\nrate_hz: 240\n", m, 1), m, {}, 1);
  EXPECT_EQ(synth.tick_time(0).ns, 0);
  EXPECT_EQ(synth.tick_time(1).ns, 4166667);   // 4166666.67 rounded
  EXPECT_EQ(synth.tick_time(240).ns, 1'000'000'000);
  EXPECT_EQ(synth.tick_time(240 * 3600).ns, 3600'000'000'000);
  std::vector<SegmentState> wrong(5);
  std::vector<SensorSample> out;
  EXPECT_THROW(synth.synthesize(Timestamp{}, wrong, out), std::invalid_argument);
  SynthesisOptions bad;
  bad.gravity_mps2 = -1.0;
  EXPECT_THROW(ImuSynthesizer(synth.suit(), m, {}, 1, bad), std::invalid_argument);
}

}  // namespace
}  // namespace kt::sim
