// The full-body engine as an aiding host (engine/body/body_aiding_host.h) and the tracker's aiding at the time of
// validity (engine/body/body_tracker.h): mount points' Jacobians by finite differences on a 17-sensor layout, a
// delayed GNSS fix giving the state of the same fix without delay (rewind and replay), and a body on a GNSS track;
// the UWB per-reader merge and the anchor without GNSS (local position fixes, UWB ranges).
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <numbers>
#include <optional>
#include <filesystem>
#include <random>

#include "aiding/aiding_set.h"
#include "aiding/registry.h"
#include "engine/body/body_aiding_host.h"
#include "engine/body/body_tracker.h"
#include "engine/math/so3.h"
#include "io/body_kinematics.h"
#include "io/recording.h"
#include "tests/engine/body/lap_speed.h"
#include "tests/testing/human23.h"
#include "tests/testing/standing_start.h"
#include "tests/testing/jacobian_checker.h"
#include "tests/testing/temp_dir_test.h"

namespace kt::body {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

constexpr double kDeg = std::numbers::pi / 180.0;

// A body filter with a random state (orientations, positions, velocities, biases) on the full-body layout.
struct RandomBody {
  BodyLayout layout;
  BodyFilter filter;
  RandomBody(const model::SkeletonModel& m, unsigned seed, const BodyFilterParams& params = {})
      : layout(m, nominal_alignments(m, test::sensor_set_sites(m, "full_body"))), filter(layout, params, 60.0) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> n(0.0, 1.0);
    std::vector<Quaterniond> q;
    std::vector<Vector3d> p;
    for (int i = 0; i < layout.sensor_count(); ++i) {
      q.push_back(math::exp_quat(Vector3d(n(rng), n(rng), n(rng))));
      p.push_back(Vector3d(n(rng), n(rng), n(rng)));
    }
    filter.initialise(q, p);
    eskf::State& s = filter.mutable_filter().state();
    for (int i = 0; i < layout.sensor_count(); ++i) {
      s.vec(filter.blocks(i).v) = Vector3d(n(rng), n(rng), n(rng));
      s.vec(filter.blocks(i).bg) = 0.1 * Vector3d(n(rng), n(rng), n(rng));
    }
  }
};

// A measurement of a 3-vector quantity of the point (z = 0: r = -h), Jacobian from the host.
eskf::Measurement<3> as_measurement(const Vector3d& h, const aiding::HostJacobian& J) {
  eskf::Measurement<3> m;
  m.residual = -h;
  aiding::add_host_jacobian<3>(m, Eigen::Matrix3d::Identity(), J);
  return m;
}

TEST(BodyAidingHost, PointJacobiansByFiniteDifferences) {
  const model::SkeletonModel& m = test::human23();
  const RandomBody body(m, 7);
  const Vector3d w_meas(0.8, -1.3, 2.1);  // rad/s, a raw rate
  const Vector3d a_G(1.0, 2.0, -3.0);
  // A sensored segment with a landmark and a lever arm, an unsensored rigid one (the toe: carried by the foot), an
  // interpolated one (L3, between pelvis and sternum) and the pelvis origin.
  const std::vector<aiding::MountSpec> specs = {
      {"Head", "HeadTop", Vector3d(0.0, 0.03, 0.0)},
      {"RightToe", "", Vector3d(0.05, 0.0, 0.01)},
      {"L3", "", Vector3d(0.0, 0.0, 0.1)},
      {"", "", Vector3d::Zero()},
  };
  for (const aiding::MountSpec& spec : specs) {
    BodyMount mount;
    std::string error;
    ASSERT_TRUE(resolve_body_mount(body.layout, spec, mount, error)) << error;
    const SensorBlocks& b = body.filter.blocks(mount.sensor);
    for (const double back_s : {0.0, 1.0 / 120.0}) {
      SCOPED_TRACE(spec.segment + " back " + std::to_string(back_s));
      const eskf::State& s0 = body.filter.filter().state();
      // Tolerance 1e-7: the checker's central differences are accurate to ~1e-10 on O(1) inputs (jacobian_checker.h);
      // a missing block or a wrong sign errs by O(1).
      EXPECT_TRUE(test::expect_measurement_jacobian(
          s0, [&](const eskf::State& s) {
            const aiding::PointState ps = body_point(s, b, mount, w_meas, a_G, back_s);
            return as_measurement(ps.p_G, ps.J_p);
          },
          1e-7));
      EXPECT_TRUE(test::expect_measurement_jacobian(
          s0, [&](const eskf::State& s) {
            const aiding::PointState ps = body_point(s, b, mount, w_meas, a_G, back_s);
            return as_measurement(ps.v_G, ps.J_v);
          },
          1e-7));
      const Quaterniond q_ref = body_point(s0, b, mount, w_meas, a_G, back_s).q_GB;
      EXPECT_TRUE(test::expect_measurement_jacobian(
          s0, [&](const eskf::State& s) {
            const aiding::PointState ps = body_point(s, b, mount, w_meas, a_G, back_s);
            return as_measurement(math::log_quat(q_ref.conjugate() * ps.q_GB), ps.J_theta);
          },
          1e-6));  // the Log's own Jacobian J_r^-1 differs from I by O(|d|^2) = 1e-12 at the checker's steps
    }
  }
}

// With the body's common translation (BodyFilterParams::body_acc_noise_density) a point's position and velocity
// include the common offset, and J_p, J_v its blocks.
TEST(BodyAidingHost, PointJacobiansWithTheCommonTranslation) {
  const model::SkeletonModel& m = test::human23();
  BodyFilterParams params;
  params.body_acc_noise_density = 0.1;
  RandomBody body(m, 11, params);
  BodyFilter& filter = body.filter;
  const BodyLayout& layout = body.layout;
  ASSERT_TRUE(filter.common_blocks().has_value());
  const CommonBlocks c = *filter.common_blocks();
  eskf::State& s0 = filter.mutable_filter().state();
  s0.vec(c.p) = Vector3d(0.3, -0.2, 0.1);  // a common offset not folded yet (between two aiding updates)
  s0.vec(c.v) = Vector3d(-0.5, 0.4, 0.2);
  BodyMount mount;
  std::string error;
  ASSERT_TRUE(resolve_body_mount(layout, {"Head", "HeadTop", Vector3d(0.0, 0.03, 0.0)}, mount, error)) << error;
  const SensorBlocks& b = filter.blocks(mount.sensor);
  const Vector3d w_meas(0.8, -1.3, 2.1), a_G(1.0, 2.0, -3.0);
  const aiding::PointState with = body_point(s0, b, &c, mount, w_meas, a_G, 0.0);
  const aiding::PointState without = body_point(s0, b, mount, w_meas, a_G, 0.0);
  EXPECT_LT((with.p_G - without.p_G - s0.vec(c.p)).norm(), 1e-12);
  EXPECT_LT((with.v_G - without.v_G - s0.vec(c.v)).norm(), 1e-12);
  // Exact at the filter's time (1e-7: see PointJacobiansByFiniteDifferences). Read back by 1/120 s, the two terms
  // the four-term HostJacobian leaves out (header) are back_s [l]x on b_g (|l| ~ 0.1 m) and back_s on dv_c: 1/120.
  for (const auto& [back_s, tol] : {std::pair{0.0, 1e-7}, std::pair{1.0 / 120.0, 0.01}}) {
    SCOPED_TRACE(back_s);
    EXPECT_TRUE(test::expect_measurement_jacobian(
        s0, [&](const eskf::State& s) {
          const aiding::PointState ps = body_point(s, b, &c, mount, w_meas, a_G, back_s);
          return as_measurement(ps.p_G, ps.J_p);
        },
        tol));
    EXPECT_TRUE(test::expect_measurement_jacobian(
        s0, [&](const eskf::State& s) {
          const aiding::PointState ps = body_point(s, b, &c, mount, w_meas, a_G, back_s);
          return as_measurement(ps.v_G, ps.J_v);
        },
        tol));
  }
  // The next refresh folds the offset into every sensor: positions move by it, the common nominal returns to zero.
  const Vector3d p_head = s0.vec(b.p);
  filter.refresh();
  EXPECT_LT((Vector3d(filter.filter().state().vec(b.p)) - p_head - Vector3d(0.3, -0.2, 0.1)).norm(), 1e-12);
  EXPECT_EQ(Vector3d(filter.filter().state().vec(c.p)), Vector3d::Zero());
  EXPECT_LT((with.p_G - body_point(filter.filter().state(), b, &c, mount, w_meas, a_G, 0.0).p_G).norm(), 1e-12);
}

// Still samples of the standing start: each sensor reads -g in its frame, no rotation, no field.
std::vector<FrameSample> still_samples(const TrackerStart& start) {
  std::vector<FrameSample> out(start.q_GS.size());
  for (std::size_t i = 0; i < out.size(); ++i) {
    out[i].valid = true;
    out[i].f_S = start.q_GS[i].conjugate() * Vector3d(0.0, 0.0, 9.81);
  }
  return out;
}

// Without contacts nothing observes where the body is. The per-sensor covariance alone lets the joint links shrink
// every sensor's position variance as if they did; the common translation keeps the absolute uncertainty growing as
// its model says (q T^3 / 3 for a white acceleration error of density q^1/2 over T).
TEST(BodyFilterCommonTranslation, AbsoluteUncertaintyGrowsWithoutContacts) {
  const model::SkeletonModel& m = test::human23();
  const TrackerStart start = test::standing_start(m);
  const BodyLayout layout(m, start.alignments);
  const double rate = 60.0, T = 10.0;
  double var_with = 0.0, var_without = 0.0;
  for (const bool common : {true, false}) {
    BodyFilterParams p;
    p.use_magnetometer = false;
    p.body_acc_noise_density = common ? 0.1 : 0.0;
    BodyFilter f(layout, p, rate);
    f.initialise(start.q_GS, start.p_G);
    EXPECT_EQ(f.common_blocks().has_value(), common);
    const std::vector<FrameSample> samples = still_samples(start);
    for (int k = 0; k < static_cast<int>(T * rate); ++k) f.step(samples, {});
    const int pelvis = layout.sensor_on(*m.find_segment("Pelvis"));
    (common ? var_with : var_without) = f.sensor_variances(pelvis).y();
    // At rest with exact samples nothing moves: the estimate stays where it started.
    EXPECT_LT((f.sensor(pelvis).p_G - start.p_G[static_cast<std::size_t>(pelvis)]).norm(), 1e-6);
  }
  const double model_var = 0.1 * 0.1 * T * T * T / 3.0;  // 3.3 m^2: 1.8 m after 10 s
  EXPECT_GT(var_with, model_var);                         // plus the initial 0.02 m and the per-sensor part
  EXPECT_LT(var_with, 1.2 * model_var);
  // The per-sensor-only covariance stays an order of magnitude below the uncertainty of a body nobody observes
  // (its own acceleration noise alone would reach 0.01 model_var; the links shrink it further).
  EXPECT_LT(var_without, 0.1 * model_var);
}

// A body gliding at 5 m/s north with both heels on the ice: sliding contacts (height and vertical velocity) leave
// A standing body with both toe tips in contact, pinned where the detector puts them (each tip's own position, at
// the floor's height): nothing may move. The filter's contact point of a tip on the rigid toe is the ball of the foot
// (landmark_lever_arm), 7 cm behind the tip and 2-3 cm above the floor; pinning the ball at the tip's touch-down
// point pulled every planted foot forward and down (measured: the body walked 5 % too far on a foot-locked walk).
// Exact samples of a still body: the feet stay within 0.1 mm (the only motion is the filter's rounding).
TEST(BodyFilterContacts, PlantedToeTipsHoldTheFootWhereItStands) {
  const model::SkeletonModel& m = test::human23();
  const TrackerStart start = test::standing_start(m);
  const BodyLayout layout(m, start.alignments);
  const model::ReferencePose rp = model::reference_pose(m, 0.0);
  model::PoseData pose(m);
  model::forward_kinematics(m, rp.p_G_root, rp.q_parent_child, pose);
  BodyFilterParams p;
  p.use_magnetometer = false;
  BodyFilter f(layout, p, 60.0);
  f.initialise(start.q_GS, start.p_G);
  std::vector<ContactConstraint> contacts;
  for (const char* tip : {"RightToeTip", "LeftToeTip"}) {
    const model::LandmarkIndex l = *m.find_landmark(tip);
    const Vector3d at = model::landmark_position(m, pose, l);
    ASSERT_NEAR(at.z(), 0.0, 1e-9);  // on the floor in the reference pose
    contacts.push_back({l, true, at, false});
  }
  const std::vector<FrameSample> samples = still_samples(start);
  for (int k = 0; k < 120; ++k) f.step(samples, contacts);
  for (const char* foot : {"RightFoot", "LeftFoot"}) {
    const int s = layout.sensor_on(*m.find_segment(foot));
    ASSERT_GE(s, 0);
    EXPECT_LT((f.sensor(s).p_G - start.p_G[static_cast<std::size_t>(s)]).norm(), 1e-4) << foot;
    EXPECT_LT(math::angle(start.q_GS[static_cast<std::size_t>(s)].conjugate() * f.sensor(s).q_GS), 1e-4) << foot;
  }
}

// the glide alone; floor contacts (zero velocity, pinned) stop it.
TEST(BodyFilterContacts, SlidingContactsKeepTheHorizontalVelocity) {
  const model::SkeletonModel& m = test::human23();
  const TrackerStart start = test::standing_start(m);
  const BodyLayout layout(m, start.alignments);
  const std::vector<FrameSample> samples = still_samples(start);  // no acceleration: a steady glide
  for (const bool sliding : {true, false}) {
    BodyFilterParams p;
    p.use_magnetometer = false;
    p.body_velocity_reset_mps = 0.0;  // the links alone (the guards: BodyFilterGuard below; the pinned feet
    p.max_sensor_speed_mps = 0.0;     // end up metres from the gliding body, which the spread guard would restart)
    BodyFilter f(layout, p, 60.0);
    const std::vector<Vector3d> v0(start.q_GS.size(), Vector3d(5.0, 0.0, 0.0));
    f.initialise(start.q_GS, start.p_G, std::nullopt, {}, v0);
    std::vector<ContactConstraint> contacts;
    for (const char* heel : {"RightHeel", "LeftHeel"}) {
      const model::LandmarkIndex l = *m.find_landmark(heel);
      int sensor = -1;
      Vector3d l_S;
      ASSERT_TRUE(landmark_lever_arm(layout, l, sensor, l_S));
      const Vector3d at = f.sensor(sensor).p_G + f.sensor(sensor).q_GS * l_S;  // the heel where it starts
      contacts.push_back({l, true, at, sliding});
    }
    for (int k = 0; k < 60; ++k) {
      if (sliding) {  // the detector's sliding contact point follows the site (a floor contact stays put)
        for (ContactConstraint& c : contacts) c.p_G.x() += 5.0 / 60.0;
      }
      f.step(samples, contacts);
    }
    const int pelvis = layout.sensor_on(*m.find_segment("Pelvis"));
    const double vx = f.sensor(pelvis).v_G.x();
    // Sliding: nothing constrains v_x, so it stays 5 m/s to rounding (1e-6); the vertical velocity stays 0.
    // Pinned: the heels' zero velocity stops the feet and reaches the pelvis through the position links (3.4 m/s
    // left after 1 s when this was written): well below 4.5 either way, and the foot slower than the pelvis.
    if (sliding) {
      EXPECT_NEAR(vx, 5.0, 1e-6);
      EXPECT_NEAR(f.sensor(pelvis).v_G.z(), 0.0, 1e-6);
    } else {
      const int foot = layout.sensor_on(*m.find_segment("RightFoot"));
      EXPECT_LT(vx, 4.5);
      EXPECT_LT(f.sensor(foot).v_G.x(), vx);
    }
  }
}

// A sensor whose state turns non-finite is detected after the step, counted and restarted at the finite sensors'
// mean position and velocity; the others are untouched and everything stays finite.
TEST(BodyFilterRecovery, NonFiniteSensorIsRestartedFromItsNeighbours) {
  const model::SkeletonModel& m = test::human23();
  const TrackerStart start = test::standing_start(m);
  const BodyLayout layout(m, start.alignments);
  for (const double common : {0.0, 0.1}) {
    BodyFilterParams p;
    p.use_magnetometer = false;
    p.body_acc_noise_density = common;
    BodyFilter f(layout, p, 60.0);
    f.initialise(start.q_GS, start.p_G);
    const std::vector<FrameSample> samples = still_samples(start);
    for (int k = 0; k < 30; ++k) f.step(samples, {});
    const int head = layout.sensor_on(*m.find_segment("Head"));
    eskf::State& s = f.mutable_filter().state();
    s.vec(f.blocks(head).p).x() = std::numeric_limits<double>::quiet_NaN();
    s.covariance()(f.blocks(head).v.err_offset, f.blocks(head).v.err_offset) =
        std::numeric_limits<double>::infinity();
    f.step(samples, {});
    EXPECT_EQ(f.counters().non_finite_recoveries, 1u);
    EXPECT_EQ(f.counters().non_finite_resets, 0u);
    Vector3d mean = Vector3d::Zero();
    for (int i = 0; i < f.sensor_count(); ++i) {
      EXPECT_TRUE(f.sensor(i).p_G.allFinite() && f.sensor(i).v_G.allFinite() && f.sensor(i).q_GS.coeffs().allFinite());
      if (i != head) mean += f.sensor(i).p_G;
    }
    mean /= f.sensor_count() - 1;
    // Restarted at the others' mean (before this step's links; 5 cm: the links moved it by one correction since).
    EXPECT_LT((f.sensor(head).p_G - mean).norm(), 0.05);
    EXPECT_TRUE(f.filter().state().covariance().allFinite());
    for (int k = 0; k < 120; ++k) f.step(samples, {});
    EXPECT_EQ(f.counters().non_finite_recoveries, 1u);  // once, not again
    EXPECT_TRUE(f.filter().state().covariance().allFinite());
  }
}

// Both heels planted, both for `seconds`, the whole body starting with a common velocity error v0 (the samples say
// it stands still): returns the filter after the run.
std::unique_ptr<BodyFilter> planted_run(const BodyLayout& layout, const TrackerStart& start, BodyFilterParams p,
                                        const std::vector<Vector3d>& v0, double seconds) {
  const model::SkeletonModel& m = layout.model();
  p.use_magnetometer = false;
  auto f = std::make_unique<BodyFilter>(layout, p, 60.0);
  f->initialise(start.q_GS, start.p_G, std::nullopt, {}, v0);
  std::vector<ContactConstraint> contacts;
  for (const char* heel : {"RightHeel", "LeftHeel"}) {
    const model::LandmarkIndex l = *m.find_landmark(heel);
    int sensor = -1;
    Vector3d l_S;
    if (!landmark_lever_arm(layout, l, sensor, l_S)) return nullptr;
    contacts.push_back({l, true, f->sensor(sensor).p_G + f->sensor(sensor).q_GS * l_S, false});
  }
  const std::vector<FrameSample> samples = still_samples(start);
  for (int k = 0; k < static_cast<int>(seconds * 60.0); ++k) f->step(samples, contacts);
  return f;
}

// A common velocity error of the whole body (0.5 m/s west, the looped walk's standing phases: every sensor moving
// together while both feet are planted) is what the per-sensor covariance cannot see: the links make every sensor
// claim 0.02 m/s. Without the guard the two heel contacts barely slow it (0.3 m/s or more left after 1 s); with it
// the contacts' common velocity is removed at once (one reset) and the pelvis is still within the contact noise.
TEST(BodyFilterGuard, CommonVelocityErrorIsRemovedAtTheContacts) {
  const model::SkeletonModel& m = test::human23();
  const TrackerStart start = test::standing_start(m);
  const BodyLayout layout(m, start.alignments);
  const std::vector<Vector3d> v0(start.q_GS.size(), Vector3d(0.0, 0.5, 0.0));
  const int pelvis = layout.sensor_on(*m.find_segment("Pelvis"));
  BodyFilterParams off;
  off.covariance = "per_sensor";  // the guard is the per-sensor covariance's patch (the dense one: the test below)
  off.correction_rate_hz = 60.0;  // as when this was measured
  off.body_velocity_reset_mps = 0.0;
  const auto without = planted_run(layout, start, off, v0, 1.0);
  ASSERT_TRUE(without);
  EXPECT_GT(without->sensor(pelvis).v_G.norm(), 0.3);
  EXPECT_EQ(without->counters().body_velocity_resets, 0u);
  BodyFilterParams on = off;
  on.body_velocity_reset_mps = 0.1;  // the guard is off by default (docs/body_engine.md)
  const auto with = planted_run(layout, start, on, v0, 1.0);
  ASSERT_TRUE(with);
  EXPECT_GE(with->counters().body_velocity_resets, 1u);
  EXPECT_LE(with->counters().body_velocity_resets, 3u);  // removed, not chattering
  // The reset removes the contacts' mean velocity, which the contact updates have already pulled towards zero on
  // the feet' own sensors (the rest of the body keeps more): not all of it, but 0.05 m/s more than the links alone.
  EXPECT_LT(with->sensor(pelvis).v_G.norm(), without->sensor(pelvis).v_G.norm() - 0.05);
  // At rest with exact samples: no reset at all.
  const auto still = planted_run(layout, start, on, std::vector<Vector3d>(v0.size(), Vector3d::Zero()), 1.0);
  ASSERT_TRUE(still);
  EXPECT_EQ(still->counters().body_velocity_resets, 0u);
}

// The dense covariance sees the common velocity error that the per-sensor one cannot: the links correlate every
// sensor's position and velocity, so the two heels' zero velocity corrects the whole body, without the guard. With an
// honest prior for the 0.5 m/s error (init_velocity_sigma 0.5), after 2 s the per-sensor filter leaves 0.24 m/s on
// the pelvis, the dense one 0.11 (pelvis) and 0.15 (head, 1.5 m from the contacts) when this was written. The
// default dense path (single-sensor updates local, small resets skipped) against the full dense reference: the
// same correction to 0.01 m/s (the gain is the same; the local updates leave the covariance larger).
TEST(BodyFilterGuard, DenseCovarianceCorrectsTheCommonVelocityAtTheContacts) {
  const model::SkeletonModel& m = test::human23();
  const TrackerStart start = test::standing_start(m);
  const BodyLayout layout(m, start.alignments);
  const std::vector<Vector3d> v0(start.q_GS.size(), Vector3d(0.0, 0.5, 0.0));
  const int pelvis = layout.sensor_on(*m.find_segment("Pelvis"));
  const int head = layout.sensor_on(*m.find_segment("Head"));
  BodyFilterParams ps;
  ps.covariance = "per_sensor";
  ps.init_velocity_sigma = 0.5;
  const auto per_sensor = planted_run(layout, start, ps, v0, 2.0);
  BodyFilterParams dense = ps;
  dense.covariance = "dense";
  const auto fast = planted_run(layout, start, dense, v0, 2.0);
  BodyFilterParams full = dense;
  full.dense_local_updates = false;
  full.dense_reset_min_angle = 0.0;
  const auto reference = planted_run(layout, start, full, v0, 2.0);
  ASSERT_TRUE(per_sensor && fast && reference);
  EXPECT_EQ(fast->counters().body_velocity_resets, 0u);  // no guard involved
  // Margins of ~20 % over the figures above; a dense filter that lost its cross-covariance would sit at 0.24.
  EXPECT_GT(per_sensor->sensor(pelvis).v_G.norm(), 0.2);
  for (const BodyFilter* f : {fast.get(), reference.get()}) {
    EXPECT_LT(f->sensor(pelvis).v_G.norm(), 0.14);
    EXPECT_LT(f->sensor(head).v_G.norm(), 0.19);
  }
  for (const int i : {pelvis, head}) {
    EXPECT_LT((fast->sensor(i).v_G - reference->sensor(i).v_G).norm(), 0.03);
    EXPECT_LT((fast->sensor(i).p_G - reference->sensor(i).p_G).norm(), 0.05);
  }
  EXPECT_EQ(fast->filter().covariance_repairs(), 0u);
}

// Contacts that disagree (one heel's sensor moving one way, the other's the other way) are no common error: no reset.
TEST(BodyFilterGuard, DisagreeingContactsAreNoCommonError) {
  const model::SkeletonModel& m = test::human23();
  const TrackerStart start = test::standing_start(m);
  const BodyLayout layout(m, start.alignments);
  std::vector<Vector3d> v0(start.q_GS.size(), Vector3d::Zero());
  v0[static_cast<std::size_t>(layout.sensor_on(*m.find_segment("RightFoot")))] = Vector3d(0.6, 0.0, 0.0);
  v0[static_cast<std::size_t>(layout.sensor_on(*m.find_segment("LeftFoot")))] = Vector3d(-0.6, 0.0, 0.0);
  BodyFilterParams on;
  on.body_velocity_reset_mps = 0.1;
  const auto f = planted_run(layout, start, on, v0, 0.5);
  ASSERT_TRUE(f);
  EXPECT_EQ(f->counters().body_velocity_resets, 0u);
}

// The runaway guard: a sensor 100 m/s fast and one 50 m away from the body are restarted from the body (the median
// position and velocity) within the step, counted; a whole body at 40 m/s is stopped (velocity reset to zero).
TEST(BodyFilterGuard, RunawaySensorsAndBodyAreRestarted) {
  const model::SkeletonModel& m = test::human23();
  const TrackerStart start = test::standing_start(m);
  const BodyLayout layout(m, start.alignments);
  BodyFilterParams p;
  p.use_magnetometer = false;
  BodyFilter f(layout, p, 60.0);
  f.initialise(start.q_GS, start.p_G);
  const std::vector<FrameSample> samples = still_samples(start);
  for (int k = 0; k < 30; ++k) f.step(samples, {});
  EXPECT_EQ(f.counters().divergence_resets, 0u);
  const int head = layout.sensor_on(*m.find_segment("Head"));
  const int hand = layout.sensor_on(*m.find_segment("RightHand"));
  eskf::State& s = f.mutable_filter().state();
  s.vec(f.blocks(head).v) = Vector3d(100.0, 0.0, 0.0);
  s.vec(f.blocks(hand).p) += Vector3d(0.0, 50.0, 0.0);
  f.step(samples, {});
  EXPECT_EQ(f.counters().divergence_resets, 2u);
  const int pelvis = layout.sensor_on(*m.find_segment("Pelvis"));
  for (const int i : {head, hand}) {
    EXPECT_LT(f.sensor(i).v_G.norm(), 1.0) << i;
    EXPECT_LT((f.sensor(i).p_G - f.sensor(pelvis).p_G).norm(), 1.5) << i;  // within a body of the pelvis
  }
  for (int i = 0; i < f.sensor_count(); ++i) s.vec(f.blocks(i).v) = Vector3d(40.0, 0.0, 0.0);
  f.step(samples, {});
  EXPECT_EQ(f.counters().body_speed_resets, 1u);
  for (int i = 0; i < f.sensor_count(); ++i) EXPECT_LT(f.sensor(i).v_G.norm(), 1.0) << i;
  for (int k = 0; k < 60; ++k) f.step(samples, {});
  EXPECT_EQ(f.counters().body_speed_resets, 1u);  // once, not again
  EXPECT_EQ(f.counters().divergence_resets, 2u);
  EXPECT_TRUE(f.filter().state().covariance().allFinite());
}

TEST(BodyAidingHost, MountResolution) {
  const model::SkeletonModel& m = test::human23();
  const RandomBody body(m, 3);
  BodyMount mount;
  std::string error;
  EXPECT_FALSE(resolve_body_mount(body.layout, {"Haed", "", Vector3d::Zero()}, mount, error));
  EXPECT_NE(error.find("did you mean 'Head'"), std::string::npos) << error;
  EXPECT_FALSE(resolve_body_mount(body.layout, {"Pelvis", "HeadTop", Vector3d::Zero()}, mount, error));
  EXPECT_NE(error.find("is on segment 'Head'"), std::string::npos) << error;
  // The toe rides on the foot's sensor; the point is the toe's origin plus the lever arm, in the foot's frame.
  ASSERT_TRUE(resolve_body_mount(body.layout, {"RightToe", "", Vector3d::Zero()}, mount, error)) << error;
  const int foot = body.layout.sensor_on(*m.find_segment("RightFoot"));
  EXPECT_EQ(mount.sensor, foot);
  const SensorAlignment& a = body.layout.sensor(foot);
  const Vector3d toe_in_foot = m.segment(*m.find_segment("RightToe")).joint_offset_parent;
  EXPECT_LT((a.q_BS * mount.l_S + a.r_B - toe_in_foot).norm(), 1e-12);
}

// Runs a standing body with GNSS fixes of the head top, `offset` away from the body's point (so that each fix
// moves the state), at 10 Hz, 60 Hz frames, for `seconds`, the fixes delivered latency_s after their validity.
struct GnssRun {
  std::vector<SensorEstimate> sensors;
  TrackerAidingCounters counters;
  std::uint64_t accepted = 0;
};

GnssRun run_standing_with_gnss(double latency_s, double seconds, const Vector3d& offset) {
  const model::SkeletonModel& m = test::human23();
  const TrackerStart start = test::standing_start(m);
  aiding::Registry registry = aiding::Registry::with_builtins();
  aiding::AidingSet set(registry);
  const std::string yaml = "- type: gnss\n  segment: Head\n  landmark: HeadTop\n  latency_s: " +
                           std::to_string(latency_s) + "\n  accuracy: config\n  sigma_h_m: 0.3\n  sigma_v_m: 0.5\n";
  set.load(YAML::Load(yaml), "test.yaml");
  aiding::StreamDescription d;
  d.name = "gnss";
  d.type = "gnss";
  d.channel_names = {"latitude", "longitude", "height"};
  d.channel_units = {"rad", "rad", "m"};
  set.bind(0, d);
  set.frame().set_origin(46.0, 7.0, 1000.0);
  const double rate = 60.0;
  BodyTracker tracker(m, start, TrackerOptions{}, rate);
  tracker.set_aiding(&set);
  // The head top in the standing pose.
  BodyMount mount;
  std::string error;
  EXPECT_TRUE(resolve_body_mount(tracker.layout(), {"Head", "HeadTop", Vector3d::Zero()}, mount, error));
  const Vector3d head_G = start.p_G[static_cast<std::size_t>(mount.sensor)] +
                          start.q_GS[static_cast<std::size_t>(mount.sensor)] * mount.l_S;
  std::vector<FrameSample> samples(start.alignments.size());
  for (std::size_t i = 0; i < samples.size(); ++i) {
    samples[i].valid = true;
    samples[i].w_S.setZero();
    samples[i].f_S = start.q_GS[i].conjugate() * Vector3d(0.0, 0.0, 9.81);
  }
  struct Fix {
    Timestamp tv;
    std::vector<double> v;
  };
  std::vector<Fix> fixes;
  for (double tf = 0.213; tf < seconds; tf += 0.1) {  // validity between frames
    const Eigen::Vector3d lla = set.frame().to_lla_deg(head_G + offset);
    fixes.push_back({Timestamp::from_seconds(tf), {lla.x() * kDeg, lla.y() * kDeg, lla.z()}});
  }
  std::size_t next = 0;
  const auto frames = static_cast<int>(seconds * rate);
  for (int k = 0; k < frames; ++k) {
    const Timestamp t = Timestamp::from_seconds(k / rate);
    while (next < fixes.size() && fixes[next].tv + duration_from_seconds(latency_s) <= t) {
      tracker.push_aiding(0, aiding::Sample{fixes[next].tv, fixes[next].v, 0});
      ++next;
    }
    tracker.step(t, samples);
  }
  GnssRun r;
  r.sensors = tracker.filter().sensors();
  r.counters = tracker.aiding_counters();
  for (const auto& rep : set.report())
    for (const auto& c : rep.channels) r.accepted += c.accepted;
  return r;
}

TEST(BodyTrackerAiding, DelayedFixGivesTheStateOfTheFixWithoutDelay) {
  const Vector3d offset(0.4, -0.3, 0.2);
  const GnssRun now = run_standing_with_gnss(0.0, 2.0, offset);
  const GnssRun late = run_standing_with_gnss(0.05, 2.0, offset);
  EXPECT_EQ(now.counters.delayed, 0u);
  EXPECT_GT(late.counters.delayed, 10u);  // every fix arrived after its frame
  EXPECT_EQ(late.counters.too_late, 0u);
  EXPECT_GT(late.counters.replayed_frames, late.counters.delayed);
  // The delayed run pushes its last fixes (valid in the last 50 ms) only after the end: compare up to the same set.
  // Both runs applied the fixes valid before 1.95 s (the last one, 1.913 s, arrives at 1.963 s < 2 s).
  ASSERT_EQ(now.sensors.size(), late.sensors.size());
  EXPECT_EQ(now.accepted, late.accepted);
  for (std::size_t i = 0; i < now.sensors.size(); ++i) {
    // Replay re-runs the same arithmetic in the same order: equal to rounding (1e-9 m, 1e-9 rad).
    EXPECT_LT((now.sensors[i].p_G - late.sensors[i].p_G).norm(), 1e-9) << i;
    EXPECT_LT((now.sensors[i].v_G - late.sensors[i].v_G).norm(), 1e-9) << i;
    EXPECT_LT(now.sensors[i].q_GS.angularDistance(late.sensors[i].q_GS), 1e-9) << i;
  }
  // And the fixes did move the body towards them. A standing body has its feet pinned at their touch-down points
  // (3 cm), so 0.3 m fixes move it slowly: 1.07 cm of the 0.54 m offset after 2 s (measured; 3.5 cm while the toe
  // contacts pinned the ball of the foot 7 cm ahead of where it stood, which pulled the feet off their own pins);
  // the guard is a third.
  const Vector3d moved = now.sensors[0].p_G - test::standing_start(test::human23()).p_G[0];
  EXPECT_GT(moved.dot(offset.normalized()), 0.0035);
}

// A standing body without contacts (the skier's settings: contacts off, the common translation) under GNSS fixes
// of the head top with 0.3 m white noise (seeded) at 10 Hz; with `glitch`, the fixes of 10-10.5 s are 10 m north.
// Returns the pelvis sensor's position per frame and the fixes accepted.
struct GlitchRun {
  std::vector<Vector3d> pelvis;
  std::uint64_t accepted = 0;
};
GlitchRun run_glitch(bool glitch) {
  const model::SkeletonModel& m = test::human23();
  const TrackerStart start = test::standing_start(m);
  aiding::Registry registry = aiding::Registry::with_builtins();
  aiding::AidingSet set(registry);
  set.load(YAML::Load("- type: gnss\n  segment: Head\n  landmark: HeadTop\n  accuracy: config\n"
                      "  sigma_h_m: 0.3\n  sigma_v_m: 0.5\n  jump_threshold_m: 3\n"),
           "test.yaml");
  aiding::StreamDescription d;
  d.name = "gnss";
  d.type = "gnss";
  d.channel_names = {"latitude", "longitude", "height"};
  d.channel_units = {"rad", "rad", "m"};
  set.bind(0, d);
  set.frame().set_origin(46.0, 7.0, 1000.0);
  TrackerOptions options;
  options.filter.body_acc_noise_density = 0.2;
  options.filter.init_body_position_sigma = 1.0;
  options.contacts.params.scenario = "none";
  const double rate = 60.0;
  BodyTracker tracker(m, start, options, rate);
  tracker.set_aiding(&set);
  BodyMount mount;
  std::string error;
  EXPECT_TRUE(resolve_body_mount(tracker.layout(), {"Head", "HeadTop", Vector3d::Zero()}, mount, error));
  const Vector3d head_G = start.p_G[static_cast<std::size_t>(mount.sensor)] +
                          start.q_GS[static_cast<std::size_t>(mount.sensor)] * mount.l_S;
  const std::vector<FrameSample> samples = still_samples(start);
  std::mt19937 rng(21);
  std::normal_distribution<double> n(0.0, 1.0);
  const int pelvis = tracker.layout().sensor_on(*m.find_segment("Pelvis"));
  GlitchRun r;
  int fix = 0;
  const auto fix_time = [](int i) { return (3.5 + 6.0 * i) / 60.0; };  // 10 Hz, valid between two frames
  for (int k = 0; k < static_cast<int>(20.0 * rate); ++k) {
    const double t = k / rate;
    for (double next_fix = fix_time(fix); next_fix <= t; next_fix = fix_time(++fix)) {
      Vector3d p = head_G + Vector3d(0.3 * n(rng), 0.3 * n(rng), 0.5 * n(rng));
      if (glitch && next_fix >= 10.0 && next_fix < 10.5) p.x() += 10.0;
      const Eigen::Vector3d lla = set.frame().to_lla_deg(p);
      const std::vector<double> v = {lla.x() * kDeg, lla.y() * kDeg, lla.z()};
      tracker.push_aiding(0, aiding::Sample{Timestamp::from_seconds(next_fix), v, 0});
    }
    tracker.step(Timestamp::from_seconds(t), samples);
    r.pelvis.push_back(tracker.filter().sensor(pelvis).p_G);
  }
  for (const auto& rep : set.report())
    for (const auto& c : rep.channels) r.accepted += c.accepted;
  return r;
}

// Issue 5's "10 m GNSS glitch rejected with no visible jump", on the body: the five glitched fixes are refused, the
// pelvis' error (against where the body stands) never exceeds the clean run's worst by more than 5 cm (the clean
// run wanders 0.4 m with the fixes' 0.3 m noise: without the 5 fixes the two runs differ by that noise), and it
// moves from one frame to the next around the glitch by no more than 1.5 x the clean run's largest step there (a
// fix's correction: with the skier's common acceleration noise a standing body follows each 0.3 m fix by up to
// 0.2 m; an accepted 10 m fix would move it by metres).
TEST(BodyTrackerAiding, TenMetreGlitchIsRejectedWithoutAJump) {
  const GlitchRun clean = run_glitch(false), glitched = run_glitch(true);
  ASSERT_EQ(clean.pelvis.size(), glitched.pelvis.size());
  EXPECT_EQ(clean.accepted, 200u);                   // 200 consistent fixes in 20 s
  EXPECT_EQ(glitched.accepted, 195u);                // the 5 glitched fixes refused
  const Vector3d p0 = clean.pelvis.front();          // the standing body's true place (the fixes are unbiased)
  double worst_clean = 0.0, worst_glitched = 0.0, step = 0.0, clean_step = 0.0;
  for (std::size_t k = 0; k < clean.pelvis.size(); ++k) {
    worst_clean = std::max(worst_clean, (clean.pelvis[k] - p0).norm());
    worst_glitched = std::max(worst_glitched, (glitched.pelvis[k] - p0).norm());
    if (k >= 594 && k < 780) {  // 9.9-13 s: the glitch and after; outside it both runs are the same
      step = std::max(step, (glitched.pelvis[k] - glitched.pelvis[k - 1]).norm());
      clean_step = std::max(clean_step, (clean.pelvis[k] - clean.pelvis[k - 1]).norm());
    }
  }
  EXPECT_LT(worst_glitched, worst_clean + 0.05);
  EXPECT_LT(step, 1.5 * clean_step);  // 0.21 vs 0.19 m when written; an accepted glitch: metres
}

TEST(BodyTrackerAiding, SampleOlderThanTheWindowIsCountedNotApplied) {
  const model::SkeletonModel& m = test::human23();
  const TrackerStart start = test::standing_start(m);
  aiding::Registry registry = aiding::Registry::with_builtins();
  aiding::AidingSet set(registry);
  set.load(YAML::Load("- type: gnss\n  latency_s: 0.05\n  accuracy: config\n"), "test.yaml");
  aiding::StreamDescription d;
  d.name = "gnss";
  d.type = "gnss";
  d.channel_names = {"latitude", "longitude", "height"};
  d.channel_units = {"rad", "rad", "m"};
  set.bind(0, d);
  set.frame().set_origin(46.0, 7.0, 1000.0);
  BodyTracker tracker(m, start, TrackerOptions{}, 60.0);
  tracker.set_aiding(&set);
  std::vector<FrameSample> samples(start.alignments.size());
  for (std::size_t i = 0; i < samples.size(); ++i) {
    samples[i].valid = true;
    samples[i].f_S = start.q_GS[i].conjugate() * Vector3d(0.0, 0.0, 9.81);
  }
  for (int k = 0; k < 60; ++k) tracker.step(Timestamp::from_seconds(k / 60.0), samples);
  const std::vector<double> v = {46.0 * kDeg, 7.0 * kDeg, 1001.0};
  tracker.push_aiding(0, aiding::Sample{Timestamp::from_seconds(0.2), v, 0});  // 0.78 s old: outside the window
  EXPECT_EQ(tracker.aiding_counters().too_late, 1u);
  EXPECT_EQ(set.report()[0].too_late, 1u);
  const std::vector<double> nan = {std::nan(""), 7.0 * kDeg, 1001.0};
  tracker.push_aiding(0, aiding::Sample{Timestamp::from_seconds(0.97), nan, 0});  // in the window: the module counts
  EXPECT_EQ(tracker.aiding_counters().delayed, 1u);
  for (const auto& s : tracker.filter().sensors()) EXPECT_TRUE(s.p_G.allFinite());
  EXPECT_THROW(tracker.step(Timestamp::from_seconds(0.5), samples), std::invalid_argument);  // backwards
}

// ---------------------------------------------------------------------------------------------------------------
// UWB per-reader streams and the anchor without GNSS
// ---------------------------------------------------------------------------------------------------------------

// A per-reader UWB stream as the simulator writes it (sim/aiding/uwb_synthesis.cpp): one `range` channel, the
// reader and its position in the device JSON.
aiding::AidingStream reader_stream(const std::string& reader, const Vector3d& p_G, std::vector<double> t_s,
                                   std::vector<double> ranges) {
  aiding::AidingStream s;
  s.info.name = "uwb_back_" + reader;
  s.info.type = "uwb_range";
  s.info.site = reader;
  s.info.channel_names = {"range"};
  s.info.channel_units = {"m"};
  s.info.device = {{"model", "test"},     {"mode", "range"},         {"reader", reader},
                   {"reader_p_G", {p_G.x(), p_G.y(), p_G.z()}},      {"tag", "back"},
                   {"tag_segment", "T8"}, {"tag_r_B", {-0.02, 0.0, 0.0}}};
  for (const double t : t_s) s.t.push_back(Timestamp::from_seconds(t));
  s.values = std::move(ranges);
  s.flags.assign(s.t.size(), 0u);
  return s;
}

TEST(AidingMerge, UwbReaderStreamsBecomeOneStreamPerTag) {
  std::vector<aiding::AidingStream> in;
  in.push_back(reader_stream("R1", Vector3d(1, 2, 3), {0.0, 0.05, 0.10}, {4.0, 4.1, 4.2}));
  in.push_back(reader_stream("R2", Vector3d(-1, 0, 3), {0.05, 0.15}, {5.0, 5.1}));  // a gap at 0 and 0.1
  aiding::AidingStream other = reader_stream("R9", Vector3d::Zero(), {0.0}, {1.0});
  other.info.device["reader"] = "";  // not a per-reader stream: ignored
  other.info.name = "something_else";
  in.push_back(other);
  EXPECT_TRUE(aiding::is_uwb_reader_stream(in[0].info));
  EXPECT_FALSE(aiding::is_uwb_reader_stream(other.info));
  EXPECT_EQ(aiding::uwb_merged_stream_name(in[0].info), "uwb_back");
  const std::vector<aiding::AidingStream> out = aiding::merge_uwb_reader_streams(in);
  ASSERT_EQ(out.size(), 1u);
  const aiding::AidingStream& m = out[0];
  EXPECT_EQ(m.info.name, "uwb_back");
  EXPECT_EQ(m.info.type, "uwb_range");
  EXPECT_EQ(m.info.site, "T8");
  EXPECT_EQ(m.info.channel_names, (std::vector<std::string>{"range_R1", "range_R2"}));
  EXPECT_EQ(m.info.channel_units, (std::vector<std::string>{"m", "m"}));
  ASSERT_EQ(m.size(), 4u);  // the union of the time stamps: 0, 0.05, 0.1, 0.15
  EXPECT_EQ(m.t[3], Timestamp::from_seconds(0.15));
  EXPECT_EQ(m.values[0], 4.0);
  EXPECT_TRUE(std::isnan(m.values[1]));  // R2 at 0: none
  EXPECT_EQ(m.values[2], 4.1);
  EXPECT_EQ(m.values[3], 5.0);
  EXPECT_TRUE(std::isnan(m.values[7]) == false && m.values[7] == 5.1);
  EXPECT_TRUE(std::isnan(m.values[6]));  // R1 at 0.15: none
  ASSERT_TRUE(m.info.device["readers"].is_array());
  EXPECT_EQ(m.info.device["readers"].size(), 2u);
  EXPECT_EQ(m.info.device["readers"][1]["name"], "R2");
  EXPECT_EQ(m.info.device["readers"][1]["p_G"][0], -1.0);
  EXPECT_EQ(m.info.device["tag_segment"], "T8");
}

// The mount point's position in G on the tracker's current state.
Vector3d mount_position(const BodyTracker& tracker, const aiding::MountSpec& spec) {
  BodyMount m;
  std::string error;
  EXPECT_TRUE(resolve_body_mount(tracker.layout(), spec, m, error)) << error;
  const BodyFilter& f = tracker.filter();
  return body_point(f.filter().state(), f.blocks(m.sensor), m, Vector3d::Zero(), Vector3d::Zero(), 0.0).p_G;
}

// The uwb_hall preset's 9 readers (a 20 x 20 m hall, 2.5 m up).
std::vector<std::pair<std::string, Vector3d>> hall_readers() {
  std::vector<std::pair<std::string, Vector3d>> r;
  int k = 1;
  for (const double x : {-10.0, 0.0, 10.0})
    for (const double y : {-10.0, 0.0, 10.0}) r.push_back({fmt::format("R{}", k++), Vector3d(x, y, 2.5)});
  return r;
}

class BodyAnchor : public test::TempDirTest {};

// Local position fixes (LPM / KTPI: p_G_x..z in G) at 25 Hz with 0.1 m noise around a helmet 12 m away from where the
// body starts: the anchor puts the mount at their mean. The anchor of a recording (RecordingAidingFeed::anchor, what
// `process` runs) and anchor_body on the same samples in memory (what `live` runs on what it has received) agree
// exactly: one function.
TEST_F(BodyAnchor, LocalPositionFixesPlaceTheMount) {
  const model::SkeletonModel& m = test::human23();
  const TrackerStart start = test::standing_start(m);
  const aiding::MountSpec spec{"Head", "HeadTop", Vector3d::Zero()};
  const Vector3d offset(12.0, -7.5, 0.3);  // where the subject really stands, relative to the start
  std::mt19937 rng(17);
  std::normal_distribution<double> n(0.0, 0.1);
  const double t0 = 3.0;
  std::vector<double> t_s, values;
  Vector3d truth = Vector3d::Zero();
  {
    BodyTracker probe(m, start, TrackerOptions{}, 60.0);
    truth = mount_position(probe, spec) + offset;
  }
  for (int k = 0; k < 125; ++k) {  // 25 Hz over 5 s
    const double t = 0.02 + 0.04 * k;
    t_s.push_back(t);
    const bool bad = std::abs(t - 2.02) < 1e-9;  // one non-finite fix in the window: skipped, not averaged
    for (int a = 0; a < 3; ++a) values.push_back(bad ? std::nan("") : truth[a] + n(rng));
  }
  // The recording: one position stream as the LPM synthesis writes it.
  io::RecordingHeader h;
  h.created = "2026-01-01T00:00:00Z";
  io::StreamInfo si;
  si.name = "lpm_helmet";
  si.type = "position";
  si.site = "Head";
  si.rate_hz = 25.0;
  si.channels = 3;
  si.channel_names = {"p_G_x", "p_G_y", "p_G_z"};
  si.channel_units = {"m", "m", "m"};
  si.device = {{"tag", "helmet"}, {"tag_segment", "Head"}};
  h.streams.push_back(si);
  {
    io::RecordingWriter w(path("lpm.ktr"), h);
    for (std::size_t k = 0; k < t_s.size(); ++k)
      w.write(io::StreamId{0}, Timestamp::from_seconds(t_s[k]), std::span<const double>(values.data() + 3 * k, 3));
    w.close();
  }
  const std::string yaml = "- {type: lpm, name: lpm, stream: lpm_helmet, segment: Head, landmark: HeadTop}\n";
  std::vector<Vector3d> shifts;
  for (const bool from_file : {true, false}) {
    SCOPED_TRACE(from_file ? "recording" : "in memory");
    aiding::Registry registry = aiding::Registry::with_builtins();
    aiding::AidingSet set(registry);
    set.load(YAML::Load(yaml), "test.yaml");
    std::optional<RecordingAidingFeed> feed;
    aiding::StreamDescription d;
    if (from_file) {
      feed.emplace(path("lpm.ktr"), set);
    } else {
      d = aiding::describe_stream(si);
      set.bind(0, d);
    }
    BodyTracker tracker(m, start, TrackerOptions{}, 60.0);
    tracker.set_aiding(&set);
    AnchorResult r;
    if (from_file) {
      r = feed->anchor(tracker, Timestamp::from_seconds(t0));
    } else {
      AnchorStream st;
      st.instance = 0;
      st.description = &d;
      for (std::size_t k = 0; k < t_s.size(); ++k)
        st.samples.push_back({Timestamp::from_seconds(t_s[k]), std::span<const double>(values.data() + 3 * k, 3), 0});
      r = anchor_body(tracker, set, std::span<const AnchorStream>(&st, 1), Timestamp::from_seconds(t0));
    }
    ASSERT_TRUE(r.anchored()) << r.text();
    EXPECT_EQ(r.source, AnchorSource::kLocalPosition);
    EXPECT_EQ(r.name, "lpm");
    EXPECT_EQ(r.samples, 49);  // fixes valid in [1, 3] s: 50, less the NaN one
    EXPECT_FALSE(r.after_t0);
    // The mean of 49 fixes with 0.1 m per axis: sigma 0.014 m per axis; 0.06 m is 4 sigma of the 3-D error.
    EXPECT_LT((mount_position(tracker, spec) - truth).norm(), 0.06) << r.text();
    EXPECT_LT((r.shift_G - offset).norm(), 0.06);
    shifts.push_back(r.shift_G);
  }
  EXPECT_EQ(shifts[0], shifts[1]);  // bit-identical: the same function on the same samples
}

// Per-reader UWB ranges in a recording (uwb_back_R1..R9, as simulated) feed one `uwb` instance on `uwb_back`:
// merged, bound (9 range channels), anchored by the multilateration of the still window, and applied afterwards.
// A reader with a 0.8 m NLOS bias (the body shadow) is dropped by the residual check; with 3 readers left there is
// no anchor, and the result says why.
struct UwbCase {
  std::vector<std::string> readers;  // which hall readers exist
  std::string biased;                // a reader with +0.8 m
};

TEST_F(BodyAnchor, UwbRangesFromPerReaderStreamsAreMergedAnchoredAndApplied) {
  const model::SkeletonModel& m = test::human23();
  const TrackerStart start = test::standing_start(m);
  const aiding::MountSpec spec{"T8", "T8", Vector3d(-0.02, 0.0, 0.0)};
  const Vector3d offset(4.3, -2.1, 0.05);
  Vector3d truth;
  {
    BodyTracker probe(m, start, TrackerOptions{}, 60.0);
    truth = mount_position(probe, spec) + offset;
  }
  const double t0 = 3.0;
  const std::vector<UwbCase> cases = {{{"R1", "R2", "R3", "R4", "R5", "R6", "R7", "R8", "R9"}, ""},
                                      {{"R1", "R2", "R3", "R4", "R5", "R6", "R7", "R8", "R9"}, "R5"},
                                      {{"R1", "R3", "R9"}, ""}};
  for (std::size_t ci = 0; ci < cases.size(); ++ci) {
    const UwbCase& c = cases[ci];
    SCOPED_TRACE(ci);
    std::mt19937 rng(23);
    std::normal_distribution<double> n(0.0, 0.1);
    io::RecordingHeader h;
    h.created = "2026-01-01T00:00:00Z";
    std::vector<aiding::AidingStream> per_reader;
    for (const auto& [name, p] : hall_readers()) {
      if (std::find(c.readers.begin(), c.readers.end(), name) == c.readers.end()) continue;
      std::vector<double> t_s, z;
      for (int k = 0; k < 100; ++k) {  // 20 Hz over 5 s
        const double t = 0.05 * k;
        t_s.push_back(t);
        z.push_back((p - truth).norm() + n(rng) + (name == c.biased ? 0.8 : 0.0));
      }
      per_reader.push_back(reader_stream(name, p, t_s, z));
      io::StreamInfo si;
      si.name = per_reader.back().info.name;
      si.type = "uwb_range";
      si.site = name;
      si.rate_hz = 20.0;
      si.channels = 1;
      si.channel_names = {"range"};
      si.channel_units = {"m"};
      si.device = per_reader.back().info.device;
      h.streams.push_back(si);
    }
    const std::string file = path("uwb" + std::to_string(ci) + ".ktr");
    {
      io::RecordingWriter w(file, h);
      for (std::size_t s = 0; s < per_reader.size(); ++s)
        for (std::size_t k = 0; k < per_reader[s].size(); ++k)
          w.write(io::StreamId{static_cast<std::uint16_t>(s)}, per_reader[s].t[k],
                  std::span<const double>(&per_reader[s].values[k], 1));
      w.close();
    }
    aiding::Registry registry = aiding::Registry::with_builtins();
    aiding::AidingSet set(registry);
    set.load(YAML::Load("- {type: uwb, name: uwb, stream: uwb_back, segment: T8, landmark: T8, "
                        "lever_arm: [-0.02, 0, 0], sigma_m: 0.1}\n"),
             "test.yaml");
    RecordingAidingFeed feed(file, set);
    EXPECT_EQ(feed.stream_count(), 1u);  // the merged stream
    EXPECT_EQ(feed.sample_count(), 100u);  // 100 epochs of 0.05 s
    ASSERT_TRUE(set.bound(0));
    TrackerOptions options;
    BodyTracker tracker(m, start, options, 60.0);
    tracker.set_aiding(&set);
    const AnchorResult r = feed.anchor(tracker, Timestamp::from_seconds(t0));
    if (c.readers.size() < 4) {
      EXPECT_FALSE(r.anchored());
      ASSERT_EQ(r.notes.size(), 1u) << r.text();
      EXPECT_NE(r.notes[0].find("3 readers with ranges in the still window, 4 needed"), std::string::npos) << r.text();
      ASSERT_FALSE(tracker.warnings().empty());  // reported, not silent
      EXPECT_NE(tracker.warnings().back().find("aiding anchor: none"), std::string::npos);
      continue;
    }
    ASSERT_TRUE(r.anchored()) << r.text();
    EXPECT_EQ(r.source, AnchorSource::kUwb);
    EXPECT_EQ(r.samples, 41);  // epochs valid in [1, 3] s
    EXPECT_EQ(r.readers, c.biased.empty() ? 9 : 8);
    EXPECT_EQ(r.readers_dropped, c.biased.empty() ? 0 : 1);
    if (!c.biased.empty()) {
      EXPECT_NE(r.text().find("dropped by the residual check: R5"), std::string::npos) << r.text();
    }
    // Per reader the mean of 41 ranges (sigma 0.016 m): horizontally ~0.01 m; vertically the planar readers 1.2 m
    // above the tag see height through dz / range (0.1-0.5), a few cm. 0.05 m horizontal, 0.15 m 3-D: > 3 sigma.
    const Vector3d e = mount_position(tracker, spec) - truth;
    EXPECT_LT(e.head<2>().norm(), 0.05) << r.text();
    EXPECT_LT(e.norm(), 0.15) << r.text();
    EXPECT_LT(r.residual_rms_m, 0.05);  // the means' noise; the biased reader (0.8 m) is out
    // The ranges are then applied by the module after its own (consistent) initial fix.
    std::vector<FrameSample> samples = still_samples(start);
    for (int k = 0; k <= 120; ++k) {
      const Timestamp t = Timestamp::from_seconds(t0 + k / 60.0);
      feed.push_until(t, tracker);
      tracker.step(t, samples);
    }
    std::uint64_t accepted = 0, init = 0;
    for (const auto& rep : set.report())
      for (const auto& ch : rep.channels) (ch.name == "uwb.init" ? init : accepted) += ch.accepted;
    EXPECT_EQ(init, 1u);
    // 40 epochs of 9 (8 good + the biased, down-weighted) ranges after t0: most accepted.
    EXPECT_GT(accepted, 200u);
    // Still where the ranges put it (a still body: the fit's error, 0.05 m horizontal with margin).
    EXPECT_LT((mount_position(tracker, spec) - truth).head<2>().norm(), 0.08);
  }
}

// ---------------------------------------------------------------------------------------------------------------
// Per-lap speed (tests/engine/body/lap_speed.h)
// ---------------------------------------------------------------------------------------------------------------

// A pelvis at rest for 2 s, then two laps of a 40 m x 20 m-radius stadium (2 x 40 + 2 pi 20 = 205.7 m) at 10 m/s
// ccw, then at rest: the truth. The estimate's velocity is 2 % fast and its CoM 1 % slow. 100 Hz.
io::BodyKinematics stadium(double v_scale, double com_scale) {
  io::BodyKinematics b;
  b.segment_names = {"Pelvis", "L5"};
  const double L = 40.0, R = 20.0, v = 10.0, lap = 2.0 * L + 2.0 * std::numbers::pi * R, rate = 100.0;
  const double t_rest = 2.0, t_move = 2.0 * lap / v;
  const int frames = static_cast<int>((t_rest + t_move + 2.0) * rate);
  b.resize(frames, true);
  // Position along the stadium at arc length s: first straight along +x from (0, 0), then a ccw bend, ...
  const auto at = [&](double s, Eigen::Vector2d& p, Eigen::Vector2d& dir) {
    s = std::fmod(s, lap);
    if (s < L) {
      p = {s, 0.0}, dir = {1.0, 0.0};
    } else if (s < L + std::numbers::pi * R) {
      const double a = (s - L) / R;
      p = {L + R * std::sin(a), R - R * std::cos(a)}, dir = {std::cos(a), std::sin(a)};
    } else if (s < 2.0 * L + std::numbers::pi * R) {
      p = {L - (s - L - std::numbers::pi * R), 2.0 * R}, dir = {-1.0, 0.0};
    } else {
      const double a = (s - 2.0 * L - std::numbers::pi * R) / R;
      p = {-R * std::sin(a), R + R * std::cos(a)}, dir = {-std::cos(a), -std::sin(a)};
    }
  };
  for (int k = 0; k < frames; ++k) {
    const double t = k / rate;
    b.t[static_cast<std::size_t>(k)] = Timestamp::from_seconds(t);
    const double tm = std::clamp(t - t_rest, 0.0, t_move);
    const bool moving = t > t_rest && t < t_rest + t_move;
    Eigen::Vector2d p, dir;
    at(tm * v, p, dir);
    if (tm >= t_move) at(2.0 * lap - 1e-9, p, dir);
    for (int sgm = 0; sgm < 2; ++sgm) {
      b.p_G[b.index(k, sgm)] = Vector3d(p.x(), p.y(), 1.0);
      b.v_G[b.index(k, sgm)] = moving ? Vector3d(v_scale * v * dir.x(), v_scale * v * dir.y(), 0.0) : Vector3d::Zero();
      b.q_GB[b.index(k, sgm)] = Quaterniond::Identity();
    }
    b.com_p_G[static_cast<std::size_t>(k)] = b.p_G[b.index(k, 0)];
    b.com_v_G[static_cast<std::size_t>(k)] = (com_scale / v_scale) * b.v_G[b.index(k, 0)];  // com_scale x truth
  }
  return b;
}

TEST(LapSpeed, LapsFromTheTruthPathAndTheSpeedErrorPerLap) {
  const io::BodyKinematics truth = stadium(1.0, 1.0), est = stadium(1.02, 0.99);
  const std::vector<eval::LapSpeed> laps = eval::lap_speeds(truth, est);
  ASSERT_EQ(laps.size(), 2u);
  const double lap_s = (80.0 + 40.0 * std::numbers::pi) / 10.0;  // 20.57 s
  for (int i = 0; i < 2; ++i) {
    const eval::LapSpeed& l = laps[static_cast<std::size_t>(i)];
    SCOPED_TRACE(i);
    EXPECT_EQ(l.lap, i + 1);
    EXPECT_FALSE(l.partial);
    // Motion starts at the first frame above 0.5 m/s (2.01 s); the first lap ends at the crossing of the start line,
    // interpolated (0.01 s after the lap, at the line 0.1 m on); the second ends where the body stops, on the line's
    // near side (the last frame above 0.5 m/s): within 0.011 s, a frame and the interpolation.
    EXPECT_NEAR(l.t_start_s, 2.0 + i * lap_s, 0.011);
    EXPECT_NEAR(l.t_end_s, 2.0 + (i + 1) * lap_s, 0.011);
    EXPECT_NEAR(l.truth_pelvis_mps, 10.0, 1e-9);  // constant speed: exact
    EXPECT_NEAR(l.pelvis_error(), 0.02, 1e-9);
    EXPECT_NEAR(l.com_error(), -0.01, 1e-9);
    EXPECT_NEAR(l.frames, lap_s * 100.0, 2.0);
  }
  // A lap cut short (the truth ends mid-lap): the rest is a partial lap, not silently dropped.
  io::BodyKinematics cut = truth;
  const int keep = static_cast<int>((2.0 + 1.5 * lap_s) * 100.0);
  cut.t.resize(static_cast<std::size_t>(keep));
  cut.p_G.resize(static_cast<std::size_t>(keep) * 2);
  cut.v_G.resize(static_cast<std::size_t>(keep) * 2);
  const std::vector<eval::LapWindow> w = eval::truth_laps(cut);
  ASSERT_EQ(w.size(), 2u);
  EXPECT_FALSE(w[0].partial);
  EXPECT_TRUE(w[1].partial);
}

// The per-lap report of a real result (an evaluation, not a test; docs/aiding_scenarios.md, "Skater"):
//   KT_LAPS_TRUTH=skate_truth.ktr KT_LAPS_EST=out/results.ktr body_aiding_test --gtest_filter=LapSpeedTools.*
TEST(LapSpeedTools, ReportFromFiles) {
  const char* truth_path = std::getenv("KT_LAPS_TRUTH");
  const char* est_path = std::getenv("KT_LAPS_EST");
  if (truth_path == nullptr || est_path == nullptr) GTEST_SKIP() << "set KT_LAPS_TRUTH and KT_LAPS_EST";
  const io::BodyKinematics truth = io::read_body_kinematics(truth_path);
  const io::BodyKinematics est = io::read_body_kinematics(est_path);
  const std::vector<eval::LapSpeed> laps = eval::lap_speeds(truth, est);
  EXPECT_FALSE(laps.empty());
  std::printf("lap | from..to (s) | frames | pelvis truth / est (m/s) | error | CoM truth / est (m/s) | error\n");
  for (const eval::LapSpeed& l : laps)
    std::printf("%d%s | %.2f..%.2f | %d | %.3f / %.3f | %+.2f %% | %.3f / %.3f | %+.2f %%\n", l.lap,
                l.partial ? " (partial)" : "", l.t_start_s, l.t_end_s, l.frames, l.truth_pelvis_mps, l.est_pelvis_mps,
                100.0 * l.pelvis_error(), l.truth_com_mps, l.est_com_mps, 100.0 * l.com_error());
}

}  // namespace
}  // namespace kt::body
