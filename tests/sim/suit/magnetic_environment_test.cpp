#include "sim/suit/magnetic_environment.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "config/config.h"

namespace kt::sim {
namespace {

using Eigen::Vector3d;
constexpr double kDeg = std::numbers::pi / 180.0;

MagneticEnvironment parse(const std::string& text, std::uint64_t seed = 1) {
  const YAML::Node root = config::load_string(text, "scene.yaml");
  return load_magnetic_environment(root["magnetic"], "scene.yaml", seed);
}

TEST(EarthField, InclinationDeclinationAndMagnitude) {
  const EarthField e{64.0, 3.0, 48.5};
  const Vector3d b = earth_field_G(e);
  EXPECT_NEAR(b.norm(), 48.5, 1e-12);
  // Dip below the horizontal (Z up) and the heading of the horizontal part (counter-clockwise from X about Z:
  // a declination east of north is a negative heading in NWU).
  EXPECT_NEAR(std::atan2(-b.z(), b.head<2>().norm()), 64.0 * kDeg, 1e-14);
  EXPECT_NEAR(std::atan2(b.y(), b.x()), -3.0 * kDeg, 1e-14);
  const Vector3d west = earth_field_G({-30.0, -10.0, 30.0});  // southern hemisphere, declination west
  EXPECT_GT(west.z(), 0.0);
  EXPECT_GT(west.y(), 0.0);
}

TEST(Dipole, MatchesTheTextbookFieldAndDecaysAsRCubed) {
  const Vector3d m(0, 0, 2.0);  // A m^2
  // On the axis B = mu0/(4 pi) 2 m / r^3, on the equator -mu0/(4 pi) m / r^3 (1e-7 T m/A = 0.1 uT m/A).
  EXPECT_NEAR((dipole_field_uT({0, 0, 0.5}, m) - Vector3d(0, 0, 0.1 * 2 * 2.0 / 0.125)).norm(), 0.0, 1e-12);
  EXPECT_NEAR((dipole_field_uT({0.5, 0, 0}, m) - Vector3d(0, 0, -0.1 * 2.0 / 0.125)).norm(), 0.0, 1e-12);
  const Vector3d dir = Vector3d(0.3, -0.5, 0.8).normalized();
  const Vector3d mm(0.4, -1.0, 0.7);
  for (double r : {0.1, 0.7, 3.0}) {
    EXPECT_NEAR(dipole_field_uT(r * dir, mm).norm() / dipole_field_uT(2 * r * dir, mm).norm(), 8.0, 1e-12);
  }
  EXPECT_EQ(dipole_field_uT({0, 0, 1e-4}, m), Vector3d::Zero());  // inside the core: no singularity
}

// The closed-form line against a midpoint-rule sum of 20000 point dipoles. The midpoint rule errs by about
// (h / d)^2 / 24 relative (h = 5e-5 m, d >= 0.05 m): below 1e-7; the tolerance 1e-6 relative leaves 10x margin.
TEST(LineDipole, MatchesANumericallyIntegratedLineOfDipoles) {
  const Vector3d a(0.2, -0.1, 0.0), b(1.0, 0.5, 0.3);
  const Vector3d lambda(1.5, -2.0, 0.7);  // A m^2/m, oblique: axial and transverse parts
  const int n = 20000;
  const double len = (b - a).norm();
  for (const Vector3d& p : {Vector3d(0.6, 0.2, 0.25), Vector3d(0.6, 0.2, 0.2), Vector3d(2.0, 1.0, -1.0),
                            Vector3d(-0.3, -0.5, 0.1), Vector3d(1.3, 0.7, 0.5)}) {
    Vector3d sum = Vector3d::Zero();
    for (int i = 0; i < n; ++i) {
      const Vector3d c = a + (i + 0.5) / n * (b - a);
      sum += dipole_field_uT(p - c, lambda * len / n);
    }
    const Vector3d exact = line_dipole_field_uT(p, a, b, lambda);
    EXPECT_LT((exact - sum).norm(), 1e-6 * sum.norm()) << p.transpose() << " | " << exact.transpose();
  }
  // An axially magnetised line is two poles at its ends: +lambda at b, -lambda at a.
  const Vector3d t = (b - a).normalized();
  const Vector3d p(0.1, 0.9, -0.4);
  const Vector3d poles = 0.1 * 2.5 * ((p - b) / std::pow((p - b).norm(), 3) - (p - a) / std::pow((p - a).norm(), 3));
  EXPECT_LT((line_dipole_field_uT(p, a, b, 2.5 * t) - poles).norm(), 1e-12 * poles.norm());
}

// Outside the sources B is a gradient of a harmonic potential: curl B = 0 and div B = 0. Central differences with
// h = 1e-4 m at 0.2..1 m from the sources err by ~(h / d)^2 ~ 1e-7 of |B| / d (plus rounding ~1e-12 |B| / h);
// tolerance 1e-5 |B| / d.
TEST(MagneticEnvironment, CurlAndDivergenceFree) {
  const MagneticEnvironment env = parse(
      "magnetic:\n  disturbances:\n"
      "    - {type: dipole, position: [0, 0, -0.5], moment_Am2: [1, 2, -3]}\n"
      "    - {type: steel_beam, start: [1, -1, -0.2], end: [1, 2, 2.5], moment_per_m_Am: 4, induced_Am2_per_uT_m: 0.5}\n"
      "    - {type: steel_floor, corner: [-1, -1], size_m: [2, 2], spacing_m: 0.25, cutoff_m: 0}\n"
      "    - {type: ice_rink, corner: [-2, 0.5], size_m: [3, 1], cutoff_m: 0}\n");
  const double h = 1e-4;
  for (const Vector3d& p : {Vector3d(0.3, 0.2, 0.6), Vector3d(-0.4, 1.0, 0.3), Vector3d(0.7, 0.3, 1.5)}) {
    Eigen::Matrix3d J;  // J(i, j) = dB_i / dx_j
    for (int j = 0; j < 3; ++j) {
      const Vector3d d = h * Vector3d::Unit(j);
      J.col(j) = (env.disturbance_G(p + d) - env.disturbance_G(p - d)) / (2 * h);
    }
    const double scale = env.disturbance_G(p).norm() / 0.2;
    EXPECT_LT(std::abs(J.trace()), 1e-5 * scale) << p.transpose();
    EXPECT_LT((J - J.transpose()).norm(), 1e-5 * scale) << p.transpose();
  }
}

TEST(MagneticEnvironment, PresetsLoadAndBehave) {
  for (const std::string& name : magnetic_preset_names()) EXPECT_NO_THROW(load_magnetic_environment_file(name, 1));
  const MagneticEnvironment clean = load_magnetic_environment_file("clean_lab", 1);
  EXPECT_EQ(clean.element_count(), 0u);
  EXPECT_EQ(clean.field_G({3, 4, 1}), earth_field_G({}));

  // RMS of the disturbance over a 2 m x 2 m patch at a height: decays with height.
  const auto rms = [](const MagneticEnvironment& e, double z) {
    double s = 0.0;
    int n = 0;
    for (double x = -1.0; x <= 1.0; x += 0.13) {
      for (double y = -1.0; y <= 1.0; y += 0.13) {
        s += e.disturbance_G({x, y, z}).squaredNorm();
        ++n;
      }
    }
    return std::sqrt(s / n);
  };
  const MagneticEnvironment office = load_magnetic_environment_file("office_floor", 1);
  const MagneticEnvironment rink = load_magnetic_environment_file("ice_rink", 1);
  const double o_feet = rms(office, 0.08), o_head = rms(office, 1.7);
  const double r_feet = rms(rink, 0.08), r_waist = rms(rink, 1.0), r_head = rms(rink, 1.7);
  std::printf("disturbance RMS (uT): office %.2f at 0.08 m, %.3f at 1.7 m; ice rink %.1f at 0.08 m, %.2f at 1 m, "
              "%.2f at 1.7 m\n", o_feet, o_head, r_feet, r_waist, r_head);
  // Regression guards on the presets' character (docs/virtual_suit.md): an office floor disturbs the feet by uT,
  // the head by a fraction; an ice rink makes foot magnetometers useless (tens of uT) and still disturbs the head.
  EXPECT_GT(o_feet, 1.0);
  EXPECT_LT(o_head, 0.5 * o_feet);
  EXPECT_GT(r_feet, 20.0);
  EXPECT_LT(r_head, r_waist);
  EXPECT_LT(r_waist, r_feet);
  EXPECT_TRUE(rink.disturbed(rink.field_G({0.05, 0.02, 0.08})));
  EXPECT_FALSE(clean.disturbed(clean.field_G({0, 0, 0.08})));
  // Same seed, same field; another seed, another realisation.
  EXPECT_EQ(load_magnetic_environment_file("ice_rink", 1).field_G({0.3, 0.2, 0.1}), rink.field_G({0.3, 0.2, 0.1}));
  EXPECT_NE(load_magnetic_environment_file("ice_rink", 2).field_G({0.3, 0.2, 0.1}), rink.field_G({0.3, 0.2, 0.1}));
}

// The far-field cut-off (a disc of radius R around p): against the exact sum of the same realisation (same seed) the
// error is the field of the left-out pieces, random with RMS 0.1 sigma sqrt(3 pi n) / (z^2 + R_eff^2) uT (sigma =
// 4 A m per axis over 1 m pieces, n = 10 pieces per m^2, R_eff = 0.875 R for the smooth fade; docs/virtual_suit.md).
// Guard: 4x that RMS at every point. The field is continuous across the cut-off (smoothstep): a 1 mm step moves it
// by at most its own gradient (~1 uT/mm next to the ice), never by the jump of a piece switching off.
TEST(MagneticEnvironment, CutoffIsAccurateAndContinuous) {
  const std::string rink = "magnetic:\n  disturbances:\n    - {type: ice_rink, corner: [-4, -4], size_m: [8, 8]";
  const double R = 1.5;
  const MagneticEnvironment cut = parse(rink + ", cutoff_m: 1.5}\n");
  const MagneticEnvironment exact = parse(rink + ", cutoff_m: 0}\n");
  double worst_ratio = 0.0, worst = 0.0, worst_step = 0.0;
  for (double x = -0.5; x <= 0.5; x += 0.1) {
    for (double z : {0.08, 0.5, 1.0, 1.7}) {
      const Vector3d p(x, 0.37 * x, z);
      const double zz = z + 0.05;  // above the pipes
      const double rms = 0.1 * 4.0 * std::sqrt(3 * std::numbers::pi * 10) / (zz * zz + 0.875 * 0.875 * R * R);
      const double err = (cut.field_G(p) - exact.field_G(p)).norm();
      worst = std::max(worst, err);
      worst_ratio = std::max(worst_ratio, err / rms);
      worst_step = std::max(worst_step, (cut.field_G(p) - cut.field_G(p + Vector3d(1e-3, 0, 0))).norm());
    }
  }
  std::printf("ice rink cut-off %.1f m: worst |B_cut - B_exact| %.3f uT, %.2f x the predicted RMS\n", R, worst,
              worst_ratio);
  EXPECT_LT(worst_ratio, 4.0);
  EXPECT_GT(worst, 0.0);  // the cut-off is really active
  EXPECT_LT(worst_step, 5.0);
}

// The ice rink preset's cut-off (4 m, random remanent pieces only; the induced part of every whole pipe is exact)
// against the exact sum of the same realisation at 60 random points (|x|, |y| < 5 m, z 0.05..2 m). The random-moment
// formula predicts 0.1 * 4 * sqrt(30 pi) / (z^2 + 3.5^2) = 0.26..0.32 uT RMS; measured 0.26 uT RMS, 0.41 uT max.
// Guards 0.5 uT RMS and 1 uT max (about 2x).
TEST(MagneticEnvironment, IceRinkPresetIsWellUnderOneMicroTesla) {
  MagneticEnvironment preset = load_magnetic_environment_file("ice_rink", 1);
  ASSERT_EQ(preset.sources().size(), 1u);
  EXPECT_EQ(preset.sources()[0].cutoff_m, 4.0);
  EXPECT_EQ(preset.cache_spacing_m(), 0.0);
  const std::string exact_text = "magnetic:\n  disturbances:\n    - {type: ice_rink, corner: [-30, -15], size_m: [60, 30]"
                                 ", cutoff_m: 0}\n";
  const MagneticEnvironment exact = parse(exact_text);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> uxy(-5.0, 5.0), uz(0.05, 2.0);
  double s2 = 0.0, worst = 0.0;
  const int n = 60;
  for (int i = 0; i < n; ++i) {
    const Vector3d p(uxy(rng), uxy(rng), uz(rng));
    const double e = (preset.disturbance_G(p) - exact.disturbance_G(p)).norm();
    s2 += e * e;
    worst = std::max(worst, e);
  }
  std::printf("ice rink preset vs exact sum: %.3f uT RMS, %.3f uT max\n", std::sqrt(s2 / n), worst);
  EXPECT_LT(std::sqrt(s2 / n), 0.5);
  EXPECT_LT(worst, 1.0);
}

// A scene with every element type (rink pipes 7 cm under the lowest points, a floor, a beam, a dipole) for the cache.
const std::string kCacheScene =
    "magnetic:\n  disturbances:\n"
    "    - {type: ice_rink, corner: [-4, -4], size_m: [8, 8], cutoff_m: 0}\n"
    "    - {type: steel_beam, start: [2.5, 1.5, -0.3], end: [2.5, 1.5, 3.0], moment_per_m_Am: 5, "
    "induced_Am2_per_uT_m: 1}\n"
    "    - {type: dipole, position: [-2, -1.5, -0.3], moment_Am2: [0.5, 0.2, -1]}\n";

// The tricubic Catmull-Rom lattice (h = 0.02 m) against the exact sum at 300 random points, |x|, |y| < 1 m,
// z 0.05..2 m (0.1..2.05 m above the pipes). Cubic convolution errs by O(h^3 |d^3 B|): ~ (h / d)^3 |B| near the
// ice, where |B| ~ 90 uT at d = 0.1 m. Measured (seed 7): 0.032 uT RMS, 0.43 uT max (at z = 0.07 m, |B| = 93 uT,
// 0.5 %); the 60 x 30 m preset gives the same figures (the error is local). Guards 0.1 uT RMS and 1 uT max.
TEST(MagneticEnvironment, CacheInterpolatesTheExactSum) {
  MagneticEnvironment env = parse(kCacheScene);
  EXPECT_EQ(env.cache_spacing_m(), 0.0);  // off unless asked for
  env.set_cache(MagneticEnvironment::kRecommendedCacheSpacing);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> uxy(-1.0, 1.0), uz(0.05, 2.0);
  double s2 = 0.0, worst = 0.0;
  const int n = 300;
  for (int i = 0; i < n; ++i) {
    const Vector3d p(uxy(rng), uxy(rng), uz(rng));
    const double e = (env.disturbance_G(p) - env.disturbance_exact_G(p)).norm();
    s2 += e * e;
    worst = std::max(worst, e);
  }
  std::printf("lattice cache h = 0.02 m vs exact: %.4f uT RMS, %.3f uT max; %zu nodes in %zu blocks (%.1f MB)\n",
              std::sqrt(s2 / n), worst, env.cache_stats().nodes_computed, env.cache_stats().blocks,
              env.cache_stats().bytes / 1048576.0);
  EXPECT_LT(std::sqrt(s2 / n), 0.1);
  EXPECT_LT(worst, 1.0);
  EXPECT_LE(env.cache_stats().nodes_computed, 64u * n);  // each node once, at most 64 per evaluation
  // The earth field is added exactly.
  const Vector3d p(0.31, -0.27, 0.9);
  EXPECT_EQ(env.field_G(p), env.earth_G() + env.disturbance_G(p));
}

// C1: on a lattice plane x = i h the value and the one-sided x derivatives from both sides agree. With delta = 1e-5 h
// the one-sided differences differ by ~delta |d^2 B| (continuous derivative) + rounding 1e-16 |B| / delta, ~1e-6 of
// |dB/dx|; a C0-only interpolant (trilinear) would differ by O(1) of it. Tolerance 1e-3 |dB/dx| + 1e-6 uT/m.
TEST(MagneticEnvironment, CacheIsContinuouslyDifferentiable) {
  MagneticEnvironment env = parse(kCacheScene);
  const double h = 0.02;
  env.set_cache(h);
  const double d = 1e-5 * h;
  for (const Vector3d& base : {Vector3d(0.0, 0.013, 0.087), Vector3d(0.4, -0.31, 0.5), Vector3d(-0.2, 0.7, 1.6)}) {
    for (int axis = 0; axis < 3; ++axis) {
      Vector3d x0 = base;
      x0[axis] = std::round(x0[axis] / h) * h;  // on a lattice plane normal to `axis`
      const Vector3d e = d * Vector3d::Unit(axis);
      const Vector3d b0 = env.disturbance_G(x0);
      const Vector3d minus = (b0 - env.disturbance_G(x0 - e)) / d;
      const Vector3d plus = (env.disturbance_G(x0 + e) - b0) / d;
      EXPECT_LT((plus - minus).norm(), 1e-3 * plus.norm() + 1e-6) << x0.transpose() << " axis " << axis;
      EXPECT_LT((env.disturbance_G(x0 + 1e-12 * Vector3d::Unit(axis)) - b0).norm(), 1e-6);
    }
  }
}

// A node's value depends only on its index: the cached field is the same function of p whatever the order of
// evaluation, after clear_cache(), in a copy (which starts empty) and under a memory cap that evicts blocks.
TEST(MagneticEnvironment, CacheIsDeterministicAndBounded) {
  MagneticEnvironment env = parse(kCacheScene);
  env.set_cache(0.02);
  std::vector<Vector3d> pts;
  for (int i = 0; i < 80; ++i) pts.emplace_back(-1.5 + 0.04 * i, 0.1 * std::sin(i), 0.05 + 0.01 * (i % 40));
  std::vector<Vector3d> first;
  for (const Vector3d& p : pts) first.push_back(env.disturbance_G(p));
  const MagneticEnvironment copy = env;
  EXPECT_EQ(copy.cache_stats().blocks, 0u);
  EXPECT_EQ(copy.cache_spacing_m(), 0.02);
  env.clear_cache();
  EXPECT_EQ(env.cache_stats().blocks, 0u);
  MagneticEnvironment capped = parse(kCacheScene);
  capped.set_cache(0.02, 0.25);  // 0.25 MB: 21 blocks, fewer than the ~60 this path touches
  for (int i = static_cast<int>(pts.size()) - 1; i >= 0; --i) {  // reversed order
    const auto k = static_cast<std::size_t>(i);
    EXPECT_EQ(env.disturbance_G(pts[k]), first[k]);
    EXPECT_EQ(copy.disturbance_G(pts[k]), first[k]);
    EXPECT_EQ(capped.disturbance_G(pts[k]), first[k]);
  }
  EXPECT_GT(capped.cache_stats().evictions, 0u);
  EXPECT_LE(capped.cache_stats().bytes, 262144u);  // within the 0.25 MB cap
  // Off again: the exact sum.
  env.set_cache(0.0);
  EXPECT_EQ(env.disturbance_G(pts[3]), env.disturbance_exact_G(pts[3]));
  EXPECT_THROW(env.set_cache(-0.01), std::invalid_argument);
  EXPECT_THROW(env.set_cache(1e-4), std::invalid_argument);
  EXPECT_THROW(env.set_cache(0.02, 0.0), std::invalid_argument);
  // The YAML keys.
  const MagneticEnvironment yaml = parse("magnetic:\n  cache_spacing_m: 0.03\n  cache_max_mb: 64\n");
  EXPECT_EQ(yaml.cache_spacing_m(), 0.03);
  EXPECT_EQ(yaml.cache_max_mb(), 64.0);
}

TEST(MagneticEnvironment, BadYamlNamesFileLineAndKey) {
  const auto expect_error = [](const std::string& text, int line, const std::string& key, const std::string& what) {
    try {
      parse(text);
      ADD_FAILURE() << text;
    } catch (const config::ConfigError& e) {
      EXPECT_EQ(e.file(), "scene.yaml");
      EXPECT_EQ(e.line(), line) << e.what();
      EXPECT_EQ(e.key(), key) << e.what();
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  expect_error("magnetic:\n  inclinaton_deg: 60\n", 2, "magnetic.inclinaton_deg", "did you mean 'inclination_deg'");
  expect_error("magnetic:\n  inclination_deg: 100\n", 2, "magnetic.inclination_deg", "above the maximum");
  expect_error("magnetic:\n  disturbances:\n    - {type: steel_bean, start: [0, 0, 0], end: [1, 0, 0]}\n", 3,
               "magnetic.disturbances[0].type", "did you mean 'steel_beam'");
  expect_error("magnetic:\n  disturbances:\n    - {type: dipole, position: [0, 0, 0], momnt_Am2: [1, 0, 0]}\n", 3,
               "magnetic.disturbances[0].momnt_Am2", "did you mean 'moment_Am2'");
  expect_error("magnetic:\n  disturbances:\n    - type: steel_floor\n      corner: [0, 0]\n      size_m: [1, 1]\n"
               "      moment_sigma_Am2: -1\n",
               6, "magnetic.disturbances[0].moment_sigma_Am2", "below the minimum");
  expect_error("magnetic:\n  disturbances:\n    - {type: dipole, moment_Am2: [1, 0, 0]}\n", 3,
               "magnetic.disturbances[0].position", "missing");
  expect_error("magnetic:\n  cache_spacing_m: 0.0005\n", 2, "magnetic.cache_spacing_m", "at least");
  expect_error("magnetic:\n  cache_spacing_m: -1\n", 2, "magnetic.cache_spacing_m", "below the minimum");
  expect_error("magnetic:\n  cache_spacing: 0.02\n", 2, "magnetic.cache_spacing", "did you mean 'cache_spacing_m'");
  EXPECT_THROW(load_magnetic_environment_file("ice_rnk", 1), config::ConfigError);
}

}  // namespace
}  // namespace kt::sim
