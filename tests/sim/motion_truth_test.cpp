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
#include <limits>
#include <numbers>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "engine/math/so3.h"
#include "io/bvh.h"
#include "tests/testing/rk4.h"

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
  double worst = 0.0;
  for (int k = 0; (k + 1) * dt <= truth.t_end_s(); ++k) {
    const double t = k * dt;
    truth.evaluate(t, s1);
    truth.evaluate(t + dt / 2, s2);
    truth.evaluate(t + dt, s4);
    for (std::size_t i = 0; i < q.size(); ++i) {
      q[i] = test::rk4_quaternion_step(q[i], s1[i].w_B, s2[i].w_B, s4[i].w_B, dt);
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
    // The pose turns with the motion by the floor's levelling q_GU (floor_from stance_plane); undone here.
    const Quaterniond q = c.q_GU.conjugate() * c.pose.q_GB[static_cast<std::size_t>(i)];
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
  // The BVH world to G, then the floor's levelling (floor_from stance_plane: q_GU, a constant rotation).
  const Quaterniond q_GW = t.calibration().q_GU * Quaterniond(rotation_G_from_source(UpAxis::kY));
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
  // floor_from stance_plane: the levelled stance plane is z = 0, so the lowest heel or toe dips a little below it
  // (-1.9 cm at the worst frame; the fit's residual RMS is 7 mm) and is near it in every frame of the walk.
  EXPECT_LT(st.foot_floor_min_m, 0.0);
  EXPECT_GT(st.foot_floor_min_m, -0.03);
  EXPECT_GT(st.foot_floor_within_5cm, 0.95);
  EXPECT_LT(st.foot_floor_p95_m, 0.03);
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
    const bool flips = std::any_of(t.warnings().begin(), t.warnings().end(),
                                   [](const std::string& w) { return w.find(" turns ") != std::string::npos; });
    std::printf("%-38s %5.1f %6.3f %6.3f | %8.3f %6.3f %6.3f %6.3f %4.0f%% | %5.2f %6.1f %4.0f%s | %8.1e %8.1e\n",
                path.stem().c_str(), st.duration_s, st.height_m, st.arm_span_m, st.foot_floor_p05_m,
                st.foot_floor_p50_m, st.foot_floor_p95_m, st.foot_floor_max_m, 100 * st.foot_floor_within_5cm,
                st.pelvis_speed_mean_mps, st.max_angular_rate_radps, st.max_step_rad * 180 / kPi,
                flips ? "!" : " ", rk4, rk4_fine);
    for (const std::string& w : t.warnings()) std::printf("    %s\n", w.c_str());
    EXPECT_GT(st.height_m, 1.2);
    EXPECT_LT(st.height_m, 2.1);
    if (t.calibration().floor_from == FloorFrom::kLowestInMotion) {
      EXPECT_NEAR(st.foot_floor_min_m, 0.0, 1e-9);
    } else {  // a levelled stance plane at z = 0: the feet dip below it in the clips' odd frames (heel turns, flips)
      EXPECT_LT(st.foot_floor_min_m, 0.0);
      EXPECT_GT(st.foot_floor_min_m, -0.15);
    }
    EXPECT_LT(st.max_fit_residual_rad, 1e-9);
    // The strapdown property on every clip whose data has no flips (steps under 60 deg between frames). RK4 is
    // 4th order: its error is ~T dt^4 |d5q| and the noisiest clips (toes at 250 rad/s in cmu_35_17) need 2 kHz for
    // 1e-6 rad; at 1 kHz they stay within 1e-5.
    if (!flips) {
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

// ---- floor_from stance_plane --------------------------------------------------------------------------------------

namespace kt::sim {
namespace {

SkeletonMapping with_floor(FloorFrom f) {
  SkeletonMapping m = cmu_mapping();
  m.floor_from = f;
  return m;
}

// The contact-truth test (sim/aiding/contact_truth.h, defaults): the fraction of sample times at which at least one
// floor landmark (heel, toe tip) is below 0.03 m and slower than 0.25 m/s.
double foot_contact_fraction(const MotionTruth& t, double height_m = 0.03, double speed_mps = 0.25) {
  std::vector<SegmentState> s;
  int hits = 0;
  for (int k = 0; k < t.sample_count(); ++k) {
    t.evaluate(t.grid().sample_time_s(k), s);
    bool any = false;
    for (const model::LandmarkIndex l : t.floor_landmarks()) {
      const model::Landmark& lm = t.model().landmark(l);
      const PointState p = point_state(s[lm.segment.slot()], lm.p_B);
      any = any || (p.p_G.z() < height_m && p.v_G.norm() < speed_mps);
    }
    hits += any;
  }
  return static_cast<double>(hits) / t.sample_count();
}

// The bundled walk's clip with its motion frames (not the T-pose of frame 0) turned by R_W about the BVH root: the
// root position and the root's ZYX rotation channels (this clip's order), i.e. the whole recorded motion in a world
// turned by R_W. A raise_m added to the root height from frame `raise_from` on puts the rest of the walk on a step.
io::BvhClip turned_walk(const Eigen::Matrix3d& R_W, double raise_m = 0.0, int raise_from = 1 << 30) {
  io::BvhClip clip = io::read_bvh(kCmuClip, cmu_mapping().bvh_options());
  const io::BvhJoint& root = clip.joints.front();
  EXPECT_EQ(root.channels.size(), 6u);
  EXPECT_EQ(root.channels[3], io::BvhChannel::kZrot);
  EXPECT_EQ(root.channels[4], io::BvhChannel::kYrot);
  EXPECT_EQ(root.channels[5], io::BvhChannel::kXrot);
  const int c0 = root.channel_offset;
  for (int f = 1; f < clip.frame_count(); ++f) {
    const Eigen::Vector3d p = root.offset + clip.frames.row(f).segment<3>(c0).transpose();
    const Eigen::Vector3d zyx = clip.frames.row(f).segment<3>(c0 + 3).transpose() * kPi / 180.0;
    const Eigen::Matrix3d R = R_W * (Eigen::AngleAxisd(zyx[0], Vector3d::UnitZ()) *
                                     Eigen::AngleAxisd(zyx[1], Vector3d::UnitY()) *
                                     Eigen::AngleAxisd(zyx[2], Vector3d::UnitX()))
                                        .toRotationMatrix();
    Vector3d pn = R_W * p - root.offset;
    if (f >= raise_from) pn.y() += raise_m;  // W.y is up
    clip.frames.row(f).segment<3>(c0) = pn.transpose();
    clip.frames.row(f).segment<3>(c0 + 3) = R.eulerAngles(2, 1, 0).transpose() * 180.0 / kPi;
  }
  return clip;
}

// The stance points of a truth as fit_stance_plane sees them (StancePlaneOptions defaults), z after the floor.
std::vector<Vector3d> stance_points(const MotionTruth& t, const StancePlaneOptions& o = {}) {
  std::vector<Vector3d> out;
  std::vector<SegmentState> s;
  for (int k = 0; k < t.sample_count(); ++k) {
    t.evaluate(t.grid().sample_time_s(k), s);
    std::vector<PointState> p;
    double low = std::numeric_limits<double>::infinity();
    for (const model::LandmarkIndex l : t.floor_landmarks()) {
      const model::Landmark& lm = t.model().landmark(l);
      p.push_back(point_state(s[lm.segment.slot()], lm.p_B));
      low = std::min(low, p.back().p_G.z());
    }
    for (const PointState& x : p) {
      if (x.v_G.norm() < o.speed_threshold_mps && x.p_G.z() <= low + o.height_band_m) out.push_back(x.p_G);
    }
  }
  return out;
}

double percentile_abs_z(const std::vector<Vector3d>& points, double q) {
  std::vector<double> z;
  for (const Vector3d& p : points) z.push_back(std::abs(p.z()));
  std::sort(z.begin(), z.end());
  return z[static_cast<std::size_t>(q * static_cast<double>(z.size() - 1))];
}

// fit_stance_plane on synthetic points: a plane sloping 2 deg along x over a 3 m x 0.8 m area, with 4 mm noise and
// 10 % outliers 3-10 cm above it (feet not yet flat), gives back the slope to well under 0.1 deg (the slope's
// standard error with 400 inliers over 3 m is ~0.005 deg) and rejects the outliers (3.5 sigma or more away).
TEST(StancePlane, FitRecoversASlopeAndRejectsOutliers) {
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 0.004);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double slope = std::tan(2.0 * kPi / 180.0);
  std::vector<Vector3d> pts;
  for (int i = 0; i < 440; ++i) {
    const double x = 3.0 * u(rng), y = 0.8 * u(rng);
    pts.emplace_back(x, y, 0.1 + slope * x + noise(rng) + (i % 11 == 0 ? 0.03 + 0.07 * u(rng) : 0.0));
  }
  const StancePlaneFit f = fit_stance_plane(pts);
  EXPECT_TRUE(f.accepted) << f.reason;
  EXPECT_FALSE(f.line);
  EXPECT_EQ(f.inliers, 400);
  EXPECT_NEAR(f.tilt_rad * 180 / kPi, 2.0, 0.1);
  EXPECT_NEAR(f.residual_rms_m, 0.004, 0.001);
  EXPECT_NEAR(f.pivot.z(), 0.1 + slope * f.pivot.x(), 0.002);
  // Too few, or no spread: not accepted, with the reason.
  EXPECT_FALSE(fit_stance_plane({pts.begin(), pts.begin() + 2}).accepted);
  std::vector<Vector3d> spot;
  for (int i = 0; i < 100; ++i) spot.emplace_back(0.1 * u(rng), 0.1 * u(rng), noise(rng));
  const StancePlaneFit small = fit_stance_plane(spot);
  EXPECT_FALSE(small.accepted);
  EXPECT_NE(small.reason.find("spread over"), std::string::npos) << small.reason;
}

// The bundled walk with the CMU mapping (floor_from stance_plane): the stance foot's sole, which rises by ~5 cm over
// the walk with lowest_in_motion, is on z = 0 after the levelling. The fit's residual RMS is ~7 mm (the model's foot
// is not the CMU foot: its heel and toe tip do not touch the floor together at every stance frame; marker noise is
// ~1 mm), so 1.5 cm is ~2 sigma: 95 % of the stance points lie within it, against under a third with
// lowest_in_motion (stance points from 0 to 7 cm).
TEST(MotionTruthCmu, StancePlaneLevelsTheWalk) {
  const MotionTruth& t = cmu_truth();
  const TruthCalibration& c = t.calibration();
  ASSERT_EQ(c.floor_from, FloorFrom::kStancePlane);
  const StancePlaneFit& f = c.floor_fit;
  std::printf("cmu_02_01: stance plane tilt %.2f deg (+- %.2f), residual RMS %.1f mm, %d of %d points over %.2f x "
              "%.2f m%s\n",
              f.tilt_rad * 180 / kPi, f.tilt_sigma_rad * 180 / kPi, 1e3 * f.residual_rms_m, f.inliers, f.points,
              f.extent_m, f.width_m, f.line ? " (a strip: slope along it only)" : "");
  EXPECT_TRUE(f.accepted);
  EXPECT_TRUE(f.line);
  // The slope along the walk: 0.96 deg here (1.2 deg from the sole's rise in the source; between 0.95 and 0.96 for
  // stance bands of 1-3 cm); a guard around it.
  EXPECT_GT(f.tilt_rad * 180 / kPi, 0.6);
  EXPECT_LT(f.tilt_rad * 180 / kPi, 1.5);
  EXPECT_NEAR(math::angle(c.q_GU), f.tilt_rad, 1e-12);
  EXPECT_NEAR((c.q_GU * Vector3d(-f.a, -f.b, 1.0).normalized() - Vector3d::UnitZ()).norm(), 0.0, 1e-12);
  const std::vector<Vector3d> after = stance_points(t);
  const MotionTruth flat = MotionTruth::from_file(kCmuClip, with_floor(FloorFrom::kLowestInMotion));
  const std::vector<Vector3d> before = stance_points(flat);
  const auto within = [](const std::vector<Vector3d>& p) {
    return static_cast<double>(std::count_if(p.begin(), p.end(), [](const Vector3d& x) { return std::abs(x.z()) < 0.015; })) /
           static_cast<double>(p.size());
  };
  std::printf("cmu_02_01: stance points within 1.5 cm of z = 0: %.0f%% levelled, %.0f%% lowest_in_motion; |z| p95 "
              "%.1f mm levelled; foot contact (0.03 m, 0.25 m/s) in %.0f%% of frames, %.0f%% before\n",
              100 * within(after), 100 * within(before), 1e3 * percentile_abs_z(after, 0.95),
              100 * foot_contact_fraction(t), 100 * foot_contact_fraction(flat));
  EXPECT_GT(within(after), 0.95);
  EXPECT_LT(within(before), 0.5);
  EXPECT_LT(percentile_abs_z(after, 0.95), 0.015);
  EXPECT_GT(foot_contact_fraction(t), 0.9);  // walking: always a foot on the floor (before: 25 %)
  EXPECT_TRUE(flat.warnings().empty());
  EXPECT_EQ(flat.calibration().q_GU.coeffs(), Quaterniond::Identity().coeffs());
}

// A clip turned by a known 2 deg about the horizontal axis across the walk (W.x, the subject's left: G's y) is
// levelled back to what the untouched clip gives: the two levellings differ by the 2 deg turn to within 0.1 deg (the
// difference's tilt; a rotation about z between them is not the floor's). The fit sees the same points turned, so
// only the spline of turned samples and the low-pass (both invariant to a constant rotation up to rounding) differ.
TEST(MotionTruthCmu, ATiltedWalkIsLevelledBack) {
  const double tilt = 2.0 * kPi / 180.0;
  const Eigen::Matrix3d R_W = Eigen::AngleAxisd(tilt, Vector3d::UnitX()).toRotationMatrix();
  const MotionTruth t = MotionTruth::from_clip(turned_walk(R_W), cmu_mapping());
  const TruthCalibration& c = t.calibration();
  ASSERT_TRUE(c.floor_fit.accepted) << c.floor_fit.reason;
  const Eigen::Matrix3d R_GW = rotation_G_from_source(UpAxis::kY);
  const Quaterniond T_G(Eigen::Matrix3d(R_GW * R_W * R_GW.transpose()));  // the turn in G
  const Quaterniond d = c.q_GU * T_G * cmu_truth().calibration().q_GU.conjugate();
  const double d_tilt = std::acos(std::clamp((d * Vector3d::UnitZ()).z(), -1.0, 1.0));
  std::printf("tilted walk: fitted tilt %.3f deg (untouched %.3f deg, turn 2 deg); levellings differ by %.4f deg "
              "of tilt\n",
              c.floor_fit.tilt_rad * 180 / kPi, cmu_truth().calibration().floor_fit.tilt_rad * 180 / kPi,
              d_tilt * 180 / kPi);
  EXPECT_LT(d_tilt, 0.1 * kPi / 180.0);
  // The levelled motions agree: the pelvis orientation's inclination at every sample within 0.1 deg.
  for (int k = 0; k < t.sample_count(); k += 10) {
    const Vector3d up_a = t.sample_q_GB(k, model::SegmentIndex(0)) * Vector3d::UnitY();
    const Vector3d up_b = cmu_truth().sample_q_GB(k, model::SegmentIndex(0)) * Vector3d::UnitY();
    EXPECT_NEAR(std::asin(up_a.z()), std::asin(up_b.z()), 0.1 * kPi / 180.0) << k;
  }
  EXPECT_TRUE(t.warnings().empty()) << t.warnings().front();
  EXPECT_LT(percentile_abs_z(stance_points(t), 0.95), 0.015);
}

// A floor that is not one plane (the second half of the walk on a 15 cm step): the fit is rejected, the truth falls
// back to lowest_in_motion, and a warning says why.
TEST(MotionTruthCmu, APoorStancePlaneFallsBackWithAWarning) {
  const io::BvhClip clip = turned_walk(Eigen::Matrix3d::Identity(), 0.15, 172);
  const MotionTruth t = MotionTruth::from_clip(clip, cmu_mapping());
  const TruthCalibration& c = t.calibration();
  EXPECT_FALSE(c.floor_fit.accepted);
  EXPECT_FALSE(c.floor_fit.reason.empty());
  EXPECT_EQ(c.floor_from, FloorFrom::kLowestInMotion);
  EXPECT_EQ(c.q_GU.coeffs(), Quaterniond::Identity().coeffs());
  ASSERT_FALSE(t.warnings().empty());
  const std::string& w = t.warnings().front();
  std::printf("step: %s\n", w.c_str());
  EXPECT_NE(w.find("floor_from stance_plane"), std::string::npos) << w;
  EXPECT_NE(w.find(c.floor_fit.reason), std::string::npos) << w;
  EXPECT_NE(w.find("using lowest_in_motion"), std::string::npos) << w;
  EXPECT_NEAR(truth_stats(t).foot_floor_min_m, 0.0, 1e-9);  // lowest_in_motion
}

// The shared clips: the measurements of docs/motion_truth.md ("The floor"). The stairs and the uneven terrain must
// fall back; the level walk and runs are levelled.
TEST(MotionTruthShared, StancePlaneOnEveryClip) {
  if (!std::filesystem::is_directory(kSharedMocap)) GTEST_SKIP() << kSharedMocap << " is absent";
  std::vector<std::filesystem::path> clips;
  for (const auto& e : std::filesystem::directory_iterator(kSharedMocap)) {
    if (e.path().extension() == ".bvh") clips.push_back(e.path());
  }
  std::sort(clips.begin(), clips.end());
  const SkeletonMapping before = with_floor(FloorFrom::kLowestInMotion);
  std::printf("%-38s %6s %6s %7s %11s %13s %-9s %8s %8s %8s\n", "clip", "tilt°", "±", "rms mm", "inliers", "extent m",
              "decision", "before", "after", "min z");
  for (const auto& path : clips) {
    SCOPED_TRACE(path.filename().string());
    const MotionTruth a = MotionTruth::from_file(path.string(), before);
    const MotionTruth b = MotionTruth::from_file(path.string(), cmu_mapping());
    const StancePlaneFit& f = b.calibration().floor_fit;
    const double ca = foot_contact_fraction(a), cb = foot_contact_fraction(b);
    std::printf("%-38s %6.2f %6.2f %7.1f %5d/%5d %6.2f x %4.2f %-9s %7.0f%% %7.0f%% %8.3f %s\n", path.stem().c_str(),
                f.tilt_rad * 180 / kPi, f.tilt_sigma_rad * 180 / kPi, 1e3 * f.residual_rms_m, f.inliers, f.points,
                f.extent_m, f.width_m, f.accepted ? (f.line ? "levelled-" : "levelled") : "fallback", 100 * ca,
                100 * cb, truth_stats(b).foot_floor_min_m, f.reason.c_str());
    const std::string stem = path.stem().string();
    if (stem.find("stairs") != std::string::npos || stem.find("uneven") != std::string::npos) {
      EXPECT_FALSE(f.accepted);
      ASSERT_FALSE(b.warnings().empty());
      EXPECT_NE(b.warnings().front().find("floor_from stance_plane"), std::string::npos);
    }
    if (stem == "cmu_02_01_walk" || stem == "cmu_02_03_runjog" || stem == "cmu_13_26_direct_traffic_wave") {
      EXPECT_TRUE(f.accepted) << f.reason;
    }
    if (f.accepted) {
      EXPECT_LT(f.tilt_rad, 3.0 * kPi / 180.0);
      EXPECT_GE(cb, ca);  // levelling never loses contacts here
    } else {
      EXPECT_EQ(cb, ca);  // the fallback is lowest_in_motion exactly
    }
  }
}

}  // namespace
}  // namespace kt::sim
