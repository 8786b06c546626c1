// SessionOptions::foot_lock (docs/session_truth.md, "Foot lock"): the cleanup of the clips' foot skate (on by
// default; false: the clips as captured).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>
#include <vector>

#include "engine/math/so3.h"
#include "sim/session_truth.h"
#include "tests/testing/bundled_walk.h"

namespace kt::sim {
namespace {

using Eigen::Vector3d;
const std::string& kWalk = test::bundled_walk_path();
const MotionTruth& walk() { return test::bundled_walk_truth(); }

// The clip alone: no calibration pose, no ramp, so that the session plays the clip at its own clock and is not
// placed (instance 0): without foot_lock, evaluate() returns the clip's own states.
SessionOptions bare(bool foot_lock, bool legs = true) {
  SessionOptions o;
  o.calibration_pose = "none";
  o.ramp_s = 0.0;
  o.foot_lock = foot_lock;
  o.foot_lock_legs = legs;
  return o;
}
// The root translation alone (foot_lock_legs false).
SessionOptions root_only() { return bare(true, false); }


// Off is the truth as it was, value for value: the session without foot_lock is the clip itself.
TEST(FootLock, OffIsTheClipBitForBit) {
  const SessionTruth off(walk(), bare(false));
  std::vector<SegmentState> a, b;
  int checked = 0;
  for (double t = 0.0; t < walk().t_end_s(); t += 0.01) {
    off.evaluate(t, a);
    walk().evaluate(t, b);
    ASSERT_EQ(a.size(), b.size());
    for (std::size_t i = 0; i < a.size(); ++i, ++checked) {
      ASSERT_EQ(a[i].p_G, b[i].p_G) << t;
      ASSERT_EQ(a[i].v_G, b[i].v_G) << t;
      ASSERT_EQ(a[i].a_G, b[i].a_G) << t;
      ASSERT_EQ(a[i].q_GB.coeffs(), b[i].q_GB.coeffs()) << t;
      ASSERT_EQ(a[i].w_B, b[i].w_B) << t;
      ASSERT_EQ(a[i].dw_B, b[i].dw_B) << t;
    }
  }
  EXPECT_GT(checked, 1000);
  // The default is on (a truth whose planted feet slide hid a stride bias of the engine's toe contacts), and
  // `foot_lock: false` is off.
  EXPECT_TRUE(SessionOptions{}.foot_lock);
  SessionOptions loaded;
  load_session_options(YAML::Load("{foot_lock: false}"), "test.yaml", loaded);
  EXPECT_FALSE(loaded.foot_lock);
  load_session_options(YAML::Load("{foot_lock: true}"), "test.yaml", loaded);
  EXPECT_TRUE(loaded.foot_lock);
  EXPECT_THROW(load_session_options(YAML::Load("{foot_lock: 2}"), "test.yaml", loaded), config::ConfigError);
}

// The root lock alone: the whole body moves by one horizontal translation d(t) (every segment the same, z
// untouched), so the orientations, rates, joint angles and heights are the clip's.
TEST(FootLock, MovesTheWholeBodyHorizontallyOnly) {
  const SessionTruth off(walk(), bare(false)), on(walk(), root_only());
  std::vector<SegmentState> a, b;
  double moved = 0.0;
  for (double t = 0.0; t < walk().t_end_s(); t += 0.0731) {
    off.evaluate(t, a);
    on.evaluate(t, b);
    const Vector3d d = b[0].p_G - a[0].p_G, dv = b[0].v_G - a[0].v_G, da = b[0].a_G - a[0].a_G;
    EXPECT_EQ(d.z(), 0.0);
    EXPECT_EQ(dv.z(), 0.0);
    EXPECT_EQ(da.z(), 0.0);
    moved = std::max(moved, d.norm());
    for (std::size_t i = 0; i < a.size(); ++i) {
      EXPECT_EQ(a[i].q_GB.coeffs(), b[i].q_GB.coeffs());
      EXPECT_EQ(a[i].w_B, b[i].w_B);
      EXPECT_EQ(a[i].dw_B, b[i].dw_B);
      EXPECT_EQ(a[i].p_G.z(), b[i].p_G.z());
      // 1e-12 m: the same d added to coordinates of ~1 m (rounding only).
      EXPECT_LT((b[i].p_G - a[i].p_G - d).norm(), 1e-12);
      EXPECT_LT((b[i].v_G - a[i].v_G - dv).norm(), 1e-12);
      EXPECT_LT((b[i].a_G - a[i].a_G - da).norm(), 1e-12);
    }
  }
  // The walk's feet slide 1-4 cm per stance: over its ~30 stances the correction adds up to decimetres at least.
  EXPECT_GT(moved, 0.02);
}

// The contact point of a foot (its lowest floor landmark, Right* / Left*) in stance by the clip's own rule (below
// 3 cm, slower than 0.25 m/s), sampled at 240 Hz: its horizontal ground speed with and without the lock.
struct PivotSpeed {
  double rms = 0.0, p95 = 0.0, seconds = 0.0;
};
PivotSpeed pivot_speed(const SessionTruth& rule, const SessionTruth& s, double ground_z = 0.0) {
  const model::SkeletonModel& m = s.model();
  std::vector<SegmentState> a, b;
  std::vector<double> v;
  const double dt = 1.0 / 240.0;
  for (double t = 0.0; t < s.t_end_s(); t += dt) {
    rule.evaluate(t, a);
    s.evaluate(t, b);
    for (const char* side : {"Right", "Left"}) {
      double low = 1e9;
      PointState pa, pb;
      for (const model::LandmarkIndex l : walk().floor_landmarks()) {
        const model::Landmark& lm = m.landmark(l);
        if (lm.name.rfind(side, 0) != 0) continue;
        const PointState p = point_state(a[lm.segment.slot()], lm.p_B);
        if (p.p_G.z() < low) {
          low = p.p_G.z();
          pa = p;
          pb = point_state(b[lm.segment.slot()], lm.p_B);
        }
      }
      if (pa.p_G.z() - ground_z < 0.03 && pa.v_G.norm() < 0.25) v.push_back(std::hypot(pb.v_G.x(), pb.v_G.y()));
    }
  }
  PivotSpeed r;
  if (v.empty()) return r;
  double ss = 0.0;
  for (const double x : v) ss += x * x;
  r.rms = std::sqrt(ss / static_cast<double>(v.size()));
  std::sort(v.begin(), v.end());
  r.p95 = v[static_cast<std::size_t>(0.95 * static_cast<double>(v.size() - 1))];
  r.seconds = static_cast<double>(v.size()) * dt;
  return r;
}

// In stance a foot's contact point stops sliding. Off, the walk's mocap skate (4-12 cm/s RMS in the docs table
// for every landmark in contact). On, what is left is mostly double support, where the one translation moves both
// feet alike and half their relative slide stays on each, plus the soft weights' edges at heel strike and toe-off
// (a 10 ms low-pass instead of 30 ms changes the RMS by 0.005 m/s only). The bounds sit at ~1.3x the root lock's
// figures (0.043 and 0.100 m/s; with the default leg lock, printed: 0.014 and 0.029, LegLock.*) and under the
// uncorrected ones (0.090, 0.140). The skate report's
// every-landmark figures keep the rigid foot's roll (a heel rising about the toe moves while still within 3 cm),
// which no translation can remove: there the slide per stance is the figure that drops.
TEST(FootLock, PlantedFeetStayPlanted) {
  const SessionTruth off(walk(), bare(false)), on(walk(), bare(true));
  const PivotSpeed s0 = pivot_speed(off, off), s1 = pivot_speed(off, on);
  const SkateReport r0 = skate_report(off, walk().floor_landmarks(), 120.0);
  const SkateReport r1 = skate_report(on, walk().floor_landmarks(), 120.0);
  std::printf("walk, contact point in stance (%.1f foot-s): ground speed RMS off %.3f on %.3f m/s, p95 off %.3f on "
              "%.3f m/s\n", s0.seconds, s0.rms, s1.rms, s0.p95, s1.p95);
  std::printf("walk, skate report: off %.1f s, %d stances, RMS %.3f p95 %.3f m/s, slide median %.1f cm, max %.1f cm; "
              "on %.1f s, %d stances, RMS %.3f p95 %.3f m/s, slide median %.1f cm, max %.1f cm\n",
              r0.motion.contact_s, r0.motion.stances, r0.motion.speed_rms_mps, r0.motion.speed_p95_mps,
              100 * r0.motion.slide_median_m, 100 * r0.motion.slide_max_m, r1.motion.contact_s, r1.motion.stances,
              r1.motion.speed_rms_mps, r1.motion.speed_p95_mps, 100 * r1.motion.slide_median_m,
              100 * r1.motion.slide_max_m);
  EXPECT_GT(s0.seconds, 1.0);
  EXPECT_GT(s0.rms, 0.04);
  EXPECT_LT(s1.rms, 0.06);
  EXPECT_LT(s1.p95, 0.12);
  EXPECT_LT(r1.motion.slide_median_m, 0.3 * r0.motion.slide_median_m);
  EXPECT_LT(r1.motion.slide_max_m, 0.5 * r0.motion.slide_max_m);
  // The clip's stances are unchanged (heights are untouched): as much stance time or more, since slower feet pass
  // the speed rule more often.
  EXPECT_GE(r1.motion.clip_stance_s, r0.motion.clip_stance_s - 1e-9);
}

// The correction's velocity and acceleration are continuous (the IMU synthesis differentiates positions twice) and
// exact derivatives of its position: checked as on - off over the whole clip, at 1 ms and across every grid node.
TEST(FootLock, CorrectionIsSmoothWithExactDerivatives) {
  const SessionTruth off(walk(), bare(false)), on(walk(), bare(true));
  std::vector<SegmentState> a, b;
  const auto correction = [&](double t, Vector3d& d, Vector3d& v, Vector3d& acc) {
    off.evaluate(t, a);
    on.evaluate(t, b);
    d = b[0].p_G - a[0].p_G;
    v = b[0].v_G - a[0].v_G;
    acc = b[0].a_G - a[0].a_G;
  };
  double acc_max = 0.0, v_err = 0.0, a_err = 0.0, jump_v = 0.0, jump_a = 0.0;
  const double h = 1e-4, eps = 1e-9, node = 1.0 / 240.0;
  Vector3d d0, v0, a0, d1, v1, a1, d2, v2, a2;
  for (double t = 0.01; t < walk().t_end_s() - 0.01; t += 0.001) {
    correction(t - h, d0, v0, a0);
    correction(t, d1, v1, a1);
    correction(t + h, d2, v2, a2);
    acc_max = std::max(acc_max, a1.norm());
    v_err = std::max(v_err, ((d2 - d0) / (2 * h) - v1).norm());
    a_err = std::max(a_err, ((v2 - v0) / (2 * h) - a1).norm());
  }
  const int nodes = static_cast<int>(walk().t_end_s() / node) - 1;
  for (int j = 1; j < nodes; ++j) {
    const double tn = walk().t_end_s() * j / std::ceil(walk().t_end_s() / node);  // the grid's nodes
    correction(tn - eps, d0, v0, a0);
    correction(tn + eps, d2, v2, a2);
    jump_v = std::max(jump_v, (v2 - v0).norm());
    jump_a = std::max(jump_a, (a2 - a0).norm());
  }
  std::printf("foot-lock correction: |d''| max %.2f m/s^2; central-difference mismatch v %.2e m/s, a %.2e m/s^2; "
              "jumps at the nodes v %.2e m/s, a %.2e m/s^2\n",
              acc_max, v_err, a_err, jump_v, jump_a);
  // A 4.4 Hz low-pass of a slide of ~0.1 m/s: accelerations of the order of 2 pi 4.4 * 0.3 m/s ~ 8 m/s^2 at most.
  EXPECT_LT(acc_max, 10.0);
  // Central differences of a cubic (d) and a quadratic (d') over h = 0.1 ms: truncation h^2 / 6 |d'''| (jerk below
  // ~1e3 m/s^3: 2e-6 m/s) plus rounding 1e-16 m / 1e-4 s; the acceleration's kink at a node adds h |d'''| / 2.
  EXPECT_LT(v_err, 1e-5);
  EXPECT_LT(a_err, 0.1);
  // Continuity across the nodes within 2 eps of slope (|d''| eps, |d'''| eps: far below 1e-6).
  EXPECT_LT(jump_v, 1e-6);
  EXPECT_LT(jump_a, 1e-5);
}

// The walk lifted by 0.3 m: the subject on a platform, every floor landmark far above z = 0. Off the floor the lock
// counts heights from the lowest floor landmark, so the lifted walk's feet stay planted as the walk's do on the
// floor (before, nothing within 3 cm of z = 0: no lock at all, the mocap skate of the stairs and raised ground was
// left). The same contact points in stance, the same bounds as on the floor; the RMS within 5 mm/s of the flat
// lock's (the heights' zero is the stance foot's lowest landmark instead of the floor: a few mm apart).
class Lifted final : public KinematicSource {
 public:
  Lifted(const KinematicSource& clip, double dz) : clip_(clip), dz_(dz) {}
  const model::SkeletonModel& model() const override { return clip_.model(); }
  double t_end_s() const override { return clip_.t_end_s(); }
  void evaluate(double t_s, std::vector<SegmentState>& out) const override {
    clip_.evaluate(t_s, out);
    for (SegmentState& s : out) s.p_G.z() += dz_;
  }

 private:
  const KinematicSource& clip_;
  double dz_;
};

TEST(FootLock, PlantedFeetStayPlantedOnRaisedGround) {
  const Lifted up(walk(), 0.3);
  const SessionTruth off(up, bare(false), std::nullopt, walk().floor_landmarks());
  const SessionTruth on(up, bare(true), std::nullopt, walk().floor_landmarks());
  const SessionTruth flat_off(walk(), bare(false)), flat_on(walk(), bare(true));
  const PivotSpeed s0 = pivot_speed(off, off, 0.3), s1 = pivot_speed(off, on, 0.3);
  const PivotSpeed f1 = pivot_speed(flat_off, flat_on);
  std::printf("walk 0.3 m up, contact point in stance (%.1f foot-s): ground speed RMS off %.3f on %.3f m/s (on the "
              "floor %.3f), p95 on %.3f m/s\n", s0.seconds, s0.rms, s1.rms, f1.rms, s1.p95);
  EXPECT_GT(s0.seconds, 1.0);
  EXPECT_GT(s0.rms, 0.04);
  EXPECT_LT(s1.rms, 0.06);
  EXPECT_LT(s1.p95, 0.12);
  EXPECT_NEAR(s1.rms, f1.rms, 0.005);
}

// The session around the clip (calibration pose, ramps, chained instances through foot_locked junctions, a
// replace_horizontal path with the gait pace) keeps its phases continuous with foot_lock, and the skate drops on the
// path's ground as it does in place.
TEST(FootLock, WorksAcrossJunctionsAndOnAPath) {
  SessionOptions o;
  o.duration_s = 40.0;
  o.foot_lock = false;
  SessionOptions lock = o;
  lock.foot_lock = true;
  const Path square = load_path_file(default_path_preset("walk_square"));
  for (const bool with_path : {false, true}) {
    const SessionTruth off = with_path ? SessionTruth(walk(), o, square) : SessionTruth(walk(), o);
    const SessionTruth on = with_path ? SessionTruth(walk(), lock, square) : SessionTruth(walk(), lock);
    ASSERT_GT(on.instances().size(), 1u);
    for (const SessionPhase& ph : on.phases()) {
      if (ph.t_start_s <= 0.0) continue;
      std::vector<SegmentState> before, after;
      on.evaluate(ph.t_start_s - 1e-9, before);
      on.evaluate(ph.t_start_s + 1e-9, after);
      for (std::size_t i = 0; i < before.size(); ++i) {
        // 2e-9 s of motion at < 10 m/s, < 100 m/s^2 and the jerk's share: the existing continuity bounds.
        EXPECT_LT((after[i].p_G - before[i].p_G).norm(), 1e-7) << ph.label << " " << ph.t_start_s;
        EXPECT_LT((after[i].v_G - before[i].v_G).norm(), 1e-6) << ph.label << " " << ph.t_start_s;
        EXPECT_LT((after[i].a_G - before[i].a_G).norm(), 1e-5) << ph.label << " " << ph.t_start_s;
      }
    }
    const SkateReport r0 = skate_report(off, walk().floor_landmarks(), 120.0);
    const SkateReport r1 = skate_report(on, walk().floor_landmarks(), 120.0);
    double j0 = 0.0, j1 = 0.0;
    for (const JunctionReport& j : r0.junctions) j0 = std::max(j0, j.stance_speed_max_mps);
    for (const JunctionReport& j : r1.junctions) j1 = std::max(j1, j.stance_speed_max_mps);
    std::printf("walk 40 s %s: stance ground speed RMS off %.3f on %.3f m/s (p95 %.3f / %.3f); slide per stance "
                "median off %.1f on %.1f cm, p95 off %.1f on %.1f cm; junction stance speed max off %.3f on %.3f m/s\n",
                with_path ? "on walk_square" : "in place", r0.motion.stance_speed_rms_mps,
                r1.motion.stance_speed_rms_mps, r0.motion.stance_speed_p95_mps, r1.motion.stance_speed_p95_mps,
                100 * r0.motion.slide_median_m, 100 * r1.motion.slide_median_m, 100 * r0.motion.slide_p95_m,
                100 * r1.motion.slide_p95_m, j0, j1);
    // The slide per stance drops as in place (measured: printed). On the path the corners add the turn rate times
    // the foot's distance from the root line (the carry's, not the clip's; docs "Pace"), so the bound is loose:
    // half the uncorrected median, and the ground speed must drop.
    EXPECT_LT(r1.motion.slide_median_m, 0.5 * r0.motion.slide_median_m);
    EXPECT_LT(r1.motion.stance_speed_rms_mps, r0.motion.stance_speed_rms_mps);
    EXPECT_LT(j1, 0.2);  // the foot_locked junctions' own bound (session_truth_test.cpp, SessionGait)
  }
}

// The leg lock (foot_lock_legs): in double support the root's one translation leaves half of the feet's relative
// slide on each foot; each leg's own offset, through its knee and hip, removes it. Measured on the walk (printed):
// root alone 0.043 m/s RMS, p95 0.100 m/s, slide median 0.55 cm; with the legs 0.014 m/s, 0.029 m/s, 0.18 cm (what
// is left: the soft weights' edges at heel strike and toe-off and the 15 ms low-pass). Bounds at ~1.4x those.
TEST(LegLock, BothFeetStayPlantedInDoubleSupport) {
  const SessionTruth off(walk(), bare(false)), root(walk(), root_only()), legs(walk(), bare(true));
  const PivotSpeed s0 = pivot_speed(off, root), s1 = pivot_speed(off, legs);
  const SkateReport r0 = skate_report(root, walk().floor_landmarks(), 120.0);
  const SkateReport r1 = skate_report(legs, walk().floor_landmarks(), 120.0);
  std::printf("walk, contact point in stance (%.1f foot-s): ground speed RMS root %.3f legs %.3f m/s, p95 root %.3f "
              "legs %.3f m/s; slide per stance median root %.2f legs %.2f cm, max root %.2f legs %.2f cm\n",
              s0.seconds, s0.rms, s1.rms, s0.p95, s1.p95, 100 * r0.motion.slide_median_m,
              100 * r1.motion.slide_median_m, 100 * r0.motion.slide_max_m, 100 * r1.motion.slide_max_m);
  EXPECT_GT(s0.rms, 0.035);  // the root lock alone leaves the double-support share (the test needs it to mean anything)
  EXPECT_LT(s1.rms, 0.020);
  EXPECT_LT(s1.p95, 0.040);
  EXPECT_LT(r1.motion.slide_median_m, 0.0025);
}

// What the leg lock changes: the thighs and shanks only, by a few degrees; every other segment keeps the
// root-locked clip's orientation and rates exactly (the feet too: a planted foot rolls as captured), the pelvis and
// everything above the hips keep their positions, and the joints stay connected (propagate_chain).
TEST(LegLock, TurnsTheThighsAndShanksOnly) {
  const SessionTruth root(walk(), root_only()), legs(walk(), bare(true));
  const model::SkeletonModel& m = walk().model();
  std::vector<bool> leg(static_cast<std::size_t>(m.segment_count()), false);
  for (const char* name : {"RightUpperLeg", "RightLowerLeg", "LeftUpperLeg", "LeftLowerLeg"}) {
    leg[m.find_segment(name)->slot()] = true;
  }
  std::vector<SegmentState> a, b;
  double turned = 0.0, foot_moved = 0.0;
  for (double t = 0.0; t < walk().t_end_s(); t += 0.0173) {
    root.evaluate(t, a);
    legs.evaluate(t, b);
    for (std::size_t i = 0; i < a.size(); ++i) {
      const double angle = Eigen::AngleAxisd(a[i].q_GB.conjugate() * b[i].q_GB).angle();
      if (leg[i]) {
        turned = std::max(turned, angle);
        continue;
      }
      EXPECT_LT(angle, 1e-12) << m.segment(model::SegmentIndex(static_cast<int>(i))).name << " " << t;
      EXPECT_LT((b[i].w_B - a[i].w_B).norm(), 1e-9);
      EXPECT_LT((b[i].dw_B - a[i].dw_B).norm(), 1e-7);
      const std::string& name = m.segment(model::SegmentIndex(static_cast<int>(i))).name;
      if (name.find("Foot") != std::string::npos) {
        foot_moved = std::max(foot_moved, (b[i].p_G - a[i].p_G).norm());
        EXPECT_LT(std::abs(b[i].p_G.z() - a[i].p_G.z()), 2e-3) << name << " " << t;  // moved horizontally
      } else if (name.find("Toe") == std::string::npos) {
        EXPECT_LT((b[i].p_G - a[i].p_G).norm(), 1e-9) << name << " " << t;
      }
    }
  }
  std::printf("leg lock on the walk: thighs and shanks turned by up to %.2f deg, feet moved by up to %.1f cm\n",
              turned * 180.0 / std::numbers::pi, 100.0 * foot_moved);
  EXPECT_GT(foot_moved, 0.003);                       // it does something
  EXPECT_LT(foot_moved, 0.10);                        // a residual slide, not a new gait
  EXPECT_LT(turned, 8.0 * std::numbers::pi / 180.0);  // a few degrees
}

// The legs' rates are exact derivatives of their orientations and the feet's accelerations of their velocities
// (the IMU synthesis integrates them): central differences over 0.1 ms of the leg-locked truth against its own
// w_B, dw_B, v and a, on every leg segment over the whole walk, and continuity across the lock's grid nodes.
TEST(LegLock, RatesAreExactDerivatives) {
  const SessionTruth legs(walk(), bare(true));
  const model::SkeletonModel& m = walk().model();
  std::vector<std::size_t> idx;
  for (const char* name : {"RightUpperLeg", "RightLowerLeg", "RightFoot", "LeftUpperLeg", "LeftLowerLeg", "LeftFoot"}) {
    idx.push_back(m.find_segment(name)->slot());
  }
  std::vector<SegmentState> x0, x1, x2;
  const double h = 1e-4;
  double w_err = 0.0, dw_err = 0.0, v_err = 0.0, a_err = 0.0, dw_max = 0.0;
  for (double t = 0.01; t < walk().t_end_s() - 0.01; t += 0.0021) {
    legs.evaluate(t - h, x0);
    legs.evaluate(t, x1);
    legs.evaluate(t + h, x2);
    for (const std::size_t i : idx) {
      const Vector3d w_num = math::log_quat(x0[i].q_GB.conjugate() * x2[i].q_GB) / (2 * h);
      w_err = std::max(w_err, (w_num - x1[i].w_B).norm());
      dw_err = std::max(dw_err, ((x2[i].w_B - x0[i].w_B) / (2 * h) - x1[i].dw_B).norm());
      dw_max = std::max(dw_max, x1[i].dw_B.norm());
      v_err = std::max(v_err, ((x2[i].p_G - x0[i].p_G) / (2 * h) - x1[i].v_G).norm());
      a_err = std::max(a_err, ((x2[i].v_G - x0[i].v_G) / (2 * h) - x1[i].a_G).norm());
    }
  }
  std::printf("leg lock derivatives: central-difference mismatch w %.2e rad/s, dw %.2e rad/s^2 (|dw| max %.0f), "
              "v %.2e m/s, a %.2e m/s^2\n", w_err, dw_err, dw_max, v_err, a_err);
  // The lock's 0.25 ms stencil has a truncation of (h^2 / 6) |d3 w| (measured 8e-6 rad/s, 4e-6 m/s: it scales as h^2,
  // 1.5e-4 rad/s at 1 ms), the test's 0.1 ms differences their own on dw and a (5e-3 rad/s^2 of |dw| up to 200,
  // 2e-3 m/s^2): bounds at 10x, still far below a gyro's noise (1e-2 rad/s) and an accelerometer's (1e-2 m/s^2).
  EXPECT_LT(w_err, 1e-4);
  EXPECT_LT(v_err, 1e-4);
  EXPECT_LT(dw_err, 0.05);
  EXPECT_LT(a_err, 0.02);
}

// The transition from the calibration pose into the clip: the blend alone slides the feet along the floor to the
// clip's first stance (a contact any engine rightly holds); with the leg lock each foot that has a way to go steps
// there, lifted, one after the other. Per floor landmark, the horizontal way it travels while down (below 3 cm)
// during the transition: measured (printed) 30.2 cm before (the toe tips included), 1.8 cm after (a standing foot
// moves with the pelvis's turn and tilt while the other steps); bound 2.5 cm. The lift: every landmark that moved
// rose above 4 cm on the way (measured 11.6 cm).
TEST(LegLock, FeetStepThroughTheCalibrationTransition) {
  SessionOptions stepping;  // the defaults: npose, foot lock with legs
  SessionOptions sliding = stepping;
  sliding.foot_lock_legs = false;
  const model::SkeletonModel& m = walk().model();
  const auto measure = [&](const SessionTruth& s, double& slide_max, double& lift_min_of_movers) {
    const SessionPhase* tr = nullptr;
    for (const SessionPhase& ph : s.phases()) {
      if (ph.label == "transition") {
        tr = &ph;
        break;
      }
    }
    ASSERT_NE(tr, nullptr);
    std::vector<SegmentState> x;
    const std::vector<model::LandmarkIndex>& floor = walk().floor_landmarks();
    std::vector<double> slide(floor.size(), 0.0), way(floor.size(), 0.0), top(floor.size(), -1.0);
    std::vector<Vector3d> last(floor.size());
    const double dt = 1.0 / 480.0;
    for (double t = tr->t_start_s; t <= tr->t_end_s; t += dt) {
      s.evaluate(t, x);
      for (std::size_t l = 0; l < floor.size(); ++l) {
        const model::Landmark& lm = m.landmark(floor[l]);
        const Vector3d p = point_state(x[lm.segment.slot()], lm.p_B).p_G;
        if (t > tr->t_start_s) {
          const double d = std::hypot(p.x() - last[l].x(), p.y() - last[l].y());
          way[l] += d;
          if (p.z() < 0.03) slide[l] += d;
        }
        top[l] = std::max(top[l], p.z());
        last[l] = p;
      }
    }
    slide_max = *std::max_element(slide.begin(), slide.end());
    lift_min_of_movers = 1.0;
    for (std::size_t l = 0; l < floor.size(); ++l) {
      if (way[l] > 0.02) lift_min_of_movers = std::min(lift_min_of_movers, top[l]);
    }
  };
  double slide0 = 0.0, slide1 = 0.0, lift0 = 0.0, lift1 = 0.0;
  measure(SessionTruth(walk(), sliding), slide0, lift0);
  measure(SessionTruth(walk(), stepping), slide1, lift1);
  std::printf("calibration transition: most a floor landmark slides while down: blend %.1f cm, stepping %.1f cm; "
              "lowest top of a moving landmark: blend %.1f cm, stepping %.1f cm\n",
              100 * slide0, 100 * slide1, 100 * lift0, 100 * lift1);
  EXPECT_GT(slide0, 0.05);  // the case this is for: the blend drags a foot by centimetres
  EXPECT_LT(slide1, 0.025);
  EXPECT_GT(lift1, 0.04);
  // A transition shorter than 1.5 s does not step (a step would take 0.4 of it): it slides as the blend does.
  SessionOptions quick = stepping;
  quick.transition_s = 0.5;
  SessionOptions quick_sliding = quick;
  quick_sliding.foot_lock_legs = false;
  double slide2 = 0.0, slide3 = 0.0, lift2 = 0.0, lift3 = 0.0;
  measure(SessionTruth(walk(), quick), slide2, lift2);
  measure(SessionTruth(walk(), quick_sliding), slide3, lift3);
  EXPECT_NEAR(slide2, slide3, 1e-9);
  EXPECT_NEAR(lift2, lift3, 1e-9);
}

}  // namespace
}  // namespace kt::sim
