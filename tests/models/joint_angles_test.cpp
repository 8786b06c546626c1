// ISB joint angles of models/joint_angles.h on the human23 model: the reference pose is all zeros, a knee flexed
// about its Z axis is pure flexion with the model's sign, mirror-symmetric motions give equal clinical angles.
#include "models/joint_angles.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "engine/math/so3.h"

namespace kt::model {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

constexpr double kDeg = std::numbers::pi / 180.0;

const SkeletonModel& human23() {
  static const SkeletonModel m = SkeletonModel::load(default_model_path("human23"), BodyDimensions{});
  return m;
}

JointIndex joint(const std::string& name) {
  const auto j = human23().find_joint(name);
  EXPECT_TRUE(j.has_value()) << name;
  return *j;
}

// q_GB of every segment for joint rotations q_PC (FK of the model, facing `heading`).
std::vector<Quaterniond> pose_q_GB(const std::vector<Quaterniond>& q_pc) {
  PoseData pose(human23());
  forward_kinematics(human23(), Vector3d::Zero(), q_pc, pose);
  return pose.q_GB;
}

TEST(JointAngles, TheReferencePoseIsAllZeros) {
  for (const double heading : {0.0, 1.0, -2.5}) {
    const std::vector<Quaterniond> q = pose_q_GB(reference_pose(human23(), heading).q_parent_child);
    std::vector<JointAngles> angles;
    all_joint_angles(human23(), q, angles);
    ASSERT_EQ(angles.size(), static_cast<std::size_t>(human23().joint_count()));
    for (std::size_t i = 0; i < angles.size(); ++i) {
      for (const double a : angles[i].rad) EXPECT_NEAR(a, 0.0, 1e-12) << human23().joints()[i].name;
    }
  }
}

// A right knee flexed by 30 deg: the lower leg rotated about its Z (right) axis so that the shank goes backward
// (a negative right-handed rotation about Z: human23 gives knee flexion the sign -1). Pure flexion, +30 deg.
TEST(JointAngles, AKneeFlexedAboutZIsPureFlexion) {
  for (const std::string name : {"jRightKnee", "jLeftKnee"}) {
    const JointIndex j = joint(name);
    const Quaterniond q_GU = q_GB_reference(0.7) * math::exp_quat(Vector3d(0.1, -0.2, 0.3));
    const Quaterniond q_GL = q_GU * Quaterniond(Eigen::AngleAxisd(-30 * kDeg, Vector3d::UnitZ()));
    // The distal end of the shank, (0, -L, 0) in L, lies behind the knee in U's frame (negative X).
    EXPECT_LT((q_GU.conjugate() * q_GL * Vector3d(0, -0.4, 0)).x(), -0.1);
    const JointAngles a = joint_angles(human23(), j, q_GU, q_GL);
    EXPECT_EQ(a.sequence, EulerSequence::kZXY);
    EXPECT_EQ(a.names[0], "flexion");
    EXPECT_EQ(a.names[1], "adduction");
    EXPECT_EQ(a.names[2], "internal_rotation");
    EXPECT_NEAR(a.rad[0], 30 * kDeg, 1e-12) << name;
    EXPECT_NEAR(a.rad[1], 0.0, 1e-12);
    EXPECT_NEAR(a.rad[2], 0.0, 1e-12);
  }
  // The hip flexes the other way: a thigh rotated +40 deg about Z swings forward = hip flexion +40 deg.
  const JointAngles hip = joint_angles(human23(), joint("jRightHip"), q_GB_reference(),
                                       q_GB_reference() * Quaterniond(Eigen::AngleAxisd(40 * kDeg, Vector3d::UnitZ())));
  EXPECT_NEAR(hip.rad[0], 40 * kDeg, 1e-12);
}

// A known ZXY composition comes back angle by angle with the model's signs: right hip (signs z +1, x +1, y +1).
TEST(JointAngles, AKnownCompositionComesBackWithTheModelSigns) {
  const Quaterniond q_UL = math::quat_from_euler(20 * kDeg, -10 * kDeg, 15 * kDeg, math::EulerSequence::kZXY);
  const JointAngles r = joint_angles(human23(), joint("jRightHip"), Quaterniond::Identity(), q_UL);
  EXPECT_NEAR(r.rad[0], 20 * kDeg, 1e-12);
  EXPECT_NEAR(r.rad[1], -10 * kDeg, 1e-12);
  EXPECT_NEAR(r.rad[2], 15 * kDeg, 1e-12);
  // The same rotation at the left hip: x and y change sign (mirrored), z does not.
  const JointAngles l = joint_angles(human23(), joint("jLeftHip"), Quaterniond::Identity(), q_UL);
  EXPECT_NEAR(l.rad[0], 20 * kDeg, 1e-12);
  EXPECT_NEAR(l.rad[1], 10 * kDeg, 1e-12);
  EXPECT_NEAR(l.rad[2], -15 * kDeg, 1e-12);
  // The segments' common global orientation does not matter (q_UL is relative).
  const Quaterniond q_G = math::exp_quat(Vector3d(0.4, -1.0, 2.0));
  const JointAngles r2 = joint_angles(human23(), joint("jRightHip"), q_G, q_G * q_UL);
  for (int n = 0; n < 3; ++n) EXPECT_NEAR(r2.rad[static_cast<std::size_t>(n)], r.rad[static_cast<std::size_t>(n)], 1e-12);
}

// Mirror images across the sagittal plane (M = diag(1, 1, -1) in the aligned body frame: R -> M R M) at the left
// and right joint give equal clinical angles, for random joint rotations and every left/right pair.
TEST(JointAngles, MirrorSymmetricMotionsGiveEqualClinicalAngles) {
  const Eigen::Matrix3d M = Eigen::Vector3d(1.0, 1.0, -1.0).asDiagonal();
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0.0, 0.5);
  int pairs = 0;
  for (const Joint& right : human23().joints()) {
    if (right.name.rfind("jRight", 0) != 0) continue;
    const std::string left_name = "jLeft" + right.name.substr(6);
    const JointIndex jr = *human23().find_joint(right.name), jl = joint(left_name);
    ++pairs;
    for (int k = 0; k < 50; ++k) {
      const Eigen::Matrix3d R = math::exp_mat(Vector3d(n(rng), n(rng), n(rng)));
      const Quaterniond q_r(R), q_l(Eigen::Matrix3d(M * R * M));
      for (const EulerSequence s : human23().joint(jr).euler.empty() ? std::vector<EulerSequence>{EulerSequence::kZXY}
                                                                     : human23().joint(jr).euler) {
        const JointAngles a = joint_angles(human23(), jr, Quaterniond::Identity(), q_r, s);
        const JointAngles b = joint_angles(human23(), jl, Quaterniond::Identity(), q_l, s);
        for (std::size_t d = 0; d < 3; ++d) {
          EXPECT_NEAR(a.rad[d], b.rad[d], 1e-12) << right.name << " " << to_string(s) << " dof " << d;
          EXPECT_EQ(a.names[d], b.names[d]) << right.name;
        }
      }
    }
  }
  EXPECT_EQ(pairs, 8);  // T4Shoulder, Shoulder, Elbow, Wrist, Hip, Knee, Ankle, BallFoot
}

TEST(JointAngles, ShouldersOfferXZYAndBadInputIsRejected) {
  const JointIndex s = joint("jRightShoulder");
  ASSERT_EQ(human23().joint(s).euler.size(), 2u);
  EXPECT_EQ(human23().joint(s).euler[1], EulerSequence::kXZY);
  // Arm abducted 90 deg (rotation about -X for the right arm, abduction sign -1): XZY gives it as the first angle.
  const Quaterniond q_UL(Eigen::AngleAxisd(-90 * kDeg, Vector3d::UnitX()));
  const JointAngles a = joint_angles(human23(), s, Quaterniond::Identity(), q_UL, EulerSequence::kXZY);
  EXPECT_EQ(a.axis[0], 0);
  EXPECT_EQ(a.names[0], "abduction");
  EXPECT_NEAR(a.rad[0], 90 * kDeg, 1e-12);
  EXPECT_THROW(joint_angles(human23(), JointIndex(99), Quaterniond::Identity(), Quaterniond::Identity()),
               std::out_of_range);
  std::vector<JointAngles> out;
  std::vector<Quaterniond> too_few(3, Quaterniond::Identity());
  EXPECT_THROW(all_joint_angles(human23(), too_few, out), std::invalid_argument);
}

}  // namespace
}  // namespace kt::model
