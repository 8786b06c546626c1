// The UWB aiding module (aiding/uwb.h): range and TDoA Jacobians by finite differences through the rigid-body host's
// mount point, multilateration, the closed loop on the navigator (heading from motion, NLOS robustness, the range
// bias state), and the YAML / bind errors.
// GCC 12 at -O3 reports a false -Warray-bounds inside Eigen when the checker's VectorXd wraps a 1-row residual.
#pragma GCC diagnostic ignored "-Warray-bounds"

#include "aiding/uwb.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <numbers>
#include <random>

#include "aiding/aiding_set.h"
#include "aiding/registry.h"
#include "config/config.h"
#include "engine/math/frames.h"
#include "engine/nav/nav_run.h"
#include "engine/nav/navigator.h"
#include "io/recording.h"
#include "tests/engine/nav/nav_test_support.h"
#include "tests/aiding/jacobian_state.h"
#include "tests/testing/jacobian_checker.h"

namespace kt::aiding {
namespace {

using JacobianState = test::AidingJacobianState;
constexpr double kTol = test::kJacobianTol;

TEST(UwbJacobians, RangeWithBiasStateAndLeverArm) {
  for (unsigned seed = 1; seed <= 4; ++seed) {
    const JacobianState js(seed);
    const Vec3 reader(12.0, -7.0, 2.5);
    EXPECT_TRUE(test::expect_measurement_jacobian(
        js.state,
        [&](const eskf::State& s) {
          return uwb_range_measurement(js.point(s), reader, 15.0, js.extra, s.scalar(js.extra), 0.1);
        },
        kTol));
  }
}

TEST(UwbJacobians, TdoaWithLeverArm) {
  for (unsigned seed = 1; seed <= 4; ++seed) {
    const JacobianState js(seed);
    EXPECT_TRUE(test::expect_measurement_jacobian(
        js.state,
        [&](const eskf::State& s) {
          return uwb_tdoa_measurement(js.point(s), Vec3(12.0, -7.0, 2.5), Vec3(-10.0, 10.0, 2.5), 1.0, 0.1);
        },
        kTol));
  }
}

TEST(UwbJacobians, RangeAndTdoaWithLeverArmState) {
  for (unsigned seed = 1; seed <= 4; ++seed) {
    JacobianState js(seed);
    std::mt19937 rng(seed);
    std::normal_distribution<double> n(0.0, 0.05);
    UwbLeverArm lever;
    lever.block = js.state.add_vector<3>("lever", Vec3(n(rng), n(rng), n(rng)), 0.03);
    const auto lv = [&](const eskf::State& s) {
      UwbLeverArm l = lever;
      l.dl_B = s.vec(lever.block);
      return l;
    };
    EXPECT_TRUE(test::expect_measurement_jacobian(
        js.state,
        [&](const eskf::State& s) {
          return uwb_range_measurement(js.point(s), Vec3(12.0, -7.0, 2.5), 15.0, js.extra, s.scalar(js.extra), 0.1,
                                       lv(s));
        },
        kTol));
    EXPECT_TRUE(test::expect_measurement_jacobian(
        js.state,
        [&](const eskf::State& s) {
          return uwb_tdoa_measurement(js.point(s), Vec3(12.0, -7.0, 2.5), Vec3(-10.0, 10.0, 2.5), 1.0, 0.1, lv(s));
        },
        kTol));
  }
}

TEST(UwbShadow, ReadersBehindTheTagsTangentPlane) {
  // A back tag (outward normal -X of B) on an upright body facing north (q_GB = identity: B's X = G's x).
  const Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  const Vec3 n_B(-1.0, 0.0, 0.0), tag(0.0, 0.0, 1.3);
  EXPECT_TRUE(uwb_shadowed(tag, q, n_B, Vec3(10.0, 0.0, 2.5), 0.0));    // ahead: through the body
  EXPECT_FALSE(uwb_shadowed(tag, q, n_B, Vec3(-10.0, 0.0, 2.5), 0.0));  // behind: line of sight
  // Abeam, 2 deg behind the tangent plane: shadowed only with a margin of more than 2 deg.
  const Vec3 abeam(-10.0 * std::sin(0.035), 10.0, 1.3);
  EXPECT_FALSE(uwb_shadowed(tag, q, n_B, abeam, 0.0));
  EXPECT_TRUE(uwb_shadowed(tag, q, n_B, abeam, 5.0 * std::numbers::pi / 180.0));
  // Turned to face south (180 deg about z): the same readers swap.
  const Eigen::Quaterniond south(Eigen::AngleAxisd(std::numbers::pi, Vec3::UnitZ()));
  EXPECT_FALSE(uwb_shadowed(tag, south, n_B, Vec3(10.0, 0.0, 2.5), 0.0));
  EXPECT_TRUE(uwb_shadowed(tag, south, n_B, Vec3(-10.0, 0.0, 2.5), 0.0));
  EXPECT_FALSE(uwb_shadowed(tag, q, Vec3::Zero(), Vec3(10.0, 0.0, 2.5), 0.0));  // no normal: never
}

TEST(UwbJacobians, RangeResidualIsMeasuredMinusPredicted) {
  const JacobianState js(3);
  const PointState p = js.point(js.state);
  const Vec3 reader = p.p_G + Vec3(3.0, 4.0, 0.0);  // 5 m away
  const auto m = uwb_range_measurement(p, reader, 5.3, eskf::BlockRef<eskf::Scalar>{}, 0.0, 0.1);
  EXPECT_NEAR(m.residual(0), 0.3, 1e-12);
  EXPECT_NEAR(m.noise(0, 0), 0.01, 1e-15);
}

TEST(UwbNlos, PosteriorSeparatesLosFromNlos) {
  const double S = 0.01, mu = 0.3;  // sigma 0.1 m, a well-known state
  // At the prediction a LOS range is likelier (likelihood ratio ~0.33): the posterior falls below the prior.
  const UwbNlosPosterior at0 = uwb_nlos_posterior(0.0, S, 0.05, mu);
  EXPECT_LT(at0.p_nlos, 0.05);
  EXPECT_GT(at0.p_nlos, 0.005);
  // 5 sigma long: NLOS for sure, the excess the truncated normal r - S/mu (0.467 m), the state barely moved.
  const UwbNlosPosterior far = uwb_nlos_posterior(0.5, S, 0.05, mu);
  EXPECT_GT(far.p_nlos, 0.99);
  EXPECT_NEAR(far.nlos_excess, 0.5 - S / mu, 1e-3);
  EXPECT_NEAR(far.excess_var, S, 0.1 * S);
  // Shorter than predicted: an excess is never negative, only the noise of an NLOS range can make it short: the
  // posterior falls well below the prior, the further the lower (likelihood ratio ~ S / (mu |r - S/mu|) far out:
  // 0.09 at 3 sigma, 0.05 at 6 sigma).
  const double p3 = uwb_nlos_posterior(-0.3, S, 0.5, mu).p_nlos, p6 = uwb_nlos_posterior(-0.6, S, 0.5, mu).p_nlos;
  EXPECT_LT(p3, 0.1);
  EXPECT_LT(p6, p3);
  // Far into the tails the log-domain arithmetic stays finite.
  const UwbNlosPosterior tail = uwb_nlos_posterior(50.0, 1e-4, 0.5, mu);
  EXPECT_TRUE(std::isfinite(tail.p_nlos) && std::isfinite(tail.excess_mean) && std::isfinite(tail.excess_var));
  EXPECT_TRUE(std::isfinite(uwb_nlos_posterior(-50.0, 1e-4, 0.5, mu).p_nlos));
  // Not finite input: no NLOS claim.
  EXPECT_EQ(uwb_nlos_posterior(std::nan(""), S, 0.5, mu).p_nlos, 0.0);
}

TEST(UwbNlos, EquivalentUpdateMatchesTheMixturePosterior) {
  // One scalar state x ~ N(0, P), z = x + B + n, n ~ N(0, R), B = 0 (LOS) or Exp(mu) (NLOS, prior pi0). The exact
  // posterior by quadrature on a fine grid against the Kalman update with (r', R') of uwb_nlos_equivalent.
  const double P = 0.04, R = 0.01, mu = 0.3, pi0 = 0.5;
  const auto phi = [](double x) { return 0.5 * std::erfc(-x / std::sqrt(2.0)); };
  for (const double z : {-0.2, 0.0, 0.15, 0.35, 0.8}) {
    double w = 0.0, m1 = 0.0, m2 = 0.0;
    for (int k = -40000; k <= 40000; ++k) {
      const double x = k * 5e-5;  // +-2 m (10 sigma)
      const double y = z - x;   // = B + n
      const double los = std::exp(-0.5 * y * y / R) / std::sqrt(2.0 * std::numbers::pi * R);
      const double nlos = std::exp(R / (2.0 * mu * mu) - y / mu) * phi((y - R / mu) / std::sqrt(R)) / mu;
      const double p = std::exp(-0.5 * x * x / P) * ((1.0 - pi0) * los + pi0 * nlos);
      w += p;
      m1 += p * x;
      m2 += p * x * x;
    }
    const double mean = m1 / w, var = m2 / w - mean * mean;
    const UwbNlosPosterior post = uwb_nlos_posterior(z, P + R, pi0, mu);
    double r2 = 0.0, R2 = 0.0;
    ASSERT_TRUE(uwb_nlos_equivalent(z, P + R, R, post, r2, R2));
    EXPECT_GE(R2, R);
    const double K = P / (P + R2);
    // Quadrature on 5e-5 m steps: 1e-4 m and 1e-5 m^2 are far below any modelling difference, and an error in the
    // moment matching (a wrong sign of E[B|z], a missing pi (1 - pi) E_b^2) is > 1e-3.
    EXPECT_NEAR(K * r2, mean, 1e-4) << "z " << z;
    if (var < 0.95 * P) {
      EXPECT_NEAR(P - K * P, var, 1e-5) << "z " << z;
    } else {
      // A posterior broader than the prior (z = 0.8: LOS and NLOS both plausible, far apart) is no measurement:
      // Var[B|z] is clamped, the update carries (almost) no information.
      EXPECT_GT(P - K * P, 0.9 * P) << "z " << z;
    }
  }
}

std::vector<Vec3> grid(const Vec3& centre, double extent, double z_alt) {
  std::vector<Vec3> r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      r.push_back(centre + Vec3((i - 1) * extent / 2, (j - 1) * extent / 2, ((i + j) % 2 ? z_alt : 0.0)));
  return r;
}

TEST(UwbMultilateration, RecoversThePointFromRangesAndFromDifferences) {
  const std::vector<Vec3> readers = grid(Vec3(0, 0, 2.5), 20.0, 1.0);
  const Vec3 truth(3.2, -4.1, 1.1);
  std::vector<double> ranges, diffs;
  for (const Vec3& r : readers) ranges.push_back((r - truth).norm());
  Vec3 p;
  Mat3 cov;
  ASSERT_TRUE(uwb_multilaterate(readers, ranges, 0.1, Vec3(0, 0, 1.5), p, cov));
  EXPECT_LT((p - truth).norm(), 1e-6);
  // 9 readers with sigma 0.1: the horizontal sigma is below the range sigma; the vertical is weaker (flat grid).
  EXPECT_LT(std::sqrt(cov(0, 0)), 0.1);
  EXPECT_GT(cov(2, 2), cov(0, 0));
  const Vec3 ref = readers.front();
  std::vector<Vec3> others(readers.begin() + 1, readers.end());
  for (const Vec3& r : others) diffs.push_back((r - truth).norm() - (ref - truth).norm());
  ASSERT_TRUE(uwb_multilaterate(others, diffs, 0.1, Vec3(0, 0, 1.5), p, cov, &ref));
  EXPECT_LT((p - truth).norm(), 1e-6);
  // Too few readers.
  EXPECT_FALSE(uwb_multilaterate({readers[0], readers[1]}, {1.0, 2.0}, 0.1, Vec3::Zero(), p, cov));
}

// --- closed loop ----------------------------------------------------------------------------------------------------

struct UwbScenario {
  double speed = 3.0;
  double sigma = 0.10;
  double nlos_probability = 0.0, nlos_mean = 0.5;
  double bias = 0.0;
  bool tdoa = false;
  unsigned seed = 7;
  // Body shadow: a reader behind the plane through the tag with outward normal R_GS shadow_normal_S gets an
  // Exp(shadow_mean) bias with probability shadow_probability (the synthesis model, docs/aiding_synthesis.md 4).
  double shadow_probability = 0.0, shadow_mean = 0.3;
  Vec3 shadow_normal_S = Vec3(-1.0, 0.0, 0.0);
  // One reader's range (the tdoa reference: index 0) longer by bias_step over [bias_t0, bias_t1) s: a person or a
  // wall between tag and reader for a while.
  int bias_reader = -1;
  double bias_t0 = 0.0, bias_t1 = 0.0, bias_step = 0.0;
  // The horizontal RMSE is also reported over [window_t0, window_t1) s.
  double window_t0 = 0.0, window_t1 = 0.0;
  // Ranges only: one stream per reader as the simulator and a recorder write them (type uwb_range, one `range`
  // channel, bit 0 set on a range that got an NLOS excess), merged by merge_uwb_reader_streams into what the module
  // binds (the device's per-reader NLOS flags then sit in bits 8 + i).
  bool per_reader_streams = false;
};

struct UwbOutcome {
  double rmse_h = 0.0, rmse_v = 0.0, heading_max_deg = 0.0;
  double rmse_h_window = 0.0;
  std::vector<Counter> counters;
  std::vector<eskf::ChannelStats> channels;
  double bias = 0.0;
};

std::uint64_t counter(const std::vector<Counter>& cs, const std::string& n) {
  for (const Counter& c : cs)
    if (c.name == n) return c.value;
  ADD_FAILURE() << "no counter " << n;
  return 0;
}

// A per-reader range stream as the simulator and a recorder write them: reader "R<i + 1>" of tag `tag` at p_G,
// one `range` channel (no samples yet).
AidingStream reader_stream(int i, const Vec3& p_G, const std::string& tag) {
  AidingStream r;
  const std::string name = "R" + std::to_string(i + 1);
  r.info.name = "uwb_" + tag + "_" + name;
  r.info.type = "uwb_range";
  r.info.channel_names = {"range"};
  r.info.channel_units = {"m"};
  r.info.device = {{"reader", name}, {"reader_p_G", {p_G.x(), p_G.y(), p_G.z()}}, {"tag", tag}};
  return r;
}

// The analytic test motion (no magnetometer: heading unknown at alignment), 9 readers around its path at 10 Hz,
// the tag 0.3 m above the IMU.
UwbOutcome run_uwb(const UwbScenario& sc, const std::string& module_yaml) {
  test::TestMotion motion;
  motion.speed = sc.speed;
  motion.duration_s = 40.0;
  motion.gyr_noise = 0.002;
  motion.acc_noise = 0.02;
  std::vector<ImuSample> imu;
  std::vector<test::MotionTruth> truth;
  motion.generate(imu, truth);
  Vec3 lo = truth.front().p_G, hi = lo;
  for (const auto& t : truth) {
    lo = lo.cwiseMin(t.p_G);
    hi = hi.cwiseMax(t.p_G);
  }
  const Vec3 centre = 0.5 * (lo + hi) + Vec3(0, 0, 2.5);
  const std::vector<Vec3> readers = grid(centre, (hi - lo).head<2>().maxCoeff() + 10.0, 1.0);
  const Vec3 r_S(0.0, 0.0, 0.3);
  AidingStream s;
  s.info.name = "uwb";
  s.info.type = sc.tdoa ? "uwb_tdoa" : "uwb_range";
  s.info.device = {{"readers", nlohmann::json::array()}};
  if (sc.tdoa) s.info.device["reference_p_G"] = {readers[0].x(), readers[0].y(), readers[0].z()};
  for (std::size_t i = sc.tdoa ? 1 : 0; i < readers.size(); ++i) {
    const std::string name = "R" + std::to_string(i + 1);
    s.info.channel_names.push_back((sc.tdoa ? "tdoa_" : "range_") + name);
    s.info.channel_units.push_back("m");
    s.info.device["readers"].push_back({{"name", name}, {"p_G", {readers[i].x(), readers[i].y(), readers[i].z()}}});
  }
  std::mt19937 rng(sc.seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  std::exponential_distribution<double> expo(1.0 / sc.nlos_mean);
  std::vector<std::uint32_t> nlos_flags;  // per epoch, bit i: reader i's range got an NLOS excess
  for (std::size_t k = 0; k < truth.size(); k += 10) {
    const Vec3 tag = truth[k].p_G + truth[k].q_GS * r_S;
    s.t.push_back(truth[k].t);
    nlos_flags.push_back(0);
    const double t_k = truth[k].t.seconds();
    const auto step = [&](std::size_t i) {
      return static_cast<int>(i) == sc.bias_reader && t_k >= sc.bias_t0 && t_k < sc.bias_t1 ? sc.bias_step : 0.0;
    };
    const double ref = (readers[0] - tag).norm() + step(0);
    for (std::size_t i = sc.tdoa ? 1 : 0; i < readers.size(); ++i) {
      double z = (readers[i] - tag).norm() + sc.sigma * n01(rng) + sc.bias + step(i);
      if (u01(rng) < sc.nlos_probability) {
        z += expo(rng);
        nlos_flags.back() |= 1u << i;
      }
      if (sc.shadow_probability > 0.0) {  // (drawn only then: the other scenarios keep their realisations)
        const bool behind = (readers[i] - tag).dot(truth[k].q_GS * sc.shadow_normal_S) < 0.0;
        const double u_shadow = u01(rng), b_shadow = std::exponential_distribution<double>(1.0 / sc.shadow_mean)(rng);
        if (behind && u_shadow < sc.shadow_probability) z += b_shadow;
      }
      if (sc.tdoa) z -= ref;
      s.values.push_back(z);
    }
    s.flags.push_back(0);
  }
  if (sc.per_reader_streams && !sc.tdoa) {
    std::vector<AidingStream> per;
    for (std::size_t i = 0; i < readers.size(); ++i) {
      AidingStream r = reader_stream(static_cast<int>(i), readers[i], "tag");
      for (std::size_t k = 0; k < s.t.size(); ++k) {
        r.t.push_back(s.t[k]);
        r.values.push_back(s.values[k * readers.size() + i]);
        r.flags.push_back((nlos_flags[k] >> i) & 1u);
      }
      per.push_back(std::move(r));
    }
    std::vector<AidingStream> merged = merge_uwb_reader_streams(per);
    EXPECT_EQ(merged.size(), 1u);
    EXPECT_EQ(merged[0].info.channel_names, s.info.channel_names);
    EXPECT_EQ(merged[0].values, s.values);  // one schedule: the rows are the epochs
    s = std::move(merged[0]);
  }
  Registry reg = Registry::with_builtins();
  AidingSet set(reg);
  set.load(YAML::Load("- type: uwb\n  lever_arm: [0, 0, 0.3]\n" + module_yaml), "test.yaml");
  set.bind(0, s.info);
  nav::Navigator nav(nav::NavParams{}, set);
  const auto sol = test::run_nav(nav, set, imu, {&s});
  UwbOutcome out;
  double se_h = 0.0, se_v = 0.0, se_w = 0.0;
  std::size_t n = 0, n_w = 0;
  for (const nav::NavSolution& x : sol) {
    const double t = x.t.seconds();
    if (t < 15.0) continue;  // motion starts at 3 s; 12 s to converge
    const std::size_t k = static_cast<std::size_t>(std::llround(t * motion.rate_hz));
    if (k >= truth.size()) continue;
    const Vec3 e = x.p_G - truth[k].p_G;
    if (t >= sc.window_t0 && t < sc.window_t1) {
      se_w += e.head<2>().squaredNorm();
      ++n_w;
    }
    se_h += e.head<2>().squaredNorm();
    se_v += e.z() * e.z();
    ++n;
    const double head = std::abs(math::split_heading_inclination((x.q_GS * truth[k].q_GS.conjugate()).normalized())
                                     .heading) * 180.0 / std::numbers::pi;
    out.heading_max_deg = std::max(out.heading_max_deg, head);
  }
  EXPECT_GT(n, 2000u);
  out.rmse_h = std::sqrt(se_h / static_cast<double>(n));
  out.rmse_v = std::sqrt(se_v / static_cast<double>(n));
  out.rmse_h_window = n_w > 0 ? std::sqrt(se_w / static_cast<double>(n_w)) : 0.0;
  const auto rep = set.report();
  out.counters = rep[0].counters;
  out.channels = rep[0].channels;
  const int bi = nav.filter().state().find("uwb.bias");
  if (bi >= 0) out.bias = nav.filter().state().nominal()[nav.filter().state().block(bi).nom_offset];
  return out;
}

TEST(UwbNav, RangesTrackTheMotionAndInitialiseTheHeading) {
  const UwbOutcome o = run_uwb(UwbScenario{}, "");
  EXPECT_EQ(counter(o.counters, "init_fixes"), 1u);
  EXPECT_EQ(counter(o.counters, "heading_inits"), 1u);
  // 9 ranges of 0.1 m at 10 Hz, with the INS smoothing between epochs: a few cm (measured ~0.03 m); 0.06 m is
  // twice that and below the 5 cm-per-range target's failure modes (a wrong Jacobian sign diverges to metres).
  EXPECT_LT(o.rmse_h, 0.06) << o.rmse_h;
  EXPECT_LT(o.rmse_v, 0.15) << o.rmse_v;
  // Position-only aiding observes yaw through the accelerations only (3 m/s, gentle turns): a few degrees at most
  // (measured 8.0 deg peak since the navigator's alignment takes the gyro-bias sigma from the rate's scatter; 12 is
  // clear of it and far below a heading that is not observed at all).
  EXPECT_LT(o.heading_max_deg, 12.0);
  std::printf("uwb: rmse_h %.4f m, rmse_v %.4f m, heading max %.2f deg\n", o.rmse_h, o.rmse_v, o.heading_max_deg);
}

TEST(UwbNav, TdoaTracksTheMotion) {
  UwbScenario sc;
  sc.tdoa = true;
  const UwbOutcome o = run_uwb(sc, "");
  EXPECT_EQ(counter(o.counters, "heading_inits"), 1u);
  EXPECT_LT(o.rmse_h, 0.10) << o.rmse_h;
}

TEST(UwbNav, AsymmetricWeightingResistsNlosBiases) {
  UwbScenario sc;
  sc.nlos_probability = 0.3;
  sc.nlos_mean = 0.5;
  const UwbOutcome robust = run_uwb(sc, "  nlos_model: weighting\n");
  // The same data without weighting (thresholds out of reach) and without the gate.
  const UwbOutcome plain =
      run_uwb(sc, "  nlos_model: weighting\n  nlos_threshold: 100\n  los_threshold: 100\n  gate_probability: 0\n");
  // The mixture model (the default), with its mean excess and LOS prior left at their defaults (0.3 m, 0.05): the
  // online estimates learn the 30 % x 0.5 m of this scene.
  const UwbOutcome mixture = run_uwb(sc, "");
  EXPECT_GT(counter(robust.counters, "nlos_downweighted"), 100u);
  EXPECT_EQ(counter(plain.counters, "nlos_downweighted"), 0u);
  EXPECT_GT(counter(mixture.counters, "nlos_detected"), 300u);  // ~1000 of the ~3400 ranges are biased
  // 30 % of the ranges carry +0.5 m on average: unweighted, the position is pulled by decimetres.
  EXPECT_LT(robust.rmse_h, 0.7 * plain.rmse_h) << robust.rmse_h << " vs " << plain.rmse_h;
  EXPECT_LT(robust.rmse_h, 0.10) << robust.rmse_h;
  EXPECT_LT(mixture.rmse_h, 0.7 * plain.rmse_h) << mixture.rmse_h << " vs " << plain.rmse_h;
  EXPECT_LT(mixture.rmse_h, 0.10) << mixture.rmse_h;
  std::printf("uwb nlos 30%% x Exp(0.5 m): rmse_h mixture %.4f m, weighting %.4f m, unweighted %.4f m\n",
              mixture.rmse_h, robust.rmse_h, plain.rmse_h);
}

// The per-reader streams' NLOS flags survive the merge (issue 5): with `nlos_flag: reject` the flagged ranges are
// skipped, exactly the ones that got an excess, and the fix is better than the mixture's without them.
TEST(UwbNav, MergedPerReaderNlosFlagsReachTheModule) {
  UwbScenario sc;
  sc.nlos_probability = 0.3;
  sc.nlos_mean = 0.5;
  sc.per_reader_streams = true;
  const UwbOutcome reject = run_uwb(sc, "  nlos_flag: reject\n");
  const UwbOutcome inflate = run_uwb(sc, "  nlos_flag: inflate\n  nlos_sigma_m: 1.0\n");
  const UwbOutcome ignore = run_uwb(sc, "");
  const std::uint64_t flagged = counter(reject.counters, "flagged_nlos");
  // ~30 % of ~3600 ranges (9 readers, 400 epochs) are NLOS: each is flagged, skipped with reject.
  EXPECT_GT(flagged, 900u);
  EXPECT_LT(flagged, 1300u);
  EXPECT_EQ(counter(reject.counters, "flagged_skipped"), flagged);
  EXPECT_EQ(counter(inflate.counters, "flagged_nlos"), flagged);
  EXPECT_EQ(counter(inflate.counters, "flagged_skipped"), 0u);
  EXPECT_EQ(counter(ignore.counters, "flagged_nlos"), flagged);  // counted, not acted on
  EXPECT_EQ(counter(ignore.counters, "flagged_skipped"), 0u);
  // With the biased ranges removed by their flags the fix is at the LOS noise (measured below); the mixture alone
  // keeps part of the biases. The guard: at least as good as the mixture.
  EXPECT_LT(reject.rmse_h, ignore.rmse_h) << reject.rmse_h << " vs " << ignore.rmse_h;
  std::printf("uwb merged per-reader flags, nlos 30%% x Exp(0.5 m): rmse_h reject %.4f m, inflate %.4f m, "
              "mixture without flags %.4f m; %llu flagged\n",
              reject.rmse_h, inflate.rmse_h, ignore.rmse_h, static_cast<unsigned long long>(flagged));
}

// merge_streams carries a member's NLOS flag to bit 8 + (its merged column), keeps bit 0 clear, leaves the rows of
// unflagged members at 0, and counts a flag whose column has no bit (>= 24).
TEST(UwbMerge, PerReaderFlagsBecomeTheRowsReaderBits) {
  const auto reader = [](int i, std::vector<double> t_s, std::vector<std::uint32_t> flags) {
    AidingStream r = reader_stream(i, Vec3(1.0 * i, 0.0, 2.5), "back");
    for (const double t : t_s) {
      r.t.push_back(Timestamp::from_seconds(t));
      r.values.push_back(5.0 + i);
    }
    r.flags = std::move(flags);
    return r;
  };
  std::vector<AidingStream> in;
  in.push_back(reader(0, {0.0, 0.1}, {1u, 0u}));               // NLOS (bit 0) at 0
  in.push_back(reader(1, {0.0, 0.1, 0.2}, {0u, 1u << 8, 0u}));  // its own per-reader bit (8 + 0) at 0.1
  in.push_back(reader(2, {0.1, 0.2}, {0u, 1u | (1u << 2)}));   // NLOS and occluded (bit 2: not a UWB flag) at 0.2
  const std::vector<AidingStream> out = merge_uwb_reader_streams(in);
  ASSERT_EQ(out.size(), 1u);
  const AidingStream& m = out[0];
  ASSERT_EQ(m.size(), 3u);
  EXPECT_EQ(m.flags[0], 1u << 8);                // R1 (column 0)
  EXPECT_EQ(m.flags[1], 1u << 9);                // R2 (column 1)
  EXPECT_EQ(m.flags[2], 1u << 10);               // R3 (column 2); bit 0 and bit 2 not carried
  EXPECT_FALSE(m.info.device.contains("nlos_flags_unmerged"));
  for (std::size_t k = 0; k < m.size(); ++k) {
    for (int c = 0; c < 3; ++c) EXPECT_EQ(uwb_channel_flagged(m.flags[k], c), (m.flags[k] >> (8 + c)) & 1u) << k;
  }
  // 26 readers: the 25th and 26th (columns 24, 25) have no bit.
  std::vector<AidingStream> many;
  for (int i = 0; i < 26; ++i) many.push_back(reader(i, {0.0}, {i >= 23 ? 1u : 0u}));
  const AidingStream big = merge_uwb_reader_streams(many)[0];
  EXPECT_EQ(big.flags[0], 1u << 31);  // column 23
  EXPECT_EQ(big.info.device.value("nlos_flags_unmerged", 0), 2);
  // The generic merge (markers) keeps its rows at 0.
  const std::vector<const AidingStream*> ptrs = {&in[0], &in[1]};
  const AidingStream plain = merge_streams(ptrs, {{"a"}, {"b"}}, in[0].info);
  for (const std::uint32_t f : plain.flags) EXPECT_EQ(f, 0u);
}

TEST(UwbNav, BodyShadowSkipsTheReadersBehindTheBody) {
  UwbScenario sc;
  sc.shadow_probability = 0.8;  // the uwb_hall preset's nlos_probability_occluded, bias mean 0.3 m
  const std::string normal = "  shadow_normal_B: [-1, 0, 0]\n";
  const std::string weighting = "  nlos_model: weighting\n  nlos_window_s: 0\n";
  const UwbOutcome with = run_uwb(sc, normal + weighting + "  body_shadow: true\n  shadow_action: reject\n");
  const UwbOutcome without = run_uwb(sc, normal + weighting + "  body_shadow: false\n");
  EXPECT_GT(counter(with.counters, "shadowed"), 1000u);
  EXPECT_EQ(counter(without.counters, "shadowed"), 0u);
  // Half the readers 80 % NLOS: weighting alone leaves the small biases (Exp: 40 % below 0.15 m) pulling the tag
  // away from them; skipping the shadowed readers removes them. Measured 0.044 vs 0.075 m (seed 7).
  EXPECT_LT(with.rmse_h, 0.75 * without.rmse_h) << with.rmse_h << " vs " << without.rmse_h;
  EXPECT_LT(with.rmse_h, 0.06) << with.rmse_h;
  // The default: the shadowed readers kept, with the prior nlos_prior_shadowed in the mixture; and the mixture
  // without the geometry (its window test finds the biased readers from their innovations).
  const UwbOutcome prior = run_uwb(sc, normal);
  const UwbOutcome blind = run_uwb(sc, normal + "  body_shadow: false\n");
  EXPECT_GT(counter(prior.counters, "shadowed"), 1000u);
  EXPECT_GT(counter(blind.counters, "window_nlos"), 300u);
  // Measured (seed 7): prior 0.049, window 0.062, reject 0.044, weighting only 0.075 m. On one seed of this
  // scene the prior and the rejection are alike; on the simulated hall the prior wins (docs/aiding_plugins.md 9).
  EXPECT_LT(prior.rmse_h, 0.75 * without.rmse_h) << prior.rmse_h << " vs " << without.rmse_h;
  EXPECT_LT(prior.rmse_h, 0.06) << prior.rmse_h;
  EXPECT_LT(blind.rmse_h, 0.9 * without.rmse_h) << blind.rmse_h << " vs " << without.rmse_h;
  std::printf("uwb body shadow 80%% x Exp(0.3 m): rmse_h mixture + shadow prior %.4f m, mixture + window %.4f m, "
              "reject shadowed %.4f m, weighting only %.4f m\n",
              prior.rmse_h, blind.rmse_h, with.rmse_h, without.rmse_h);
}

TEST(UwbNav, NlosReaderIsDetectedAndDownWeighted) {
  // Reader R3 +0.5 m for 2 s (20 epochs at 10 Hz), no other NLOS, no geometry: the innovations alone.
  UwbScenario sc;
  sc.bias_reader = 2;
  sc.bias_t0 = 20.0;
  sc.bias_t1 = 22.0;
  sc.bias_step = 0.5;
  sc.window_t0 = 20.0;
  sc.window_t1 = 24.0;
  const UwbOutcome robust = run_uwb(sc, "");
  const UwbOutcome plain =
      run_uwb(sc, "  nlos_model: weighting\n  nlos_threshold: 100\n  los_threshold: 100\n  gate_probability: 0\n");
  // 0.5 m is 5 sigma of a range: every one of its 20 epochs is NLOS (posterior > 0.5) and down-weighted.
  const std::uint64_t hits = counter(robust.counters, "nlos_R3");
  EXPECT_GE(hits, 19u);
  EXPECT_LE(hits, 32u);  // and few LOS epochs of R3 before or after (measured 24: the 20 and 4 Gaussian tails)
  std::uint64_t others = 0;
  for (int i = 1; i <= 9; ++i)
    if (i != 3) others += counter(robust.counters, "nlos_R" + std::to_string(i));
  EXPECT_LT(others, 40u);  // false alarms among ~3000 LOS ranges (Gaussian tail: p > 0.5 needs e > ~2.5)
  EXPECT_GE(counter(robust.counters, "nlos_downweighted"), 19u);
  // The other eight keep the fix: a few cm while R3 is biased (measured ~0.03 m), where the unweighted filter is
  // pulled by ~1/8 of 0.5 m.
  EXPECT_LT(robust.rmse_h_window, 0.06) << robust.rmse_h_window;
  EXPECT_LT(robust.rmse_h_window, 0.6 * plain.rmse_h_window) << robust.rmse_h_window << " vs " << plain.rmse_h_window;
  std::printf("uwb R3 +0.5 m for 2 s: nlos_R3 %llu, others %llu; rmse_h in [20, 24) s %.4f m (unweighted %.4f m)\n",
              static_cast<unsigned long long>(hits), static_cast<unsigned long long>(others), robust.rmse_h_window,
              plain.rmse_h_window);
}

TEST(UwbNav, TdoaReReferencesAwayFromABlockedReference) {
  // The reference reader R1 +0.5 m for 10 s: every difference of those epochs is 0.5 m short. No geometry.
  UwbScenario sc;
  sc.tdoa = true;
  sc.bias_reader = 0;
  sc.bias_t0 = 20.0;
  sc.bias_t1 = 30.0;
  sc.bias_step = 0.5;
  sc.window_t0 = 20.0;
  sc.window_t1 = 32.0;
  const UwbOutcome robust = run_uwb(sc, "");
  const UwbOutcome fixed = run_uwb(sc, "  nlos_window_s: 0\n");  // no detection: the reference is kept
  // The window test (minus the median of the differences' innovations is the reference's) flags R1 within ~0.5 s
  // and the epochs reference another reader until the block ends (measured 107 epochs for the 100 blocked).
  const std::uint64_t reref = counter(robust.counters, "rereferenced");
  EXPECT_GE(reref, 80u);
  EXPECT_LE(reref, 120u);  // the window lags the block's end by a few epochs
  EXPECT_EQ(counter(fixed.counters, "rereferenced"), 0u);
  EXPECT_GT(counter(robust.counters, "nlos_ref"), 70u);  // the reference (device reference_p_G, unnamed)
  EXPECT_LT(robust.rmse_h_window, 0.10) << robust.rmse_h_window;
  EXPECT_LT(robust.rmse_h_window, 0.5 * fixed.rmse_h_window) << robust.rmse_h_window << " vs " << fixed.rmse_h_window;
  std::printf("uwb tdoa, reference +0.5 m for 10 s: rereferenced %llu; rmse_h in [20, 32) s %.4f m (kept reference "
              "%.4f m)\n",
              static_cast<unsigned long long>(reref), robust.rmse_h_window, fixed.rmse_h_window);
}

TEST(UwbNav, ConstantHeightStateHoldsTheVertical) {
  // The test motion keeps its height; the flat grid 1-3.5 m above sees it poorly (rmse_v 0.118 m without). The
  // height state halves it (measured 0.063 m; 0.75 leaves margin, a state that did nothing would give 1.0).
  const UwbOutcome plain = run_uwb(UwbScenario{}, "");
  const UwbOutcome held = run_uwb(UwbScenario{}, "  tag_height_sigma_m: 1.0\n  tag_height_bounce_m: 0.02\n");
  bool has_channel = false;
  for (const auto& c : held.channels)  // 10 Hz for 40 s
    has_channel = has_channel || (c.name == "uwb.height" && c.accepted > 300);
  EXPECT_TRUE(has_channel);
  EXPECT_LT(held.rmse_v, 0.75 * plain.rmse_v) << held.rmse_v << " vs " << plain.rmse_v;
  EXPECT_LT(held.rmse_h, 0.06) << held.rmse_h;
  std::printf("uwb constant height: rmse_v %.4f m (without %.4f m), rmse_h %.4f m\n", held.rmse_v, plain.rmse_v,
              held.rmse_h);
}

TEST(UwbNav, RangeBiasStateConverges) {
  UwbScenario sc;
  sc.bias = 0.25;
  const UwbOutcome o = run_uwb(sc, "  range_bias: true\n  bias_sigma_m: 0.5\n");
  // ~3000 epochs of 9 ranges: the common bias is observable with a few mm of sigma; 0.03 m covers the coupling with
  // the vertical (a flat grid trades height for a common range offset).
  EXPECT_NEAR(o.bias, 0.25, 0.03);
  EXPECT_LT(o.rmse_h, 0.06) << o.rmse_h;
}

TEST(UwbNav, DelayedRangesReplayWithTheReadersNlosState) {
  // 60 ms latency: every epoch arrives after the host has passed its time of validity, so the host rewinds to a
  // checkpoint (restoring the module's memory: windows, posteriors, online estimates) and replays. A module whose
  // memory did not round-trip would count every replayed range twice or judge it against a stale window.
  UwbScenario sc;
  sc.shadow_probability = 0.8;
  const std::string normal = "  shadow_normal_B: [-1, 0, 0]\n";
  const UwbOutcome now = run_uwb(sc, normal);
  const UwbOutcome late = run_uwb(sc, normal + "  latency_s: 0.06\n");
  for (const char* n : {"ranges", "nlos_detected", "window_nlos", "shadowed", "nlos_R5", "window_nlos_R5"})
    EXPECT_EQ(counter(late.counters, n), counter(now.counters, n)) << n;
  // The same updates in the same order at the same states: the same solution to rounding.
  EXPECT_NEAR(late.rmse_h, now.rmse_h, 1e-9);
}

// --- configuration --------------------------------------------------------------------------------------------------

TEST(UwbYaml, ReadersFromYamlAndErrorsNameTheLine) {
  Registry reg = Registry::with_builtins();
  {
    AidingSet set(reg);
    set.load(YAML::Load("- type: uwb\n  sigma_m: 0.2\n  readers:\n    - {name: A, position: [0, 0, 2]}\n"
                        "    - {name: B, position: [10, 0, 2]}\n"),
             "hall.yaml");
    StreamDescription d;
    d.name = "uwb";
    d.type = "uwb_range";
    d.channel_names = {"range_A", "range_B"};
    set.bind(0, d);
    const auto& m = dynamic_cast<const UwbModule&>(set.module(0));
    ASSERT_EQ(m.bound_readers().size(), 2u);
    EXPECT_EQ(m.bound_readers()[1].p_G, Vec3(10, 0, 2));
    EXPECT_DOUBLE_EQ(m.params().sigma_m, 0.2);
    // A reader the YAML does not know: the bind error names it, with a suggestion.
    d.channel_names = {"range_A", "range_C"};
    AidingSet set2(reg);
    set2.load(YAML::Load("- type: uwb\n  readers:\n    - {name: C1, position: [0, 0, 2]}\n"), "hall.yaml");
    try {
      set2.bind(0, d);
      FAIL();
    } catch (const std::exception& e) {
      EXPECT_NE(std::string(e.what()).find("no position for reader 'A'"), std::string::npos) << e.what();
    }
  }
  const auto expect_error = [&](const std::string& text, int line, const std::string& what) {
    AidingSet set(reg);
    try {
      set.load(YAML::Load(text), "hall.yaml");
      FAIL() << text;
    } catch (const config::ConfigError& e) {
      EXPECT_EQ(e.line(), line) << e.what();
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  expect_error("- type: uwb\n  readers:\n    - {name: A, position: [0, 0]}\n", 3, "expected [x, y, z]");
  expect_error("- type: uwb\n  readers:\n    - {name: A, postion: [0, 0, 1]}\n", 3, "did you mean 'position'");
  expect_error("- type: uwb\n  sigma: 0.1\n", 2, "did you mean 'sigma_m'");
  expect_error("- type: uwb\n  sigma_m: -1\n", 2, "sigma_m");
  expect_error("- type: uwb\n  nlos_flag: maybe\n", 2, "nlos_flag");
  expect_error("- type: uwb\n  shadow_normal_B: [0, 1]\n", 2, "expected [x, y, z]");
  expect_error("- type: uwb\n  shadow_normal_B: [0, 0, 0]\n", 2, "non-zero");
  expect_error("- type: uwb\n  shadow_action: drop\n", 2, "shadow_action");
}

TEST(UwbBind, WrongTypeAndUnitAreNamed) {
  UwbModule m;
  StreamDescription d;
  d.name = "x";
  d.type = "position";
  EXPECT_THROW(m.bind(d), std::invalid_argument);
  d.type = "uwb_range";
  d.channel_names = {"range_A"};
  d.channel_units = {"cm"};
  m.params().readers = {{"A", Vec3::Zero()}};
  try {
    m.bind(d);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("unit 'cm'"), std::string::npos) << e.what();
  }
}

// Evaluation on a simulated recording (`kinetrack simulate --aiding uwb_hall ...`, docs/aiding_plugins.md section 9):
// runs `kinetrack navigate`'s engine on KT_EVAL_RECORDING with KT_EVAL_CONFIG on KT_EVAL_IMU (default imu_T8) and
// prints navigate's report plus the horizontal RMSE of the IMU point over every solution from KT_EVAL_FROM_S after
// the start of motion (default 2 s: the heading from motion is set within ~1.5 s at a walk) while the true point is
// inside the reader grid's extent (|x|, |y| <= KT_EVAL_HALF_M, default 10 m). Skipped when KT_EVAL_RECORDING is unset.
TEST(UwbEvaluation, SimulatedRecording) {
  const char* rec = std::getenv("KT_EVAL_RECORDING");
  if (rec == nullptr) GTEST_SKIP() << "KT_EVAL_RECORDING not set";
  const auto env = [](const char* k, const char* d) { return std::string(std::getenv(k) ? std::getenv(k) : d); };
  nav::NavRunOptions o;
  o.recording = rec;
  o.truth = env("KT_EVAL_TRUTH", "");
  o.imu_stream = env("KT_EVAL_IMU", "imu_T8");
  o.config_path = env("KT_EVAL_CONFIG", "");
  const double from_s = std::stod(env("KT_EVAL_FROM_S", "2"));
  const double half = std::stod(env("KT_EVAL_HALF_M", "10"));
  const nav::NavRunResult r = nav::run_navigation(o);
  for (const std::string& x : r.aiding_summary) std::printf("  %s\n", x.c_str());
  const nav::NavMetrics& m = r.metrics;
  ASSERT_TRUE(m.has_truth);
  std::printf("eval: navigate window (motion %.1f s + 10 s, %zu samples): RMSE h %.4f m v %.4f m; heading RMS %.2f "
              "deg\n", m.t_motion_s, m.n, m.rmse_h, m.rmse_v, m.heading_rms_after_10s_deg);
  io::RecordingReader tr(o.truth);
  const io::StreamInfo* info = tr.header().find_stream("sensor_" + o.imu_stream.substr(4));
  ASSERT_NE(info, nullptr);
  std::size_t px = info->channel_names.size();
  for (std::size_t i = 0; i < info->channel_names.size(); ++i)
    if (info->channel_names[i] == "p_G_x") px = i;
  ASSERT_LT(px + 2, info->channel_names.size());
  std::vector<Timestamp> t;
  std::vector<Vec3> p;
  tr.for_each_sample(info->id, [&](const io::SampleRecord& x) {
    t.push_back(x.t);
    p.emplace_back(x.values[px], x.values[px + 1], x.values[px + 2]);
  });
  double se = 0.0, se_v = 0.0, worst = 0.0;
  std::size_t n = 0;
  std::FILE* csv = std::getenv("KT_EVAL_CSV") ? std::fopen(std::getenv("KT_EVAL_CSV"), "w") : nullptr;
  for (const nav::NavSolution& x : r.solutions) {
    if (x.t.seconds() < m.t_motion_s + from_s) continue;
    // The truth at the IMU's true sample time; the solution carries the reported (jittered) one: nearest, 2 ms.
    auto it = std::lower_bound(t.begin(), t.end(), x.t);
    if (it != t.begin() && (it == t.end() || (x.t - *(it - 1)) < (*it - x.t))) --it;
    if (it == t.end() || std::abs(to_seconds(*it - x.t)) > 0.002) continue;
    const Vec3& pt = p[static_cast<std::size_t>(it - t.begin())];
    if (std::abs(pt.x()) > half || std::abs(pt.y()) > half) continue;
    const Vec3 e = x.p_G - pt;
    se += e.head<2>().squaredNorm();
    se_v += e.z() * e.z();
    worst = std::max(worst, e.head<2>().norm());
    ++n;
    if (csv != nullptr)
      std::fprintf(csv, "%.4f,%.4f,%.4f,%.4f,%.4f,%.4f\n", x.t.seconds(), pt.x(), pt.y(), e.x(), e.y(), e.z());
  }
  if (csv != nullptr) std::fclose(csv);
  ASSERT_GT(n, 0u);
  std::printf("eval: inside the grid from motion + %.1f s (%zu samples): RMSE h %.4f m, v %.4f m, max h %.4f m\n",
              from_s, n, std::sqrt(se / static_cast<double>(n)),
              std::sqrt(se_v / static_cast<double>(n)), worst);
}

}  // namespace
}  // namespace kt::aiding
