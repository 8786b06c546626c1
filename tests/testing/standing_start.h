#pragma once
// A tracker start for full-body tests: the model's reference pose at heading 0 (every segment frame aligned with G,
// q_GB = I), the full suit at its nominal alignments (q_GS = q_BS), at rest, zero gyro biases, heading known
// (magnetometer true; tests that give no field samples get no heading updates).
#include <Eigen/Core>

#include "engine/body/body_layout.h"
#include "engine/body/body_tracker.h"
#include "models/skeleton_model.h"
#include "tests/testing/human23.h"

namespace kt::test {

inline body::TrackerStart standing_start(const model::SkeletonModel& m) {
  body::TrackerStart s;
  s.alignments = body::nominal_alignments(m, sensor_set_sites(m, "full_body"));
  const model::ReferencePose rp = model::reference_pose(m, 0.0);
  model::PoseData pose(m);
  model::forward_kinematics(m, rp.p_G_root, rp.q_parent_child, pose);
  for (const body::SensorAlignment& a : s.alignments) {
    s.q_GS.push_back(pose.q_GB[a.segment.slot()] * a.q_BS);
    s.p_G.push_back(pose.p_G[a.segment.slot()] + pose.q_GB[a.segment.slot()] * a.r_B);
    s.gyr_bias_S.push_back(Eigen::Vector3d::Zero());
  }
  s.magnetometer = true;
  return s;
}

}  // namespace kt::test
