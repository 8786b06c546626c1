// The body's common heading (BodyFilterParams::body_heading_rw, body_filter.h) and the re-acquisition after a long
// gated stretch of absolute aiding (aiding_reacquire_s): the heading's Jacobians by finite differences (an aiding
// point's position, velocity and orientation through body_aiding_host.h; the filter's own contact and magnetometer
// measurements through BodyFilter::add_common_heading), a rigid body on a curved track with a 10 deg common heading
// error recovering it from position fixes, and a body whose fixes jump away being re-acquired after the stretch.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "engine/body/body_aiding_host.h"
#include "engine/body/body_filter.h"
#include "engine/body/body_measurements.h"
#include "engine/math/so3.h"
#include "tests/testing/human23.h"
#include "tests/testing/jacobian_checker.h"

namespace kt::body {
namespace {

using Eigen::Matrix3d;
using Eigen::Quaterniond;
using Eigen::Vector3d;

constexpr double kDeg = std::numbers::pi / 180.0;

BodyLayout full_body(const model::SkeletonModel& m) {
  return BodyLayout(m, nominal_alignments(m, test::sensor_set_sites(m, "full_body")));
}

// A filter with a random state on the full-body layout (orientations, positions, velocities, biases).
void randomise(BodyFilter& f, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  std::vector<Quaterniond> q;
  std::vector<Vector3d> p;
  for (int i = 0; i < f.sensor_count(); ++i) {
    q.push_back(math::exp_quat(Vector3d(n(rng), n(rng), n(rng))));
    p.push_back(Vector3d(n(rng), n(rng), n(rng)));
  }
  f.initialise(q, p);
  eskf::State& s = f.mutable_filter().state();
  for (int i = 0; i < f.sensor_count(); ++i) {
    s.vec(f.blocks(i).v) = Vector3d(n(rng), n(rng), n(rng));
    s.vec(f.blocks(i).bg) = 0.1 * Vector3d(n(rng), n(rng), n(rng));
  }
  f.refresh();  // the pivot: the mean of these positions
}

eskf::Measurement<3> as_measurement(const Vector3d& h, const aiding::HostJacobian& J) {
  eskf::Measurement<3> m;
  m.residual = -h;
  aiding::add_host_jacobian<3>(m, Matrix3d::Identity(), J);
  return m;
}

// The state with the common heading's nominal turned into sensor i (what fold_common does to every sensor): the
// finite-difference side of the filter's own measurements, which read the sensor blocks only.
eskf::State turned(const eskf::State& s, const SensorBlocks& b, const CommonHeading& h) {
  eskf::State out = s;
  const Vector3d th = s.vec(h.theta);
  const Quaterniond R = math::exp_quat(th);
  out.set_quat(b.q, (R * s.quat(b.q)).normalized());
  out.vec(b.p) = h.pivot_G + R * (Vector3d(s.vec(b.p)) - h.pivot_G);
  out.vec(b.v) = R * Vector3d(s.vec(b.v));
  return out;
}

// Tolerances: 1e-7 as BodyAidingHost.PointJacobiansByFiniteDifferences (central differences ~1e-10 on O(1) inputs;
// a missing block or a wrong sign errs by O(1)); 1e-6 for the orientation (the Log's J_r^-1, O(eps^2)).
TEST(BodyFilterHeading, AidingPointJacobiansByFiniteDifferences) {
  const model::SkeletonModel& m = test::human23();
  const BodyLayout layout = full_body(m);
  BodyFilterParams params;
  params.body_heading_rw = 0.01;
  params.body_acc_noise_density = 0.1;  // required with the heading (validate)
  BodyFilter f(layout, params, 60.0);
  randomise(f, 5);
  ASSERT_TRUE(f.common_heading().has_value());
  ASSERT_TRUE(f.common_blocks().has_value());
  const CommonHeading h = *f.common_heading();
  const CommonBlocks c = *f.common_blocks();
  eskf::State& s0 = f.mutable_filter().state();
  s0.vec(c.p) = Vector3d(0.3, -0.2, 0.1);  // a common offset not folded yet
  s0.vec(c.v) = Vector3d(-0.5, 0.4, 0.2);
  const int head = layout.sensor_on(*m.find_segment("Head"));
  // The head top with a lever arm, and the head sensor's own point (l_S = 0: its b_g term, which the four-term
  // HostJacobian leaves out with both common states (body_aiding_host.h), is zero, so J_v is exact there).
  const std::vector<aiding::MountSpec> specs = {{"Head", "HeadTop", Vector3d(0.0, 0.03, 0.0)},
                                                {"Head", "", layout.sensor(head).r_B}};
  for (const aiding::MountSpec& spec : specs) {
    SCOPED_TRACE(spec.landmark.empty() ? "sensor point" : spec.landmark);
    BodyMount mount;
    std::string error;
    ASSERT_TRUE(resolve_body_mount(layout, spec, mount, error)) << error;
    const SensorBlocks& b = f.blocks(mount.sensor);
    const Vector3d w_meas(0.8, -1.3, 2.1), a_G(1.0, 2.0, -3.0);
    const auto point = [&](const eskf::State& s) { return body_point(s, b, &c, &h, mount, w_meas, a_G, 0.0); };
    EXPECT_TRUE(test::expect_measurement_jacobian(
        s0, [&](const eskf::State& s) { return as_measurement(point(s).p_G, point(s).J_p); }, 1e-7));
    if (mount.l_S.norm() < 1e-12) {
      EXPECT_TRUE(test::expect_measurement_jacobian(
          s0, [&](const eskf::State& s) { return as_measurement(point(s).v_G, point(s).J_v); }, 1e-7));
    }
    const Quaterniond q_ref = point(s0).q_GB;
    EXPECT_TRUE(test::expect_measurement_jacobian(
        s0,
        [&](const eskf::State& s) {
          return as_measurement(math::log_quat(q_ref.conjugate() * point(s).q_GB), point(s).J_theta);
        },
        1e-6));
    // The heading's z column is the small-rotation formula: a turn dpsi about z through c moves the point by
    // dpsi e_z x (p - c) (checked above by differences; here against the closed form, to rounding).
    const aiding::PointState ps = point(s0);
    Vector3d col = Vector3d::Constant(1e9);
    for (int k = 0; k < ps.J_p.size; ++k)
      if (ps.J_p.terms[static_cast<std::size_t>(k)].block.err_offset == h.theta.err_offset)
        col = ps.J_p.terms[static_cast<std::size_t>(k)].J.col(2);
    const Vector3d p_sensor_part = ps.p_G - Vector3d(s0.vec(c.p));
    EXPECT_LT((col - Vector3d::UnitZ().cross(p_sensor_part - h.pivot_G)).norm(), 1e-12);
  }
}

// Re-pivoting (the pivot follows the body at every refresh) moves the heading's cross-track effect into the common
// translation: the position uncertainty of a point far from the old pivot is unchanged by the move.
TEST(BodyFilterHeading, RepivotKeepsThePointUncertainty) {
  const model::SkeletonModel& m = test::human23();
  const BodyLayout layout = full_body(m);
  BodyFilterParams params;
  params.body_heading_rw = 0.01;
  params.body_acc_noise_density = 0.1;
  params.init_body_heading_sigma = 0.1;
  BodyFilter f(layout, params, 60.0);
  randomise(f, 2);
  const CommonHeading h0 = *f.common_heading();
  const CommonBlocks c = *f.common_blocks();
  BodyMount mount;
  std::string error;
  ASSERT_TRUE(resolve_body_mount(layout, {"Head", "HeadTop", Vector3d::Zero()}, mount, error)) << error;
  const SensorBlocks& b = f.blocks(mount.sensor);
  const auto point_var = [&](const BodyFilter& g) {
    const aiding::PointState ps = body_point(g.filter().state(), b, &c, &*g.common_heading(), mount, Vector3d::Zero(),
                                             Vector3d::Zero(), 0.0);
    eskf::Measurement<3> meas = as_measurement(ps.p_G, ps.J_p);
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(3, g.filter().state().error_dim());
    for (int k = 0; k < meas.block_count(); ++k)
      H.middleCols(meas.column(k).err_offset, meas.column(k).dim) += meas.H().middleCols(meas.column(k).col,
                                                                                          meas.column(k).dim);
    return Eigen::Matrix3d(H * g.filter().state().covariance() * H.transpose());
  };
  // The body travelled 50 m (every sensor's nominal moved; a heading error now means a cross-track error of
  // dtheta x 50 m about the old pivot): the refresh re-pivots onto the body.
  eskf::State& s = f.mutable_filter().state();
  for (int i = 0; i < f.sensor_count(); ++i) s.vec(f.blocks(i).p) += Vector3d(50.0, 0.0, 0.0);
  s.vec(c.p) = Vector3d::Zero();
  const Matrix3d before = point_var(f);
  f.refresh();
  EXPECT_LT((f.common_heading()->pivot_G - h0.pivot_G - Vector3d(50.0, 0.0, 0.0)).norm(), 1e-9);
  // The point's covariance is the same function of the same errors (1e-9 relative: rounding of a 3 x 3 product).
  EXPECT_LT((point_var(f) - before).norm(), 1e-9 * before.norm());
}

TEST(BodyFilterHeading, FilterMeasurementJacobiansByFiniteDifferences) {
  const model::SkeletonModel& m = test::human23();
  const BodyLayout layout = full_body(m);
  BodyFilterParams params;
  params.body_heading_rw = 0.01;
  params.body_acc_noise_density = 0.1;
  BodyFilter f(layout, params, 60.0);
  randomise(f, 9);
  const CommonHeading h = *f.common_heading();
  const eskf::State& s0 = f.filter().state();
  const int foot = layout.sensor_on(*m.find_segment("RightFoot"));
  const SensorBlocks& b = f.blocks(foot);
  const Vector3d l_S(0.05, -0.08, 0.02), gyro(0.4, -0.7, 1.1), m_S(0.3, -0.1, 0.9);
  const auto check = [&](auto build) {
    return test::expect_measurement_jacobian(
        s0,
        [&](const eskf::State& s) {
          auto meas = build(turned(s, b, h));
          f.add_common_heading(meas, b);  // at s0: the analytic side (the checker reads the Jacobian there only)
          return meas;
        },
        1e-7);
  };
  EXPECT_TRUE(check([&](const eskf::State& s) {
    return contact_position_measurement(s, b, l_S, Vector3d(0.1, 0.2, 0.0), 0.03, 0.005);
  }));
  EXPECT_TRUE(check([&](const eskf::State& s) { return contact_velocity_measurement(s, b, gyro, l_S, 0.1); }));
  // The magnetometer heading: its own q Jacobian is the heading component only (body_measurements.h), so only the
  // heading's z column is checked, by a central difference of the residual in the yaw of the whole body.
  {
    eskf::Measurement<1> hm = heading_measurement(s0, b, m_S, 0.2, 0.05);
    f.add_common_heading(hm, b);
    double analytic = 0.0;
    for (int k = 0; k < hm.block_count(); ++k)
      if (hm.column(k).err_offset == h.theta.err_offset) analytic = hm.H()(0, hm.column(k).col + 2);
    const double eps = 1e-6;
    const auto residual = [&](double dz) {
      eskf::State s = s0;
      s.vec(h.theta).z() = dz;
      return heading_measurement(turned(s, b, h), b, m_S, 0.2, 0.05).residual(0);
    };
    const double numeric = -(residual(eps) - residual(-eps)) / (2.0 * eps);
    EXPECT_NEAR(analytic, numeric, 1e-7);
    EXPECT_NEAR(analytic, 1.0, 1e-9);  // a turn of the whole body by dpsi turns every heading by dpsi
  }
}

// A rigid body circling (radius r, speed u, facing the direction of travel): every sensor turns at w = u / r about
// G's z, its point accelerates by -w^2 (p - centre) horizontally. Returns the samples at time t and the truth of sensor i.
struct Circle {
  Vector3d centre;
  double w;
  std::vector<Quaterniond> q0;
  std::vector<Vector3d> p0;
  Quaterniond turn(double t) const { return Quaterniond(Eigen::AngleAxisd(w * t, Vector3d::UnitZ())); }
  Vector3d p(int i, double t) const { return centre + turn(t) * (p0[static_cast<std::size_t>(i)] - centre); }
  Vector3d v(int i, double t) const { return Vector3d(0.0, 0.0, w).cross(p(i, t) - centre); }
  Quaterniond q(int i, double t) const { return turn(t) * q0[static_cast<std::size_t>(i)]; }
  std::vector<FrameSample> samples(double t) const {
    std::vector<FrameSample> out(q0.size());
    for (std::size_t i = 0; i < out.size(); ++i) {
      const int k = static_cast<int>(i);
      Vector3d a_G = -w * w * (p(k, t) - centre);
      a_G.z() = 0.0;  // centripetal: towards the vertical axis through the centre
      out[i].valid = true;
      out[i].w_S = q(k, t).conjugate() * Vector3d(0.0, 0.0, w);
      out[i].f_S = q(k, t).conjugate() * (a_G + Vector3d(0.0, 0.0, 9.81));
    }
    return out;
  }
};

double yaw_error_deg(const Quaterniond& est, const Quaterniond& truth) {
  const Vector3d x = (est * truth.conjugate()) * Vector3d::UnitX();
  return std::atan2(x.y(), x.x()) / kDeg;
}

struct CircleRun {
  double yaw_error_deg = 0.0;  // pelvis, at the end
  std::uint64_t accepted = 0, gated = 0;
};

// The reference pose on a 15 m circle at 6 m/s, the estimate starting with the whole body turned by 10 deg about the
// pelvis; a fix of the head top every 0.1 s (0.03 m noise, seeded) for 20 s; no magnetometer, no contacts.
CircleRun run_circle(bool heading_state, double error_deg = 10.0) {
  const model::SkeletonModel& m = test::human23();
  const BodyLayout layout = full_body(m);
  const model::ReferencePose rp = model::reference_pose(m, 0.0);
  model::PoseData pose(m);
  model::forward_kinematics(m, rp.p_G_root, rp.q_parent_child, pose);
  Circle c;
  const double r = 15.0, u = 6.0;
  c.w = u / r;
  // Facing +X (the reference pose at heading 0), travelling +X: the centre lies to the left (+Y, west).
  c.centre = pose.p_G[0] + Vector3d(0.0, r, 0.0);
  c.centre.z() = 0.0;
  for (int i = 0; i < layout.sensor_count(); ++i) {
    const SensorAlignment& a = layout.sensor(i);
    c.q0.push_back(pose.q_GB[a.segment.slot()] * a.q_BS);
    c.p0.push_back(pose.p_G[a.segment.slot()] + pose.q_GB[a.segment.slot()] * a.r_B);
  }
  BodyFilterParams p;
  // The common heading is the per-sensor covariance's state (measured so, at 60 Hz, when written). With the dense
  // default and no state the fixes are gated as well (16 deg, 195 of 200 gated when measured on 2026-12-13).
  p.covariance = "per_sensor";
  p.correction_rate_hz = 60.0;
  p.use_magnetometer = false;
  p.body_acc_noise_density = 0.1;
  p.link_velocity_sigma = 0.1;
  p.body_heading_rw = heading_state ? 0.002 : 0.0;
  p.init_body_heading_sigma = 0.2;  // rad: the heading is not known at the start (10 deg is 0.87 sigma)
  BodyFilter f(layout, p, 60.0);
  const int pelvis = layout.sensor_on(*m.find_segment("Pelvis"));
  const Quaterniond err(Eigen::AngleAxisd(error_deg * kDeg, Vector3d::UnitZ()));
  const Vector3d pivot = c.p(pelvis, 0.0);
  std::vector<Quaterniond> q;
  std::vector<Vector3d> pos, vel;
  for (int i = 0; i < layout.sensor_count(); ++i) {
    q.push_back(err * c.q(i, 0.0));
    pos.push_back(pivot + err * (c.p(i, 0.0) - pivot));
    vel.push_back(err * c.v(i, 0.0));
  }
  f.initialise(q, pos, std::nullopt, {}, vel);
  BodyAidingHost host(f, true);
  std::string error;
  const aiding::MountHandle mh = host.resolve_mount({"Head", "HeadTop", Vector3d::Zero()}, error);
  EXPECT_TRUE(mh.valid()) << error;
  const BodyMount& mount = host.mounts().front();
  const eskf::ChannelId ch = f.mutable_filter().add_channel("fix", 3, 0.999);
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 0.03);
  const double rate = 60.0, T = 20.0, sigma = 0.03;
  f.step(c.samples(0.0), {});  // the first frame: the initial state's time (no propagation)
  for (int k = 1; k <= static_cast<int>(T * rate); ++k) {
    const double t = k / rate;
    f.step(c.samples(t), {});
    if (k % 6 != 0) continue;
    // The truth of the mount point: the carrying sensor's truth plus its lever arm.
    const Vector3d z = c.p(mount.sensor, t) + c.q(mount.sensor, t) * mount.l_S +
                       Vector3d(noise(rng), noise(rng), noise(rng));
    const aiding::PointState ps = host.point(mh);
    eskf::Measurement<3> meas;
    meas.residual = z - ps.p_G;
    aiding::add_host_jacobian<3>(meas, Matrix3d::Identity(), ps.J_p);
    meas.noise = sigma * sigma * Matrix3d::Identity();
    f.mutable_filter().update(ch, meas);
    f.refresh();
  }
  CircleRun out;
  out.yaw_error_deg = yaw_error_deg(f.sensor(pelvis).q_GS, c.q(pelvis, T));
  out.accepted = f.filter().stats(ch).accepted;
  out.gated = f.filter().stats(ch).rejected_gate;
  return out;
}

TEST(BodyFilterHeading, CurvedTrackRecoversATenDegreeCommonHeadingError) {
  // The synthetic circle itself is consistent: started at the truth, every fix passes and the yaw stays (0.5 deg:
  // the trapezoidal integration of the turn at 60 Hz and the fixes' noise).
  const CircleRun truth_start = run_circle(true, 0.0);
  EXPECT_EQ(truth_start.gated, 0u);
  EXPECT_LT(std::abs(truth_start.yaw_error_deg), 0.5);
  const CircleRun with = run_circle(true);
  const CircleRun without = run_circle(false);
  RecordProperty("yaw_error_with_deg", std::to_string(with.yaw_error_deg));
  RecordProperty("yaw_error_without_deg", std::to_string(without.yaw_error_deg));
  std::printf("common heading: yaw error %.2f deg (%llu fixes accepted, %llu gated); without: %.2f deg (%llu / %llu)\n",
              with.yaw_error_deg, static_cast<unsigned long long>(with.accepted),
              static_cast<unsigned long long>(with.gated), without.yaw_error_deg,
              static_cast<unsigned long long>(without.accepted), static_cast<unsigned long long>(without.gated));
  // With the common heading the fixes on the bend turn the whole body back: within 2 deg (the target; 0.42 deg
  // when written) after 20 s, and (almost) no fix is gated (0 of 200 when written).
  EXPECT_LT(std::abs(with.yaw_error_deg), 2.0);
  EXPECT_LT(with.gated, with.accepted / 10);
  // Without it the per-sensor headings claim ~2 deg: the fixes are gated (194 of 200 when written) and the error
  // stays (11.5 deg).
  EXPECT_GT(std::abs(without.yaw_error_deg), 5.0);
  EXPECT_GT(without.gated, without.accepted);
}

// A still body with fixes of the pelvis every 0.1 s; at 3 s the fixes jump 3 m east (the estimate lost: the
// fixes stay consistent among themselves), every one of them then gated against a covariance of centimetres. The
// filter is told each outcome (as the tracker does); after aiding_reacquire_s of gated fixes the common states are
// widened and the next fixes pull the body over.
struct GatedRun {
  std::uint64_t reacquisitions = 0, gated = 0;
  double final_error_m = 0.0;  // pelvis against the jumped fixes
};

GatedRun run_gated(double reacquire_s) {
  const model::SkeletonModel& m = test::human23();
  const BodyLayout layout = full_body(m);
  const model::ReferencePose rp = model::reference_pose(m, 0.0);
  model::PoseData pose(m);
  model::forward_kinematics(m, rp.p_G_root, rp.q_parent_child, pose);
  std::vector<Quaterniond> q;
  std::vector<Vector3d> pos;
  std::vector<FrameSample> samples(static_cast<std::size_t>(layout.sensor_count()));
  for (int i = 0; i < layout.sensor_count(); ++i) {
    const SensorAlignment& a = layout.sensor(i);
    q.push_back(pose.q_GB[a.segment.slot()] * a.q_BS);
    pos.push_back(pose.p_G[a.segment.slot()] + pose.q_GB[a.segment.slot()] * a.r_B);
    samples[static_cast<std::size_t>(i)].valid = true;
    samples[static_cast<std::size_t>(i)].f_S = q.back().conjugate() * Vector3d(0.0, 0.0, 9.81);
  }
  BodyFilterParams p;
  p.use_magnetometer = false;
  p.body_acc_noise_density = 0.05;  // 0.5 m after 7 s unobserved: the 3 m jump stays gated without the widening
  p.body_heading_rw = 0.002;
  p.aiding_reacquire_s = reacquire_s;
  BodyFilter f(layout, p, 60.0);
  f.initialise(q, pos);
  BodyAidingHost host(f, true);
  std::string error;
  const aiding::MountHandle mh = host.resolve_mount({"Pelvis", "", Vector3d::Zero()}, error);
  const eskf::ChannelId ch = f.mutable_filter().add_channel("fix", 3, 0.999);
  const Vector3d start = host.point(mh).p_G;
  std::mt19937 rng(4);
  std::normal_distribution<double> noise(0.0, 0.02);
  Vector3d z_last = start;
  for (int k = 1; k <= 60 * 10; ++k) {
    f.step(samples, {});
    if (k % 6 != 0) continue;
    const double t = k / 60.0;
    z_last = start + (t >= 3.0 ? Vector3d(0.0, -3.0, 0.0) : Vector3d::Zero()) +
             Vector3d(noise(rng), noise(rng), noise(rng));
    const aiding::PointState ps = host.point(mh);
    eskf::Measurement<3> meas;
    meas.residual = z_last - ps.p_G;
    aiding::add_host_jacobian<3>(meas, Matrix3d::Identity(), ps.J_p);
    meas.noise = 0.02 * 0.02 * Matrix3d::Identity();
    const bool accepted = f.mutable_filter().update(ch, meas).accepted();
    f.refresh();
    f.note_absolute_aiding(0, t, accepted ? 1 : 0, accepted ? 0 : 1);
  }
  GatedRun out;
  out.reacquisitions = f.counters().aiding_reacquisitions;
  out.gated = f.filter().stats(ch).rejected_gate;
  out.final_error_m = (host.point(mh).p_G - (start + Vector3d(0.0, -3.0, 0.0))).norm();
  return out;
}

TEST(BodyFilterHeading, LongGatedStretchIsReacquiredAndCounted) {
  const GatedRun off = run_gated(0.0);
  const GatedRun on = run_gated(2.0);
  std::printf("re-acquisition off: %llu gated, error %.2f m; on: %llu re-acquisitions, %llu gated, error %.3f m\n",
              static_cast<unsigned long long>(off.gated), off.final_error_m,
              static_cast<unsigned long long>(on.reacquisitions), static_cast<unsigned long long>(on.gated),
              on.final_error_m);
  // Off: nothing re-acquires; the 70 fixes after the jump stay gated (all but a few) and the body stays metres away.
  EXPECT_EQ(off.reacquisitions, 0u);
  EXPECT_GT(off.gated, 60u);
  EXPECT_GT(off.final_error_m, 2.0);
  // On: one re-acquisition after 2 s (20 gated fixes), then the fixes pull the body over: within 0.1 m (5 sigma
  // of a 0.02 m fix averaged over the last seconds, a margin for the links' pull back) at the end.
  EXPECT_EQ(on.reacquisitions, 1u);
  EXPECT_LE(on.gated, 25u);
  EXPECT_LT(on.final_error_m, 0.1);
}

}  // namespace
}  // namespace kt::body
