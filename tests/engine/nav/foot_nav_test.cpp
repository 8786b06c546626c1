// Foot-mounted navigation (--zupt) on an analytic gait whose stance is exactly still (tests/engine/nav/foot_gait.h):
// the algorithm's floor without mocap skate, the ZARU's robustness to a foot that pivots in stance, and the stance
// reference of the evaluation.
#include <gtest/gtest.h>

#include <numbers>

#include "aiding/registry.h"
#include "engine/math/so3.h"
#include "engine/nav/nav_run.h"
#include "engine/nav/navigator.h"
#include "engine/nav/zupt_aiding.h"
#include "tests/engine/nav/foot_gait.h"
#include "tests/engine/nav/nav_test_support.h"

namespace kt::nav {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

struct FootRun {
  std::vector<NavSolution> sol;
  std::vector<aiding::InstanceReport> report;
  zupt::ZuptSummary summary;
};

NavParams foot_nav_params() {
  NavParams p;
  p.use_magnetometer = true;  // the heading at alignment (a ZUPT navigator cannot observe it)
  return p;
}

FootRun run_foot(const std::vector<ImuSample>& imu, const zupt::ZuptParams& zp,
                 const NavParams& np = foot_nav_params()) {
  aiding::Registry reg = aiding::Registry::with_builtins();
  aiding::AidingSet set(reg);
  double latency = 0.0;
  FootRun r;
  const aiding::AidingStream zs = zupt_stream(imu, zp, &latency, &r.summary);
  aiding::InstanceConfig c = test::instance(ZuptModule::kType, "zupt", latency);
  c.has_mount = true;
  c.gate_probability = 0.0;
  set.add(c, std::make_unique<ZuptModule>(zp));
  set.bind(0, zs.info);
  Navigator nav(np, set);
  r.sol = test::run_nav(nav, set, imu, {&zs});
  r.report = set.report();
  return r;
}

const test::MotionTruth& truth_at(const std::vector<test::MotionTruth>& truth, Timestamp t) {
  const auto it = std::lower_bound(truth.begin(), truth.end(), t,
                                   [](const test::MotionTruth& a, Timestamp b) { return a.t < b; });
  return *it;
}

double heading_error(const Eigen::Quaterniond& est, const Eigen::Quaterniond& truth) {
  return std::abs(math::split_heading_inclination((est * truth.conjugate()).normalized()).heading);
}

// MTx-like white noise at 120 Hz (0.1 deg/s/sqrt(Hz) -> 0.019 rad/s per sample; 0.002 m/s^2/sqrt(Hz) -> 0.022
// m/s^2) and constant turn-on biases; the heading starts at the truth (as with a magnetometer at alignment).
test::FootGait noisy_gait() {
  test::FootGait g;
  g.strides = 50;
  g.turn_per_stride = std::numbers::pi / 6.0;  // 90 deg turns over 3 strides, every 8 strides
  g.gyr_noise = 0.019;
  g.acc_noise = 0.022;
  g.gyr_bias = Eigen::Vector3d(0.017, 0.021, 0.034);
  g.acc_bias = Eigen::Vector3d(0.01, -0.02, 0.015);
  return g;
}

// Strapdown of the noiseless IMU from the true initial state: the largest position and attitude errors against the
// generator's truth.
std::pair<double, double> strapdown_errors(const test::FootGait& g, std::vector<test::MotionTruth>* truth_out) {
  std::vector<ImuSample> imu;
  std::vector<test::MotionTruth> truth;
  g.generate(imu, truth);
  Eigen::Quaterniond q = truth.front().q_GS;
  Eigen::Vector3d p = truth.front().p_G, v = Eigen::Vector3d::Zero();
  const Eigen::Vector3d g_G(0.0, 0.0, -g.g);
  double max_err = 0.0, max_att = 0.0;
  for (std::size_t k = 0; k + 1 < imu.size(); ++k) {
    const double dt = to_seconds(imu[k + 1].t - imu[k].t);
    const Eigen::Vector3d w = 0.5 * (imu[k].w_S + imu[k + 1].w_S);
    const Eigen::Quaterniond qm = q * math::exp_quat(0.5 * w * dt);
    const Eigen::Vector3d a = qm * (0.5 * (imu[k].f_S + imu[k + 1].f_S)) + g_G;
    p += v * dt + 0.5 * a * dt * dt;
    v += a * dt;
    q = (q * math::exp_quat(w * dt)).normalized();
    max_err = std::max(max_err, (p - truth[k + 1].p_G).norm());
    max_att = std::max(max_att, q.angularDistance(truth[k + 1].q_GS));
  }
  if (truth_out) *truth_out = truth;
  return {max_err, max_att};
}

TEST(FootNav, GaitTruthIsConsistentWithItsImu) {
  // The generator's own check: strapdown of the noiseless IMU from the true initial state reproduces the truth.
  test::FootGait g;
  g.strides = 6;
  g.turn_per_stride = 0.4;
  g.stance_yaw_rate = 0.5;
  g.rate_hz = 1200.0;  // the integration error of this check (O(dt^2)) then sits far below the bound
  std::vector<test::MotionTruth> truth;
  const auto [max_err, max_att] = strapdown_errors(g, &truth);
  // Trapezoidal integration at 120 Hz of a swing with jerk ~ L 720 / T^3 ~ 6000 m/s^3: a few mm over 6 strides,
  // attitude well under 0.1 deg. A sign or frame error in w_S or f_S gives metres and degrees.
  EXPECT_LT(max_err, 0.02);
  EXPECT_LT(max_att, 0.1 * kDeg);
  EXPECT_NEAR((truth.back().p_G - truth.front().p_G).head<2>().norm(), 0.0, 100.0);
  EXPECT_GT(truth.back().p_G.head<2>().norm(), 6.0);
}

// A rolling stance (heel strike about the heel, toe-off about the ball; foot_gait.h): a real stance's IMU point moves
// (w x r), and that motion must be in the IMU as well as in the truth.
test::FootGait rolling(test::FootGait g) {
  g.heel_roll_rad = 0.35;  // 20 deg toe up at heel strike
  g.toe_roll_rad = 0.6;    // 34 deg heel up at toe-off (gait-lab values: Perry, "Gait analysis", 1992)
  // The swing's pitch then runs from heel up to toe up (3.2 rad/s in mid-swing); the still gait's extra pitch
  // bump would cancel that rate in mid-swing and make a false stance at constant velocity.
  g.pitch_rad = 0.0;
  return g;
}

TEST(FootNav, RollingGaitTruthIsConsistentWithItsImu) {
  test::FootGait g = rolling(test::FootGait{});
  g.strides = 6;
  g.turn_per_stride = 0.4;
  g.rate_hz = 1200.0;
  std::vector<test::MotionTruth> truth;
  const auto [max_err, max_att] = strapdown_errors(g, &truth);
  EXPECT_LT(max_err, 0.02);  // as above: a wrong roll derivative (velocity or acceleration) gives decimetres
  EXPECT_LT(max_att, 0.1 * kDeg);
  // The IMU point moves in stance: toe-off about the ball carries it forward by about h theta_t = 0.029 m and up.
  const auto at = [&](double t) { return truth[static_cast<std::size_t>(std::lround(t * g.rate_hz))].p_G; };
  const double t1 = g.t_static + g.period();  // start of stance 1
  const Eigen::Vector3d d = at(t1 + 0.5 * g.stance_s) - at(t1 - 1e-3);
  // Heel roll (IMU 0.148 m ahead of the heel, 0.048 m up; 0.35 rad): 0.0255 m forward, 0.048 m down to foot flat.
  EXPECT_NEAR(d.head<2>().norm(), 0.0255, 1e-3);
  EXPECT_NEAR(d.z(), -0.0479, 1e-3);
  // Toe-off roll (IMU 0.043 m behind the ball, 0.048 m up; 0.6 rad): 0.0346 m forward and 0.0159 m up.
  const Eigen::Vector3d e = at(t1 + g.stance_s) - at(t1 + 0.5 * g.stance_s);
  EXPECT_NEAR(e.head<2>().norm(), 0.0346, 1e-3);
  EXPECT_NEAR(e.z(), 0.0159, 1e-3);
}

// The stride analysis of the evaluation (nav_run.h, StrideAnalysis) on truths whose answer is known: the rolling
// gait, and the same gait on a "moving walkway" (every truth point moved by a constant 0.05 m/s forward, the IMU
// unchanged: a constant velocity is invisible to it), which is what a skating truth looks like to a ZUPT INS.
TEST(FootNav, StrideAnalysisSeesTheMovingWalkwayThatTheNavigatorCannot) {
  test::FootGait g = rolling(test::FootGait{});
  g.strides = 30;
  g.turn_per_stride = 0.0;
  std::vector<ImuSample> imu;
  std::vector<test::MotionTruth> truth;
  g.generate(imu, truth);
  const FootRun r = run_foot(imu, zupt::ZuptParams{});
  std::vector<Timestamp> t, stance;
  std::vector<Eigen::Vector3d> p, v, w_S;
  std::vector<Eigen::Quaterniond> q;
  const auto fill = [&](const Eigen::Vector3d& walkway_G) {
    t.clear(), p.clear(), v.clear(), w_S.clear(), q.clear();
    for (const test::MotionTruth& m : truth) {
      const double ts = m.t.seconds();
      t.push_back(m.t);
      p.push_back(m.p_G + walkway_G * ts);
      v.push_back(m.v_G + walkway_G);
      q.push_back(m.q_GS);
      w_S.push_back(m.q_GS.conjugate() * g.at(ts).w_G);
    }
  };
  const aiding::AidingStream zs = zupt_stream(imu, zupt::ZuptParams{}, nullptr, nullptr);
  stance = zs.t;
  fill(Eigen::Vector3d::Zero());
  const StrideAnalysis a = analyse_strides(t, p, v, q, w_S, stance, r.sol);
  ASSERT_GE(a.strides, 28u);
  EXPECT_NEAR(a.stride_length_m / a.strides, g.stride_m, 0.05);
  // The detected stance holds the flat foot and the slow ends of the swing (the rolls themselves are fast: 4 and
  // 7 rad/s peak, never detected), so the IMU point moves little during it, and the navigator is close.
  EXPECT_LT(std::abs(a.stance_along_sum_m) / a.stride_length_m, 0.01);
  EXPECT_LT(std::abs(a.nav_along_sum_m) / a.stride_length_m, 0.005);
  // On a walkway moving forward at 0.05 m/s the IMU point moves more in stance and the swing starts at the
  // walkway's speed; the navigator (same IMU: a constant velocity is invisible to it) falls short by all of it.
  // (The roll fit is not asserted here: this gait's pitch rate has one sign in stance, so a forward slide correlates
  // with it and inflates h; on the simulator's truth the fit came out ~0, so no slide hid in it there.)
  const Eigen::Vector3d walkway = 0.05 * Eigen::Vector3d(std::cos(g.psi0), std::sin(g.psi0), 0.0);
  fill(walkway);
  const StrideAnalysis b = analyse_strides(t, p, v, q, w_S, stance, r.sol);
  ASSERT_EQ(b.strides, a.strides);
  // Detected stance ~0.42 s and swing ~0.68 s per stride here: half the nominal phase lengths is a safe floor.
  EXPECT_GT(b.stance_along_sum_m - a.stance_along_sum_m, 0.5 * 0.05 * g.stance_s * a.strides);
  EXPECT_GT(b.swing_offset_along_sum_m - a.swing_offset_along_sum_m, 0.5 * 0.05 * g.swing_s * a.strides);
  EXPECT_LT(b.nav_along_sum_m, a.nav_along_sum_m - 0.5 * 0.05 * g.period() * a.strides);  // the INS cannot see it
}

// The signed along-track error of a straight walk: (distance estimated - distance true) / distance true, from the
// first sample.
double along_track_error(const FootRun& r, const std::vector<test::MotionTruth>& truth) {
  const test::MotionTruth& tr = truth_at(truth, r.sol.back().t);
  const Eigen::Vector2d d_true = (tr.p_G - truth.front().p_G).head<2>();
  const Eigen::Vector2d d_est = (r.sol.back().p_G - r.sol.front().p_G).head<2>();
  return d_est.dot(d_true.normalized()) / d_true.norm() - 1.0;
}

TEST(FootNav, ContactPointZuptRemovesTheRollOverStrideBias) {
  // A straight walk of 50 strides (70 m) on the rolling stance with MTx-like noise and biases. The classic ZUPT holds
  // the IMU point still while the foot rolls inside the detected stance, so every stride comes out short; the
  // contact-point ZUPT (zupt.pivot_height_m = the IMU's height above the sole, 0.048 m here) predicts the roll-over.
  test::FootGait g = rolling(noisy_gait());
  g.turn_per_stride = 0.0;
  std::vector<ImuSample> imu;
  std::vector<test::MotionTruth> truth;
  g.generate(imu, truth);
  zupt::ZuptParams classic;
  classic.pivot_height_m = 0.0;
  zupt::ZuptParams contact;
  contact.pivot_height_m = 0.048;
  const FootRun a = run_foot(imu, classic), b = run_foot(imu, contact);
  const double ea = along_track_error(a, truth), eb = along_track_error(b, truth);
  // Measured (seeds 1-4 and noiseless): classic -0.31 to -0.34 %, contact point -0.07 to -0.11 %. The classic
  // ZUPT's shortfall is the roll-over inside the detected stance (h times the pitch swept there); the bounds sit
  // between the two with margin on both sides, so either model's regression fails the test.
  EXPECT_LT(ea, -0.0025) << "classic " << ea;
  EXPECT_LT(std::abs(eb), 0.6 * std::abs(ea)) << "contact " << eb << " classic " << ea;
  EXPECT_LT(std::abs(eb), 0.002) << "contact " << eb;
}

TEST(FootNav, ZuptNavigationOnAStillStanceGaitDriftsLittle) {
  const test::FootGait g = noisy_gait();
  std::vector<ImuSample> imu;
  std::vector<test::MotionTruth> truth;
  g.generate(imu, truth);
  const FootRun r = run_foot(imu, {});
  ASSERT_FALSE(r.sol.empty());
  const NavSolution& last = r.sol.back();
  const test::MotionTruth& tr = truth_at(truth, last.t);
  const double err = (last.p_G - tr.p_G).head<2>().norm();
  const double dist = g.distance();
  // Measured: 0.14 m after 70 m (0.20 %; 0.126 m with the default contact-point ZUPT), heading 0.8 deg at the end, ZUPT NIS 0.03 (the default sigma of 0.045 m/s
  // is fitted to the mocap foot, far looser than this still stance). The bound, the 0.5 % target, stays clear
  // of it; a false stance in mid-swing (a foot without pitch rate there) or a ZARU pulled by stance rotation gives
  // 1-3 %.
  EXPECT_LT(err / dist, 0.005) << "final error " << err << " m after " << dist << " m";
  EXPECT_LT(heading_error(last.q_GS, tr.q_GS), 2.0 * kDeg);
  // The ZUPT's NIS is consistent with 3 dof on a truly still stance (the model's noise is not too small).
  const auto& vel = r.report[0].channels[0];
  EXPECT_LT(vel.mean_nis(), 3.0);
}

// The ZUPT parameters with the heading aids (stance magnetometer, still-detector bias) off: the plain ZUPT filter
// the aids are compared against.
zupt::ZuptParams heading_aids_off() {
  zupt::ZuptParams p;
  p.mag_heading = false;
  p.still_bias = false;
  return p;
}

double final_heading_error(const FootRun& r, const std::vector<test::MotionTruth>& truth);

TEST(FootNav, ZaruDoesNotTakeAStancePivotForGyroBias) {
  // The foot turns on its planted heel in every stance (0.3 rad/s peak): the position is still, the rate is not. A
  // ZARU that trusts every stance sample pulls the z gyro bias towards the mean pivot rate (~0.14 rad/s), and the
  // heading then drifts by that rate during every swing.
  test::FootGait g = noisy_gait();
  g.stance_yaw_rate = 0.3;
  std::vector<ImuSample> imu;
  std::vector<test::MotionTruth> truth;
  g.generate(imu, truth);
  // The ZARU default alone (the heading aids off), then with the stance magnetometer heading.
  zupt::ZuptParams zp = heading_aids_off();
  const FootRun r = run_foot(imu, zp);
  ASSERT_FALSE(r.sol.empty());
  double max_bias_err = 0.0;
  for (const NavSolution& s : r.sol) max_bias_err = std::max(max_bias_err, std::abs(s.b_g.z() - g.gyr_bias.z()));
  // Measured with the default (ZARU off): bias error at most 1.1e-3 rad/s (the alignment's 0.019 / sqrt(240) = 1.2e-3
  // rad/s), heading 3.6 deg at the end (1.5 deg before the alignment set the bias covariance from its own scatter:
  // the unobserved heading's noise). With `zaru: true` (even limited to |w - b| < 0.02 rad/s, which admits the
  // pivot's slow start and end, all of one sign): 2.8e-3 rad/s, 7.4 deg, 0.75 m; with the ZARU on every stance
  // sample (the former default): 15-20 deg. The bounds sit between.
  EXPECT_LT(max_bias_err, 2.2e-3);
  const NavSolution& last = r.sol.back();
  const test::MotionTruth& tr = truth_at(truth, last.t);
  EXPECT_LT(heading_error(last.q_GS, tr.q_GS), 5.0 * kDeg);
  // The pivot does not disturb the stance magnetometer (the field is carried through it with the gyro): measured
  // 0.6 deg at the end.
  zupt::ZuptParams with_mag;
  with_mag.still_bias = false;
  const FootRun m = run_foot(imu, with_mag);
  ASSERT_FALSE(m.sol.empty());
  EXPECT_LT(final_heading_error(m, truth), 1.5 * kDeg);
}

std::uint64_t counter(const FootRun& r, const std::string& name) {
  for (const aiding::Counter& c : r.report.at(0).counters)
    if (c.name == name) return c.value;
  ADD_FAILURE() << "no counter " << name;
  return 0;
}

double final_heading_error(const FootRun& r, const std::vector<test::MotionTruth>& truth) {
  const NavSolution& last = r.sol.back();
  return heading_error(last.q_GS, truth_at(truth, last.t).q_GS);
}

// A straight walk of 60 strides (66 s) whose z gyro bias grows by 0.005 rad/s at the end of the static start (a
// warm-up step): the alignment cannot see it and a ZUPT filter does not observe heading, so the heading integrates
// 0.005 * 66 = 0.33 rad (19 deg) of drift. MTx-like noise, magnetometer noise 0.05 uT.
test::FootGait drifting_straight_walk() {
  test::FootGait g = noisy_gait();
  g.strides = 60;
  g.turn_per_stride = 0.0;
  g.gyr_bias_change = Eigen::Vector3d(0.0, 0.0, 0.005);
  g.mag_noise = 0.05;
  return g;
}

TEST(FootHeading, StanceMagnetometerKeepsTheHeadingThatAGyroBiasDriftLoses) {
  const test::FootGait g = drifting_straight_walk();
  std::vector<ImuSample> imu;
  std::vector<test::MotionTruth> truth;
  g.generate(imu, truth);
  zupt::ZuptParams off = heading_aids_off();
  const FootRun without = run_foot(imu, off);
  const FootRun with = run_foot(imu, {});
  ASSERT_FALSE(without.sol.empty());
  ASSERT_FALSE(with.sol.empty());
  // Measured: without 14.3 deg (of the step's 19: the mount's tilt lets the ZUPTs see a part of the z bias), with
  // 1.0 deg; every stance after the learning ones (3) gives an update (58). The bounds sit far from both.
  EXPECT_GT(final_heading_error(without, truth), 8.0 * kDeg);
  EXPECT_LT(final_heading_error(with, truth), 2.0 * kDeg);
  EXPECT_GE(counter(with, "mag_updates"), 50u);
  EXPECT_EQ(counter(with, "mag_learning"), 3u);
  EXPECT_EQ(counter(with, "mag_gated") + counter(with, "mag_norm_rejected") + counter(with, "mag_dip_rejected"), 0u);
  // The position: 0.57 % with it (the bias step's first strides, before the heading update has learnt the bias),
  // 14 % without.
  const double dist = g.distance();
  const double err = (with.sol.back().p_G - truth_at(truth, with.sol.back().t).p_G).head<2>().norm();
  const double err_without = (without.sol.back().p_G - truth_at(truth, without.sol.back().t).p_G).head<2>().norm();
  EXPECT_LT(err / dist, 0.015);
  EXPECT_GT(err_without / dist, 0.05);
}

// A heading error made before the first stances (here a z gyro bias step of 0.008 rad/s right after the static
// start, ~0.5 deg per stride until the magnetometer updates begin): with the reference's direction learnt from the
// first stances it inherits that error and the updates then hold the heading there; with the direction of the
// magnetometer alignment (what `kinetrack navigate` sets with nav.use_magnetometer) they pull it back. Measured
// (printed): 1.31 deg learnt, 0.25 deg with the alignment's direction; bounds at half the first and ~2.4x the second.
// (A 0.02 rad/s step loses both, 57-58 deg: faster than the stance updates can follow.)
TEST(FootHeading, AlignmentDirectionPullsBackAnErrorMadeBeforeTheFirstStances) {
  test::FootGait g = drifting_straight_walk();
  g.gyr_bias_change = Eigen::Vector3d(0.0, 0.0, 0.008);
  std::vector<ImuSample> imu;
  std::vector<test::MotionTruth> truth;
  g.generate(imu, truth);
  zupt::ZuptParams learnt;
  learnt.mag_reference_direction = "learn";
  zupt::ZuptParams aligned;
  aligned.mag_direction_known = true;
  aligned.mag_direction_rad = std::atan2(test::FootGait::kField_G.y(), test::FootGait::kField_G.x());
  const FootRun a = run_foot(imu, learnt), b = run_foot(imu, aligned);
  ASSERT_FALSE(a.sol.empty());
  ASSERT_FALSE(b.sol.empty());
  const double ea = final_heading_error(a, truth), eb = final_heading_error(b, truth);
  std::printf("heading error at the end: learnt reference %.2f deg, alignment's direction %.2f deg\n", ea / kDeg,
              eb / kDeg);
  EXPECT_GT(ea, 2.0 * eb);
  EXPECT_LT(eb, 0.6 * kDeg);
  EXPECT_GT(ea, 0.65 * kDeg);
}

TEST(FootHeading, DisturbedStanceFieldIsRejectedAndCounted) {
  // Strides 20-35 stand on a steel floor: +9 uT west and +6 uT down (the office floor's 10 uT at foot height):
  // the field's heading turns by atan(9 / 20) = 24 deg and its norm grows 4 %, its dip by 6 deg.
  test::FootGait g = drifting_straight_walk();
  g.field_disturbance_G = Eigen::Vector3d(0.0, 9.0, -6.0);
  g.disturbance_from_s = g.t_static + 20 * g.period();
  g.disturbance_to_s = g.t_static + 36 * g.period();
  std::vector<ImuSample> imu;
  std::vector<test::MotionTruth> truth;
  g.generate(imu, truth);
  const FootRun r = run_foot(imu, {});
  ASSERT_FALSE(r.sol.empty());
  const std::uint64_t rejected =
      counter(r, "mag_norm_rejected") + counter(r, "mag_dip_rejected") + counter(r, "mag_gated");
  // Measured: the 16 disturbed stances are all refused (by the norm test: +4 %), and the heading ends 1.0 deg off
  // (the gyro's drift over those 18 s, then recovered).
  EXPECT_GE(rejected, 15u);
  EXPECT_LE(rejected, 17u);
  EXPECT_LT(final_heading_error(r, truth), 2.0 * kDeg);
  // Accepting every field (checks and gate off) turns the heading towards the disturbance during those stances
  // (measured: 23 deg at worst).
  zupt::ZuptParams lax;
  lax.mag_norm_tolerance = 1.0;
  lax.mag_dip_tolerance_deg = 90.0;
  lax.mag_gate_probability = 0.0;
  const FootRun bad = run_foot(imu, lax);
  double worst = 0.0;
  for (const NavSolution& s : bad.sol) worst = std::max(worst, heading_error(s.q_GS, truth_at(truth, s.t).q_GS));
  EXPECT_GT(worst, 10.0 * kDeg);
}

TEST(FootHeading, HdrAndHdeHoldAStraightWalkWithoutTheMagnetometer) {
  // The bias-step walk with the magnetometer off: HDR takes the step-to-step heading change (0.005 rad/s * 1.1 s =
  // 0.3 deg, under hdr_threshold_deg) for drift; HDE also snaps the strides to the walk's own direction (the gait
  // walks at psi0 = 0.4 rad: a grid at 22.9 deg).
  const test::FootGait g = drifting_straight_walk();
  std::vector<ImuSample> imu;
  std::vector<test::MotionTruth> truth;
  g.generate(imu, truth);
  zupt::ZuptParams off = heading_aids_off();
  zupt::ZuptParams hdr = off;
  hdr.hdr = true;
  zupt::ZuptParams hde = hdr;
  hde.hde = true;
  hde.hde_grid_deg = g.psi0 / kDeg;
  const FootRun a = run_foot(imu, off), b = run_foot(imu, hdr), c = run_foot(imu, hde);
  ASSERT_FALSE(a.sol.empty());
  ASSERT_FALSE(b.sol.empty());
  ASSERT_FALSE(c.sol.empty());
  const double e_off = final_heading_error(a, truth), e_hdr = final_heading_error(b, truth);
  const double e_hde = final_heading_error(c, truth);
  // Measured: 14.3 deg off, 8.6 deg with HDR (a pull of hdr_sigma_deg = 2 deg against a drift of 0.3 deg per step
  // only slows it: HDR reduces drift, it does not observe heading), and with HDE on the right grid the heading holds
  // (< 3 deg; HDE is opt-in because a wrong grid would hold it just as firmly to the wrong direction).
  EXPECT_LT(e_hdr, 0.75 * e_off) << e_hdr / kDeg << " vs " << e_off / kDeg << " deg";
  EXPECT_GE(counter(b, "hdr_updates"), 50u);
  EXPECT_EQ(counter(b, "hdr_turns"), 0u);
  EXPECT_LT(e_hde, 3.0 * kDeg) << e_hde / kDeg << " deg";
  EXPECT_GE(counter(c, "hde_updates"), 50u);
}

TEST(FootHeading, StillDetectorEstimatesTheBiasDuringALongStandNotWhileWalking) {
  // 30 s standing, then the pivoting walk of ZaruDoesNotTakeAStancePivotForGyroBias. The alignment sees the first
  // 2 s (bias error ~ 0.019 / sqrt(240) = 1.2e-3 rad/s per axis); the still blocks of the remaining stand average
  // 28 s more (2.2e-4 rad/s, plus the 5e-4 floor per block).
  test::FootGait g = noisy_gait();
  g.t_static = 30.0;
  g.strides = 30;
  g.stance_yaw_rate = 0.3;
  std::vector<ImuSample> imu;
  std::vector<test::MotionTruth> truth;
  g.generate(imu, truth);
  zupt::ZuptParams off = heading_aids_off();
  zupt::ZuptParams still = off;
  still.still_bias = true;
  const FootRun a = run_foot(imu, off);
  const FootRun b = run_foot(imu, still);
  ASSERT_FALSE(a.sol.empty());
  ASSERT_FALSE(b.sol.empty());
  const auto bias_err_at = [&](const FootRun& r, double t_s) {
    const auto it = std::lower_bound(r.sol.begin(), r.sol.end(), Timestamp::from_seconds(t_s),
                                     [](const NavSolution& s, Timestamp t) { return s.t < t; });
    return (it->b_g - g.gyr_bias).norm();
  };
  const double t_end_stand = g.t_static - 0.2;
  // Measured: 1.0e-3 rad/s (alignment only) -> 2.8e-4 rad/s with the still blocks (57 updates).
  EXPECT_GT(bias_err_at(a, t_end_stand), 2.0 * bias_err_at(b, t_end_stand));
  EXPECT_LT(bias_err_at(b, t_end_stand), 6e-4);
  // Blocks from 1 s into the stand to its end, every 0.5 s (the alignment's 2 s are before the filter starts).
  EXPECT_GE(counter(b, "still_updates"), 45u);
  // The walk adds no still update: the same stand with 5 strides gives the same count, and the pivoting stances
  // are far shorter than still_min_s.
  test::FootGait g5 = g;
  g5.strides = 5;
  std::vector<ImuSample> imu5;
  std::vector<test::MotionTruth> truth5;
  g5.generate(imu5, truth5);
  const FootRun b5 = run_foot(imu5, still);
  EXPECT_EQ(counter(b, "still_updates"), counter(b5, "still_updates"));
  // ... and the bias stays estimated through the walk (no pivot pulled into it; measured 3.6e-4 rad/s at worst).
  double max_bias_err = 0.0;
  for (const NavSolution& s : b.sol)
    if (s.t.seconds() > g.t_static) max_bias_err = std::max(max_bias_err, (s.b_g - g.gyr_bias).norm());
  EXPECT_LT(max_bias_err, 1.5e-3);
}

}  // namespace
}  // namespace kt::nav
