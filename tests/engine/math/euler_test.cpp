// Tait-Bryan angles of engine/math/euler.h: round trips for every sequence, known rotations, gimbal lock.
#include "engine/math/euler.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>
#include <vector>

namespace kt::math {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180.0;
const std::vector<EulerSequence> kAll = {EulerSequence::kXYZ, EulerSequence::kXZY, EulerSequence::kYXZ,
                                         EulerSequence::kYZX, EulerSequence::kZXY, EulerSequence::kZYX};

double rotation_distance(const Quat& a, const Quat& b) { return angle(a.conjugate() * b); }

Quat random_rotation(std::mt19937& rng) {
  std::normal_distribution<double> n;
  return Quat(n(rng), n(rng), n(rng), n(rng)).normalized();  // uniform on SO(3)
}

TEST(Euler, NamesAndAxes) {
  for (const EulerSequence s : kAll) EXPECT_EQ(parse_euler_sequence_name(to_string(s)), s);
  EXPECT_FALSE(parse_euler_sequence_name("XYX").has_value());
  EXPECT_FALSE(parse_euler_sequence_name("zxy").has_value());
  EXPECT_EQ(euler_axes(EulerSequence::kZXY), (std::array<int, 3>{2, 0, 1}));
}

// Random rotations: angles -> rotation reproduces it to rounding (1e-12 rad: a few ulps of the trig functions
// times the matrix conditioning away from the lock), and angles -> quaternion -> angles gives the same angles.
TEST(Euler, RoundTripOnRandomRotationsForEverySequence) {
  std::mt19937 rng(20240501);
  for (const EulerSequence s : kAll) {
    for (int n = 0; n < 2000; ++n) {
      const Quat q = random_rotation(rng);
      const EulerAngles e = euler_from_quat(q, s);
      ASSERT_LE(std::abs(e.beta), 0.5 * kPi);
      ASSERT_LE(std::abs(e.alpha), kPi);
      ASSERT_LE(std::abs(e.gamma), kPi);
      EXPECT_LT(rotation_distance(quat_from_euler(e, s), q), 1e-12) << to_string(s);
      // Angles in the principal ranges come back unchanged.
      std::uniform_real_distribution<double> u(-kPi + 1e-6, kPi - 1e-6), ub(-0.5 * kPi + 0.01, 0.5 * kPi - 0.01);
      const EulerAngles a{u(rng), ub(rng), u(rng), false};
      const EulerAngles b = euler_from_quat(quat_from_euler(a, s), s);
      EXPECT_NEAR(b.alpha, a.alpha, 1e-10) << to_string(s);
      EXPECT_NEAR(b.beta, a.beta, 1e-10) << to_string(s);
      EXPECT_NEAR(b.gamma, a.gamma, 1e-10) << to_string(s);
      EXPECT_FALSE(b.gimbal_lock);
    }
  }
}

// Known rotations: a single-axis rotation shows up as that axis's angle only, in every sequence.
TEST(Euler, SingleAxisRotationsAreThatAxisOnly) {
  for (const EulerSequence s : kAll) {
    for (int axis = 0; axis < 3; ++axis) {
      const double t = 30.0 * kDeg;
      const Vec3 by_axis = euler_from_quat(axis_rotation(axis, t), s).by_axis(s);
      for (int a = 0; a < 3; ++a) EXPECT_NEAR(by_axis[a], a == axis ? t : 0.0, 1e-14) << to_string(s) << axis;
    }
  }
  // Intrinsic order: ZXY with z = 90 deg, then x = 90 deg about the NEW x (the old y): the old z axis goes to...
  // R = Rz(90) Rx(90): e_z -> Rz(90) (Rx(90) e_z) = Rz(90) (-e_y) = e_x.
  const Quat q = quat_from_euler(90 * kDeg, 90 * kDeg, 0.0, EulerSequence::kZXY);
  EXPECT_LT((q * Vec3::UnitZ() - Vec3::UnitX()).norm(), 1e-15);
  // And the matrix product order: q = q_z * q_x, not q_x * q_z.
  EXPECT_LT(rotation_distance(q, axis_rotation(2, 90 * kDeg) * axis_rotation(0, 90 * kDeg)), 1e-15);
  // A known mixed rotation decomposes into its angles (ZYX: yaw 40, pitch -20, roll 10 deg).
  const EulerAngles e = euler_from_quat(
      axis_rotation(2, 40 * kDeg) * axis_rotation(1, -20 * kDeg) * axis_rotation(0, 10 * kDeg), EulerSequence::kZYX);
  EXPECT_NEAR(e.alpha, 40 * kDeg, 1e-14);
  EXPECT_NEAR(e.beta, -20 * kDeg, 1e-14);
  EXPECT_NEAR(e.gamma, 10 * kDeg, 1e-14);
}

// beta = +-90 deg: gamma = 0, alpha carries the combined rotation, and the result reproduces the rotation. The
// reconstruction tolerance is 1e-8 rad: near the lock the computed beta is exact only to sqrt(eps) ~ 1e-8.
TEST(Euler, GimbalLockPutsTheCombinedRotationIntoAlpha) {
  for (const EulerSequence s : kAll) {
    for (const double beta : {0.5 * kPi, -0.5 * kPi}) {
      for (const double a : {0.3, -1.2}) {
        for (const double g : {0.0, 0.5, -2.0}) {
          const Quat q = quat_from_euler(a, beta, g, s);
          const EulerAngles e = euler_from_quat(q, s);
          EXPECT_TRUE(e.gimbal_lock) << to_string(s);
          EXPECT_EQ(e.gamma, 0.0);
          EXPECT_NEAR(e.beta, beta, 1e-7);
          EXPECT_LT(rotation_distance(quat_from_euler(e, s), q), 1e-8) << to_string(s) << " " << a << " " << g;
          if (g == 0.0) {
            EXPECT_NEAR(e.alpha, a, 1e-8);  // no split to choose: alpha is the rotation's own
          }
        }
      }
    }
  }
  // Just outside the lock the ordinary branch runs and still reproduces the rotation.
  const Quat q = quat_from_euler(0.2, 0.5 * kPi - 1e-6, 0.4, EulerSequence::kZXY);
  const EulerAngles e = euler_from_quat(q, EulerSequence::kZXY);
  EXPECT_FALSE(e.gimbal_lock);
  EXPECT_LT(rotation_distance(quat_from_euler(e, EulerSequence::kZXY), q), 1e-9);
}

TEST(Euler, SignOfTheQuaternionDoesNotMatter) {
  const Quat q = quat_from_euler(0.1, 0.2, 0.3, EulerSequence::kXZY);
  const Quat neg(-q.w(), -q.x(), -q.y(), -q.z());
  const EulerAngles a = euler_from_quat(q, EulerSequence::kXZY), b = euler_from_quat(neg, EulerSequence::kXZY);
  EXPECT_NEAR(a.alpha, b.alpha, 1e-15);
  EXPECT_NEAR(a.beta, b.beta, 1e-15);
  EXPECT_NEAR(a.gamma, b.gamma, 1e-15);
  EXPECT_NEAR(a.alpha, 0.1, 1e-14);
}

}  // namespace
}  // namespace kt::math
