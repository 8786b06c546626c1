#pragma once
// The one interface every consumer of truth kinematics codes against: the IMU synthesis, the aiding synthesis, the
// contact truth and the truth writer. A source is a continuous-time trajectory of every segment of one model:
// MotionTruth (a motion-capture clip), SessionTruth (a capture session built around a clip: calibration pose,
// transition, motion, an optional path), or a test's analytic motion.
#include <Eigen/Core>
#include <Eigen/Geometry>

#include <vector>

#include "models/skeleton_model.h"

namespace kt::sim {

// One segment at one time. G is NWU; B the segment frame (origin at its proximal joint centre).
struct SegmentState {
  Eigen::Vector3d p_G = Eigen::Vector3d::Zero();   // m, the segment origin
  Eigen::Vector3d v_G = Eigen::Vector3d::Zero();   // m/s, d(p_G)/dt
  Eigen::Vector3d a_G = Eigen::Vector3d::Zero();   // m/s^2, d(v_G)/dt: kinematic acceleration, gravity not included
  Eigen::Quaterniond q_GB = Eigen::Quaterniond::Identity();  // body to global
  Eigen::Vector3d w_B = Eigen::Vector3d::Zero();   // rad/s, body frame, d(q_GB)/dt = q_GB (0, w_B) / 2: a gyro on B
  Eigen::Vector3d w_G = Eigen::Vector3d::Zero();   // rad/s, global frame, R_GB w_B
  Eigen::Vector3d dw_B = Eigen::Vector3d::Zero();  // rad/s^2, d(w_B)/dt; the global one is R_GB dw_B
};

// A point fixed on a segment, r_B in its frame (a sensor site, a landmark): p = p_G + R r_B,
// v = v_G + R (w_B x r_B), a = a_G + R (dw_B x r_B + w_B x (w_B x r_B)).
struct PointState {
  Eigen::Vector3d p_G = Eigen::Vector3d::Zero();  // m
  Eigen::Vector3d v_G = Eigen::Vector3d::Zero();  // m/s
  Eigen::Vector3d a_G = Eigen::Vector3d::Zero();  // m/s^2
};
PointState point_state(const SegmentState& segment, const Eigen::Vector3d& r_B);

// Positions, velocities and accelerations of every non-root segment from its parent's state and the model's joint
// offsets (p_C = p_P + R_GP o_C and its exact derivatives): on entry every segment's q_GB, w_B, dw_B and the root's
// p_G, v_G, a_G are set; w_G is filled in for every segment. Segments are parents first (a model invariant).
// std::invalid_argument when states.size() != model.segment_count().
void propagate_chain(const model::SkeletonModel& model, std::vector<SegmentState>& states);

class KinematicSource {
 public:
  virtual ~KinematicSource() = default;
  // The model whose segments evaluate() returns, in model order.
  virtual const model::SkeletonModel& model() const = 0;
  // The trajectory is defined on [0, t_end_s()] (s, session time).
  virtual double t_end_s() const = 0;
  // Every segment at t_s. Resizes `out` only when its size is not model().segment_count(), so a reused vector
  // makes this allocation-free. Thread-safe (const, no hidden state).
  virtual void evaluate(double t_s, std::vector<SegmentState>& out) const = 0;
};

}  // namespace kt::sim
