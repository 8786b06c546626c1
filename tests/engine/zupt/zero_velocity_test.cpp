// The zero-velocity detectors on synthetic data with exact expectations: the four statistics of Skog et al. 2010,
// the decisions and their latency, streaming == batch, NaN samples, gaps, bad times, rate changes, the adaptive
// variant's threshold, hysteresis and minimum stance, and the `zupt:` YAML section.
#include "engine/zupt/zero_velocity.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <sstream>
#include <vector>

namespace kt::zupt {
namespace {

constexpr double kG = 9.81;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

ImuSample sample(double t_s, const Eigen::Vector3d& w, const Eigen::Vector3d& f) {
  ImuSample s;
  s.t = Timestamp::from_seconds(t_s);
  s.w_S = w;
  s.f_S = f;
  return s;
}

ImuSample still(double t_s) { return sample(t_s, Eigen::Vector3d::Zero(), Eigen::Vector3d(0, 0, kG)); }

// Moving: rotating at 10 rad/s and shaking +-8 m/s^2 along x, so that every detector sees even one moving sample
// in a window of 7 with the default thresholds (SHOE/ARED: 100 / sigma_w^2 / 7 = 4.7e6 > 1.25 gamma_shoe = 1e6;
// MV: > 64 / 7 / sigma_a^2 * (6/7) = 7.8e4 > 300; MAG: (sqrt(g^2 + 64) - g)^2 / 7 / sigma_a^2 = 1.2e4 > 7e3).
ImuSample moving(double t_s, int k) {
  return sample(t_s, Eigen::Vector3d(10.0, 0, 0), Eigen::Vector3d((k % 2 == 0 ? 8.0 : -8.0), 0, kG));
}

// Static [0, n0), moving [n0, n1), static [n1, n) at `rate_hz`.
std::vector<ImuSample> still_move_still(int n0, int n1, int n, double rate_hz) {
  std::vector<ImuSample> out;
  for (int k = 0; k < n; ++k) out.push_back(k >= n0 && k < n1 ? moving(k / rate_hz, k) : still(k / rate_hz));
  return out;
}

ZuptParams params_for(const std::string& detector) {
  ZuptParams p;
  p.detector = detector;
  return p;
}

TEST(WindowStatistics, StillWithAnyTiltIsZero) {
  const ZuptParams p;
  std::vector<ImuSample> w;
  const Eigen::Vector3d f = kG * Eigen::Vector3d(std::sin(0.3), 0.2, std::cos(0.3)).normalized();
  for (int k = 0; k < 7; ++k) w.push_back(sample(k * 0.01, Eigen::Vector3d::Zero(), f));
  const WindowStatistics s = window_statistics(w, p);
  // Exact up to the rounding of |f| (|f - g f/|f||^2 ~ (1e-15 g)^2 / sigma_a^2 = 1e-26 / 1e-4).
  EXPECT_NEAR(s.shoe, 0.0, 1e-18);
  EXPECT_NEAR(s.mv, 0.0, 1e-18);
  EXPECT_NEAR(s.mag, 0.0, 1e-18);
  EXPECT_EQ(s.ared, 0.0);
  EXPECT_TRUE(s.f_mean_S.isApprox(f, 1e-15));
}

TEST(WindowStatistics, ConstantRateIsSeenByShoeAndAredOnly) {
  const ZuptParams p;
  std::vector<ImuSample> w;
  for (int k = 0; k < 5; ++k) w.push_back(sample(k * 0.01, Eigen::Vector3d(0.1, -0.2, 0.05), Eigen::Vector3d(0, 0, kG)));
  const WindowStatistics s = window_statistics(w, p);
  const double expected = (0.01 + 0.04 + 0.0025) / (p.sigma_gyr_radps * p.sigma_gyr_radps);
  EXPECT_NEAR(s.ared, expected, 1e-9 * expected);
  EXPECT_NEAR(s.shoe, expected, 1e-9 * expected);
  EXPECT_EQ(s.mv, 0.0);
  EXPECT_EQ(s.mag, 0.0);
  EXPECT_TRUE(s.w_mean_S.isApprox(Eigen::Vector3d(0.1, -0.2, 0.05), 1e-15));
}

TEST(WindowStatistics, AlternatingAccelerationExactValues) {
  // Two samples g z +- d x: mean g z, so u = z; each deviates by d from g u and from the mean; |f| = sqrt(g^2+d^2).
  ZuptParams p;
  p.sigma_acc_mps2 = 0.5;
  const double d = 0.7;
  const std::vector<ImuSample> w = {sample(0, Eigen::Vector3d::Zero(), Eigen::Vector3d(d, 0, kG)),
                                    sample(0.01, Eigen::Vector3d::Zero(), Eigen::Vector3d(-d, 0, kG))};
  const WindowStatistics s = window_statistics(w, p);
  const double inv = 1.0 / (0.5 * 0.5);
  EXPECT_NEAR(s.shoe, d * d * inv, 1e-12);
  EXPECT_NEAR(s.mv, d * d * inv, 1e-12);
  const double dm = std::sqrt(kG * kG + d * d) - kG;
  EXPECT_NEAR(s.mag, dm * dm * inv, 1e-12);
  EXPECT_EQ(s.ared, 0.0);
}

TEST(WindowStatistics, FreeFallUsesTheExpectationOverDirections) {
  const ZuptParams p;
  const std::vector<ImuSample> w(3, sample(0, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()));
  const WindowStatistics s = window_statistics(w, p);
  const double g2 = kG * kG / (p.sigma_acc_mps2 * p.sigma_acc_mps2);
  EXPECT_DOUBLE_EQ(s.shoe, g2);
  EXPECT_DOUBLE_EQ(s.mag, g2);
  EXPECT_EQ(s.mv, 0.0);
}

// Every detector: at 100 Hz, window_s 0.05 gives h = round(2.5) = 3 (W = 7). Sample n is stance exactly when its
// whole window [n-3, n+3] is still; the first and last 3 samples have no full window.
class EveryDetector : public ::testing::TestWithParam<std::string> {};

TEST_P(EveryDetector, StillMoveStillExactDecisions) {
  ZuptParams p = params_for(GetParam());
  p.adaptive_min_stance_s = 0.0;  // the opening is tested below; here every detector decides the same
  const int n0 = 100, n1 = 150, n = 300, h = 3;
  const auto data = still_move_still(n0, n1, n, 100.0);
  ZuptSummary summary;
  const auto d = detect_zero_velocity(data, p, &summary);
  ASSERT_EQ(d.size(), static_cast<std::size_t>(n));
  EXPECT_EQ(summary.window_samples, 7);
  EXPECT_NEAR(summary.rate_hz, 100.0, 1e-6);
  for (int k = 0; k < n; ++k) {
    SCOPED_TRACE(k);
    EXPECT_EQ(d[k].index, k);
    EXPECT_EQ(d[k].t, data[k].t);
    if (k < h || k >= n - h) {
      EXPECT_EQ(d[k].status, DecisionStatus::kNoWindow);
      EXPECT_FALSE(d[k].stance);
      continue;
    }
    EXPECT_EQ(d[k].status, DecisionStatus::kDecided);
    const bool window_still = k + h < n0 || k - h >= n1;
    EXPECT_EQ(d[k].stance, window_still);
    if (window_still) {
      EXPECT_LT(d[k].ratio(), 1e-12);
    }
  }
  EXPECT_EQ(summary.stance, (n0 - 2 * h) + (n - n1 - 2 * h));
  EXPECT_EQ(summary.stance_phases, 2);
  EXPECT_EQ(summary.no_window, 2 * h);
}

INSTANTIATE_TEST_SUITE_P(Detectors, EveryDetector, ::testing::Values("shoe", "ared", "mv", "mag", "adaptive"));

TEST(ZeroVelocityDetector, FixedLatencyOfHalfAWindow) {
  ZeroVelocityDetector det(params_for("shoe"));
  const auto data = still_move_still(1000, 1000, 60, 100.0);
  for (int k = 0; k < 60; ++k) {
    const auto out = det.push(data[k]);
    if (k < 6) {
      // The rate is known at the second sample; the first full window (W = 7) is complete at k = 6.
      EXPECT_TRUE(out.empty()) << k;
      continue;
    }
    // From then on exactly one decision per push, for the sample h = 3 before (k = 6 also releases 0..2).
    ASSERT_EQ(out.size(), k == 6 ? 4u : 1u) << k;
    EXPECT_EQ(out.back().index, k - 3);
    EXPECT_EQ(out.back().status, DecisionStatus::kDecided);
  }
  EXPECT_EQ(det.latency_samples(), 3);
  const auto rest = det.finish();
  ASSERT_EQ(rest.size(), 3u);
  for (const auto& d : rest) EXPECT_EQ(d.status, DecisionStatus::kNoWindow);
}

TEST(ZeroVelocityDetector, AdaptiveLatencyAddsTheMinimumStance) {
  ZuptParams p = params_for("adaptive");
  p.adaptive_min_stance_s = 0.05;  // M = 5 at 100 Hz
  ZeroVelocityDetector det(p);
  const auto data = still_move_still(1000, 1000, 40, 100.0);
  std::int64_t last = -1;
  for (const auto& s : data) {
    for (const auto& d : det.push(s)) last = d.index;
  }
  EXPECT_EQ(det.latency_samples(), 3 + 5 - 1);
  EXPECT_EQ(last, 39 - (3 + 5 - 1));
}

// Seeded random motion with NaN samples, a gap, bad times, dropped packets and a rate change.
std::vector<ImuSample> messy_series() {
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0.0, 1.0);
  std::vector<ImuSample> out;
  double t = 0.0;
  for (int k = 0; k < 2000; ++k) {
    const double period = k < 1200 ? 0.01 : 0.0025;  // 100 Hz, then 400 Hz
    t += period;
    if (k == 500) t += 0.5;            // a gap
    if (k % 97 == 0) t += period;      // a dropped packet
    const bool quiet = (k / 60) % 2 == 0;
    const double a = quiet ? 0.002 : 1.5, r = quiet ? 0.0005 : 2.0;
    ImuSample s = sample(t, Eigen::Vector3d(r * n(rng), r * n(rng), r * n(rng)),
                         Eigen::Vector3d(a * n(rng), a * n(rng), kG + a * n(rng)));
    if (k % 211 == 0) s.f_S.x() = kNaN;
    if (k == 800) s.t = out.back().t;  // a repeated time
    if (k == 900) s.t = Timestamp::invalid();
    out.push_back(s);
  }
  return out;
}

TEST(ZeroVelocityDetector, StreamingEqualsBatchForEveryDetector) {
  const auto data = messy_series();
  for (const std::string& name : detector_names()) {
    SCOPED_TRACE(name);
    const ZuptParams p = params_for(name);
    const auto batch = detect_zero_velocity(data, p);
    ZeroVelocityDetector det(p);
    std::vector<ZuptDecision> stream;
    for (const auto& s : data) {
      for (const auto& d : det.push(s)) stream.push_back(d);
    }
    for (const auto& d : det.finish()) stream.push_back(d);
    ASSERT_EQ(stream.size(), data.size());
    ASSERT_EQ(batch.size(), data.size());
    for (std::size_t i = 0; i < data.size(); ++i) {
      // One decision per sample, in push order, bit-identical.
      ASSERT_EQ(stream[i].index, static_cast<std::int64_t>(i));
      EXPECT_EQ(batch[i].index, stream[i].index);
      EXPECT_EQ(batch[i].status, stream[i].status);
      EXPECT_EQ(batch[i].stance, stream[i].stance);
      if (stream[i].status == DecisionStatus::kDecided) {
        EXPECT_EQ(batch[i].statistic, stream[i].statistic);
      }
    }
    // Something of everything happened.
    const auto& s = det.summary();
    EXPECT_EQ(s.samples, 2000);
    EXPECT_EQ(s.gaps, 1);
    EXPECT_EQ(s.rate_changes, 1);
    EXPECT_EQ(s.bad_times, 2);
    EXPECT_EQ(s.bad_samples, 10);  // k = 0, 211, ..., 1899
    EXPECT_GT(s.stance, 100);
    EXPECT_EQ(s.decided + s.no_window + s.bad_samples + s.bad_times, s.samples);
  }
}

TEST(ZeroVelocityDetector, NanSampleIsSkippedWithoutRestartingTheWindow) {
  auto data = still_move_still(1000, 1000, 100, 100.0);
  data[50].w_S.y() = kNaN;
  ZuptSummary summary;
  const auto d = detect_zero_velocity(data, params_for("shoe"), &summary);
  EXPECT_EQ(d[50].status, DecisionStatus::kBadSample);
  EXPECT_FALSE(d[50].stance);
  EXPECT_TRUE(std::isnan(d[50].statistic));
  for (int k = 3; k < 97; ++k) {
    if (k == 50) continue;
    EXPECT_EQ(d[k].status, DecisionStatus::kDecided) << k;
    EXPECT_TRUE(d[k].stance) << k;
  }
  EXPECT_EQ(summary.bad_samples, 1);
  EXPECT_EQ(summary.gaps, 0);
  EXPECT_EQ(summary.stance_phases, 1);  // the skipped sample does not split the stance
}

TEST(ZeroVelocityDetector, GapRestartsTheWindow) {
  std::vector<ImuSample> data;
  for (int k = 0; k < 100; ++k) data.push_back(still(k * 0.01));
  for (int k = 0; k < 100; ++k) data.push_back(still(1.49 + k * 0.01));  // 0.5 s gap > max_gap_s 0.1
  ZuptSummary summary;
  const auto d = detect_zero_velocity(data, params_for("shoe"), &summary);
  EXPECT_EQ(summary.gaps, 1);
  for (int k = 0; k < 200; ++k) {
    const int j = k % 100;  // position within its segment
    const bool edge = j < 3 || j >= 97;
    EXPECT_EQ(d[k].status, edge ? DecisionStatus::kNoWindow : DecisionStatus::kDecided) << k;
    EXPECT_EQ(d[k].stance, !edge) << k;
  }
  EXPECT_EQ(summary.no_window, 12);
}

TEST(ZeroVelocityDetector, DroppedPacketsDoNotRestart) {
  std::vector<ImuSample> data;
  for (int k = 0; k < 300; ++k) {
    if (k % 10 == 5) continue;  // every tenth packet lost: dt = 2 periods, alone
    data.push_back(still(k * 0.01));
  }
  ZuptSummary summary;
  const auto d = detect_zero_velocity(data, params_for("shoe"), &summary);
  EXPECT_EQ(summary.gaps, 0);
  EXPECT_EQ(summary.rate_changes, 0);
  EXPECT_EQ(summary.no_window, 6);
  EXPECT_EQ(summary.stance, static_cast<std::int64_t>(data.size()) - 6);
}

TEST(ZeroVelocityDetector, BadTimesAreRejected) {
  std::vector<ImuSample> data;
  for (int k = 0; k < 50; ++k) data.push_back(still(k * 0.01));
  data[20].t = data[19].t;                            // repeated
  data[30].t = data[29].t - std::chrono::milliseconds(5);  // backwards
  ZuptSummary summary;
  const auto d = detect_zero_velocity(data, params_for("shoe"), &summary);
  EXPECT_EQ(d[20].status, DecisionStatus::kBadTime);
  EXPECT_EQ(d[30].status, DecisionStatus::kBadTime);
  EXPECT_EQ(summary.bad_times, 2);
  EXPECT_EQ(summary.gaps, 0);
  EXPECT_EQ(d[21].status, DecisionStatus::kDecided);
  EXPECT_TRUE(d[31].stance);
}

TEST(ZeroVelocityDetector, RateChangeResizesTheWindowInSeconds) {
  std::vector<ImuSample> data;
  double t = 0.0;
  for (int k = 0; k < 100; ++k) data.push_back(still(t += 0.01));
  for (int k = 0; k < 400; ++k) data.push_back(still(t += 0.0025));
  ZeroVelocityDetector det(params_for("shoe"));
  std::size_t decisions = 0;
  for (const auto& s : data) decisions += det.push(s).size();
  decisions += det.finish().size();
  EXPECT_EQ(decisions, data.size());
  EXPECT_EQ(det.summary().rate_changes, 1);
  EXPECT_NEAR(det.summary().rate_hz, 400.0, 1.0);
  EXPECT_EQ(det.summary().window_samples, 21);  // 0.05 s at 400 Hz: h = round(10) = 10
}

TEST(ZeroVelocityDetector, AdaptiveThresholdFollowsTheStrideMinimum) {
  // A "gait" of 100 Hz: 0.3 s quiet at T = 3 gamma (a rolling foot: rate sqrt(3 gamma) sigma_w), 0.7 s swing.
  ZuptParams p = params_for("adaptive");
  p.gamma_shoe = 1e5;
  p.adaptive_gamma_min = 1e5;
  p.adaptive_gamma_max = 1e7;
  p.adaptive_ratio = 4.0;
  p.adaptive_min_stance_s = 0.0;
  const double roll = std::sqrt(3.0 * p.gamma_shoe) * p.sigma_gyr_radps;
  std::vector<ImuSample> data;
  for (int k = 0; k < 500; ++k) {
    const bool quiet = (k % 100) < 30;
    data.push_back(quiet ? sample(k * 0.01, Eigen::Vector3d(roll, 0, 0), Eigen::Vector3d(0, 0, kG)) : moving(k * 0.01, k));
  }
  ZuptSummary shoe_summary, adaptive_summary;
  ZuptParams shoe = p;
  shoe.detector = "shoe";
  detect_zero_velocity(data, shoe, &shoe_summary);
  const auto d = detect_zero_velocity(data, p, &adaptive_summary);
  EXPECT_EQ(shoe_summary.stance, 0);  // T = 3 gamma everywhere in the quiet phases
  // Adaptive: gamma_eff = 4 * 3 gamma = 12 gamma > T: each quiet phase's full-window samples (30 - 2 h = 24) are
  // stance, the first one included (Tmin includes the current window).
  EXPECT_EQ(adaptive_summary.stance, 5 * 24);
  EXPECT_EQ(adaptive_summary.stance_phases, 5);
  EXPECT_NEAR(d[15].threshold, 12.0 * p.gamma_shoe, 1e-6 * p.gamma_shoe);
}

TEST(ZeroVelocityDetector, AdaptiveHysteresisKeepsAStanceOnly) {
  // Still, then rolling at T = 1.1 gamma_min, motion, rolling again. ratio 1: gamma_eff = max(Tmin, gamma_min) = T
  // while rolling: a stance in progress goes on (T < hysteresis gamma_eff), none starts (T is not < gamma_eff).
  ZuptParams p = params_for("adaptive");
  p.adaptive_ratio = 1.0;
  p.adaptive_horizon_s = 0.1;
  p.adaptive_min_stance_s = 0.0;
  p.adaptive_hysteresis = 1.25;
  const double roll = std::sqrt(1.1 * p.adaptive_gamma_min) * p.sigma_gyr_radps;
  const auto rolling = [&](double t) { return sample(t, Eigen::Vector3d(0, roll, 0), Eigen::Vector3d(0, 0, kG)); };
  std::vector<ImuSample> data;
  int k = 0;
  for (; k < 50; ++k) data.push_back(still(k * 0.01));
  for (; k < 100; ++k) data.push_back(rolling(k * 0.01));
  for (; k < 150; ++k) data.push_back(moving(k * 0.01, k));
  for (; k < 200; ++k) data.push_back(rolling(k * 0.01));
  const auto d = detect_zero_velocity(data, p);
  for (int j = 60; j < 97; ++j) EXPECT_TRUE(d[j].stance) << j;   // rolling after still: the stance holds
  for (int j = 160; j < 197; ++j) EXPECT_FALSE(d[j].stance) << j;  // rolling after motion: no stance
}

TEST(ZeroVelocityDetector, AdaptiveMinimumStanceDropsShortRuns) {
  // Quiet runs of 10 and 20 samples in motion (W = 7: 4 and 14 full-window samples); M = 5 drops the first.
  ZuptParams p = params_for("adaptive");
  p.adaptive_min_stance_s = 0.05;
  std::vector<ImuSample> data;
  for (int k = 0; k < 200; ++k) {
    const bool quiet = (k >= 50 && k < 60) || (k >= 120 && k < 140);
    data.push_back(quiet ? still(k * 0.01) : moving(k * 0.01, k));
  }
  ZuptSummary summary;
  const auto d = detect_zero_velocity(data, p, &summary);
  EXPECT_EQ(summary.stance, 14);
  EXPECT_EQ(summary.stance_phases, 1);
  for (int j = 123; j < 137; ++j) EXPECT_TRUE(d[j].stance) << j;
  p.adaptive_min_stance_s = 0.0;
  ZuptSummary without;
  detect_zero_velocity(data, p, &without);
  EXPECT_EQ(without.stance, 18);
}

TEST(ZeroVelocityDetector, ResetForgetsEverything) {
  ZeroVelocityDetector det(params_for("shoe"));
  for (const auto& s : still_move_still(10, 20, 40, 100.0)) det.push(s);
  det.reset();
  EXPECT_EQ(det.summary().samples, 0);
  EXPECT_EQ(det.latency_samples(), 0);
  const auto out = det.push(still(0.0));
  EXPECT_TRUE(out.empty());
}

TEST(ZeroVelocityDetector, InvalidParamsThrowNamingTheField) {
  ZuptParams p;
  p.window_s = -1.0;
  try {
    ZeroVelocityDetector det(p);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("window_s"), std::string::npos) << e.what();
  }
  p = ZuptParams{};
  p.adaptive_gamma_max = 1.0;
  EXPECT_NE(validate(p).find("adaptive_gamma_max"), std::string::npos);
  EXPECT_EQ(validate(ZuptParams{}), "");
}

// ---- YAML ----

config::ConfigError load_error(const std::string& text) {
  try {
    load_zupt_params(config::load_string(text, "zupt.yaml")["zupt"], "zupt.yaml");
  } catch (const config::ConfigError& e) {
    return e;
  }
  ADD_FAILURE() << "no error for:\n" << text;
  return config::ConfigError("", 0, 0, "", "");
}

TEST(ZuptConfig, LoadsKeysAndKeepsDefaults) {
  const ZuptParams p = load_zupt_params(
      config::load_string("zupt:\n  detector: ared\n  window_s: 0.1\n  gamma_ared: 2.5e5\n", "zupt.yaml")["zupt"],
      "zupt.yaml");
  EXPECT_EQ(p.detector, "ared");
  EXPECT_EQ(p.window_s, 0.1);
  EXPECT_EQ(p.gamma_ared, 2.5e5);
  EXPECT_EQ(p.gamma_shoe, ZuptParams{}.gamma_shoe);
  const ZuptParams none = load_zupt_params(config::load_string("other: 1\n", "x.yaml")["zupt"], "x.yaml");
  EXPECT_EQ(none.detector, "shoe");
}

TEST(ZuptConfig, UnknownKeyNamesFileLineKeyAndSuggests) {
  const auto e = load_error("zupt:\n  detector: shoe\n  gama_shoe: 1e5\n");
  EXPECT_EQ(e.file(), "zupt.yaml");
  EXPECT_EQ(e.line(), 3);
  EXPECT_EQ(e.key(), "zupt.gama_shoe");
  EXPECT_NE(e.message().find("did you mean 'gamma_shoe'"), std::string::npos) << e.what();
}

TEST(ZuptConfig, BadValuesNameTheKey) {
  auto e = load_error("zupt:\n  window_s: -0.5\n");
  EXPECT_EQ(e.line(), 2);
  EXPECT_EQ(e.key(), "zupt.window_s");
  e = load_error("zupt:\n  detector: shoee\n");
  EXPECT_EQ(e.key(), "zupt.detector");
  EXPECT_NE(std::string(e.what()).find("shoe"), std::string::npos) << e.what();
  e = load_error("zupt:\n  gamma_shoe: .nan\n");
  EXPECT_EQ(e.key(), "zupt.gamma_shoe");
  e = load_error("zupt:\n  adaptive_gamma_min: 1e6\n  adaptive_gamma_max: 2e5\n");
  EXPECT_EQ(e.line(), 3);
  EXPECT_EQ(e.key(), "zupt.adaptive_gamma_max");
  // The contact-point ZUPT's geometry: a negative height or an IMU half a metre above its contact is a typo.
  e = load_error("zupt:\n  detector: shoe\n  pivot_height_m: -0.05\n");
  EXPECT_EQ(e.line(), 3);
  EXPECT_EQ(e.key(), "zupt.pivot_height_m");
  e = load_error("zupt:\n  pivot_spread_m: 2\n");
  EXPECT_EQ(e.key(), "zupt.pivot_spread_m");
  e = load_error("zupt:\n  pivot_hieght_m: 0.05\n");
  EXPECT_NE(e.message().find("did you mean 'pivot_height_m'"), std::string::npos) << e.what();
}

TEST(ZuptConfig, DumpLoadsBackUnchanged) {
  ZuptParams p;
  p.detector = "mag";
  p.gamma_mag = 1234.5;
  p.max_gap_s = 0.25;
  std::ostringstream os;
  os << "zupt:\n";
  zupt_schema().dump(p, os, 2);
  const ZuptParams q = load_zupt_params(config::load_string(os.str(), "dump.yaml")["zupt"], "dump.yaml");
  EXPECT_EQ(q.detector, "mag");
  EXPECT_EQ(q.gamma_mag, 1234.5);
  EXPECT_EQ(q.max_gap_s, 0.25);
  EXPECT_EQ(q.window_s, p.window_s);
}

}  // namespace
}  // namespace kt::zupt
