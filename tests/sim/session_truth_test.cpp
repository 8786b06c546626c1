#include "sim/session_truth.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <numbers>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "config/config.h"
#include "engine/math/so3.h"
#include "tests/testing/rk4.h"
#include "tests/testing/bundled_walk.h"

namespace kt::sim {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

const std::string& kWalk = test::bundled_walk_path();
const MotionTruth& walk() { return test::bundled_walk_truth(); }

// A synthetic clip on a model (by default the walk's, so that it chains with the walk): the body in its reference
// pose, turning, drifting and bobbing, every segment rocking about its own axis n_i:
//   q_GB = Rz(psi) q_ref Exp(theta n),  w_B = psi' g + theta' n,  dw_B = psi'' g - psi' theta' n x g + theta'' n,
// g = R(q_ref Exp(theta n))^T e_z (Rz(psi) turns about e_z, Exp(theta n) about the fixed n); the root origin an
// analytic curve, every other origin by propagate_chain. Exact derivatives, so the session's checks apply to it.
class Sway : public KinematicSource {
 public:
  Sway(const model::SkeletonModel& m, double duration_s, double turn_rad) : m_(m), t_end_(duration_s), turn_(turn_rad) {
    const model::ReferencePose rp = model::reference_pose(m, 0.0, Vector3d(0.5, -0.3, 0.0));
    model::PoseData pose(m);
    model::forward_kinematics(m, rp.p_G_root, rp.q_parent_child, pose);
    q_ref_ = pose.q_GB;
    p0_ = pose.p_G[0];
    for (int i = 0; i < m.segment_count(); ++i) {
      axis_.push_back(Vector3d(std::sin(i + 0.3), std::cos(1.3 * i), 0.5).normalized());
      omega_.push_back(1.0 + 0.1 * i);
    }
  }
  const model::SkeletonModel& model() const override { return m_; }
  double t_end_s() const override { return t_end_; }
  void evaluate(double t, std::vector<SegmentState>& out) const override {
    out.resize(static_cast<std::size_t>(m_.segment_count()));
    const double psi = 0.4 + turn_ * std::sin(0.6 * t), dpsi = 0.6 * turn_ * std::cos(0.6 * t),
                 ddpsi = -0.36 * turn_ * std::sin(0.6 * t);
    const Quaterniond rz(Eigen::AngleAxisd(psi, Vector3d::UnitZ()));
    for (std::size_t i = 0; i < out.size(); ++i) {
      const double w = omega_[i], a = 0.15;
      const double th = a * std::sin(w * t + 0.7 * i), dth = a * w * std::cos(w * t + 0.7 * i),
                   ddth = -a * w * w * std::sin(w * t + 0.7 * i);
      const Vector3d& n = axis_[i];
      const Quaterniond body = q_ref_[i] * Quaterniond(Eigen::AngleAxisd(th, n));
      const Vector3d g = body.conjugate() * Vector3d::UnitZ();
      out[i].q_GB = rz * body;
      out[i].w_B = dpsi * g + dth * n;
      out[i].dw_B = ddpsi * g - dpsi * dth * n.cross(g) + ddth * n;
    }
    out[0].p_G = p0_ + Vector3d(0.25 * t + 0.05 * std::sin(1.1 * t), 0.1 * std::sin(0.7 * t), 0.02 * std::sin(1.9 * t));
    out[0].v_G = Vector3d(0.25 + 0.055 * std::cos(1.1 * t), 0.07 * std::cos(0.7 * t), 0.038 * std::cos(1.9 * t));
    out[0].a_G = Vector3d(-0.0605 * std::sin(1.1 * t), -0.049 * std::sin(0.7 * t), -0.0722 * std::sin(1.9 * t));
    propagate_chain(m_, out);
  }

 private:
  const model::SkeletonModel& m_;
  double t_end_, turn_;
  std::vector<Quaterniond> q_ref_;
  Vector3d p0_;
  std::vector<Vector3d> axis_;
  std::vector<double> omega_;
};

const Sway& sway() {
  static const Sway s(walk().model(), 3.0, 0.5);
  return s;
}

// A second CMU clip from ../shared/data (nullptr when absent), and the walk again, both built with the same body
// dimensions (the walk's estimates) so that their models are the same and they can be chained.
const std::string kSharedMocap = std::string(KINETRACK_SHARED_DATA) + "/mocap";
MotionTruthOptions fixed_body() {
  MotionTruthOptions o;
  o.body.height = walk().calibration().height_m;
  o.body.arm_span = walk().calibration().arm_span_model_m;
  o.estimate_height = false;
  o.estimate_arm_span = false;
  return o;
}
const MotionTruth* shared_clip(const std::string& file) {
  const std::string path = kSharedMocap + "/" + file;
  if (!std::ifstream(path)) return nullptr;
  return new MotionTruth(  // leaked on purpose: lives for the test binary, like walk()
      MotionTruth::from_file(path, load_skeleton_mapping(default_mapping_path("cmu_to_human23")), fixed_body()));
}
const MotionTruth* runjog() {
  static const MotionTruth* t = shared_clip("cmu_02_03_runjog.bvh");
  return t;
}
const MotionTruth* walk_fixed() {
  static const MotionTruth* t = runjog() ? shared_clip("cmu_02_01_walk.bvh") : nullptr;
  return t;
}

SessionOptions options(const std::string& pose) {
  SessionOptions o;
  o.calibration_pose = pose;
  return o;
}

Vector3d origin(const SessionTruth& s, double t, const char* segment) {
  std::vector<SegmentState> out;
  s.evaluate(t, out);
  return out[s.model().find_segment(segment)->slot()].p_G;
}

double lowest_floor_landmark(const SessionTruth& s, double t) {
  std::vector<SegmentState> out;
  s.evaluate(t, out);
  model::PoseData pose(s.model());
  for (std::size_t i = 0; i < out.size(); ++i) {
    pose.q_GB[i] = out[i].q_GB;
    pose.p_G[i] = out[i].p_G;
  }
  double z = std::numeric_limits<double>::infinity();
  for (const model::LandmarkIndex l : walk().floor_landmarks()) {
    z = std::min(z, model::landmark_position(s.model(), pose, l).z());
  }
  return z;
}

TEST(SessionTruth, PhasesAndClipTime) {
  const SessionTruth s(walk(), options("tpose"));
  ASSERT_EQ(s.phases().size(), 3u);
  EXPECT_EQ(s.phases()[0].label, "tpose");
  EXPECT_EQ(s.phases()[1].label, "transition");
  EXPECT_EQ(s.phases()[2].label, "motion");
  EXPECT_DOUBLE_EQ(s.phases()[0].t_end_s, 3.0);
  EXPECT_DOUBLE_EQ(s.phases()[1].t_end_s, 5.0);
  // the ramp plays T_r / 2 of clip time over T_r: the motion lasts the clip plus T_r / 2
  EXPECT_NEAR(s.t_end_s(), 5.0 + walk().t_end_s() + 0.5, 1e-12);
  EXPECT_DOUBLE_EQ(s.clip_at(4.0).t_s, 0.0);
  EXPECT_NEAR(s.clip_at(6.0).t_s, 0.5, 1e-15);  // the ramp's end: I5(1) T_r
  EXPECT_NEAR(s.clip_at(7.0).t_s, 1.5, 1e-15);
  EXPECT_NEAR(s.clip_at(s.t_end_s()).t_s, walk().t_end_s(), 1e-12);
  const SessionTruth none(walk(), options("none"));
  ASSERT_EQ(none.phases().size(), 1u);
  EXPECT_EQ(none.motion_start_s(), 0.0);
}

// The calibration phase is static, in the right pose, on the floor.
TEST(SessionTruth, CalibrationIsStaticInThePoseOnTheFloor) {
  for (const char* pose : {"npose", "tpose"}) {
    const SessionTruth s(walk(), options(pose));
    std::vector<SegmentState> a, b;
    s.evaluate(0.2, a);
    s.evaluate(2.9, b);
    for (std::size_t i = 0; i < a.size(); ++i) {
      EXPECT_EQ(a[i].v_G.norm() + a[i].a_G.norm() + a[i].w_B.norm() + a[i].dw_B.norm() + a[i].w_G.norm(), 0.0);
      EXPECT_EQ((a[i].p_G - b[i].p_G).norm(), 0.0);
      EXPECT_EQ(a[i].q_GB.coeffs(), b[i].q_GB.coeffs());
    }
    EXPECT_NEAR(lowest_floor_landmark(s, 1.0), 0.0, 1e-12) << pose;
    const double hand = origin(s, 1.0, "RightHand").z(), shoulder = origin(s, 1.0, "RightUpperArm").z();
    const double hand_l = origin(s, 1.0, "LeftHand").z(), hip = origin(s, 1.0, "Pelvis").z();
    std::printf("%s: right hand %.3f m, shoulder %.3f m, left hand %.3f m, pelvis %.3f m\n", pose, hand, shoulder,
                hand_l, hip);
    const double tip = model::landmark_position(
        s.model(), [&] {
          model::PoseData d(s.model());
          std::vector<SegmentState> x;
          s.evaluate(1.0, x);
          for (std::size_t i = 0; i < x.size(); ++i) {
            d.q_GB[i] = x[i].q_GB;
            d.p_G[i] = x[i].p_G;
          }
          return d;
        }(),
        *s.model().find_landmark("RightFingerTip")).z();
    if (std::string(pose) == "tpose") {
      // Arms horizontal sideways: the wrist at the shoulder joint's height (rounding: the upper arm and forearm
      // continue straight out), the right hand to the body's right, the left to its left.
      EXPECT_NEAR(hand, shoulder, 1e-9);
      EXPECT_NEAR(hand_l, origin(s, 1.0, "LeftUpperArm").z(), 1e-9);
      const double h = s.clip_heading_rad();
      const Vector3d right(std::sin(h), -std::cos(h), 0.0);  // facing h, the right is h - 90 deg
      EXPECT_GT((origin(s, 1.0, "RightHand") - origin(s, 1.0, "Pelvis")).dot(right), 0.5);
      EXPECT_LT((origin(s, 1.0, "LeftHand") - origin(s, 1.0, "Pelvis")).dot(right), -0.5);
    } else {
      // Arms beside the body: the finger tips below the hip joint centres (the Pelvis origin), the wrists well
      // below the shoulders.
      EXPECT_LT(tip, hip);
      EXPECT_LT(hand, shoulder - 0.3);
      EXPECT_NEAR(hand_l, hand, 1e-9);  // symmetric
    }
  }
}

// The sessions every continuity and derivative check runs on: no path, and the walk carried along each preset.
// A case with `clips` plays that sequence (with the options' repeat and duration_s); without, the walk alone through
// the MotionTruth constructor.
struct Case {
  std::string name;
  SessionOptions options;
  std::optional<Path> path;
  std::vector<const KinematicSource*> clips = {};
  std::vector<std::string> names = {};
};
SessionTruth make_session(const Case& c) {
  if (c.clips.empty()) return SessionTruth(walk(), c.options, c.path);
  return SessionTruth(c.clips, c.options, c.path, walk().floor_landmarks(), c.names);
}
SessionOptions repeated(const std::string& pose, int repeat, const std::string& junction = "foot_locked") {
  SessionOptions o = options(pose);
  o.repeat = repeat;
  o.junction = junction;
  return o;
}
// The chained sessions: the walk repeated (each repeat placed where the last ended), the walk and the synthetic clip,
// with and without a path (add and replace_horizontal carry), a hold after the last clip, duration_s, and two CMU
// clips when ../shared/data is there.
// A preset path with its pace set (gait, clock or auto).
Path paced(const char* preset, const char* pace) {
  PathParams p = load_path_file(default_path_preset(preset)).params();
  p.pace = pace;
  return Path(p);
}
std::vector<Case> chain_cases() {
  std::vector<Case> c;
  const std::vector<const KinematicSource*> walk3 = {&walk()};
  c.push_back({"walk x3, tpose", repeated("tpose", 3), std::nullopt, walk3});
  c.push_back({"walk x3, tpose, rest junctions", repeated("tpose", 3, "rest"), std::nullopt, walk3});
  c.push_back({"walk x3, npose, walk_square, rest junctions", repeated("npose", 3, "rest"),
               load_path_file(default_path_preset("walk_square")), walk3});
  c.push_back({"walk x3, npose, walk_square", repeated("npose", 3), load_path_file(default_path_preset("walk_square")),
               walk3});
  c.push_back({"walk x3, npose, walk_square, clock pace", repeated("npose", 3), paced("walk_square", "clock"), walk3});
  c.push_back({"walk x3, none, ice_rink", repeated("none", 3), load_path_file(default_path_preset("ice_rink_oval")),
               walk3});
  SessionOptions to_end = repeated("npose", 1);
  to_end.until = "path";
  c.push_back({"walk, uwb_hall_sprint gait, until path", to_end, paced("uwb_hall_sprint", "gait"), walk3});
  c.push_back({"walk+sway+walk, tpose", options("tpose"), std::nullopt, {&walk(), &sway(), &walk()},
               {"walk", "sway", "walk"}});
  SessionOptions hold = repeated("npose", 2);
  hold.until = "path";
  c.push_back({"walk+sway x2, track (clock), until path", hold, paced("running_track", "clock"),
               {&walk(), &sway()}});
  SessionOptions lasting = options("none");
  lasting.duration_s = 20.0;
  c.push_back({"sway+walk, 20 s", lasting, std::nullopt, {&sway(), &walk()}});
  if (runjog()) {
    c.push_back({"walk+runjog (shared), tpose", repeated("tpose", 2), std::nullopt, {walk_fixed(), runjog()}});
  }
  return c;
}
std::vector<Case> cases() {
  std::vector<Case> c;
  c.push_back({"tpose, no path", options("tpose"), std::nullopt});
  c.push_back({"npose, no path", options("npose"), std::nullopt});
  for (const char* p : {"ski_slope", "ice_rink_oval", "running_track", "walk_square"}) {
    c.push_back({std::string("tpose, ") + p, options("tpose"), load_path_file(default_path_preset(p))});
  }
  c.push_back({"none, walk_square", options("none"), load_path_file(default_path_preset("walk_square"))});
  SessionOptions hold = options("tpose");
  hold.until = "path";
  c.push_back({"tpose, ski_slope, until path", hold, load_path_file(default_path_preset("ski_slope"))});
  for (Case& chain : chain_cases()) c.push_back(std::move(chain));
  return c;
}

// Worst mismatches over all segments, relative to 1 + |value|.
struct Mismatch {
  double p = 0, v = 0, a = 0, q = 0, w = 0, dw = 0;
  void take(const std::vector<SegmentState>& x, const std::vector<SegmentState>& y) {
    for (std::size_t i = 0; i < x.size(); ++i) {
      p = std::max(p, (x[i].p_G - y[i].p_G).norm());
      v = std::max(v, (x[i].v_G - y[i].v_G).norm() / (1 + x[i].v_G.norm()));
      a = std::max(a, (x[i].a_G - y[i].a_G).norm() / (1 + x[i].a_G.norm()));
      q = std::max(q, math::angle(x[i].q_GB.conjugate() * y[i].q_GB));
      w = std::max(w, (x[i].w_B - y[i].w_B).norm() / (1 + x[i].w_B.norm()));
      dw = std::max(dw, (x[i].dw_B - y[i].dw_B).norm() / (1 + x[i].dw_B.norm()));
    }
  }
};

// Continuity at every phase boundary: the states just before and just after (2e-9 s apart) agree; values and
// first derivatives move by at most their derivative times 2e-9 s (|a| < 1e3 m/s^2, |dw| < 1e4 rad/s^2 here).
TEST(SessionTruth, ContinuousAtEveryPhaseBoundary) {
  for (const Case& c : cases()) {
    const SessionTruth s = make_session(c);
    for (const SessionPhase& ph : s.phases()) {
      if (ph.t_start_s <= 0.0) continue;
      std::vector<SegmentState> before, after;
      s.evaluate(ph.t_start_s - 1e-9, before);
      s.evaluate(ph.t_start_s + 1e-9, after);
      Mismatch m;
      m.take(before, after);
      EXPECT_LT(m.p, 1e-7) << c.name << " at " << ph.label;
      EXPECT_LT(m.q, 1e-7) << c.name << " at " << ph.label;
      EXPECT_LT(m.v, 1e-6) << c.name << " at " << ph.label;
      EXPECT_LT(m.w, 1e-6) << c.name << " at " << ph.label;
      EXPECT_LT(m.a, 1e-5) << c.name << " at " << ph.label;
      EXPECT_LT(m.dw, 1e-5) << c.name << " at " << ph.label;
    }
  }
}

// until: path. The clip slows to rest at its end (the stop ramp mirrors the start ramp), the body then holds its last
// pose while the path carries it to the path's end: the session lasts the path, and in the hold phase the body is
// rigid relative to the path (every segment's velocity is the carry's, the clip time stays at the clip's end).
TEST(SessionTruth, UntilPathHoldsTheLastPoseToThePathsEnd) {
  const Path path = load_path_file(default_path_preset("ski_slope"));
  SessionOptions o = options("npose");
  o.until = "path";
  const SessionTruth s(walk(), o, path);
  ASSERT_GT(path.duration_s(), walk().t_end_s() + 1.0);  // the case this option is for
  EXPECT_NEAR(s.t_end_s(), s.motion_start_s() + path.duration_s(), 1e-9);
  ASSERT_EQ(s.phases().back().label, "hold");
  const SessionPhase motion = s.phases()[s.phases().size() - 2];
  EXPECT_EQ(motion.label, "motion");
  EXPECT_NEAR(motion.t_end_s - motion.t_start_s, walk().t_end_s() + o.ramp_s, 1e-12);
  EXPECT_NEAR(s.clip_at(motion.t_end_s).t_s, walk().t_end_s(), 1e-12);
  EXPECT_NEAR(s.clip_at(s.t_end_s()).t_s, walk().t_end_s(), 1e-12);
  // Monotone clip time that never passes the clip's end.
  double last = 0.0;
  for (int k = 0; k <= 400; ++k) {
    const double tau = s.clip_at(s.t_end_s() * k / 400.0).t_s;
    EXPECT_GE(tau, last - 1e-15);
    EXPECT_LE(tau, walk().t_end_s() + 1e-12);
    last = tau;
  }
  // In the hold, the relative pose is frozen: the joint rotations equal those at the motion's end.
  std::vector<SegmentState> h1, h2, end;
  s.evaluate(0.5 * (s.phases().back().t_start_s + s.t_end_s()), h1);
  s.evaluate(s.t_end_s(), h2);
  s.evaluate(motion.t_end_s, end);  // the session's own last motion state (the foot lock's legs differ from the clip)
  for (std::size_t i = 1; i < h1.size(); ++i) {
    const std::size_t parent = s.model().segments()[i].parent.slot();
    const Quaterniond r1 = h1[parent].q_GB.conjugate() * h1[i].q_GB;
    const Quaterniond r2 = h2[parent].q_GB.conjugate() * h2[i].q_GB;
    const Quaterniond r0 = end[parent].q_GB.conjugate() * end[i].q_GB;
    EXPECT_LT(math::angle(r1.conjugate() * r0), 1e-9) << i;
    EXPECT_LT(math::angle(r2.conjugate() * r0), 1e-9) << i;
  }
  // A clip shorter than the ramp cannot slow down: a clear error.
  SessionOptions long_ramp = o;
  long_ramp.ramp_s = walk().t_end_s() + 1.0;
  EXPECT_THROW(SessionTruth(walk(), long_ramp, path), std::invalid_argument);
}

// Every derivative is exact: central differences of p, v, q and w_B against v, a, w_B and dw_B on a grid across all
// phases, at h = 1e-5 s and 1e-6 s. An exact derivative leaves only the truncation error h^2 f3 / 6 (the clip's
// jerk and angular jerk at heel strike make it ~1e-5 relative at h = 1e-5), which falls 100x with h; a wrong
// derivative would leave a floor that does not fall. Rounding at h = 1e-6: 1e-16 |p| / h ~ 1e-7 (|p| < 1e3 m: the
// ski slope held to the path's end runs 600 m), so below 1e-7 the ratio test is waived.
// The grid: 160 points over the session and 8 more in every phase (a chained session has many short phases).
Mismatch fd_mismatch(const SessionTruth& s, double h) {
  Mismatch worst;
  std::vector<SegmentState> a, b, x, fd;
  std::vector<double> grid;
  for (int k = 0; k < 160; ++k) grid.push_back(s.t_end_s() * (k + 0.37) / 160.0);
  for (const SessionPhase& ph : s.phases()) {
    for (int k = 0; k < 8; ++k) grid.push_back(ph.t_start_s + (ph.t_end_s - ph.t_start_s) * (k + 0.37) / 8.0);
  }
  for (const double t : grid) {
    s.evaluate(t - h, a);
    s.evaluate(t + h, b);
    s.evaluate(t, x);
    fd = x;
    for (std::size_t i = 0; i < x.size(); ++i) {
      fd[i].v_G = (b[i].p_G - a[i].p_G) / (2 * h);
      fd[i].a_G = (b[i].v_G - a[i].v_G) / (2 * h);
      fd[i].w_B = math::log_quat(a[i].q_GB.conjugate() * b[i].q_GB) / (2 * h);
      fd[i].dw_B = (b[i].w_B - a[i].w_B) / (2 * h);
    }
    worst.take(x, fd);
  }
  return worst;
}

TEST(SessionTruth, DerivativesAreExactInEveryPhase) {
  for (const Case& c : cases()) {
    const SessionTruth s = make_session(c);
    const Mismatch m1 = fd_mismatch(s, 1e-5), m2 = fd_mismatch(s, 1e-6);
    std::printf("%-22s FD mismatch at h = 1e-5 / 1e-6 s: v %.1e / %.1e, a %.1e / %.1e, w %.1e / %.1e, "
                "dw %.1e / %.1e\n",
                c.name.c_str(), m1.v, m2.v, m1.a, m2.a, m1.w, m2.w, m1.dw, m2.dw);
    // Exact derivatives: the mismatch shrinks with h or sits at a rounding floor. The floor is 1e-7 for v and w; for
    // a and dw (differences of v and w) 1e-6, because the foot lock's legs take their rates from Richardson
    // differences over 0.25 ms (sim/session_truth.cpp): accurate to ~1e-9, they carry ~1e-12 of rounding that the
    // 2 us difference here amplifies to a few 1e-7 (measured 3e-8 .. 5.5e-7; an inexact rate shows as 1e-5 and more).
    const auto converges = [](double e1, double e2, double floor) {
      return e2 < 1e-6 && (e2 < floor || e1 / e2 > 30.0);
    };
    EXPECT_TRUE(converges(m1.v, m2.v, 1e-7)) << c.name;
    EXPECT_TRUE(converges(m1.a, m2.a, 1e-6)) << c.name;
    EXPECT_TRUE(converges(m1.w, m2.w, 1e-7)) << c.name;
    EXPECT_TRUE(converges(m1.dw, m2.dw, 1e-6)) << c.name;
  }
}

TEST(SessionTruth, GlobalRateIsTheRotatedBodyRate) {
  for (const Case& c : cases()) {
    const SessionTruth s = make_session(c);
    std::vector<SegmentState> x;
    for (int k = 0; k < 50; ++k) {
      s.evaluate(s.t_end_s() * (k + 0.5) / 50.0, x);
      for (const SegmentState& y : x) ASSERT_LT((y.w_G - y.q_GB * y.w_B).norm(), 1e-12) << c.name;
    }
  }
}

// Joints stay connected in every phase and after the carry: each child origin is its parent's FK point
// p_P + R_GP o_C, with the velocity and acceleration of that point (propagate_chain reproduces the states).
TEST(SessionTruth, JointsStayConnected) {
  for (const Case& c : cases()) {
    const SessionTruth s = make_session(c);
    std::vector<SegmentState> x, y;
    for (int k = 0; k < 40; ++k) {
      s.evaluate(s.t_end_s() * (k + 0.5) / 40.0, x);
      y = x;
      propagate_chain(s.model(), y);
      Mismatch m;
      m.take(x, y);
      ASSERT_LT(m.p, 1e-9) << c.name;
      ASSERT_LT(m.v, 1e-9) << c.name;
      ASSERT_LT(m.a, 1e-9) << c.name;
    }
  }
}

// Strapdown of the truth's own rates and accelerations reproduces it: RK4 of dq/dt = q (0, w_B) / 2 and of
// (p, v) with a_G, from the session start, for every segment, across all phases along the ice rink. RK4 is O(dt^4):
// the error at 2000 Hz is ~1/16 of that at 1000 Hz (the rates of motion_truth_test's strapdown check); a wrong rate
// or acceleration anywhere would leave a drift that does not shrink.
struct StrapdownError {
  double q = 0.0, p = 0.0;
};
StrapdownError strapdown(const SessionTruth& s, double rate_hz) {
  const double dt = 1.0 / rate_hz;
  std::vector<SegmentState> s1, s2, s4;
  s.evaluate(0.0, s1);
  std::vector<Quaterniond> q;
  std::vector<Vector3d> p, v;
  for (const SegmentState& x : s1) {
    q.push_back(x.q_GB);
    p.push_back(x.p_G);
    v.push_back(x.v_G);
  }
  StrapdownError e;
  for (int k = 0; (k + 1) * dt <= s.t_end_s(); ++k) {
    const double t = k * dt;
    s.evaluate(t, s1);
    s.evaluate(t + dt / 2, s2);
    s.evaluate(t + dt, s4);
    for (std::size_t i = 0; i < q.size(); ++i) {
      q[i] = test::rk4_quaternion_step(q[i], s1[i].w_B, s2[i].w_B, s4[i].w_B, dt);
      // (p, v) driven by a time function a(t): RK4 is Simpson's rule
      p[i] += dt * v[i] + dt * dt / 6 * (s1[i].a_G + 2 * s2[i].a_G);
      v[i] += dt / 6 * (s1[i].a_G + 4 * s2[i].a_G + s4[i].a_G);
      e.q = std::max(e.q, math::angle(q[i].conjugate() * s4[i].q_GB));
      e.p = std::max(e.p, (p[i] - s4[i].p_G).norm());
    }
  }
  return e;
}

// The clips as captured (no foot lock): their curves are smooth enough for Simpson's fourth order; the foot lock's
// piecewise-linear d'' keeps only the second (SessionTruth.StrapdownReproducesAFootLockedSession).
SessionOptions unlocked(SessionOptions o) {
  o.foot_lock = false;
  return o;
}

void expect_strapdown_converges(const SessionTruth& s) {
  const StrapdownError e1 = strapdown(s, 1000.0), e2 = strapdown(s, 2000.0);
  std::printf("strapdown over %.2f s at 1000 / 2000 Hz: orientation %.2e / %.2e rad, position %.2e / %.2e m\n",
              s.t_end_s(), e1.q, e2.q, e1.p, e2.p);
  EXPECT_LT(e1.q, 1e-6);
  EXPECT_LT(e2.q, e1.q / 8);
  EXPECT_LT(e1.p, 1e-4);
  // Fourth order down to the rounding floor of a double-precision integration over seconds (~1e-9 m: a session
  // whose junctions keep the feet off grazing cuts reaches it already at 1000 Hz, 1.4e-9 m).
  EXPECT_LT(e2.p, std::max(e1.p / 8, 1e-8));
}

TEST(SessionTruth, StrapdownReproducesTheTruth) {
  expect_strapdown_converges(
      SessionTruth(walk(), unlocked(options("tpose")), load_path_file(default_path_preset("ice_rink_oval"))));
}

// With foot_lock the correction's d'' is piecewise linear on a 1/240 s grid (its jerk steps at the nodes), so
// Simpson's rule loses its fourth order at the nodes that fall inside a step: O(dt^2) overall, the error at 2000 Hz
// ~1/4 of that at 1000 Hz (bounded at 1/3), and still far below what a sensor sees (1e-4 m over the session).
TEST(SessionTruth, StrapdownReproducesAFootLockedSession) {
  SessionOptions o = options("npose");
  o.foot_lock = true;
  const SessionTruth s(walk(), o, load_path_file(default_path_preset("walk_square")));
  const StrapdownError e1 = strapdown(s, 1000.0), e2 = strapdown(s, 2000.0);
  std::printf("foot-locked strapdown over %.2f s at 1000 / 2000 Hz: orientation %.2e / %.2e rad, position %.2e / "
              "%.2e m\n", s.t_end_s(), e1.q, e2.q, e1.p, e2.p);
  EXPECT_LT(e1.q, 1e-6);
  EXPECT_LT(e1.p, 1e-4);
  EXPECT_LT(e2.p, e1.p / 3);
}

TEST(SessionTruth, DeterministicAndReusable) {
  const Path path = load_path_file(default_path_preset("ski_slope"));
  const SessionTruth s1(walk(), options("tpose"), path), s2(walk(), options("tpose"), path);
  std::vector<SegmentState> a, b;
  for (const double t : {0.5, 3.3, 4.9, 6.1, 8.0}) {
    s1.evaluate(t, a);
    s2.evaluate(t, b);
    for (std::size_t i = 0; i < a.size(); ++i) {
      EXPECT_EQ(a[i].p_G, b[i].p_G);
      EXPECT_EQ(a[i].a_G, b[i].a_G);
      EXPECT_EQ(a[i].q_GB.coeffs(), b[i].q_GB.coeffs());
      EXPECT_EQ(a[i].dw_B, b[i].dw_B);
    }
  }
}

// The path carries the body: with follow, the pelvis faces the tangent; with fixed, it keeps the clip's heading;
// the calibration happens at the path's start.
TEST(SessionTruth, PathCarriesTheSession) {
  const Path track = paced("running_track", "clock");  // the clock pace faces the clip's root along the tangent
  const SessionTruth s(walk(), options("npose"), track);
  std::vector<SegmentState> x;
  s.evaluate(1.0, x);  // calibration at the start line: the root horizontally at c(0) = (0, 0)
  EXPECT_LT(x[0].p_G.head<2>().norm(), 1e-12);
  EXPECT_NEAR(lowest_floor_landmark(s, 1.0), 0.0, 1e-12);
  const Vector3d f = x[0].q_GB * Vector3d::UnitX();
  EXPECT_NEAR(std::remainder(std::atan2(f.y(), f.x()) - track.evaluate(0.0).psi, 2 * std::numbers::pi), 0.0, 1e-9);
  PathParams fixed = track.params();
  fixed.heading = "fixed";
  const SessionTruth sf(walk(), options("npose"), Path(fixed));
  sf.evaluate(1.0, x);
  const Vector3d ff = x[0].q_GB * Vector3d::UnitX();
  EXPECT_NEAR(std::remainder(std::atan2(ff.y(), ff.x()) - sf.clip_heading_rad(), 2 * std::numbers::pi), 0.0, 1e-9);
}

// ---- chained and looped clips ------------------------------------------------------------------------------------

double forward_heading(const Quaterniond& q) {
  const Vector3d f = q * Vector3d::UnitX();
  return std::atan2(f.y(), f.x());
}

TEST(SessionChain, PhasesClipIndicesNamesAndClipTimes) {
  // Rest junctions: every instance plays the whole clip (foot_locked cuts: SessionChain.FootLocked* below).
  const SessionTruth s(std::vector<const MotionTruth*>{&walk()}, repeated("tpose", 3, "rest"));
  const double T = walk().t_end_s();
  ASSERT_EQ(s.instances().size(), 3u);
  ASSERT_EQ(s.phases().size(), 7u);
  const std::vector<std::string> labels = {"tpose", "transition", "motion", "transition", "motion", "transition",
                                           "motion"};
  const std::vector<int> index = {-1, 0, 0, 1, 1, 2, 2};
  for (std::size_t j = 0; j < 7; ++j) {
    EXPECT_EQ(s.phases()[j].label, labels[j]) << j;
    EXPECT_EQ(s.phases()[j].clip_index, index[j]) << j;
    EXPECT_EQ(s.phases()[j].clip, j == 0 ? "" : walk().source()) << j;
    if (j > 0) {
      EXPECT_DOUBLE_EQ(s.phases()[j].t_start_s, s.phases()[j - 1].t_end_s) << j;  // contiguous
    }
  }
  // Every motion but the last lasts T + T_r (start and stop ramps), each transition T_t = 2 s; the last motion
  // T + T_r / 2 (start ramp only).
  EXPECT_NEAR(s.phases()[2].t_end_s - s.phases()[2].t_start_s, T + 1.0, 1e-12);
  EXPECT_NEAR(s.phases()[3].t_end_s - s.phases()[3].t_start_s, 2.0, 1e-12);
  EXPECT_NEAR(s.t_end_s(), 5.0 + 3 * T + 2 * (1.0 + 2.0) + 0.5, 1e-9);
  for (int k = 0; k < 3; ++k) {
    const ClipInstance& c = s.instances()[static_cast<std::size_t>(k)];
    EXPECT_EQ(c.index, k);
    EXPECT_EQ(c.source, 0);
    EXPECT_EQ(c.stop_ramp, k < 2);
    EXPECT_EQ(s.clip_at(c.t_transition_s + 0.5).index, k);
    EXPECT_EQ(s.clip_at(c.t_transition_s + 0.5).t_s, 0.0);  // a transition plays no clip time
    EXPECT_NEAR(s.clip_at(c.t_motion_s + 1.0).t_s, 0.5, 1e-12);  // the start ramp's end: I5(1) T_r
    // Each clip plays to its end: at rest (the stop ramp) 1e-9 s before the next transition begins (where clip_at
    // names the next clip); the last one at the session's end.
    EXPECT_NEAR(s.clip_at(c.stop_ramp ? c.t_motion_end_s - 1e-9 : c.t_motion_end_s).t_s, T, 1e-12);
    // Monotone clip time within the instance, never past its end.
    double last = 0.0;
    for (int i = 0; i < 100; ++i) {
      const ClipTime ct = s.clip_at(c.t_motion_s + (c.t_motion_end_s - c.t_motion_s) * i / 100.0);
      EXPECT_EQ(ct.index, k);
      EXPECT_GE(ct.t_s, last - 1e-15);
      EXPECT_LE(ct.t_s, T + 1e-12);
      last = ct.t_s;
    }
  }
  EXPECT_EQ(s.clip_at(4.0).index, 0);
  EXPECT_EQ(s.clip_at(s.t_end_s()).index, 2);
  EXPECT_DOUBLE_EQ(s.motion_start_s(), 5.0);
  // Names given with KinematicSource clips label their phases; the calibration pose has none.
  const SessionTruth named(std::vector<const KinematicSource*>{&walk(), &sway()}, options("npose"), std::nullopt, {},
                           {"walk", "sway"});
  ASSERT_EQ(named.phases().size(), 5u);
  EXPECT_EQ(named.phases()[2].clip, "walk");
  EXPECT_EQ(named.phases()[3].clip, "sway");
  EXPECT_EQ(named.phases()[4].clip, "sway");
  EXPECT_EQ(named.instances()[1].source, 1);
}

// Each junction: instance k starts where instance k - 1 ended. At the end of k - 1's stop ramp and at the start of
// k's motion (both at rest), the root's horizontal position and heading agree (1e-9: rounding of the placement), B
// keeps its own heights, and the placement is what instances() reports.
TEST(SessionChain, EachClipStartsWhereThePreviousEnded) {
  for (const Case& c : chain_cases()) {
    const SessionTruth s = make_session(c);
    ASSERT_GE(s.instances().size(), 2u) << c.name;
    std::vector<SegmentState> a, b, raw;
    for (std::size_t k = 1; k < s.instances().size(); ++k) {
      const ClipInstance& prev = s.instances()[k - 1];
      const ClipInstance& cur = s.instances()[k];
      s.evaluate_local(prev.t_motion_end_s, a);
      s.evaluate_local(cur.t_motion_s, b);
      if (cur.anchor < 0) {  // rest: the root continues
        EXPECT_LT((a[0].p_G - b[0].p_G).head<2>().norm(), 1e-9) << c.name << " junction " << k;
        EXPECT_NEAR(std::remainder(forward_heading(a[0].q_GB) - forward_heading(b[0].q_GB), 2 * std::numbers::pi),
                    0.0, 1e-9)
            << c.name << " junction " << k;
        EXPECT_LT((cur.start_G - Vector3d(a[0].p_G.x(), a[0].p_G.y(), 0.0)).norm(), 1e-9) << c.name;
        EXPECT_NEAR(std::remainder(cur.heading_start_rad - prev.heading_end_rad, 2 * std::numbers::pi), 0.0, 1e-9);
      } else {  // foot_locked: the anchor landmark continues, and its segment's heading
        const model::Landmark& lm = s.model().landmark(model::LandmarkIndex(cur.anchor));
        const PointState pa = point_state(a[lm.segment.slot()], lm.p_B), pb = point_state(b[lm.segment.slot()], lm.p_B);
        EXPECT_LT((pa.p_G - pb.p_G).head<2>().norm(), 1e-9) << c.name << " junction " << k;
        EXPECT_LT(pa.p_G.z(), 0.03) << c.name << " junction " << k;  // planted
        EXPECT_LT(pb.p_G.z(), 0.03) << c.name << " junction " << k;
        EXPECT_NEAR(std::remainder(forward_heading(a[lm.segment.slot()].q_GB) -
                                       forward_heading(b[lm.segment.slot()].q_GB),
                                   2 * std::numbers::pi),
                    0.0, 1e-9)
            << c.name << " junction " << k;
        EXPECT_LT((cur.start_G - Vector3d(pa.p_G.x(), pa.p_G.y(), 0.0)).norm(), 1e-9) << c.name;
      }
      const KinematicSource& clip = *(c.clips[static_cast<std::size_t>(cur.source)]);
      clip.evaluate(cur.clip_begin_s, raw);
      EXPECT_NEAR(b[0].p_G.z(), raw[0].p_G.z(), 1e-12) << c.name;  // its own height
      for (std::size_t i = 0; i < a.size(); ++i) {  // both ends of the transition at rest (the ramps' rounding)
        EXPECT_LT(a[i].v_G.norm() + a[i].w_B.norm() + b[i].v_G.norm() + b[i].w_B.norm(), 1e-12) << c.name;
      }
    }
    const ClipInstance& second = s.instances()[1];
    std::printf("%-32s %zu instances, junction 1: yaw %+.3f rad, moved %.3f m\n", c.name.c_str(),
                s.instances().size(), second.yaw_rad, (second.start_G - second.pivot_G).norm());
  }
  // The walk covers ground: its repeat is really moved (to the walk's end, metres from its start).
  for (const char* junction : {"rest", "foot_locked"}) {
    const SessionTruth s(walk(), repeated("npose", 2, junction));
    EXPECT_GT((s.instances()[1].start_G - s.instances()[1].pivot_G).norm(), 1.0) << junction;
  }
}

// duration_s: clips of the sequence follow one another (after `repeat` passes) until the session lasts at least
// duration_s; the session ends at a clip's end, and one clip fewer would have been too short.
TEST(SessionChain, DurationEndsAtTheFirstClipEndPastIt) {
  for (const double duration : {20.0, 31.0}) {
    SessionOptions o = options("tpose");
    o.duration_s = duration;
    const SessionTruth s(std::vector<const KinematicSource*>{&sway(), &walk()}, o);
    const std::vector<ClipInstance>& in = s.instances();
    ASSERT_GE(in.size(), 2u);
    EXPECT_GE(s.t_end_s(), duration);
    EXPECT_EQ(s.phases().back().label, "motion");
    EXPECT_DOUBLE_EQ(s.phases().back().t_end_s, s.t_end_s());
    const ClipTime end = s.clip_at(s.t_end_s());
    EXPECT_EQ(end.index, static_cast<int>(in.size()) - 1);
    EXPECT_NEAR(end.t_s, in.back().clip_end_s, 1e-12);  // at the clip's end
    const ClipInstance& prev = in[in.size() - 2];
    EXPECT_LT(prev.t_motion_s + prev.t_clip_s + 0.5 * o.ramp_s, duration);  // ending there would be too short
    for (std::size_t k = 0; k < in.size(); ++k) EXPECT_EQ(in[k].source, static_cast<int>(k % 2));  // the sequence
  }
  // repeat passes come first: a duration shorter than them changes nothing.
  SessionOptions o = repeated("none", 3);
  o.duration_s = 1.0;
  EXPECT_EQ(SessionTruth(walk(), o).instances().size(), 3u);
  EXPECT_EQ(SessionTruth(walk(), options("none")).instances().size(), 1u);
  // 30 minutes of chained clips (issue 4's long-session target): a few hundred instances, built quickly.
  o = options("npose");
  o.duration_s = 1800.0;
  const SessionTruth long_session(walk(), o);
  EXPECT_GE(long_session.t_end_s(), 1800.0);
  EXPECT_LT(long_session.t_end_s(), 1800.0 + walk().t_end_s() + 3.5);
  std::printf("30 min: %zu instances, %zu phases, t_end %.2f s\n", long_session.instances().size(),
              long_session.phases().size(), long_session.t_end_s());
  std::vector<SegmentState> x;
  long_session.evaluate(1799.0, x);
  EXPECT_TRUE(x[0].p_G.allFinite());
}

// Strapdown of the truth's rates and accelerations reproduces it over a 3-repeat session on walk_square (carry
// replace_horizontal: the drift of every instance, placed, is replaced by the path), through every junction.
TEST(SessionChain, StrapdownReproducesAThreeRepeatSession) {
  expect_strapdown_converges(
      SessionTruth(walk(), unlocked(repeated("tpose", 3)), load_path_file(default_path_preset("walk_square"))));
}

// Two real clips of one subject (CMU 02_01 walk and 02_03 run/jog, built with the same body dimensions): they chain
// (the phase checks above run on them too).
TEST(SessionChain, TwoCmuClips) {
  if (!runjog()) GTEST_SKIP() << "../shared/data/mocap is absent: the two-CMU-clip chain is not tested";
  const SessionTruth s({walk_fixed(), runjog()}, options("tpose"));  // a braced list of MotionTruth pointers
  ASSERT_EQ(s.instances().size(), 2u);
  EXPECT_EQ(s.phases().back().clip, runjog()->source());
  EXPECT_EQ(s.phases()[2].clip, walk_fixed()->source());
  EXPECT_NEAR(s.t_end_s(), 5.0 + s.instances()[0].t_clip_s + 1.0 + 2.0 + s.instances()[1].t_clip_s + 0.5, 1e-9);
  EXPECT_NEAR(s.instances()[1].clip_end_s, runjog()->t_end_s(), 1e-12);  // the last plays to its clip's end
}

// foot_locked junctions (the default) against rest ones on the walk played 4 times: each junction is cut at a pose
// where a foot landmark is planted in both clips; through the transition that landmark does not move (1e-9 m/s:
// rounding, the blend is exact), where the rest junction slides both feet with the pelvis. The figures are
// printed (docs/long_runs.md, "Junctions").
TEST(SessionChain, FootLockedJunctionKeepsTheStanceFootPlanted) {
  const SessionTruth locked(walk(), repeated("npose", 4, "foot_locked"));
  const SessionTruth rest(walk(), repeated("npose", 4, "rest"));
  const SkateReport rl = skate_report(locked, walk().floor_landmarks(), 240.0);
  const SkateReport rr = skate_report(rest, walk().floor_landmarks(), 240.0);
  ASSERT_EQ(rl.junctions.size(), 3u);
  ASSERT_EQ(rr.junctions.size(), 3u);
  std::vector<SegmentState> x;
  for (std::size_t j = 0; j < 3; ++j) {
    const ClipInstance& c = locked.instances()[j + 1];
    ASSERT_GE(c.anchor, 0) << "junction " << j + 1 << ": the walk has a planted foot at matching poses";
    EXPECT_EQ(rl.junctions[j].anchor, locked.model().landmark(model::LandmarkIndex(c.anchor)).name);
    const model::Landmark& lm = locked.model().landmark(model::LandmarkIndex(c.anchor));
    double speed = 0.0, height = 0.0;
    for (double t = c.t_transition_s; t <= c.t_motion_s; t += 0.01) {
      locked.evaluate_local(t, x);
      const PointState p = point_state(x[lm.segment.slot()], lm.p_B);
      speed = std::max(speed, std::hypot(p.v_G.x(), p.v_G.y()));
      height = std::max(height, p.p_G.z());
    }
    EXPECT_LT(speed, 1e-9) << "junction " << j + 1;  // the anchor stays planted
    EXPECT_LT(height, 0.03) << "junction " << j + 1;
    // The cut matches the poses: the key points within 10 cm RMS after the alignment (measured ~2-5 cm).
    EXPECT_LT(c.junction_cost_m, 0.10) << "junction " << j + 1;
    // Rest junctions slide a stance foot by decimetres (the walk ends mid-stride and starts from its first frame).
    EXPECT_GT(rr.junctions[j].stance_slide_max_m, 0.1) << "junction " << j + 1;
    EXPECT_LT(rl.junctions[j].stance_slide_max_m, rr.junctions[j].stance_slide_max_m) << "junction " << j + 1;
    std::printf("junction %zu: foot_locked %s cost %.3f m, cut %.2f s + %.2f s, stance speed max %.3f m/s slide %.3f m, "
                "root |a| max %.2f; rest: stance speed max %.3f m/s slide %.3f m, root |a| max %.2f\n",
                j + 1, rl.junctions[j].anchor.c_str(), c.junction_cost_m,
                walk().t_end_s() - locked.instances()[j].clip_end_s, c.clip_begin_s, rl.junctions[j].stance_speed_max_mps, rl.junctions[j].stance_slide_max_m,
                rl.junctions[j].root_accel_max_mps2, rr.junctions[j].stance_speed_max_mps,
                rr.junctions[j].stance_slide_max_m, rr.junctions[j].root_accel_max_mps2);
  }
  // The clip's own skating is the same in both (the same clip time-warped); the walk's is a few cm per stance.
  EXPECT_GT(rl.motion.stances, 10);
  EXPECT_GT(rl.motion.contact_s, 1.0);
  std::printf("walk foot skate in contact: %.1f s, %d stances, speed RMS %.3f m/s p95 %.3f, slide median %.3f m p95 "
              "%.3f m\n",
              rl.motion.contact_s, rl.motion.stances, rl.motion.speed_rms_mps, rl.motion.speed_p95_mps,
              rl.motion.slide_median_m, rl.motion.slide_p95_m);
  // Only chained sessions have junctions; a single clip plays whole.
  const SessionTruth one(walk(), options("npose"));
  EXPECT_TRUE(skate_report(one, walk().floor_landmarks(), 120.0).junctions.empty());
  EXPECT_EQ(one.instances()[0].clip_begin_s, 0.0);
  EXPECT_EQ(one.instances()[0].clip_end_s, walk().t_end_s());
  EXPECT_THROW(skate_report(one, walk().floor_landmarks(), 0.0), std::invalid_argument);
}

TEST(SessionChain, RejectsWhatCannotChain) {
  EXPECT_THROW(SessionTruth(std::vector<const KinematicSource*>{}, options("npose")), std::invalid_argument);
  EXPECT_THROW(SessionTruth(std::vector<const KinematicSource*>{&walk(), nullptr}, options("npose")),
               std::invalid_argument);
  EXPECT_THROW(SessionTruth(std::vector<const KinematicSource*>{&walk()}, options("npose"), std::nullopt, {},
                            {"a", "b"}),
               std::invalid_argument);  // one name per clip
  // Another body size: the joints would jump at the junction.
  model::BodyDimensions small;
  small.height = 1.5;
  const model::SkeletonModel other = model::SkeletonModel::load(model::default_model_path("human23"), small);
  const Sway other_sway(other, 3.0, 0.5);
  try {
    SessionTruth(std::vector<const KinematicSource*>{&walk(), &other_sway}, options("npose"));
    ADD_FAILURE() << "no error for clips of different models";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("another model"), std::string::npos) << e.what();
  }
  // A chained clip must be able to slow to rest; alone it may be shorter than the ramp.
  const Sway brief(walk().model(), 0.8, 0.5);
  EXPECT_THROW(SessionTruth(brief, repeated("npose", 2)), std::invalid_argument);
  EXPECT_NO_THROW(SessionTruth(brief, options("npose")));
  SessionOptions bad = options("npose");
  bad.repeat = 0;
  EXPECT_THROW(SessionTruth(walk(), bad), std::invalid_argument);
  bad = options("npose");
  bad.duration_s = -1.0;
  EXPECT_THROW(SessionTruth(walk(), bad), std::invalid_argument);
}

// ---- options ---------------------------------------------------------------------------------------------------------

std::string options_error(const std::string& text) {
  const YAML::Node root = config::load_string(text, "scene.yaml");
  SessionOptions o;
  try {
    load_session_options(root["session"], "scene.yaml", o);
  } catch (const config::ConfigError& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(SessionOptionsYaml, ErrorsNameFileLineAndKey) {
  std::string e = options_error("session:\n  calibration_pose: tpose\n  calibraton_s: 2\n");
  EXPECT_NE(e.find("scene.yaml:3:"), std::string::npos) << e;
  EXPECT_NE(e.find("did you mean 'calibration_s'"), std::string::npos) << e;
  e = options_error("session:\n  calibration_s: -1\n");
  EXPECT_NE(e.find("scene.yaml:2:"), std::string::npos) << e;
  EXPECT_NE(e.find("calibration_s"), std::string::npos) << e;
  e = options_error("session:\n  calibration_pose: apose\n");
  EXPECT_NE(e.find("scene.yaml:2:"), std::string::npos) << e;
  e = options_error("session:\n  calibration_pose: npose\n  transition_s: 0\n");
  EXPECT_NE(e.find("scene.yaml:3:"), std::string::npos) << e;
  EXPECT_NE(e.find("transition_s"), std::string::npos) << e;
  EXPECT_EQ(options_error("session:\n  calibration_pose: none\n  transition_s: 0\n  ramp_s: 0\n"), "(no error)");
  SessionOptions bad;
  bad.ramp_s = 0.0;
  EXPECT_THROW(SessionTruth(walk(), bad), std::invalid_argument);
}

TEST(SessionOptionsYaml, ChainingErrorsNameTheKey) {
  std::string e = options_error("session:\n  repeat: 0\n");
  EXPECT_NE(e.find("scene.yaml:2:"), std::string::npos) << e;
  EXPECT_NE(e.find("repeat"), std::string::npos) << e;
  e = options_error("session:\n  repeat: 1.5\n");
  EXPECT_NE(e.find("scene.yaml:2:"), std::string::npos) << e;
  EXPECT_NE(e.find("repeat"), std::string::npos) << e;
  e = options_error("session:\n  calibration_pose: none\n  duration_s: -10\n");
  EXPECT_NE(e.find("scene.yaml:3:"), std::string::npos) << e;
  EXPECT_NE(e.find("duration_s"), std::string::npos) << e;
  e = options_error("session:\n  calibration_pose: none\n  ramp_s: 0\n  repeat: 2\n");
  EXPECT_NE(e.find("scene.yaml:3:"), std::string::npos) << e;  // at ramp_s: chaining needs the ramps
  EXPECT_NE(e.find("ramp_s"), std::string::npos) << e;
  EXPECT_EQ(options_error("session:\n  repeat: 4\n  duration_s: 1800\n"), "(no error)");
  SessionOptions o;
  o.repeat = 0;
  EXPECT_EQ(validate(o).rfind("repeat:", 0), 0u) << validate(o);
  o = SessionOptions{};
  o.duration_s = -1.0;
  EXPECT_EQ(validate(o).rfind("duration_s:", 0), 0u) << validate(o);
}

}  // namespace
}  // namespace kt::sim

namespace kt::sim {
namespace {

// The gait pace (the default of a replace_horizontal path) against the clock pace on walk_square, 45 s of the walk
// repeated: over the samples where a floor landmark is planted in the clip itself, its speed over the ground. The
// clock pace slides it at the path speed minus the clip's rotated drift (p95 measured 1.30 m/s); the gait pace leaves
// the clip's own mocap skate (p95 measured 0.18 m/s; the clip repeated in place: 0.14 m/s). Guards: 0.35 m/s (twice the
// measured) and 0.8 m/s. Junctions: the anchor moves at most 0.05 m/s (measured), guard 0.2 m/s.
TEST(SessionGait, PlantedFeetStayPlantedOnWalkSquare) {
  SessionOptions o = options("npose");
  o.duration_s = 45.0;
  const SessionTruth gait(walk(), o, load_path_file(default_path_preset("walk_square")));
  const SessionTruth clock(walk(), o, paced("walk_square", "clock"));
  const SessionTruth still(walk(), o);
  ASSERT_TRUE(gait.gait_pace());
  ASSERT_FALSE(clock.gait_pace());
  const SkateReport rg = skate_report(gait, walk().floor_landmarks(), 120.0);
  const SkateReport rc = skate_report(clock, walk().floor_landmarks(), 120.0);
  const SkateReport rs = skate_report(still, walk().floor_landmarks(), 120.0);
  EXPECT_LT(rg.motion.stance_speed_p95_mps, 0.35);
  EXPECT_GT(rc.motion.stance_speed_p95_mps, 0.8);
  EXPECT_GT(rg.motion.contact_s, 0.8 * rg.motion.clip_stance_s);  // the planted feet are in contact on the ground
  double junction = 0.0;
  for (const JunctionReport& j : rg.junctions) junction = std::max(junction, j.stance_speed_max_mps);
  EXPECT_LT(junction, 0.2);
  for (const auto& [name, r] : {std::pair{"gait", &rg}, std::pair{"clock", &rc}, std::pair{"no path", &rs}}) {
    double jmax = 0.0;
    for (const JunctionReport& j : r->junctions) jmax = std::max(jmax, j.stance_speed_max_mps);
    std::printf("walk_square 45 s, %s: clip stance %.1f s, ground speed RMS %.3f p95 %.3f max %.3f m/s; contact "
                "%.1f s; junction stance speed max %.3f m/s\n",
                name, r->motion.clip_stance_s, r->motion.stance_speed_rms_mps, r->motion.stance_speed_p95_mps,
                r->motion.stance_speed_max_mps, r->motion.contact_s, jmax);
  }
  // The path advances with the clip: the arc length is continuous over instances and grows only while one moves.
  const std::vector<ClipInstance>& in = gait.instances();
  for (std::size_t k = 1; k < in.size(); ++k) {
    EXPECT_GT(in[k].path_sigma_start_m, in[k - 1].path_sigma_end_m - 0.5) << k;  // the junction moves < 0.5 m
    EXPECT_NEAR(in[k].path_sigma_end_m - in[k].path_sigma_start_m, in[k].drift_G.norm() * in[k].t_clip_s, 1e-9);
  }
}

// With until path, the gait pace repeats the clips until their progression covers the path, and ends at rest
// with the last instance (no hold); the root then stands within one clip's progression past the path's end.
TEST(SessionGait, UntilPathEndsWithThePath) {
  SessionOptions o = options("npose");
  o.until = "path";
  const Path line = paced("uwb_hall_sprint", "gait");  // 18 m
  const SessionTruth s(walk(), o, line);
  const std::vector<ClipInstance>& in = s.instances();
  ASSERT_GT(in.size(), 2u);
  EXPECT_GE(in.back().path_sigma_end_m, line.length_m());
  EXPECT_LT(in[in.size() - 2].path_sigma_end_m, line.length_m());
  EXPECT_EQ(s.phases().back().label, "motion");
  EXPECT_NEAR(s.t_end_s(), in.back().t_motion_end_s, 1e-12);
  std::vector<SegmentState> x;
  s.evaluate(s.t_end_s(), x);
  EXPECT_LT(x[0].v_G.norm(), 1e-9);  // at rest
}

}  // namespace
}  // namespace kt::sim
