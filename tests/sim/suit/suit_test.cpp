#include "sim/suit/suit.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include "config/config.h"
#include "engine/math/so3.h"
#include "tests/testing/human23.h"

namespace kt::sim {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

constexpr double kDeg = std::numbers::pi / 180.0;

const model::SkeletonModel& human() { return test::human23(); }

SuitConfig parse(const std::string& text) { return load_suit(config::load_string(text, "suit.yaml"), "suit.yaml", human()); }

// Expects a ConfigError whose message names suit.yaml, `line` and `key` and contains `fragment`.
void expect_error(const std::string& text, int line, const std::string& key, const std::string& fragment) {
  try {
    parse(text);
    ADD_FAILURE() << "no error for:\n" << text;
  } catch (const config::ConfigError& e) {
    EXPECT_EQ(e.file(), "suit.yaml") << e.what();
    EXPECT_EQ(e.line(), line) << e.what();
    EXPECT_EQ(e.key(), key) << e.what();
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
  }
}

TEST(SuitFile, PresetsLoadWithTheirSensorCounts) {
  const std::vector<std::pair<std::string, std::size_t>> expected = {
      {"full_body", 17}, {"lower_body", 7}, {"upper_body", 11}, {"mixed_sparse", 6}};
  for (const auto& [name, count] : expected) {
    const SuitConfig c = load_suit_file(name, human());
    EXPECT_EQ(c.sites.size(), count) << name;
    EXPECT_EQ(c.model_name, "human23");
    const Suit s = resolve_suit(c, human(), 1);
    EXPECT_EQ(s.sensors.size(), count);
  }
  // Every preset on disk loads (a new preset cannot rot).
  EXPECT_GE(suit_preset_names().size(), 4u);
  for (const std::string& name : suit_preset_names()) EXPECT_NO_THROW(load_suit_file(name, human())) << name;
  EXPECT_EQ(load_suit_file("mixed_sparse", human()).rate_hz, 60.0);
}

TEST(SuitFile, DefaultsAndAList) {
  const SuitConfig c = parse("sensors: [Pelvis, Head]\nerror_preset: ideal\n");
  ASSERT_EQ(c.sites.size(), 2u);
  EXPECT_EQ(human().sensor_site(c.sites[1]).name, "Head");
  EXPECT_EQ(c.rate_hz, 240.0);
  EXPECT_EQ(c.mounting.offset_sigma_m, 0.01);
  EXPECT_NEAR(c.mounting.misalignment_sigma_rad, 3.0 * kDeg, 1e-15);
  EXPECT_TRUE(is_ideal(c.errors));
  // No `sensors:` -> the model's default set; the default preset is the MTw.
  const SuitConfig d = parse("{}");
  EXPECT_EQ(d.sites.size(), 17u);
  EXPECT_EQ(d.error_preset, "xsens_mtw");
  EXPECT_GT(d.errors.gyr.noise_density, 0.0);
}

TEST(SuitFile, InlineErrorsOverrideThePreset) {
  const SuitConfig c = parse("error_preset: ideal\nerrors:\n  gyr: {noise_density: 0.001}\n");
  EXPECT_EQ(c.errors.gyr.noise_density, 0.001);
  EXPECT_EQ(c.errors.acc.noise_density, 0.0);
}

TEST(SuitFile, BadInputNamesFileLineAndKey) {
  expect_error("sensors: [Pelvis, RightForArm]\n", 1, "sensors[1]", "did you mean 'RightForeArm'");
  expect_error("sensors: ful_body\n", 1, "sensors", "did you mean 'full_body'");
  expect_error("sensors: Pelvis\n", 1, "sensors", "[Pelvis]");
  expect_error("sensors: [Pelvis, Pelvis]\n", 1, "sensors[1]", "twice");
  expect_error("rate_hz: 240\nrate_h: 100\n", 2, "rate_h", "did you mean 'rate_hz'");
  expect_error("rate_hz: 5000\n", 1, "rate_hz", "above the maximum");
  expect_error("error_preset: xsens_mtww\n", 1, "error_preset", "did you mean 'xsens_mtw'");
  expect_error("mounting:\n  offset_sigma_m: -0.01\n", 2, "mounting.offset_sigma_m", "below the minimum");
  expect_error("mounting:\n  misalignment_sigma: 3\n", 2, "mounting.misalignment_sigma",
               "did you mean 'misalignment_sigma_deg'");
  expect_error("model: rigid_body\n", 1, "model", "human23");
  expect_error("errors:\n  gyr: {noise_density: -1}\n", 2, "errors.gyr.noise_density", "below the minimum");
  expect_error("sensors: [Pelvis, Head]\nmounting:\n  overrides:\n    RightFoot: {magnet_uT: [1, 2, 3]}\n", 4,
               "mounting.overrides.RightFoot", "not one of this suit's sensors");
  expect_error("mounting:\n  overrides:\n    Haed: {magnet_uT: [1, 2, 3]}\n", 3, "mounting.overrides.Haed",
               "did you mean 'Head'");
  expect_error("mounting:\n  overrides:\n    Head: {magnet_ut: [1, 2, 3]}\n", 3, "mounting.overrides.Head.magnet_ut",
               "did you mean 'magnet_uT'");
  expect_error("mounting:\n  overrides:\n    Head: {magnet_uT: [1, 2]}\n", 3, "mounting.overrides.Head.magnet_uT",
               "[x, y, z]");
}

// Mounting: drawn from the seed, deterministic, with the configured statistics; overrides exact.
TEST(SuitMounting, DeterministicPerSeedAndSite) {
  const SuitConfig c = load_suit_file("full_body", human());
  const Suit a = resolve_suit(c, human(), 42);
  const Suit b = resolve_suit(c, human(), 42);
  const Suit other = resolve_suit(c, human(), 43);
  for (std::size_t i = 0; i < a.sensors.size(); ++i) {
    EXPECT_EQ(a.sensors[i].r_B, b.sensors[i].r_B);
    EXPECT_EQ(a.sensors[i].q_BS.coeffs(), b.sensors[i].q_BS.coeffs());
    EXPECT_NE(a.sensors[i].r_B, other.sensors[i].r_B);
  }
  // Removing sensors leaves the others' mountings identical (streams by site index, not suit position).
  const Suit sparse = resolve_suit(load_suit_file("mixed_sparse", human()), human(), 42);
  for (const SuitSensor& s : sparse.sensors) {
    const SuitSensor* full = a.find(s.name);
    ASSERT_NE(full, nullptr) << s.name;
    EXPECT_EQ(s.r_B, full->r_B) << s.name;
    EXPECT_EQ(s.q_BS.coeffs(), full->q_BS.coeffs()) << s.name;
  }
}

TEST(SuitMounting, StatisticsMatchTheSigmas) {
  // 17 sensors x 300 seeds = 5100 draws per component. The sample std of N normal draws has a relative standard
  // error 1 / sqrt(2 N) = 1 %: a 5 % tolerance is 5 standard errors. The offset lies in the skin plane (S z = 0).
  SuitConfig c = load_suit_file("full_body", human());
  c.mounting.offset_sigma_m = 0.02;
  c.mounting.misalignment_sigma_rad = 5.0 * kDeg;
  double sum_o = 0.0, sum_m = 0.0, worst_normal = 0.0;
  int n_o = 0, n_m = 0;
  for (std::uint64_t seed = 0; seed < 300; ++seed) {
    const Suit s = resolve_suit(c, human(), seed);
    for (const SuitSensor& x : s.sensors) {
      const Vector3d o_S = x.q_BS_site.conjugate() * x.offset_B;
      worst_normal = std::max(worst_normal, std::abs(o_S.z()));
      sum_o += o_S.x() * o_S.x() + o_S.y() * o_S.y();
      n_o += 2;
      sum_m += x.misalignment_S.squaredNorm();
      n_m += 3;
      // The resolved mount is exactly the nominal site plus the drawn errors.
      EXPECT_EQ(x.r_B, x.p_B_site + x.offset_B);
      EXPECT_LT(math::angle(x.q_BS.conjugate() * x.q_BS_site * math::exp_quat(x.misalignment_S)), 1e-12);
    }
  }
  EXPECT_LT(worst_normal, 1e-15);
  EXPECT_NEAR(std::sqrt(sum_o / n_o), 0.02, 0.05 * 0.02);
  EXPECT_NEAR(std::sqrt(sum_m / n_m), 5.0 * kDeg, 0.05 * 5.0 * kDeg);
}

TEST(SuitMounting, OverridesAreAppliedExactly) {
  const SuitConfig c = parse(
      "sensors: [Pelvis, RightForeArm]\n"
      "error_preset: ideal\n"
      "mounting:\n"
      "  overrides:\n"
      "    RightForeArm: {offset_B: [0.01, -0.02, 0.005], misalignment_deg: [0, 0, 10], magnet_uT: [30, -10, 5],\n"
      "                   error_preset: xsens_mtx}\n");
  const Suit s = resolve_suit(c, human(), 7);
  const SuitSensor& f = s.sensors[1];
  EXPECT_EQ(f.name, "RightForeArm");
  EXPECT_EQ(f.segment_name, "RightForeArm");
  EXPECT_EQ(f.offset_B, Vector3d(0.01, -0.02, 0.005));
  EXPECT_EQ(f.r_B, f.p_B_site + Vector3d(0.01, -0.02, 0.005));
  EXPECT_NEAR(math::angle(f.q_BS_site.conjugate() * f.q_BS), 10.0 * kDeg, 1e-12);
  EXPECT_NEAR((math::log_quat(f.q_BS_site.conjugate() * f.q_BS) - Vector3d(0, 0, 10.0 * kDeg)).norm(), 0.0, 1e-12);
  EXPECT_EQ(f.magnet_S_uT, Vector3d(30, -10, 5));
  EXPECT_EQ(f.error_preset, "xsens_mtx");
  EXPECT_FALSE(is_ideal(f.errors));
  EXPECT_TRUE(is_ideal(s.sensors[0].errors));
  EXPECT_EQ(s.sensors[0].magnet_S_uT, Vector3d::Zero());
  // The pelvis keeps its drawn mounting: identical to a suit without the override.
  const Suit plain = resolve_suit(parse("sensors: [Pelvis]\nerror_preset: ideal\n"), human(), 7);
  EXPECT_EQ(plain.sensors[0].r_B, s.sensors[0].r_B);
}

TEST(SuitJson, LayoutAndTruth) {
  const Suit s = resolve_suit(load_suit_file("lower_body", human()), human(), 3);
  const nlohmann::json layout = suit_to_json(s, false);
  const nlohmann::json truth = suit_to_json(s, true);
  ASSERT_EQ(layout["sensors"].size(), 7u);
  EXPECT_EQ(layout["model"], "human23");
  EXPECT_EQ(layout["sensors"][0]["name"], "Pelvis");
  EXPECT_EQ(layout["sensors"][0]["segment"], "Pelvis");
  EXPECT_FALSE(layout["sensors"][0].contains("r_B"));
  EXPECT_FALSE(layout.contains("seed"));
  EXPECT_EQ(truth["seed"], 3u);
  const auto& r = truth["sensors"][3]["r_B"];
  EXPECT_EQ(Vector3d(r[0], r[1], r[2]), s.sensors[3].r_B);
  const auto& q = truth["sensors"][3]["q_BS"];
  EXPECT_LT(math::angle(Quaterniond(q[0], q[1], q[2], q[3]).conjugate() * s.sensors[3].q_BS), 1e-12);
}

}  // namespace
}  // namespace kt::sim
