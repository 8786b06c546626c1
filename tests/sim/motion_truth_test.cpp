#include "sim/motion_truth.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <new>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include "engine/math/so3.h"
#include "io/bvh.h"

// Counts heap allocations, to prove that evaluate() is allocation-free (the only replacement in this binary). The
// replaced new and delete are a matched malloc/free pair; GCC's -Wmismatched-new-delete cannot see that once they
// are inlined into each other (Debug builds), hence the pragma.
namespace {
std::atomic<long> g_allocations{0};
}  // namespace
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif
void* operator new(std::size_t n) {
  ++g_allocations;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

namespace kt::sim {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

constexpr double kPi = std::numbers::pi;
const std::string kCmuClip = std::string(KINETRACK_SOURCE_DIR) + "/data/mocap/cmu_02_01_walk.bvh";
const std::string kSharedMocap = std::string(KINETRACK_SHARED_DATA) + "/mocap";

double rotation_error(const Quaterniond& a, const Quaterniond& b) { return math::angle(a.conjugate() * b); }

const SkeletonMapping& cmu_mapping() {
  static const SkeletonMapping m = load_skeleton_mapping(default_mapping_path("cmu_to_human23"));
  return m;
}
const MotionTruth& cmu_truth() {
  static const MotionTruth t = MotionTruth::from_file(kCmuClip, cmu_mapping());
  return t;
}

// The raw samples, without the marker-noise low-pass: for the tests of the mapping's exactness.
const MotionTruth& cmu_raw_truth() {
  static const MotionTruth t = [] {
    MotionTruthOptions o;
    o.lowpass_hz = 0.0;
    return MotionTruth::from_file(kCmuClip, cmu_mapping(), o);
  }();
  return t;
}

// The worst orientation error of RK4 strapdown integration of w_B(t) (dq/dt = q (0, w_B) / 2) at `rate_hz` over
// the whole truth, for every segment, against q_GB(t).
double rk4_orientation_error(const MotionTruth& truth, double rate_hz) {
  const int n = truth.segment_count();
  const double dt = 1.0 / rate_hz;
  std::vector<SegmentState> s1, s2, s4;
  truth.evaluate(0.0, s1);
  std::vector<Quaterniond> q(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) q[static_cast<std::size_t>(i)] = s1[static_cast<std::size_t>(i)].q_GB;
  const auto f = [](const Quaterniond& qa, const Vector3d& w) {
    return Eigen::Vector4d(0.5 * (qa * Quaterniond(0, w.x(), w.y(), w.z())).coeffs());
  };
  double worst = 0.0;
  for (int k = 0; (k + 1) * dt <= truth.t_end_s(); ++k) {
    const double t = k * dt;
    truth.evaluate(t, s1);
    truth.evaluate(t + dt / 2, s2);
    truth.evaluate(t + dt, s4);
    for (std::size_t i = 0; i < q.size(); ++i) {
      const Eigen::Vector4d k1 = f(q[i], s1[i].w_B);
      const Eigen::Vector4d k2 = f(Quaterniond(Eigen::Vector4d(q[i].coeffs() + dt / 2 * k1)), s2[i].w_B);
      const Eigen::Vector4d k3 = f(Quaterniond(Eigen::Vector4d(q[i].coeffs() + dt / 2 * k2)), s2[i].w_B);
      const Eigen::Vector4d k4 = f(Quaterniond(Eigen::Vector4d(q[i].coeffs() + dt * k3)), s4[i].w_B);
      q[i] = Quaterniond(Eigen::Vector4d(q[i].coeffs() + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4))).normalized();
      worst = std::max(worst, rotation_error(q[i], s4[i].q_GB));
    }
  }
  return worst;
}

// ---- the bundled CMU walk ----------------------------------------------------------------------------------------

TEST(MotionTruthCmu, AllSegmentsAndAPlausibleSubject) {
  const MotionTruth& t = cmu_truth();
  const TruthCalibration& c = t.calibration();
  EXPECT_EQ(t.segment_count(), 23);
  EXPECT_EQ(t.model().name(), "human23");
  EXPECT_EQ(t.sample_count(), 343);  // 344 frames, frame 0 the T-pose
  EXPECT_NEAR(t.t_end_s(), 342 * 0.0083333, 1e-9);
  EXPECT_GE(c.height_m, 1.5);
  EXPECT_LE(c.height_m, 2.0);
  EXPECT_GT(c.arm_span_measured_m, 1.2);
  EXPECT_LT(c.arm_span_measured_m, 2.1);
  EXPECT_TRUE(t.warnings().empty()) << t.warnings().front();
  std::printf("cmu_02_01: height %.3f m, arm span %.3f m (model arm_span %.3f), heading %.1f deg, shift %.3f m, "
              "calibration pose floor %.3f m\n",
              c.height_m, c.arm_span_measured_m, c.arm_span_model_m, c.heading_rad * 180 / kPi, c.vertical_shift_m,
              c.calibration_floor_m);
  // The model's finger tips in its calibration pose are exactly the measured span apart (the arm_span solve).
  const auto lf = *t.model().find_landmark("LeftFingerTip");
  const auto rf = *t.model().find_landmark("RightFingerTip");
  EXPECT_NEAR((model::landmark_position(t.model(), c.pose, lf) - model::landmark_position(t.model(), c.pose, rf)).norm(),
              c.arm_span_measured_m, 1e-6);
}

// Joints are connected exactly, at the samples and between them: every child origin is its parent's FK point,
// p_C = p_P + R_GP o_C (a few additions of metre-sized terms: 1e-12 m is rounding).
TEST(MotionTruthCmu, JointsAreConnectedExactlyAtEveryTime) {
  const MotionTruth& t = cmu_truth();
  const auto& segs = t.model().segments();
  std::vector<SegmentState> s;
  for (double time = 0.0; time <= t.t_end_s(); time += 0.25 * t.grid().dt_s()) {
    t.evaluate(time, s);
    for (std::size_t i = 1; i < segs.size(); ++i) {
      const SegmentState& p = s[segs[i].parent.slot()];
      EXPECT_LT((s[i].p_G - (p.p_G + p.q_GB * segs[i].joint_offset_parent)).norm(), 1e-12) << segs[i].name << time;
    }
  }
}

// At the calibration frame every segment has the model's T-pose orientation: the reference pose at the subject's
// heading with the upper arms abducted 90 deg. Checked against the model directly (not through the alignment): the
// trunk and legs upright, the arms horizontal and pointing to the subject's left and right.
TEST(MotionTruthCmu, TheCalibrationFrameIsTheModelsTPose) {
  const MotionTruth& t = cmu_truth();
  const TruthCalibration& c = t.calibration();
  const model::SkeletonModel& m = t.model();
  const Quaterniond ref = model::q_GB_reference(c.heading_rad);
  const Vector3d right_G = ref * Vector3d::UnitZ();  // the subject's right in the reference pose
  for (int i = 0; i < m.segment_count(); ++i) {
    const std::string& name = m.segments()[static_cast<std::size_t>(i)].name;
    const Quaterniond& q = c.pose.q_GB[static_cast<std::size_t>(i)];
    const bool right_arm = name == "RightUpperArm" || name == "RightForeArm" || name == "RightHand";
    const bool left_arm = name == "LeftUpperArm" || name == "LeftForeArm" || name == "LeftHand";
    if (right_arm || left_arm) {
      // The distal direction -Y_B points sideways (right or left), horizontally; forward X_B stays forward.
      EXPECT_LT((q * Vector3d(0, -1, 0) - (right_arm ? right_G : Vector3d(-right_G))).norm(), 1e-12) << name;
      EXPECT_LT((q * Vector3d::UnitX() - ref * Vector3d::UnitX()).norm(), 1e-12) << name;
    } else {
      EXPECT_LT(rotation_error(q, ref), 1e-12) << name;
    }
  }
  // The heading points the subject along the BVH's W.z at frame 0 (about north for this clip).
  EXPECT_LT(std::abs(c.heading_rad), 0.2);
}

// The curves interpolate: at the sample times q_GB is the BVH-derived orientation q_GW q_WJ(frame) q_JB, recomputed
// here from the clip (with the slerp for L3); 1e-12 rad is rounding of a 4-D spline solve.
TEST(MotionTruthCmu, SampledOrientationsAreTheBvhOrientations) {
  const MotionTruth& t = cmu_raw_truth();
  const io::BvhClip clip = io::read_bvh(kCmuClip, cmu_mapping().bvh_options());
  const Quaterniond q_GW(rotation_G_from_source(UpAxis::kY));
  const model::SkeletonModel& m = t.model();
  const auto seg = [&](const char* n) { return *m.find_segment(n); };
  const int lower_back = clip.find("LowerBack"), spine = clip.find("Spine"), thigh = clip.find("RightUpLeg");
  std::vector<Quaterniond> q_WJ;
  std::vector<Vector3d> p_W;
  std::vector<SegmentState> s;
  for (int k = 0; k < t.sample_count(); ++k) {
    clip.global_pose(t.bvh_frame(k), q_WJ, p_W);
    const Quaterniond thigh_q = q_GW * q_WJ[static_cast<std::size_t>(thigh)] * t.calibration().q_JB[seg("RightUpperLeg").slot()];
    const Quaterniond l3_q = (q_GW * q_WJ[static_cast<std::size_t>(lower_back)]).slerp(0.5, q_GW * q_WJ[static_cast<std::size_t>(spine)]) *
                             t.calibration().q_JB[seg("L3").slot()];
    t.evaluate(t.grid().sample_time_s(k), s);
    EXPECT_LT(rotation_error(s[seg("RightUpperLeg").slot()].q_GB, thigh_q), 1e-11) << k;
    EXPECT_LT(rotation_error(s[seg("L3").slot()].q_GB, l3_q), 1e-11) << k;
    for (int i = 0; i < m.segment_count(); ++i) {
      EXPECT_LT(rotation_error(s[static_cast<std::size_t>(i)].q_GB, t.sample_q_GB(k, model::SegmentIndex(i))), 1e-12);
    }
  }
}

// Every derivative is the derivative of the one trajectory, for every segment, between the samples too: central
// differences at e = 1e-6 s. Their truncation error is e^2/6 times the next-but-one derivative: the interpolant of
// noisy mocap has |d^2 w / dt^2| up to ~1e6 rad/s^3 on the toes (and the same scale for positions), so ~2e-7;
// rounding is 1e-16 |p| / e ~ 1e-10. Bounds: 1e-6 relative for v and w_B, 1e-4 relative for a and dw_B (whose
// truncation terms, e^2/6 times the fourth derivatives, are a hundred times larger on this clip).
TEST(MotionTruthCmu, DerivativesAreConsistent) {
  const MotionTruth& t = cmu_truth();
  const double e = 1e-6;
  std::vector<SegmentState> s, sm, sp;
  for (double time = 0.011; time < t.t_end_s() - 0.01; time += 0.0531) {
    t.evaluate(time, s);
    t.evaluate(time - e, sm);
    t.evaluate(time + e, sp);
    for (std::size_t i = 0; i < s.size(); ++i) {
      const Vector3d v_num = (sp[i].p_G - sm[i].p_G) / (2 * e);
      const Vector3d a_num = (sp[i].v_G - sm[i].v_G) / (2 * e);
      const Vector3d w_num = math::log_quat(sm[i].q_GB.conjugate() * sp[i].q_GB) / (2 * e);
      const Vector3d dw_num = (sp[i].w_B - sm[i].w_B) / (2 * e);
      EXPECT_LT((v_num - s[i].v_G).norm(), 1e-6 * (1 + s[i].v_G.norm())) << i << " " << time;
      EXPECT_LT((a_num - s[i].a_G).norm(), 1e-4 * (1 + s[i].a_G.norm())) << i << " " << time;
      EXPECT_LT((w_num - s[i].w_B).norm(), 1e-6 * (1 + s[i].w_B.norm())) << i << " " << time;
      EXPECT_LT((dw_num - s[i].dw_B).norm(), 1e-4 * (1 + s[i].dw_B.norm())) << i << " " << time;
      EXPECT_LT((s[i].w_G - s[i].q_GB * s[i].w_B).norm(), 1e-12);
    }
  }
}

// Strapdown integration of w_B with RK4 at 1 kHz (not aligned with the 120 Hz knots) over the whole clip reproduces
// every segment's q_GB(t) to 1e-6 rad: the property the IMU self-consistency test relies on.
TEST(MotionTruthCmu, Rk4OfTheBodyRatesReproducesTheOrientations) {
  const double worst = rk4_orientation_error(cmu_truth(), 1000.0);
  std::printf("cmu_02_01: RK4 at 1 kHz, worst orientation error over %.2f s and 23 segments: %.3g rad\n",
              cmu_truth().t_end_s(), worst);
  EXPECT_LT(worst, 1e-6);
}

TEST(MotionTruthCmu, FeetNearTheFloorAndAWalkingSpeed) {
  const TruthStats st = truth_stats(cmu_truth());
  std::printf("cmu_02_01: lowest foot point z: min %.3f p05 %.3f p50 %.3f p95 %.3f max %.3f m; within 5 cm in "
              "%.0f%% of frames; pelvis speed %.2f m/s (path %.2f m/s); max |w| %.1f rad/s (%s)\n",
              st.foot_floor_min_m, st.foot_floor_p05_m, st.foot_floor_p50_m, st.foot_floor_p95_m,
              st.foot_floor_max_m, 100 * st.foot_floor_within_5cm, st.pelvis_speed_mean_mps,
              st.pelvis_path_speed_mps, st.max_angular_rate_radps, st.max_angular_rate_segment.c_str());
  // floor_from lowest_in_motion: the lowest heel or toe over the clip is the floor.
  EXPECT_NEAR(st.foot_floor_min_m, 0.0, 1e-9);
  // A foot is on the floor in walking: the lowest foot point within 5 cm in most frames. (It drifts up by ~5 cm over
  // the clip in the source itself: the CMU stance toe rises from 1.5 cm to 6.5 cm between frames 16 and 330.)
  EXPECT_GT(st.foot_floor_within_5cm, 0.5);
  EXPECT_LT(st.foot_floor_p95_m, 0.08);
  EXPECT_GT(st.pelvis_speed_mean_mps, 0.5);
  EXPECT_LT(st.pelvis_speed_mean_mps, 2.0);
}

// evaluate() allocates nothing once its output is sized, and is fast (the suit calls it ~17 x 240 times per second
// of motion). The time is printed, not asserted tightly (speed targets live in bench/); the guard is 100x the goal.
TEST(MotionTruthCmu, EvaluationIsAllocationFreeAndFast) {
  const MotionTruth& t = cmu_truth();
  std::vector<SegmentState> s;
  t.evaluate(0.0, s);
  const int n = 20000;
  const long before = g_allocations.load();
  const auto start = std::chrono::steady_clock::now();
  double sink = 0.0;
  for (int k = 0; k < n; ++k) {
    t.evaluate(t.t_end_s() * k / n, s);
    sink += s[10].a_G.x();
  }
  const double us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - start).count() / n;
  EXPECT_EQ(g_allocations.load() - before, 0);
  std::printf("evaluate, 23 segments: %.2f us per call (%g)\n", us, sink * 0.0);
  EXPECT_LT(us, 1000.0);
}

TEST(MotionTruthCmu, SampledExport) {
  const MotionTruth& t = cmu_truth();
  const io::BodyKinematics st = sample_truth(t, 240.0);
  EXPECT_EQ(st.model, "human23");
  EXPECT_EQ(st.body.height, t.model().body().height);
  EXPECT_EQ(st.body.arm_span, t.model().body().arm_span);
  EXPECT_EQ(st.rate_hz, 240.0);
  EXPECT_EQ(st.segment_count(), 23);
  EXPECT_EQ(st.segment_names.front(), "Pelvis");
  EXPECT_EQ(st.sample_count(), static_cast<int>(std::floor(t.t_end_s() * 240.0 + 1e-9)) + 1);
  ASSERT_EQ(st.p_G.size(), static_cast<std::size_t>(st.sample_count() * 23));
  EXPECT_EQ(st.check(), "");
  ASSERT_TRUE(st.has_com());
  EXPECT_FALSE(st.has_contacts());
  std::vector<SegmentState> s;
  model::PoseData pose(t.model());
  for (const int k : {0, 1, 100, st.sample_count() - 1}) {
    const auto ks = static_cast<std::size_t>(k);
    EXPECT_EQ(st.t[ks].ns, static_cast<std::int64_t>(std::llround(k / 240.0 * 1e9)));
    t.evaluate(st.t[ks].seconds(), s);
    for (int i = 0; i < 23; ++i) {
      const std::size_t at = st.index(k, i);
      const SegmentState& x = s[static_cast<std::size_t>(i)];
      EXPECT_EQ(st.p_G[at], x.p_G);
      EXPECT_EQ(st.v_G[at], x.v_G);
      EXPECT_EQ(st.a_G[at], x.a_G);
      EXPECT_EQ(st.w_G[at], x.w_G);
      EXPECT_EQ(st.q_GB[at].coeffs(), x.q_GB.coeffs());
      // dw_G is the body-frame angular acceleration rotated to G (d(R w_B)/dt = R dw_B).
      EXPECT_LT((st.dw_G[at] - x.q_GB * x.dw_B).norm(), 1e-12);
      pose.q_GB[static_cast<std::size_t>(i)] = x.q_GB;
      pose.p_G[static_cast<std::size_t>(i)] = x.p_G;
    }
    // The centre of mass is the model's (1e-12 m: the same sums in another order).
    EXPECT_LT((st.com_p_G[ks] - model::centre_of_mass(t.model(), pose)).norm(), 1e-12);
  }
  // The CoM velocity and acceleration are the derivatives of the model's CoM of the continuous truth: central
  // differences (truncation e^2 |d3p| / 6 with e = 1e-5 s for v; e^2 |d4p| / 12 with e = 1e-4 s for a, whose
  // rounding is 1e-16 / e^2 = 1e-8 m/s^2).
  const auto com_at = [&](double time) {
    t.evaluate(time, s);
    for (std::size_t i = 0; i < s.size(); ++i) {
      pose.q_GB[i] = s[i].q_GB;
      pose.p_G[i] = s[i].p_G;
    }
    return Vector3d(model::centre_of_mass(t.model(), pose));
  };
  for (const int k : {100, st.sample_count() / 2, st.sample_count() - 100}) {
    const auto ks = static_cast<std::size_t>(k);
    const double time = st.t[ks].seconds();
    const Vector3d c0 = com_at(time);
    EXPECT_LT(((com_at(time + 1e-5) - com_at(time - 1e-5)) / 2e-5 - st.com_v_G[ks]).norm(),
              1e-6 * (1 + st.com_v_G[ks].norm()))
        << k;
    EXPECT_LT(((com_at(time + 1e-4) - 2 * c0 + com_at(time - 1e-4)) / 1e-8 - st.com_a_G[ks]).norm(),
              1e-3 * (1 + st.com_a_G[ks].norm()))
        << k;
  }
  EXPECT_THROW(sample_truth(t, 0.0), std::invalid_argument);
  EXPECT_THROW(sample_truth(t, std::nan("")), std::invalid_argument);
}

TEST(MotionTruthCmu, PointStateIsTheLeverArm) {
  const MotionTruth& t = cmu_truth();
  std::vector<SegmentState> s, sm, sp;
  const double time = 1.234, e = 1e-5;
  t.evaluate(time, s);
  t.evaluate(time - e, sm);
  t.evaluate(time + e, sp);
  const Vector3d r(0.03, -0.2, 0.05);
  const PointState p = point_state(s[9], r);  // on the right forearm
  EXPECT_LT(((point_state(sp[9], r).p_G - point_state(sm[9], r).p_G) / (2 * e) - p.v_G).norm(), 1e-6 * (1 + p.v_G.norm()));
  EXPECT_LT(((point_state(sp[9], r).v_G - point_state(sm[9], r).v_G) / (2 * e) - p.a_G).norm(), 1e-4 * (1 + p.a_G.norm()));
}

// ---- an MVN-named BVH generated from the model: the pipeline must give back the generating motion -----------------

// The human23 model as an MVN BVH (cm, Y up, joints named by segments, the rest pose a T-pose facing W.z with every
// joint frame along W), moving by known smooth joint rotations from a T-pose at frame 0.
struct GeneratedClip {
  std::string text;
  double dt = 1.0 / 64.0;  // exactly representable: the reader's frame time is the generator's
  std::vector<std::vector<Quaterniond>> q_GB;  // [frame][segment]
  std::vector<std::vector<Vector3d>> p_G;
};

// The generating motion: q_PC(t) = q_PC_T Exp(theta_i(t)), theta_i(0) = 0 (the T-pose at t = 0), and a root that
// walks forward, turns and bobs, starting standing on the floor.
void generating_pose(const model::SkeletonModel& m, const std::vector<Quaterniond>& q_pc_T, double t,
                     model::PoseData& pose) {
  std::vector<Quaterniond> q = q_pc_T;
  for (std::size_t i = 1; i < q.size(); ++i) {
    const double a = 0.25 + 0.01 * static_cast<double>(i);
    const Vector3d theta(a * std::sin((1.1 + 0.07 * i) * t), 0.6 * a * std::sin((0.7 + 0.05 * i) * t),
                         1.2 * a * std::sin((1.7 - 0.04 * i) * t));
    q[i] = q[i] * math::exp_quat(theta);
  }
  q[0] = Quaterniond(Eigen::AngleAxisd(0.4 * t, Vector3d::UnitZ())) * q[0] *
         math::exp_quat(Vector3d(0.05 * std::sin(2 * t), 0.03 * std::sin(3 * t), 0.04 * std::sin(1.5 * t)));
  const Vector3d root = m.root_position_reference().y() * Vector3d::UnitZ() +
                        Vector3d(0.9 * t, 0.2 * std::sin(t), 0.02 * std::sin(4 * t));
  model::forward_kinematics(m, root, q, pose);
}

GeneratedClip generate_mvn_clip(const model::SkeletonModel& m, int frames) {
  GeneratedClip g;
  const Eigen::Matrix3d R_GW = rotation_G_from_source(UpAxis::kY);
  const Eigen::Matrix3d R_WG = R_GW.transpose();
  const Quaterniond q_GW(R_GW), q_WG(R_WG);
  const double cm = 100.0;
  std::vector<Quaterniond> q_pc_T = model::reference_pose(m).q_parent_child;
  q_pc_T[m.find_segment("RightUpperArm")->slot()] = Quaterniond(Eigen::AngleAxisd(-kPi / 2, Vector3d::UnitX()));
  q_pc_T[m.find_segment("LeftUpperArm")->slot()] = Quaterniond(Eigen::AngleAxisd(kPi / 2, Vector3d::UnitX()));
  model::PoseData T(m);
  model::forward_kinematics(m, Vector3d::Zero(), q_pc_T, T);
  const auto& segs = m.segments();
  const std::size_t n = segs.size();
  // End Sites at the leaves' end landmarks.
  const auto end_offset = [&](const char* landmark) {
    const model::Landmark& l = m.landmark(*m.find_landmark(landmark));
    return Vector3d(R_WG * (T.q_GB[l.segment.slot()] * l.p_B) * cm);
  };
  const std::vector<std::pair<std::string, Vector3d>> ends = {
      {"Head", end_offset("HeadTop")},          {"RightHand", end_offset("RightFingerTip")},
      {"LeftHand", end_offset("LeftFingerTip")}, {"RightToe", end_offset("RightToeTip")},
      {"LeftToe", end_offset("LeftToeTip")}};
  std::ostringstream os;
  os.precision(17);
  os << "HIERARCHY\n";
  // Depth-first over the model tree (children in model order), as BVH nesting needs.
  std::vector<std::size_t> order;
  const std::function<void(std::size_t, int)> emit = [&](std::size_t i, int depth) {
    const std::string ind(static_cast<std::size_t>(depth), '\t');
    order.push_back(i);
    const Vector3d off = i == 0 ? Vector3d::Zero() : Vector3d(R_WG * (T.p_G[i] - T.p_G[segs[i].parent.slot()]) * cm);
    os << ind << (i == 0 ? "ROOT " : "JOINT ") << segs[i].name << "\n" << ind << "{\n";
    os << ind << "\tOFFSET " << off.x() << " " << off.y() << " " << off.z() << "\n";
    os << ind << "\tCHANNELS " << (i == 0 ? "6 Xposition Yposition Zposition " : "3 ")
       << "Zrotation Xrotation Yrotation\n";
    for (const model::SegmentIndex c : m.children(model::SegmentIndex(static_cast<int>(i)))) emit(c.slot(), depth + 1);
    for (const auto& [name, e] : ends) {
      if (name == segs[i].name) {
        os << ind << "\tEnd Site\n" << ind << "\t{\n" << ind << "\t\tOFFSET " << e.x() << " " << e.y() << " " << e.z()
           << "\n" << ind << "\t}\n";
      }
    }
    os << ind << "}\n";
  };
  emit(0, 0);
  os << "MOTION\nFrames: " << frames << "\nFrame Time: " << g.dt << "\n";
  model::PoseData pose(m);
  std::vector<Quaterniond> q_WJ(n);
  for (int f = 0; f < frames; ++f) {
    generating_pose(m, q_pc_T, f * g.dt, pose);
    g.q_GB.push_back(pose.q_GB);
    g.p_G.push_back(pose.p_G);
    for (std::size_t i = 0; i < n; ++i) q_WJ[i] = q_WG * pose.q_GB[i] * T.q_GB[i].conjugate() * q_GW;
    for (const std::size_t i : order) {
      const Quaterniond local = i == 0 ? q_WJ[0] : Quaterniond(q_WJ[segs[i].parent.slot()].conjugate() * q_WJ[i]);
      const Vector3d zxy = local.toRotationMatrix().eulerAngles(2, 0, 1) * 180.0 / kPi;  // R = Rz Rx Ry
      if (i == 0) {
        const Vector3d p = R_WG * pose.p_G[0] * cm;
        os << p.x() << " " << p.y() << " " << p.z() << " ";
      }
      os << zxy.x() << " " << zxy.y() << " " << zxy.z() << " ";
    }
    os << "\n";
  }
  g.text = os.str();
  return g;
}

model::BodyDimensions generating_body() {
  model::BodyDimensions b;
  b.height = 1.72;
  b.arm_span = 1.69;
  b.mass = 68.0;
  return b;
}

// The whole pipeline (frames, height, arm span, heading, alignment, root offset, FK, floor) inverts the generator:
// the truth at the samples is the generating motion to rounding (1e-9: the arm-span solve stops at 1e-9 m), and in
// between it is the spline's O(dt^6) approximation of the smooth generator.
TEST(MotionTruthMvn, AGeneratedMvnClipGivesBackItsMotion) {
  const model::SkeletonModel gen = model::SkeletonModel::load(model::default_model_path("human23"), generating_body());
  const GeneratedClip g = generate_mvn_clip(gen, 200);
  const SkeletonMapping mapping = load_skeleton_mapping(default_mapping_path("mvn_to_human23"));
  std::istringstream in(g.text);
  const io::BvhClip clip = io::read_bvh(in, "generated_mvn.bvh", mapping.bvh_options());
  MotionTruthOptions options;
  options.body.mass = 68.0;
  options.lowpass_hz = 0.0;  // the generator is smooth and noise-free: the exact curves are under test
  const MotionTruth t = MotionTruth::from_clip(clip, mapping, options);
  const TruthCalibration& c = t.calibration();
  EXPECT_NEAR(c.height_m, 1.72, 1e-9);
  EXPECT_NEAR(c.arm_span_model_m, 1.69, 1e-6);
  EXPECT_NEAR(c.heading_rad, 0.0, 1e-9);
  EXPECT_NEAR(c.vertical_shift_m, 0.0, 1e-9);
  EXPECT_LT(c.root_offset_B.norm(), 1e-9);
  EXPECT_TRUE(t.warnings().empty());
  std::vector<SegmentState> s;
  for (int k = 0; k < t.sample_count(); ++k) {
    t.evaluate(t.grid().sample_time_s(k), s);
    for (std::size_t i = 0; i < s.size(); ++i) {
      EXPECT_LT(rotation_error(s[i].q_GB, g.q_GB[static_cast<std::size_t>(k)][i]), 1e-10) << k << " " << i;
      EXPECT_LT((s[i].p_G - g.p_G[static_cast<std::size_t>(k)][i]).norm(), 1e-8) << k << " " << i;
    }
  }
  // Between the samples: the generator at 64 Hz, rates up to ~2 rad/s and accelerations of a few m/s^2; the quintic
  // error there is ~1e-11 rad and ~1e-11 m (O(dt^6)), and the central differences of the generator (e = 1e-6 s) are
  // good to ~1e-9. Bounds 1e-9 rad, 1e-9 m, 1e-6 m/s, 1e-6 rad/s: two orders above what is achieved, while a frame,
  // sign or interpolation mistake is of order 1e-3 or more.
  model::PoseData pm(gen), pp(gen), p0(gen);
  std::vector<Quaterniond> q_pc_T = model::reference_pose(gen).q_parent_child;
  q_pc_T[gen.find_segment("RightUpperArm")->slot()] = Quaterniond(Eigen::AngleAxisd(-kPi / 2, Vector3d::UnitX()));
  q_pc_T[gen.find_segment("LeftUpperArm")->slot()] = Quaterniond(Eigen::AngleAxisd(kPi / 2, Vector3d::UnitX()));
  double eq = 0, ep = 0, ev = 0, ew = 0;
  const double e = 1e-6;
  for (double time = 0.1; time < t.t_end_s() - 0.1; time += 0.0377) {
    t.evaluate(time, s);
    generating_pose(gen, q_pc_T, time, p0);
    generating_pose(gen, q_pc_T, time - e, pm);
    generating_pose(gen, q_pc_T, time + e, pp);
    for (std::size_t i = 0; i < s.size(); ++i) {
      eq = std::max(eq, rotation_error(s[i].q_GB, p0.q_GB[i]));
      ep = std::max(ep, (s[i].p_G - p0.p_G[i]).norm());
      ev = std::max(ev, (s[i].v_G - (pp.p_G[i] - pm.p_G[i]) / (2 * e)).norm());
      ew = std::max(ew, (s[i].w_B - math::log_quat(pm.q_GB[i].conjugate() * pp.q_GB[i]) / (2 * e)).norm());
    }
  }
  std::printf("generated MVN clip at 64 Hz, between samples: q %.3g rad, p %.3g m, v %.3g m/s, w %.3g rad/s\n", eq,
              ep, ev, ew);
  EXPECT_LT(eq, 1e-9);
  EXPECT_LT(ep, 1e-9);
  EXPECT_LT(ev, 1e-6);
  EXPECT_LT(ew, 1e-6);
}

// ---- the shared CMU clips ----------------------------------------------------------------------------------------

TEST(MotionTruthShared, AllClipsMapAndTheirStatsArePrinted) {
  if (!std::filesystem::is_directory(kSharedMocap)) GTEST_SKIP() << kSharedMocap << " is absent";
  std::vector<std::filesystem::path> clips;
  for (const auto& e : std::filesystem::directory_iterator(kSharedMocap)) {
    if (e.path().extension() == ".bvh") clips.push_back(e.path());
  }
  std::sort(clips.begin(), clips.end());
  EXPECT_EQ(clips.size(), 13u);
  std::printf("%-38s %5s %6s %6s | %8s %6s %6s %6s %5s | %5s %6s %5s | %8s %8s\n", "clip", "s", "H m", "span m",
              "foot p05", "p50", "p95", "max", "<5cm", "v m/s", "|w|max", "step", "RK4 1kHz", "RK4 2kHz");
  for (const auto& path : clips) {
    SCOPED_TRACE(path.filename().string());
    const MotionTruth t = MotionTruth::from_file(path.string(), cmu_mapping());
    const TruthStats st = truth_stats(t);
    const double rk4 = rk4_orientation_error(t, 1000.0);
    const double rk4_fine = rk4_orientation_error(t, 2000.0);
    std::printf("%-38s %5.1f %6.3f %6.3f | %8.3f %6.3f %6.3f %6.3f %4.0f%% | %5.2f %6.1f %4.0f%s | %8.1e %8.1e\n",
                path.stem().c_str(), st.duration_s, st.height_m, st.arm_span_m, st.foot_floor_p05_m,
                st.foot_floor_p50_m, st.foot_floor_p95_m, st.foot_floor_max_m, 100 * st.foot_floor_within_5cm,
                st.pelvis_speed_mean_mps, st.max_angular_rate_radps, st.max_step_rad * 180 / kPi,
                t.warnings().empty() ? " " : "!", rk4, rk4_fine);
    for (const std::string& w : t.warnings()) std::printf("    %s\n", w.c_str());
    EXPECT_GT(st.height_m, 1.2);
    EXPECT_LT(st.height_m, 2.1);
    EXPECT_NEAR(st.foot_floor_min_m, 0.0, 1e-9);
    EXPECT_LT(st.max_fit_residual_rad, 1e-9);
    // The strapdown property on every clip whose data has no flips (steps under 60 deg between frames). RK4 is
    // 4th order: its error is ~T dt^4 |d5q| and the noisiest clips (toes at 250 rad/s in cmu_35_17) need 2 kHz for
    // 1e-6 rad; at 1 kHz they stay within 1e-5.
    if (t.warnings().empty()) {
      EXPECT_LT(rk4, 1e-5);
      EXPECT_LT(rk4_fine, 1e-6);
    }
  }
}

// The low-pass makes the truth physiological. The CMU walk's root positions carry millimetre marker noise, which the
// interpolating curves turn into pelvis accelerations of tens of m/s^2 (raw: 99th percentile above 30 m/s^2); real
// walking keeps the pelvis within about 0.5 g (Winter 2009; Zijlstra & Hof 2003 report peak vertical pelvis
// accelerations of 3-5 m/s^2 at normal speed). With the default 6 Hz the 99th percentile is under 8 m/s^2.
TEST(MotionTruthCmu, LowPassMakesTheAccelerationsPhysiological) {
  const auto p99 = [](const MotionTruth& t) {
    std::vector<double> a;
    std::vector<SegmentState> s;
    for (int k = 0; k < 2000; ++k) {
      t.evaluate(t.t_end_s() * (k + 0.5) / 2000.0, s);
      a.push_back(s[0].a_G.norm());
    }
    std::sort(a.begin(), a.end());
    return a[static_cast<std::size_t>(0.99 * static_cast<double>(a.size()))];
  };
  const double raw = p99(cmu_raw_truth()), filtered = p99(cmu_truth());
  std::printf("pelvis |a_G| 99th percentile: raw %.1f m/s^2, 6 Hz low-pass %.1f m/s^2\n", raw, filtered);
  EXPECT_GT(raw, 30.0);
  EXPECT_LT(filtered, 8.0);
  // The low-pass keeps the motion: the filtered orientations stay within a few degrees of the raw ones.
  std::vector<SegmentState> a, b;
  double worst = 0.0, sum2 = 0.0;
  int count = 0;
  for (int k = 0; k < 200; ++k) {
    const double t = cmu_truth().t_end_s() * (k + 0.5) / 200.0;
    cmu_truth().evaluate(t, a);
    cmu_raw_truth().evaluate(t, b);
    for (std::size_t i = 0; i < a.size(); ++i) {
      const double e = rotation_error(a[i].q_GB, b[i].q_GB);
      worst = std::max(worst, e);
      sum2 += e * e;
      ++count;
    }
  }
  std::printf("filtered vs raw orientation: RMS %.2f deg, max %.2f deg\n", std::sqrt(sum2 / count) * 180 / std::numbers::pi,
              worst * 180 / std::numbers::pi);
  EXPECT_LT(std::sqrt(sum2 / count), 0.02) << "rad";
  EXPECT_LT(worst, 0.2) << "rad";
}

}  // namespace
}  // namespace kt::sim
