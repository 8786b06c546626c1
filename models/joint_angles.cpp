#include "models/joint_angles.h"

#include <fmt/format.h>

#include <stdexcept>

namespace kt::model {

math::EulerSequence to_math(EulerSequence s) {
  switch (s) {
    case EulerSequence::kXYZ: return math::EulerSequence::kXYZ;
    case EulerSequence::kXZY: return math::EulerSequence::kXZY;
    case EulerSequence::kYXZ: return math::EulerSequence::kYXZ;
    case EulerSequence::kYZX: return math::EulerSequence::kYZX;
    case EulerSequence::kZXY: return math::EulerSequence::kZXY;
    case EulerSequence::kZYX: return math::EulerSequence::kZYX;
  }
  return math::EulerSequence::kZXY;
}

EulerSequence default_sequence(const Joint& joint) {
  return joint.euler.empty() ? EulerSequence::kZXY : joint.euler.front();
}

JointAngles joint_angles(const SkeletonModel& model, JointIndex joint, const Eigen::Quaterniond& q_GU,
                         const Eigen::Quaterniond& q_GL, EulerSequence sequence) {
  if (!joint.valid() || joint.value >= model.joint_count()) {
    throw std::out_of_range(fmt::format("joint_angles: joint index {} of a model with {} joints", joint.value,
                                        model.joint_count()));
  }
  const Joint& j = model.joint(joint);
  const math::EulerSequence s = to_math(sequence);
  const Eigen::Quaterniond q_UL = q_GU.normalized().conjugate() * q_GL.normalized();  // MVN paper eq. 9
  const math::EulerAngles e = math::euler_from_quat(q_UL, s);
  JointAngles out;
  out.sequence = sequence;
  out.axis = math::euler_axes(s);
  out.gimbal_lock = e.gimbal_lock;
  const std::array<double, 3> raw = {e.alpha, e.beta, e.gamma};
  for (std::size_t n = 0; n < 3; ++n) {
    const JointDof& dof = j.dofs[static_cast<std::size_t>(out.axis[n])];
    out.rad[n] = dof.sign * raw[n];
    out.names[n] = dof.name;
  }
  return out;
}

JointAngles joint_angles(const SkeletonModel& model, JointIndex joint, const Eigen::Quaterniond& q_GU,
                         const Eigen::Quaterniond& q_GL) {
  return joint_angles(model, joint, q_GU, q_GL, default_sequence(model.joint(joint)));
}

void all_joint_angles(const SkeletonModel& model, std::span<const Eigen::Quaterniond> q_GB,
                      std::vector<JointAngles>& out) {
  if (q_GB.size() != static_cast<std::size_t>(model.segment_count())) {
    throw std::invalid_argument(fmt::format("all_joint_angles: {} orientations for a model of {} segments",
                                            q_GB.size(), model.segment_count()));
  }
  const auto n = static_cast<std::size_t>(model.joint_count());
  if (out.size() != n) out.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const Joint& j = model.joints()[i];
    out[i] = joint_angles(model, JointIndex(static_cast<int>(i)), q_GB[j.parent.slot()], q_GB[j.child.slot()],
                          default_sequence(j));
  }
}

}  // namespace kt::model
