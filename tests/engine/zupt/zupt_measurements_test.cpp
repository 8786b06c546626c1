// The ZUPT / ZARU pseudo-measurement helpers: residuals, the noise growth with the detector statistic, and that
// only stance decisions give a measurement.
#include "engine/zupt/zupt_measurements.h"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace kt::zupt {
namespace {

ZuptDecision stance_decision(double ratio) {
  ZuptDecision d;
  d.t = Timestamp::from_seconds(1.5);
  d.status = DecisionStatus::kDecided;
  d.stance = true;
  d.threshold = 1e5;
  d.statistic = ratio * 1e5;
  d.w_mean_S = Eigen::Vector3d(0.01, -0.02, 0.03);
  return d;
}

TEST(ZuptMeasurement, ResidualIsMinusTheVelocityWithGrowingNoise) {
  ZuptParams p;
  p.velocity_sigma_mps = 0.02;
  p.velocity_sigma_slope_mps = 0.1;
  const Eigen::Vector3d v(0.1, -0.2, 0.3);
  const auto m0 = zupt_measurement(stance_decision(0.0), v, p);
  ASSERT_TRUE(m0.has_value());
  EXPECT_EQ(m0->residual, -v);
  EXPECT_EQ(m0->t, Timestamp::from_seconds(1.5));
  EXPECT_DOUBLE_EQ(m0->sigma, 0.02);
  EXPECT_TRUE(m0->covariance.isApprox(Eigen::Matrix3d::Identity() * 4e-4, 1e-15));
  const auto m1 = zupt_measurement(stance_decision(1.0), v, p);
  EXPECT_DOUBLE_EQ(m1->sigma, std::sqrt(0.02 * 0.02 + 0.1 * 0.1));
  const auto mh = zupt_measurement(stance_decision(0.5), v, p);
  EXPECT_DOUBLE_EQ(mh->sigma, std::sqrt(0.02 * 0.02 + 0.5 * 0.1 * 0.1));
  EXPECT_LT(m0->sigma, mh->sigma);
  EXPECT_LT(mh->sigma, m1->sigma);
}

TEST(ZuptMeasurement, OnlyStanceDecisionsGiveOne) {
  const ZuptParams p;
  ZuptDecision d = stance_decision(0.5);
  d.stance = false;
  EXPECT_FALSE(zupt_measurement(d, Eigen::Vector3d::Zero(), p).has_value());
  EXPECT_FALSE(zaru_measurement(d, Eigen::Vector3d::Zero(), p).has_value());
  d = stance_decision(0.5);
  d.status = DecisionStatus::kNoWindow;
  EXPECT_FALSE(zupt_measurement(d, Eigen::Vector3d::Zero(), p).has_value());
  d = stance_decision(0.5);
  EXPECT_FALSE(zupt_measurement(d, Eigen::Vector3d(std::numeric_limits<double>::quiet_NaN(), 0, 0), p).has_value());
}

TEST(ZaruMeasurement, ResidualIsTheMeanRateMinusTheBias) {
  ZuptParams p;
  p.rate_sigma_radps = 0.003;
  p.rate_sigma_slope_radps = 0.05;
  const Eigen::Vector3d b(0.005, 0.0, -0.01);
  const auto m = zaru_measurement(stance_decision(0.25), b, p);
  ASSERT_TRUE(m.has_value());
  EXPECT_TRUE(m->residual.isApprox(Eigen::Vector3d(0.005, -0.02, 0.04), 1e-15));
  EXPECT_DOUBLE_EQ(m->sigma, std::sqrt(0.003 * 0.003 + 0.25 * 0.05 * 0.05));
}

// A foot rolling about its contact point C: pick a pitch rate w_G about a horizontal axis and an IMU at
// r_CI_G = h e_z + r_h above C. The IMU's true velocity is w_G x r_CI_G; the contact-point ZUPT's residual must then
// be the part the model cannot know, -(w_G x r_h), which is vertical for a horizontal w_G and a horizontal r_h, and
// its covariance must carry exactly that direction (and nothing along w_G, where a pivot moves nothing).
TEST(ContactZuptMeasurement, RemovesTheRollOverOfAFootRollingAboutItsContact) {
  ZuptParams p;
  p.velocity_sigma_mps = 0.02;
  p.velocity_sigma_slope_mps = 0.0;
  p.pivot_height_m = 0.05;
  p.pivot_spread_m = 0.1;
  const Eigen::Vector3d w_G(0.3, -1.2, 0.0);       // rad/s: toe-off pitch about a horizontal axis
  const Eigen::Vector3d r_h(0.08, 0.02, 0.0);      // m: the ball ahead of the IMU
  const Eigen::Vector3d r_CI = 0.05 * Eigen::Vector3d::UnitZ() + r_h;
  const Eigen::Vector3d v_G = w_G.cross(r_CI);     // the IMU point's true velocity
  const auto m = contact_zupt_measurement(stance_decision(0.0), v_G, w_G, p);
  ASSERT_TRUE(m.has_value());
  const Eigen::Vector3d expected = -w_G.cross(r_h);
  EXPECT_LT((m->residual - expected).norm(), 1e-15);  // exact algebra: only rounding
  EXPECT_NEAR(m->residual.head<2>().norm(), 0.0, 1e-15);  // nothing horizontal is left: no stride-length bias
  // The classic ZUPT leaves the horizontal roll-over h |w| = 0.05 * 1.24 = 0.062 m/s in the residual.
  const auto classic = zupt_measurement(stance_decision(0.0), v_G, p);
  EXPECT_NEAR(classic->residual.head<2>().norm(), 0.05 * w_G.norm(), 1e-12);
  // Covariance: sigma^2 I + s^2 [w]x P_h [w]x^T; along w_G no pivot term (a rotation moves no point along its axis).
  const Eigen::Vector3d u = w_G.normalized();
  EXPECT_NEAR(u.dot(m->covariance * u), 0.02 * 0.02, 1e-15);
  // Vertically: a horizontal offset r_h perpendicular to the horizontal w_G gives |w| |r_h| vertical speed.
  EXPECT_NEAR(m->covariance(2, 2), 0.02 * 0.02 + 0.01 * w_G.squaredNorm(), 1e-15);
  EXPECT_TRUE(m->covariance.isApprox(m->covariance.transpose(), 1e-15));
}

TEST(ContactZuptMeasurement, WithoutHeightAndSpreadItIsTheClassicZuptAndRejectsBadInput) {
  ZuptParams p;
  p.pivot_height_m = 0.0;
  p.pivot_spread_m = 0.0;
  const Eigen::Vector3d v(0.1, -0.2, 0.3), w(0.5, 0.7, -0.2);
  const auto a = contact_zupt_measurement(stance_decision(0.4), v, w, p);
  const auto b = zupt_measurement(stance_decision(0.4), v, p);
  ASSERT_TRUE(a && b);
  EXPECT_EQ(a->residual, b->residual);
  EXPECT_EQ(a->covariance, b->covariance);
  p.pivot_height_m = 0.05;
  EXPECT_FALSE(contact_zupt_measurement(stance_decision(0.4), v, Eigen::Vector3d(std::nan(""), 0, 0), p));
  ZuptDecision swing = stance_decision(0.4);
  swing.stance = false;
  EXPECT_FALSE(contact_zupt_measurement(swing, v, w, p));
}

TEST(ZuptSigma, NegativeAndNanRatiosCountAsZero) {
  const ZuptParams p;
  EXPECT_DOUBLE_EQ(zupt_sigma(-1.0, p), p.velocity_sigma_mps);
  EXPECT_DOUBLE_EQ(zupt_sigma(std::numeric_limits<double>::quiet_NaN(), p), p.velocity_sigma_mps);
  EXPECT_DOUBLE_EQ(zaru_sigma(-3.0, p), p.rate_sigma_radps);
}

}  // namespace
}  // namespace kt::zupt
