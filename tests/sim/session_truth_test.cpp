#include "sim/session_truth.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <optional>
#include <string>
#include <vector>

#include "config/config.h"
#include "engine/math/so3.h"

namespace kt::sim {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

const std::string kWalk = std::string(KINETRACK_SOURCE_DIR) + "/data/mocap/cmu_02_01_walk.bvh";

const MotionTruth& walk() {
  static const MotionTruth t =
      MotionTruth::from_file(kWalk, load_skeleton_mapping(default_mapping_path("cmu_to_human23")));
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
  EXPECT_DOUBLE_EQ(s.clip_time(4.0), 0.0);
  EXPECT_NEAR(s.clip_time(6.0), 0.5, 1e-15);  // the ramp's end: I5(1) T_r
  EXPECT_NEAR(s.clip_time(7.0), 1.5, 1e-15);
  EXPECT_NEAR(s.clip_time(s.t_end_s()), walk().t_end_s(), 1e-12);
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
struct Case {
  std::string name;
  SessionOptions options;
  std::optional<Path> path;
};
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
    const SessionTruth s(walk(), c.options, c.path);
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
  EXPECT_NEAR(s.clip_time(motion.t_end_s), walk().t_end_s(), 1e-12);
  EXPECT_NEAR(s.clip_time(s.t_end_s()), walk().t_end_s(), 1e-12);
  // Monotone clip time that never passes the clip's end.
  double last = 0.0;
  for (int k = 0; k <= 400; ++k) {
    const double tau = s.clip_time(s.t_end_s() * k / 400.0);
    EXPECT_GE(tau, last - 1e-15);
    EXPECT_LE(tau, walk().t_end_s() + 1e-12);
    last = tau;
  }
  // In the hold, the relative pose is frozen: the joint rotations equal those of the clip's last frame.
  std::vector<SegmentState> h1, h2, end;
  s.evaluate(0.5 * (s.phases().back().t_start_s + s.t_end_s()), h1);
  s.evaluate(s.t_end_s(), h2);
  walk().evaluate(walk().t_end_s(), end);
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
Mismatch fd_mismatch(const SessionTruth& s, double h) {
  Mismatch worst;
  std::vector<SegmentState> a, b, x, fd;
  for (int k = 0; k < 160; ++k) {
    const double t = s.t_end_s() * (k + 0.37) / 160.0;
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
    const SessionTruth s(walk(), c.options, c.path);
    const Mismatch m1 = fd_mismatch(s, 1e-5), m2 = fd_mismatch(s, 1e-6);
    std::printf("%-22s FD mismatch at h = 1e-5 / 1e-6 s: v %.1e / %.1e, a %.1e / %.1e, w %.1e / %.1e, "
                "dw %.1e / %.1e\n",
                c.name.c_str(), m1.v, m2.v, m1.a, m2.a, m1.w, m2.w, m1.dw, m2.dw);
    const auto converges = [](double e1, double e2) { return e2 < 1e-6 && (e2 < 1e-7 || e1 / e2 > 30.0); };
    EXPECT_TRUE(converges(m1.v, m2.v)) << c.name;
    EXPECT_TRUE(converges(m1.a, m2.a)) << c.name;
    EXPECT_TRUE(converges(m1.w, m2.w)) << c.name;
    EXPECT_TRUE(converges(m1.dw, m2.dw)) << c.name;
  }
}

TEST(SessionTruth, GlobalRateIsTheRotatedBodyRate) {
  for (const Case& c : cases()) {
    const SessionTruth s(walk(), c.options, c.path);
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
    const SessionTruth s(walk(), c.options, c.path);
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
  const auto f = [](const Quaterniond& qa, const Vector3d& w) {
    return Eigen::Vector4d(0.5 * (qa * Quaterniond(0, w.x(), w.y(), w.z())).coeffs());
  };
  StrapdownError e;
  for (int k = 0; (k + 1) * dt <= s.t_end_s(); ++k) {
    const double t = k * dt;
    s.evaluate(t, s1);
    s.evaluate(t + dt / 2, s2);
    s.evaluate(t + dt, s4);
    for (std::size_t i = 0; i < q.size(); ++i) {
      const Eigen::Vector4d k1 = f(q[i], s1[i].w_B);
      const Eigen::Vector4d k2 = f(Quaterniond(Eigen::Vector4d(q[i].coeffs() + dt / 2 * k1)), s2[i].w_B);
      const Eigen::Vector4d k3 = f(Quaterniond(Eigen::Vector4d(q[i].coeffs() + dt / 2 * k2)), s2[i].w_B);
      const Eigen::Vector4d k4 = f(Quaterniond(Eigen::Vector4d(q[i].coeffs() + dt * k3)), s4[i].w_B);
      q[i] = Quaterniond(Eigen::Vector4d(q[i].coeffs() + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4))).normalized();
      // (p, v) driven by a time function a(t): RK4 is Simpson's rule
      p[i] += dt * v[i] + dt * dt / 6 * (s1[i].a_G + 2 * s2[i].a_G);
      v[i] += dt / 6 * (s1[i].a_G + 4 * s2[i].a_G + s4[i].a_G);
      e.q = std::max(e.q, math::angle(q[i].conjugate() * s4[i].q_GB));
      e.p = std::max(e.p, (p[i] - s4[i].p_G).norm());
    }
  }
  return e;
}

TEST(SessionTruth, StrapdownReproducesTheTruth) {
  const SessionTruth s(walk(), options("tpose"), load_path_file(default_path_preset("ice_rink_oval")));
  const StrapdownError e1 = strapdown(s, 1000.0), e2 = strapdown(s, 2000.0);
  std::printf("strapdown over %.2f s at 1000 / 2000 Hz: orientation %.2e / %.2e rad, position %.2e / %.2e m\n",
              s.t_end_s(), e1.q, e2.q, e1.p, e2.p);
  EXPECT_LT(e1.q, 1e-6);
  EXPECT_LT(e2.q, e1.q / 8);
  EXPECT_LT(e1.p, 1e-4);
  EXPECT_LT(e2.p, e1.p / 8);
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
  const Path track = load_path_file(default_path_preset("running_track"));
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

}  // namespace
}  // namespace kt::sim
