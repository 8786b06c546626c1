#pragma once
// Tait-Bryan angles (three distinct axes) for the six sequences, intrinsic (mobile axes), and their inverse.
//
// For the sequence "abc" (a, b, c a permutation of X, Y, Z) the angles (alpha, beta, gamma) define
//   R = R_a(alpha) R_b(beta) R_c(gamma),      q = q_a(alpha) q_b(beta) q_c(gamma),
// a rotation first about a, then about the rotated b, then about the twice rotated c (the mobile-axis reading of the
// ISB joint coordinate systems, Wu et al. 2002/2005). R_x(t) is the right-handed rotation by t (rad) about x.
//
// Extraction. With i, j, k the indices of a, b, c and e = +1 when (i, j, k) is an even permutation of (0, 1, 2)
// (XYZ, YZX, ZXY), else -1:
//   sin(beta)          = e R(i,k)                      beta  in [-pi/2, pi/2]
//   tan(alpha)         = -e R(j,k) / R(k,k)            alpha in (-pi, pi]
//   tan(gamma)         = -e R(i,j) / R(i,i)            gamma in (-pi, pi]
// with beta = atan2(e R(i,k), hypot(R(i,i), R(i,j))) (well conditioned near +-90 deg, unlike asin).
//
// Gimbal lock. When cos(beta) < kGimbalLockCos (|beta| within ~1e-9 rad of 90 deg) alpha and gamma turn about the
// same axis and only their combination is defined. The split is then: gamma = 0 and alpha carries the whole
// rotation, alpha = the angle of M = R R_b(beta)^T (a pure rotation about a), read as atan2(vee(M)_i, (tr M - 1)/2);
// EulerAngles::gimbal_lock is set. The returned angles reproduce R to about 1e-9 rad there (to rounding elsewhere);
// only the split is a choice.
// Outside the lock, alpha and gamma carry an error of about eps / cos(beta) (below 1e-7 rad at the threshold).
#include <Eigen/Core>
#include <Eigen/Geometry>

#include <array>
#include <cmath>
#include <numbers>
#include <optional>
#include <string_view>

#include "engine/math/so3.h"

namespace kt::math {

// The six Tait-Bryan sequences (the same enumerators as kt::model::EulerSequence, which names a joint's sequence).
enum class EulerSequence { kXYZ, kXZY, kYXZ, kYZX, kZXY, kZYX };

// Below this cos(beta) the decomposition takes the gimbal-lock branch (see above).
inline constexpr double kGimbalLockCos = 1e-9;

// The axes (0 = X, 1 = Y, 2 = Z) of a sequence, in order: kZXY -> {2, 0, 1}.
constexpr std::array<int, 3> euler_axes(EulerSequence s) {
  switch (s) {
    case EulerSequence::kXYZ: return {0, 1, 2};
    case EulerSequence::kXZY: return {0, 2, 1};
    case EulerSequence::kYXZ: return {1, 0, 2};
    case EulerSequence::kYZX: return {1, 2, 0};
    case EulerSequence::kZXY: return {2, 0, 1};
    case EulerSequence::kZYX: return {2, 1, 0};
  }
  return {0, 1, 2};
}

constexpr std::string_view to_string(EulerSequence s) {
  switch (s) {
    case EulerSequence::kXYZ: return "XYZ";
    case EulerSequence::kXZY: return "XZY";
    case EulerSequence::kYXZ: return "YXZ";
    case EulerSequence::kYZX: return "YZX";
    case EulerSequence::kZXY: return "ZXY";
    case EulerSequence::kZYX: return "ZYX";
  }
  return "?";
}

// "ZXY" etc. (upper case); nullopt otherwise.
inline std::optional<EulerSequence> parse_euler_sequence_name(std::string_view text) {
  for (const EulerSequence s : {EulerSequence::kXYZ, EulerSequence::kXZY, EulerSequence::kYXZ, EulerSequence::kYZX,
                                EulerSequence::kZXY, EulerSequence::kZYX}) {
    if (to_string(s) == text) return s;
  }
  return std::nullopt;
}

// Angles of one decomposition, rad, about the sequence's first, second and third axis.
struct EulerAngles {
  double alpha = 0.0;  // about the first axis, (-pi, pi]
  double beta = 0.0;   // about the second axis, [-pi/2, pi/2]
  double gamma = 0.0;  // about the third axis, (-pi, pi]; 0 in gimbal lock
  bool gimbal_lock = false;

  // The same angles indexed by axis (0 = X, 1 = Y, 2 = Z) for the sequence they came from.
  Vec3 by_axis(EulerSequence s) const {
    const std::array<int, 3> ax = euler_axes(s);
    Vec3 out;
    out[ax[0]] = alpha;
    out[ax[1]] = beta;
    out[ax[2]] = gamma;
    return out;
  }
};

// R_axis(angle), right-handed, axis 0 = X, 1 = Y, 2 = Z.
inline Quat axis_rotation(int axis, double angle_rad) {
  const double h = 0.5 * angle_rad;
  Quat q(std::cos(h), 0.0, 0.0, 0.0);
  q.coeffs()[axis] = std::sin(h);  // coeffs() is (x, y, z, w)
  return q;
}

// R = R_a(alpha) R_b(beta) R_c(gamma) as a unit quaternion.
inline Quat quat_from_euler(const EulerAngles& e, EulerSequence s) {
  const std::array<int, 3> ax = euler_axes(s);
  return (axis_rotation(ax[0], e.alpha) * axis_rotation(ax[1], e.beta) * axis_rotation(ax[2], e.gamma)).normalized();
}
inline Quat quat_from_euler(double alpha, double beta, double gamma, EulerSequence s) {
  return quat_from_euler(EulerAngles{alpha, beta, gamma, false}, s);
}

// The decomposition of a rotation matrix (assumed orthonormal with det +1).
inline EulerAngles euler_from_matrix(const Mat3& R, EulerSequence s) {
  const std::array<int, 3> ax = euler_axes(s);
  const int i = ax[0], j = ax[1], k = ax[2];
  // Even permutations of (0, 1, 2) are the cyclic ones: j follows i.
  const double e = (j == (i + 1) % 3) ? 1.0 : -1.0;
  EulerAngles out;
  const double cb = std::hypot(R(i, i), R(i, j));
  out.beta = std::atan2(e * R(i, k), cb);
  if (cb >= kGimbalLockCos) {
    out.alpha = std::atan2(-e * R(j, k), R(k, k));
    out.gamma = std::atan2(-e * R(i, j), R(i, i));
  } else {
    out.gimbal_lock = true;
    const Mat3 M = R * axis_rotation(j, out.beta).toRotationMatrix().transpose();  // = R_a(alpha)
    out.alpha = std::atan2(vee(M)[i], 0.5 * (M.trace() - 1.0));
    out.gamma = 0.0;
  }
  // atan2 returns [-pi, pi]; fold -pi to +pi so that the ranges are (-pi, pi].
  if (out.alpha == -std::numbers::pi) out.alpha = std::numbers::pi;
  if (out.gamma == -std::numbers::pi) out.gamma = std::numbers::pi;
  return out;
}

// The decomposition of a quaternion (normalised here; q and -q give the same angles).
inline EulerAngles euler_from_quat(const Quat& q, EulerSequence s) {
  return euler_from_matrix(q.normalized().toRotationMatrix(), s);
}

}  // namespace kt::math
