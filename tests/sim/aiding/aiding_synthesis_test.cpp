#include "sim/aiding/aiding_synthesis.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>

#include "config/config.h"
#include "tests/sim/aiding/aiding_test_support.h"

namespace kt::sim::aiding {
namespace {

using test::human23;
using test::moments;
using test::RigidPoseSource;

constexpr double kDeg = std::numbers::pi / 180.0;

AidingConfig from_text(const std::string& text) {
  return load_aiding_config(config::load_string(text, "test.yaml"), "test.yaml");
}

// Statistical tolerances: a mean within 4 standard errors (sigma / sqrt(n)); a sample std within 4 standard errors
// of a Gaussian std (sigma / sqrt(2 n)). With fixed seeds these either pass or fail for good; 4 SE keeps a correct
// implementation clear of the edge for any seed (two-sided p ~ 6e-5).
void expect_mean(double mean, double expected, double sigma, std::size_t n, const std::string& what) {
  EXPECT_NEAR(mean, expected, 4.0 * sigma / std::sqrt(static_cast<double>(n))) << what;
}
void expect_std(double std, double sigma, std::size_t n, const std::string& what) {
  EXPECT_NEAR(std, sigma, 4.0 * sigma / std::sqrt(2.0 * static_cast<double>(n))) << what;
}

RigidPoseSource::Motion constant_velocity(const Eigen::Vector3d& v) {
  return {[=](double t) { return Eigen::Vector3d(v * t); }, [=](double) { return v; },
          [](double) { return Eigen::Vector3d::Zero().eval(); }};
}

// ---- GNSS -----------------------------------------------------------------------------------------------------------

TEST(Gnss, GeodeticRoundTripAndDirections) {
  const GeodeticOrigin o;  // Innsbruck, east of Greenwich
  const Eigen::Vector3d origin = lla_from_G(o, Eigen::Vector3d::Zero());
  EXPECT_NEAR(origin.x(), o.latitude_deg * kDeg, 1e-12);
  EXPECT_NEAR(origin.y(), o.longitude_deg * kDeg, 1e-12);
  EXPECT_NEAR(origin.z(), o.height_m, 1e-9);
  const Eigen::Vector3d north = lla_from_G(o, {100, 0, 0});
  EXPECT_GT(north.x(), origin.x());
  // 100 m of meridian arc at 47 deg is 100 / 6.37e6 rad within 0.5 % (the meridian radius of curvature there).
  EXPECT_NEAR(north.x() - origin.x(), 100.0 / 6.3727e6, 0.005 * 100.0 / 6.3727e6);
  EXPECT_NEAR(north.y(), origin.y(), 1e-12);
  const Eigen::Vector3d west = lla_from_G(o, {0, 100, 0});
  EXPECT_LT(west.y(), origin.y());  // west: a smaller east longitude
  const Eigen::Vector3d up = lla_from_G(o, {0, 0, 10});
  EXPECT_NEAR(up.z(), o.height_m + 10.0, 1e-6);
  for (const Eigen::Vector3d& p : {Eigen::Vector3d(123.4, -56.7, 8.9), Eigen::Vector3d(-2000, 3000, -15)}) {
    EXPECT_LT((G_from_lla(o, lla_from_G(o, p)) - p).norm(), 1e-6);
  }
}

TEST(Gnss, WhiteNoiseMatchesTheConfiguration) {
  const RigidPoseSource source(600.0, 0.0, constant_velocity({1.0, -0.5, 0.0}));
  const AidingConfig c = from_text(
      "gnss: {rate_hz: 10, sigma_h_m: 0.5, sigma_v_m: 0.8, markov_sigma_h_m: 0, markov_sigma_v_m: 0, "
      "velocity_sigma_mps: 0.05}\n");
  const AidingScene scene;
  const SimSeries s = generate_gnss(source, c, scene, 7);
  ASSERT_EQ(s.size(), s.truth_size());
  ASSERT_EQ(s.size(), 6001u);
  EXPECT_EQ(s.info.type, "gnss");
  EXPECT_EQ(s.info.channels, 9u);
  EXPECT_EQ(s.info.channel_names[3], "std_n");
  std::vector<double> en, ew, eu, vn, vu;
  for (std::size_t k = 0; k < s.size(); ++k) {
    const Eigen::Vector3d p_meas = G_from_lla(scene.origin, {s.value(k, 0), s.value(k, 1), s.value(k, 2)});
    const Eigen::Vector3d p_true(s.truth_value(k, 3), s.truth_value(k, 4), s.truth_value(k, 5));
    en.push_back(p_meas.x() - p_true.x());
    ew.push_back(p_meas.y() - p_true.y());
    eu.push_back(p_meas.z() - p_true.z());
    vn.push_back(s.value(k, 6) - s.truth_value(k, 6));   // north = x
    vu.push_back(s.value(k, 8) - s.truth_value(k, 8));
    EXPECT_NEAR(s.value(k, 3), 0.5, 1e-12);  // reported std = sqrt(white^2 + markov^2)
    EXPECT_NEAR(s.value(k, 5), 0.8, 1e-12);
  }
  const auto check = [&](const std::vector<double>& e, double sigma, const std::string& what) {
    const test::Moments m = moments(e);
    expect_mean(m.mean, 0.0, sigma, m.n, what);
    expect_std(m.std, sigma, m.n, what);
  };
  check(en, 0.5, "north");
  check(ew, 0.5, "west");
  check(eu, 0.8, "up");
  check(vn, 0.05, "v north");
  check(vu, 0.05, "v up");
  // The antenna moves with the body: the last truth fix is 600 m north, 300 m east of the first.
  EXPECT_NEAR(s.truth_value(s.size() - 1, 3) - s.truth_value(0, 3), 600.0, 1e-9);
  EXPECT_NEAR(s.truth_value(s.size() - 1, 4) - s.truth_value(0, 4), -300.0, 1e-9);
  EXPECT_GT(s.truth_value(s.size() - 1, 0), s.truth_value(0, 0));  // further north: higher latitude
  EXPECT_GT(s.truth_value(s.size() - 1, 1), s.truth_value(0, 1));  // further east: higher longitude
}

TEST(Gnss, SlowErrorIsFirstOrderGaussMarkov) {
  const RigidPoseSource source(3000.0);
  const AidingConfig c = from_text(
      "gnss: {rate_hz: 1, sigma_h_m: 0, sigma_v_m: 0, markov_sigma_h_m: 1.5, markov_sigma_v_m: 2.5, "
      "markov_tau_s: 30}\n");
  const AidingScene scene;
  const SimSeries s = generate_gnss(source, c, scene, 11);
  std::vector<double> e;
  for (std::size_t k = 0; k < s.size(); ++k) {
    const Eigen::Vector3d p = G_from_lla(scene.origin, {s.value(k, 0), s.value(k, 1), s.value(k, 2)});
    e.push_back(p.x() - s.truth_value(k, 3));
  }
  // e_{k+1} - phi e_k must be white with std sigma sqrt(1 - phi^2): the exact discretisation.
  const double phi = std::exp(-1.0 / 30.0);
  std::vector<double> innovation;
  double cov = 0.0, var = 0.0;
  for (std::size_t k = 0; k + 1 < e.size(); ++k) {
    innovation.push_back(e[k + 1] - phi * e[k]);
    cov += e[k + 1] * e[k];
    var += e[k] * e[k];
  }
  const test::Moments m = moments(innovation);
  expect_std(m.std, 1.5 * std::sqrt(1.0 - phi * phi), m.n, "innovation");
  // Lag-1 autocorrelation phi = 0.967: with ~100 correlation times its estimate scatters by ~0.005; 0.02 is 4 SE.
  EXPECT_NEAR(cov / var, phi, 0.02);
}

TEST(Gnss, OutagesRemoveFixesAndMultipathIsFlagged) {
  const RigidPoseSource source(600.0);
  const AidingConfig c = from_text(
      "gnss:\n  rate_hz: 10\n  sigma_h_m: 0.1\n  sigma_v_m: 0.1\n  markov_sigma_h_m: 0\n  markov_sigma_v_m: 0\n"
      "  outages: [[100, 110.05]]\n  outage_rate_per_min: 1\n  outage_mean_duration_s: 2\n"
      "  multipath_rate_per_min: 2\n  multipath_mean_duration_s: 3\n  multipath_sigma_h_m: 5\n");
  const AidingScene scene;
  const SimSeries s = generate_gnss(source, c, scene, 3);
  ASSERT_EQ(s.truth_size(), 6001u);
  std::size_t lost = 0;
  for (std::size_t k = 0; k < s.truth_size(); ++k) {
    const double t = s.truth_t[k].seconds();
    if (t >= 100.0 && t < 110.05) {
      EXPECT_TRUE(s.truth_flags[k] & kFlagOutage) << t;
    }
    lost += (s.truth_flags[k] & kFlagOutage) != 0;
  }
  EXPECT_EQ(s.size() + lost, s.truth_size());
  // Random outages too: ~10 of 2 s in 10 min beyond the scheduled 101 fixes.
  EXPECT_GT(lost, 101u + 40u);
  std::size_t j = 0;
  std::vector<double> clean, jumped;
  for (std::size_t k = 0; k < s.size(); ++k) {
    EXPECT_FALSE(s.t[k].seconds() >= 100.0 && s.t[k].seconds() < 110.05) << "fix inside the scheduled outage";
    while (s.truth_t[j] != s.t[k]) ++j;
    const Eigen::Vector3d p = G_from_lla(scene.origin, {s.value(k, 0), s.value(k, 1), s.value(k, 2)});
    const double err = (p - Eigen::Vector3d(s.truth_value(j, 3), s.truth_value(j, 4), s.truth_value(j, 5))).norm();
    ((s.flags[k] & kFlagMultipath) ? jumped : clean).push_back(err);
    EXPECT_EQ(s.flags[k], s.truth_flags[j]);
  }
  ASSERT_GT(jumped.size(), 100u);
  // Clean fixes: 3-D error of 0.1 m per axis, never beyond 6 sigma; jumps: several metres.
  for (double e : clean) ASSERT_LT(e, 0.6);
  EXPECT_GT(moments(jumped).mean, 3.0);
}

// ---- UWB ------------------------------------------------------------------------------------------------------------

TEST(Uwb, RangesAreGeometricDistancePlusNoiseAndPositiveNlosBias) {
  const RigidPoseSource source(300.0, 0.3, constant_velocity({0.01, 0.01, 0.0}));
  const AidingConfig c = from_text(
      "uwb: {rate_hz: 10, sigma_m: 0.1, nlos_probability: 0.1, nlos_probability_occluded: 0.6, "
      "nlos_bias_mean_m: 0.3, dropout_probability: 0.05}\n");
  const std::vector<SimSeries> series = generate_uwb(source, c, {}, 5);
  ASSERT_EQ(series.size(), 9u);
  const std::vector<UwbReader> readers = uwb_readers(c.uwb);
  std::vector<double> los, nlos_err, nlos_bias;
  std::size_t dropped = 0, total = 0, occluded = 0, occluded_nlos = 0;
  for (std::size_t i = 0; i < series.size(); ++i) {
    const SimSeries& s = series[i];
    EXPECT_EQ(s.info.type, "uwb_range");
    EXPECT_EQ(s.info.site, readers[i].name);
    EXPECT_EQ(s.info.device["reader_p_G"][2].get<double>(), 2.5);
    std::size_t j = 0;
    for (std::size_t k = 0; k < s.truth_size(); ++k) {
      const Eigen::Vector3d tag(s.truth_value(k, 1), s.truth_value(k, 2), s.truth_value(k, 3));
      ASSERT_NEAR(s.truth_value(k, 0), (readers[i].p_G - tag).norm(), 1e-12);
      ++total;
      dropped += (s.truth_flags[k] & kFlagOutage) != 0;
      if (s.truth_flags[k] & kFlagOccluded) {
        ++occluded;
        occluded_nlos += (s.truth_flags[k] & kFlagNlos) != 0;
      }
      if (s.truth_flags[k] & kFlagNlos) {
        ASSERT_GT(s.truth_value(k, 4), 0.0);
      } else {
        ASSERT_EQ(s.truth_value(k, 4), 0.0);
      }
      if (j < s.size() && s.t[j] == s.truth_t[k]) {
        const double err = s.values[j] - s.truth_value(k, 0);
        if (s.flags[j] & kFlagNlos) {
          nlos_err.push_back(err);
          nlos_bias.push_back(s.truth_value(k, 4));
        } else {
          los.push_back(err);
        }
        ++j;
      }
    }
    EXPECT_EQ(j, s.size());
  }
  const test::Moments l = moments(los);
  expect_mean(l.mean, 0.0, 0.1, l.n, "LOS error");
  expect_std(l.std, 0.1, l.n, "LOS error");
  // NLOS: error = exponential bias (mean 0.3, std 0.3) + noise: mean 0.3 within 4 SE of sqrt(0.3^2 + 0.1^2).
  const test::Moments nl = moments(nlos_err);
  expect_mean(nl.mean, 0.3, std::hypot(0.3, 0.1), nl.n, "NLOS error");
  expect_mean(moments(nlos_bias).mean, 0.3, 0.3, nl.n, "NLOS bias");
  // Dropouts: a binomial fraction 0.05 within 4 SE.
  const double p_drop = static_cast<double>(dropped) / static_cast<double>(total);
  EXPECT_NEAR(p_drop, 0.05, 4.0 * std::sqrt(0.05 * 0.95 / static_cast<double>(total)));
  // Occluded links turn NLOS with the occluded probability.
  ASSERT_GT(occluded, 1000u);
  const double p_occ = static_cast<double>(occluded_nlos) / static_cast<double>(occluded);
  EXPECT_NEAR(p_occ, 0.6, 4.0 * std::sqrt(0.6 * 0.4 / static_cast<double>(occluded)));
}

TEST(Uwb, BodyBlocksReadersInFrontOfABackTag) {
  // Facing north with the tag on the back (T8 spinous process): readers to the north are behind the body.
  const RigidPoseSource source(1.0);
  const AidingConfig c = from_text("uwb: {rate_hz: 10, nlos_probability: 0, nlos_probability_occluded: 1}\n");
  const std::vector<SimSeries> series = generate_uwb(source, c, {}, 5);
  for (const SimSeries& s : series) {
    const double reader_x = s.info.device["reader_p_G"][0].get<double>();
    const double tag_x = s.truth_value(0, 1);
    const bool behind = (s.truth_flags[0] & kFlagOccluded) != 0;
    EXPECT_EQ(behind, reader_x > tag_x) << s.info.name;
    EXPECT_EQ((s.truth_flags[0] & kFlagNlos) != 0, behind) << s.info.name;
  }
}

TEST(Uwb, TdoaIsTheDifferenceOfRangesToTheReference) {
  const RigidPoseSource source(5.0, 0.0, constant_velocity({0.5, 0.2, 0.0}));
  const AidingConfig c = from_text(
      "uwb:\n  mode: tdoa\n  reference_reader: R5\n  sigma_m: 0\n  nlos_probability: 0\n"
      "  nlos_probability_occluded: 0\n  dropout_probability: 0\n");
  const std::vector<SimSeries> series = generate_uwb(source, c, {}, 5);
  ASSERT_EQ(series.size(), 8u);
  const std::vector<UwbReader> readers = uwb_readers(c.uwb);
  const Eigen::Vector3d ref = readers[4].p_G;
  for (const SimSeries& s : series) {
    EXPECT_EQ(s.info.type, "uwb_tdoa");
    EXPECT_EQ(s.info.device["reference_reader"], "R5");
    const Eigen::Vector3d r(s.info.device["reader_p_G"][0].get<double>(), s.info.device["reader_p_G"][1].get<double>(),
                            s.info.device["reader_p_G"][2].get<double>());
    ASSERT_EQ(s.size(), s.truth_size());
    for (std::size_t k = 0; k < s.size(); ++k) {
      const Eigen::Vector3d tag(s.truth_value(k, 1), s.truth_value(k, 2), s.truth_value(k, 3));
      ASSERT_NEAR(s.values[k], (r - tag).norm() - (ref - tag).norm(), 1e-12);
    }
  }
}

// ---- LPM ------------------------------------------------------------------------------------------------------------

TEST(Lpm, FixesMatchTheTagWithinTheNoise) {
  const RigidPoseSource source(300.0, 0.0, constant_velocity({8.0, 0.0, 0.0}));  // a skater's speed
  const AidingConfig c = from_text(
      "lpm:\n  rate_hz: 25\n  sigma_h_m: 0.1\n  sigma_v_m: 0.2\n  dropout_probability: 0.01\n  tags:\n"
      "    - {name: helmet, landmark: HeadTop}\n    - {name: back, landmark: T8}\n");
  const std::vector<SimSeries> series = generate_lpm(source, c, {}, 9);
  ASSERT_EQ(series.size(), 2u);
  EXPECT_EQ(series[0].info.type, "position");
  EXPECT_EQ(series[1].info.name, "lpm_back");
  // Time multiplexing: the second tag's epochs are 1 / (25 * 2) s later.
  EXPECT_EQ(series[1].truth_t[0].ns - series[0].truth_t[0].ns, 20'000'000);
  for (const SimSeries& s : series) {
    std::vector<double> ex, ez;
    std::size_t j = 0;
    for (std::size_t k = 0; k < s.size(); ++k) {
      while (s.truth_t[j] != s.t[k]) ++j;
      ex.push_back(s.value(k, 0) - s.truth_value(j, 0));
      ez.push_back(s.value(k, 2) - s.truth_value(j, 2));
    }
    expect_std(moments(ex).std, 0.1, ex.size(), "x");
    expect_mean(moments(ex).mean, 0.0, 0.1, ex.size(), "x");
    expect_std(moments(ez).std, 0.2, ez.size(), "z");
    const double lost = 1.0 - static_cast<double>(s.size()) / static_cast<double>(s.truth_size());
    EXPECT_NEAR(lost, 0.01, 4.0 * std::sqrt(0.01 * 0.99 / static_cast<double>(s.truth_size())));
  }
}

// ---- barometer ------------------------------------------------------------------------------------------------------

TEST(Baro, IsaGradientNearSeaLevel) {
  const double p0 = isa_pressure(0.0, 101325.0, 288.15, 0.0065, 9.80665);
  EXPECT_DOUBLE_EQ(p0, 101325.0);
  // ICAO: 12.0 Pa/m near sea level (rho g = 1.225 * 9.80665); 0.7 m -> 8.4 Pa (8.3 Pa with the exact formula).
  const double d07 = p0 - isa_pressure(0.7, 101325.0, 288.15, 0.0065, 9.80665);
  EXPECT_NEAR(d07, 8.43, 0.05);
  EXPECT_NEAR(p0 - isa_pressure(1.0, 101325.0, 288.15, 0.0065, 9.80665), 1.225 * 9.80665, 0.01);
  // 1000 m: 89874.6 Pa in the ICAO table.
  EXPECT_NEAR(isa_pressure(1000.0, 101325.0, 288.15, 0.0065, 9.80665), 89874.6, 1.0);
  EXPECT_NEAR(isa_height(isa_pressure(574.0, 101325.0, 288.15, 0.0065, 9.81), 101325.0, 288.15, 0.0065, 9.81),
              574.0, 1e-6);
}

TEST(Baro, PressureFollowsHeightWithNoiseAndDrift) {
  // Rising 0.7 m over 700 s at sea level.
  const RigidPoseSource source(700.0, 0.0, constant_velocity({0.0, 0.0, 0.001}));
  const AidingConfig c = from_text(
      "baro: {rate_hz: 20, noise_pa: 1.5, drift_random_walk_pa_per_sqrt_s: 0.05, resolution_pa: 0}\n");
  AidingScene scene;
  scene.origin.height_m = 0.0;
  const SimSeries s = generate_baro(source, c, scene, 21);
  EXPECT_EQ(s.info.type, "pressure");
  ASSERT_EQ(s.size(), s.truth_size());
  const std::size_t n = s.size();
  EXPECT_NEAR(s.truth_value(0, 0) - s.truth_value(n - 1, 0), 8.4, 0.1);
  EXPECT_NEAR(s.truth_value(n - 1, 1) - s.truth_value(0, 1), 0.7, 1e-9);
  std::vector<double> white, walk;
  for (std::size_t k = 0; k < n; ++k) {
    white.push_back(s.values[k] - s.truth_value(k, 0) - s.truth_value(k, 2));
    if (k > 0) walk.push_back(s.truth_value(k, 2) - s.truth_value(k - 1, 2));
  }
  expect_std(moments(white).std, 1.5, n, "white");
  expect_mean(moments(white).mean, 0.0, 1.5, n, "white");
  expect_std(moments(walk).std, 0.05 * std::sqrt(1.0 / 20.0), n - 1, "random walk increments");
  // Quantisation: every value a multiple of the resolution.
  const AidingConfig q = from_text("baro: {resolution_pa: 0.16}\n");
  const SimSeries sq = generate_baro(RigidPoseSource(2.0), q, scene, 21);
  for (double v : sq.values) EXPECT_NEAR(v / 0.16, std::round(v / 0.16), 1e-6);
}

// ---- insoles --------------------------------------------------------------------------------------------------------

TEST(Insoles, StandingCarriesBodyWeightSharedByTheFeet) {
  const RigidPoseSource source(2.0);
  const AidingConfig c = from_text("insoles: {force_noise_n: 0, cop_noise_m: 0}\n");
  const AidingScene scene;
  const std::vector<SimSeries> feet = generate_insoles(source, c, scene, 1);
  ASSERT_EQ(feet.size(), 2u);
  EXPECT_EQ(feet[0].info.site, "RightFoot");
  EXPECT_EQ(feet[0].info.type, "insole");
  const double weight = human23().total_mass() * 9.81;
  const model::Landmark& heel = human23().landmark(*human23().find_landmark("RightHeel"));
  for (std::size_t k = 0; k < feet[0].size(); ++k) {
    EXPECT_NEAR(feet[0].value(k, 0) + feet[1].value(k, 0), weight, 1e-9 * weight);
    EXPECT_NEAR(feet[0].value(k, 0), 0.5 * weight, 1e-9 * weight);  // symmetric pose
    for (const SimSeries& f : feet) {
      // CoP between the heel and the toe tip, on the sole (below the ankle).
      EXPECT_GT(f.value(k, 1), heel.p_B.x());
      EXPECT_LT(f.value(k, 1), 0.25);
      EXPECT_LT(f.value(k, 2), 0.0);
    }
  }
}

TEST(Insoles, FlightCarriesNothing) {
  const RigidPoseSource source(1.0, 0.0,
                               {[](double) { return Eigen::Vector3d(0, 0, 0.4); },
                                [](double) { return Eigen::Vector3d::Zero().eval(); },
                                [](double) { return Eigen::Vector3d(0, 0, -9.81); }});
  const std::vector<SimSeries> feet = generate_insoles(source, from_text("insoles: {}\n"), {}, 1);
  for (const SimSeries& f : feet) {
    for (std::size_t k = 0; k < f.size(); ++k) {
      EXPECT_EQ(f.value(k, 0), 0.0);
      EXPECT_TRUE(f.flags[k] & kFlagNoContact);
      EXPECT_EQ(f.truth_value(k, 0), 0.0);
    }
  }
}

TEST(Insoles, WalkAveragesBodyWeight) {
  const MotionTruth& walk = test::cmu_walk();
  // The clip's floor rises by ~5 cm over the walk (contact_truth_test.cpp, WalkAlternatesTheFeet): 0.10 m.
  const AidingConfig c = from_text("insoles: {rate_hz: 200}\ncontact: {height_threshold_m: 0.10}\n");
  const std::vector<SimSeries> feet = generate_insoles(walk, c, {}, 4);
  const double weight = walk.model().total_mass() * 9.81;
  double sum = 0.0, sum_meas = 0.0;
  std::size_t loaded = 0;
  const model::Landmark& heel = walk.model().landmark(*walk.model().find_landmark("RightHeel"));
  for (std::size_t k = 0; k < feet[0].truth_size(); ++k) {
    sum += feet[0].truth_value(k, 0) + feet[1].truth_value(k, 0);
    sum_meas += feet[0].value(k, 0) + feet[1].value(k, 0);
    for (const SimSeries& f : feet) {
      if (f.truth_value(k, 0) > 0.0) {
        ++loaded;
        EXPECT_GE(f.truth_value(k, 1), heel.p_B.x() - 1e-9);  // CoP inside the foot: from the heel ...
        EXPECT_LT(f.truth_value(k, 1), 0.3);                  // ... to the toe tip
      }
    }
  }
  const double mean = sum / static_cast<double>(feet[0].truth_size());
  std::printf("walk: mean vertical GRF %.1f N = %.3f body weight (measured %.3f)\n", mean, mean / weight,
              sum_meas / static_cast<double>(feet[0].truth_size()) / weight);
  // Over whole strides the mean vertical CoM acceleration is ~0 (-0.04 m/s^2 on this clip), so the mean force
  // would be m g; but the clip's truth has a root acceleration noise of +-40 m/s^2 (BVH root noise through the
  // interpolating spline, see the report), which F = max(0, .) clips: the mean lands at ~1.16 m g. The exact check
  // of the force physics is BouncingStanceAveragesBodyWeight; here a regression guard around the achieved 1.16.
  EXPECT_GT(mean / weight, 0.95);
  EXPECT_LT(mean / weight, 1.30);
  EXPECT_GT(loaded, feet[0].truth_size());  // feet share the load for much of the clip
}

TEST(Insoles, BouncingStanceAveragesBodyWeight) {
  // Standing and bobbing 15 mm up and down at 2 Hz (the feet stay within the 30 mm contact height): the vertical
  // force is m (g + a_z), a_z = -A w^2 sin(w t) (peak 2.4 m/s^2), and its mean over whole periods is exactly m g.
  constexpr double kA = 0.015, kW = 2.0 * std::numbers::pi * 2.0;
  const RigidPoseSource source(10.0, 0.0,
                               {[](double t) { return Eigen::Vector3d(0, 0, kA * (1.0 + std::sin(kW * t))); },
                                [](double t) { return Eigen::Vector3d(0, 0, kA * kW * std::cos(kW * t)); },
                                [](double t) { return Eigen::Vector3d(0, 0, -kA * kW * kW * std::sin(kW * t)); }});
  const AidingConfig c = from_text("insoles: {rate_hz: 100, force_noise_n: 0, cop_noise_m: 0}\n");
  const std::vector<SimSeries> feet = generate_insoles(source, c, {}, 4);
  const double weight = human23().total_mass() * 9.81;
  double sum = 0.0, peak = 0.0;
  const std::size_t n = feet[0].truth_size() - 1;  // [0, 10) s: 20 whole periods
  for (std::size_t k = 0; k < n; ++k) {
    const double f = feet[0].truth_value(k, 0) + feet[1].truth_value(k, 0);
    const double t = feet[0].truth_t[k].seconds();
    ASSERT_NEAR(f, human23().total_mass() * (9.81 - kA * kW * kW * std::sin(kW * t)), 1e-6 * weight) << t;
    sum += f;
    peak = std::max(peak, f);
  }
  EXPECT_NEAR(sum / static_cast<double>(n) / weight, 1.0, 1e-9);
  EXPECT_GT(peak / weight, 1.2);  // the dynamics are really there
}

// ---- markers ----------------------------------------------------------------------------------------------------------

TEST(Markers, OcclusionRateAndOmittedSamples) {
  const RigidPoseSource source(300.0);
  const AidingConfig c = from_text("markers: {rate_hz: 100, noise_m: 0.0005, occlusion_fraction: 0.05, "
                                   "occlusion_mean_duration_s: 0.2}\n");
  const std::vector<SimSeries> markers = generate_markers(source, c, {}, 13);
  ASSERT_EQ(markers.size(), 20u);
  std::size_t occluded = 0, total = 0, gaps = 0;
  std::vector<double> err;
  for (const SimSeries& m : markers) {
    EXPECT_EQ(m.info.type, "marker");
    std::size_t j = 0;
    for (std::size_t k = 0; k < m.truth_size(); ++k) {
      ++total;
      const bool occ = (m.truth_flags[k] & kFlagOccluded) != 0;
      occluded += occ;
      if (occ && (k == 0 || !(m.truth_flags[k - 1] & kFlagOccluded))) ++gaps;
      if (!occ) {
        ASSERT_LT(j, m.size());
        ASSERT_EQ(m.t[j], m.truth_t[k]);  // visible: present
        for (int a = 0; a < 3; ++a) err.push_back(m.value(j, static_cast<std::size_t>(a)) - m.truth_value(k, a));
        ++j;
      }
    }
    EXPECT_EQ(j, m.size());  // occluded: omitted
  }
  const double fraction = static_cast<double>(occluded) / static_cast<double>(total);
  // The occluded fraction is a sum over ~gaps independent gaps of geometric length: its standard error is about
  // fraction / sqrt(gaps) * sqrt(2) (gap count and gap length both vary); 4 SE.
  EXPECT_NEAR(fraction, 0.05, 4.0 * 0.05 * std::sqrt(2.0 / static_cast<double>(gaps)));
  const double mean_gap_s = static_cast<double>(occluded) / static_cast<double>(gaps) / 100.0;
  EXPECT_NEAR(mean_gap_s, 0.2, 4.0 * 0.2 / std::sqrt(static_cast<double>(gaps)));
  expect_std(moments(err).std, 0.0005, err.size(), "marker noise");
}

// ---- seeding ----------------------------------------------------------------------------------------------------------

bool same(const SimSeries& a, const SimSeries& b) {
  return a.info == b.info && a.t == b.t && a.values == b.values && a.flags == b.flags && a.truth_t == b.truth_t &&
         a.truth_values == b.truth_values && a.truth_flags == b.truth_flags;
}

TEST(Seeding, DeterministicPerSeedAndIndependentPerModule) {
  const MotionTruth& walk = test::cmu_walk();
  const AidingConfig all = load_aiding_preset("all");
  const AidingScene scene;
  const std::vector<SimSeries> a = generate_aiding(walk, all, scene, 42);
  const std::vector<SimSeries> b = generate_aiding(walk, all, scene, 42);
  const std::vector<SimSeries> other = generate_aiding(walk, all, scene, 43);
  ASSERT_EQ(a.size(), b.size());
  ASSERT_GT(a.size(), 20u);
  std::size_t differ = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_TRUE(same(a[i], b[i])) << a[i].info.name;
    differ += a[i].values != other[i].values;
  }
  EXPECT_EQ(differ, a.size());  // another seed changes every stream

  AidingConfig gnss_only = all;
  gnss_only.uwb.enabled = gnss_only.lpm.enabled = gnss_only.baro.enabled = false;
  gnss_only.insoles.enabled = gnss_only.markers.enabled = false;
  const std::vector<SimSeries> g = generate_aiding(walk, gnss_only, scene, 42);
  ASSERT_EQ(g.size(), 1u);
  EXPECT_TRUE(same(g[0], a[0]));  // adding the other modules left GNSS unchanged
}

TEST(Seeding, AddingAReaderOrAMarkerLeavesTheOthersUnchanged) {
  const MotionTruth& walk = test::cmu_walk();
  const AidingConfig two = from_text("uwb:\n  readers: [{name: A, position: [0, 0, 3]}, {name: B, position: [5, 0, 3]}]\n"
                                     "markers:\n  landmarks: [C7, RightHeel]\n");
  const AidingConfig three = from_text(
      "uwb:\n  readers: [{name: A, position: [0, 0, 3]}, {name: B, position: [5, 0, 3]}, "
      "{name: C, position: [0, 5, 3]}]\nmarkers:\n  landmarks: [LeftHeel, C7, RightHeel]\n");
  const std::vector<SimSeries> u2 = generate_uwb(walk, two, {}, 8), u3 = generate_uwb(walk, three, {}, 8);
  ASSERT_EQ(u3.size(), 3u);
  EXPECT_TRUE(same(u2[0], u3[0]));
  EXPECT_TRUE(same(u2[1], u3[1]));
  const std::vector<SimSeries> m2 = generate_markers(walk, two, {}, 8), m3 = generate_markers(walk, three, {}, 8);
  EXPECT_TRUE(same(m2[0], m3[1]));
  EXPECT_TRUE(same(m2[1], m3[2]));
}

}  // namespace
}  // namespace kt::sim::aiding
