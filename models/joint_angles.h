#pragma once
// ISB joint angles (CONVENTIONS.md; MVN paper eq. 9; Wu et al. 2002, 2005).
//
// For a joint with proximal (parent) segment U and distal (child) segment L:
//   q_UL = q_GU^-1 q_GL                                     (MVN paper eq. 9)
// decomposed with the joint's Tait-Bryan sequence (intrinsic, engine/math/euler.h), by default ZXY:
//   R_UL = R_z(e_z) R_x(e_x) R_y(e_y).
// The segment frames are aligned in the reference pose (every q_GB equal: X forward, Y up, Z right), so the
// reference pose gives q_UL = identity and all angles zero. The clinical angle of an axis is
//   angle_a = dofs[a].sign * e_a                            (rad; model::JointDof::sign, +-1)
// named by dofs[a].name ("flexion", "adduction", "internal_rotation"; the positive direction). Left joints mirror
// the right in the model file (the same z sign, opposite x and y signs): a motion and its mirror image across the
// sagittal plane (X-Y plane of the aligned frames) give equal clinical angles, since M R_z(a) R_x(b) R_y(c) M =
// R_z(a) R_x(-b) R_y(-c) for M = diag(1, 1, -1).
// Angles come in the order of the sequence: for ZXY (z, x, y) = (flexion/extension, ab/adduction, axial rotation).
#include <Eigen/Geometry>

#include <array>
#include <span>
#include <string_view>
#include <vector>

#include "engine/math/euler.h"
#include "models/skeleton_model.h"

namespace kt::model {

struct JointAngles {
  EulerSequence sequence = EulerSequence::kZXY;
  std::array<double, 3> rad = {0.0, 0.0, 0.0};        // clinical angles in sequence order, rad
  std::array<int, 3> axis = {2, 0, 1};                // the segment axis of each (0 = X, 1 = Y, 2 = Z)
  std::array<std::string_view, 3> names;              // the model's dof names (views into the model), in order
  bool gimbal_lock = false;                           // the second angle is at +-90 deg (euler.h's split applies)
};

// The Euler sequence type of engine/math for a model's sequence (the same enumerators).
math::EulerSequence to_math(EulerSequence s);
// The joint's default sequence: Joint::euler.front(), ZXY when the model gives none.
EulerSequence default_sequence(const Joint& joint);

// The clinical angles of one joint from the global orientations of its parent (q_GU) and child (q_GL) segments.
// Any sequence may be asked for; the signs and names are those of the model's dofs for each axis.
// std::out_of_range for an invalid joint index.
JointAngles joint_angles(const SkeletonModel& model, JointIndex joint, const Eigen::Quaterniond& q_GU,
                         const Eigen::Quaterniond& q_GL, EulerSequence sequence);
// The same with the joint's default sequence.
JointAngles joint_angles(const SkeletonModel& model, JointIndex joint, const Eigen::Quaterniond& q_GU,
                         const Eigen::Quaterniond& q_GL);

// Every joint (model order) with its default sequence, from q_GB per segment (model order). Resizes `out` only
// when its size is not joint_count(). std::invalid_argument when q_GB.size() != segment_count().
void all_joint_angles(const SkeletonModel& model, std::span<const Eigen::Quaterniond> q_GB,
                      std::vector<JointAngles>& out);

}  // namespace kt::model
