// SessionOptions::foot_lock (docs/session_truth.md, "Foot lock"): the cleanup of the clips' foot skate (on by
// default; false: the clips as captured).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "sim/session_truth.h"
#include "tests/testing/bundled_walk.h"

namespace kt::sim {
namespace {

using Eigen::Vector3d;
const std::string& kWalk = test::bundled_walk_path();
const MotionTruth& walk() { return test::bundled_walk_truth(); }

// The clip alone: no calibration pose, no ramp, so that the session plays the clip at its own clock and is not
// placed (instance 0): without foot_lock, evaluate() returns the clip's own states.
SessionOptions bare(bool foot_lock) {
  SessionOptions o;
  o.calibration_pose = "none";
  o.ramp_s = 0.0;
  o.foot_lock = foot_lock;
  return o;
}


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

// On: the whole body moves by one horizontal translation d(t) (every segment the same, z untouched), so the
// orientations, rates, joint angles and heights are the clip's.
TEST(FootLock, MovesTheWholeBodyHorizontallyOnly) {
  const SessionTruth off(walk(), bare(false)), on(walk(), bare(true));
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
// (a 10 ms low-pass instead of 30 ms changes the RMS by 0.005 m/s only). The bounds sit at ~1.3x the measured
// figures (0.043 and 0.100 m/s, printed) and under the uncorrected ones (0.090, 0.140). The skate report's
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

}  // namespace
}  // namespace kt::sim
