#pragma once
// The six kinematic quantities of every segment (G = NWU), the centre of mass and the joint angles, from the
// fusion filter's per-sensor estimates (MVN eq. 5 and the model's kinematics):
//   orientation  q_GB by the BodyLayout rules (q_GS q_BS^-1 for sensored segments, interpolated along chains,
//                rigid otherwise);
//   angular velocity  w_G = R_GS (w_S - b_g) of the segment's sensor; interpolated segments (1 - alpha) w_A +
//                alpha w_D (first order in the chain's bend); rigid ones their reference's;
//   angular acceleration  dw_G: the backward difference of w_G over one frame, low-passed with a
//                first-order filter of time constant dw_tau_s (gyro noise divided by dt would dominate otherwise);
//   position     forward kinematics of the model from the anchor sensor's segment (its origin p_s - R r_B),
//                so that the joints of the output skeleton are exactly connected: p_C = p_P + R_GP o_C, and up
//                the tree from the anchor: p_P = p_C - R_GP o_C;
//   velocity, acceleration  the same chain differentiated: v_C = v_P + w_P x (R_P o_C),
//                a_C = a_P + dw_P x r + w_P x (w_P x r), r = R_P o_C; the anchor segment's origin from its sensor:
//                v = v_s - w x (R r_B), a = a_s - dw x (R r_B) - w x (w x (R r_B)) with a_s = R_GS f + g;
//   centre of mass  the mass-weighted segment centres of mass (model::centre_of_mass) and their v, a.
#include <span>
#include <vector>

#include "engine/body/body_filter.h"
#include "engine/body/body_layout.h"
#include "io/body_kinematics.h"
#include "models/joint_angles.h"

namespace kt::body {

struct BodyOutputOptions {
  double dw_tau_s = 0.02;  // s, low-pass of the differentiated angular velocity
};

class BodyOutputs {
 public:
  BodyOutputs(const BodyLayout& layout, double frame_dt, const BodyOutputOptions& options = {});

  // Computes every segment (model order), the centre of mass and the joint angles for one frame.
  void update(std::span<const SensorEstimate> sensors);

  const std::vector<io::SegmentKinematics>& segments() const { return segments_; }
  const io::CentreOfMassState& centre_of_mass() const { return com_; }
  const std::vector<model::JointAngles>& joint_angles() const { return angles_; }

 private:
  const BodyLayout* layout_;
  double dt_;
  BodyOutputOptions options_;
  std::vector<io::SegmentKinematics> segments_;
  std::vector<Eigen::Quaterniond> q_GS_, q_GB_;
  std::vector<Eigen::Vector3d> w_prev_;
  bool first_ = true;
  io::CentreOfMassState com_;
  std::vector<model::JointAngles> angles_;
  model::PoseData pose_;
};

}  // namespace kt::body
