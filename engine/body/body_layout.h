#pragma once
// How a suit's sensors determine every segment of a model: the one place where the full-body engine decides which
// segment follows which sensor, so that the fusion filter's joint constraints, the segment outputs and the contact
// model agree (issue 4: "unsensored segments are estimated through stiffness between connected segments").
//
// Orientation of every segment (q_GB), from the sensors' orientations through their alignments (MVN eq. 5,
// q_GB = q_GS q_BS^-1):
//   sensored       the segment's own sensor;
//   interpolated   an unsensored segment on the tree path between two sensored segments A and D (the spine between
//                  pelvis and sternum, the neck between sternum and head): q_GB = q_A Exp(alpha Log(q_A^-1 q_D)), a
//                  uniform bending of the chain, alpha = the path length from A's origin to this segment's origin
//                  over the path length from A's origin to D's origin (joint offsets along the path);
//   rigid          an unsensored segment with a sensored segment on one side only (toes, and a whole upper body when
//                  only the legs are sensored), or on neither (the neck when only the arms are): rigid to the
//                  nearest sensored ancestor, else descendant, else segment through the tree; the relative rotation
//                  is the reference pose's (identity: segment frames are aligned in the reference pose).
// Links: the sensor pairs whose segments are joined through a tree path of unsensored segments only. A link is
// the filter's joint constraint (MVN eqs. 6-8): the origin of the far segment computed from either end must agree,
//   p_far(from A) = p_A + sum over the path's steps of  sign * R_GB(step segment) o_step,
// within the summed laxity of the joints along the path.
// Unsensored segments take the first rule that applies, in the order above; ties between several sensored
// segments at the same distance go to the lower segment index. A model without any sensored segment is an error.
#include <Eigen/Core>
#include <Eigen/Geometry>

#include <span>
#include <string>
#include <vector>

#include "models/skeleton_model.h"

namespace kt::body {

// One sensor as the engine uses it: where it is and how it is aligned (calibration's output).
struct SensorAlignment {
  std::string name;                 // the recording's stream name, e.g. "imu_RightForeArm"
  std::string site;                 // the model's sensor site name, e.g. "RightForeArm"
  model::SegmentIndex segment;      // the segment it is on
  Eigen::Quaterniond q_BS = Eigen::Quaterniond::Identity();  // sensor to segment (v_B = q_BS v_S)
  Eigen::Vector3d r_B = Eigen::Vector3d::Zero();             // m, the sensor's position in the segment frame
};

// Nominal alignments from the model's sensor sites (q_BS_nominal, p_B), for the named sites: the starting point of a
// calibration and what a test with exact mounting uses. std::invalid_argument for an unknown site name.
std::vector<SensorAlignment> nominal_alignments(const model::SkeletonModel& model,
                                                const std::vector<std::string>& sites);

enum class OrientationRule { kSensored, kInterpolated, kRigid };

struct SegmentRule {
  OrientationRule rule = OrientationRule::kRigid;
  int sensor = -1;       // kSensored: its sensor; kInterpolated: the sensor of A; kRigid: of the reference segment
  int sensor_b = -1;     // kInterpolated: the sensor of D
  model::SegmentIndex from;  // kInterpolated: A; kRigid: the segment it is rigid to; kSensored: itself
  model::SegmentIndex to;    // kInterpolated: D
  double alpha = 0.0;    // kInterpolated: 0 at A, 1 at D
};

// One step of a link's path: p += sign * R_GB(segment) * offset_B.
struct LinkStep {
  model::SegmentIndex segment;  // whose orientation rotates the offset
  Eigen::Vector3d offset_B = Eigen::Vector3d::Zero();  // m, a joint offset in that segment's frame
  double sign = 1.0;
};

struct SensorLink {
  int sensor_a = -1, sensor_b = -1;  // A is the one nearer the root (or the first of two branches)
  model::SegmentIndex segment_a, segment_b;
  // From A's segment origin to B's segment origin.
  std::vector<LinkStep> steps;
  std::vector<model::JointIndex> joints;  // the joints along the path (their laxities add)
  // Every sensor whose orientation the path uses (A, B and the ends of interpolated segments): the blocks a
  // constraint's Jacobian touches.
  std::vector<int> sensors;
};

class BodyLayout {
 public:
  // std::invalid_argument: no sensors, a sensor on a segment the model lacks, two sensors on one segment.
  BodyLayout(const model::SkeletonModel& model, std::vector<SensorAlignment> sensors);

  const model::SkeletonModel& model() const { return *model_; }
  int sensor_count() const { return static_cast<int>(sensors_.size()); }
  const std::vector<SensorAlignment>& sensors() const { return sensors_; }
  const SensorAlignment& sensor(int i) const { return sensors_.at(static_cast<std::size_t>(i)); }
  void set_alignment(int i, const Eigen::Quaterniond& q_BS, const Eigen::Vector3d& r_B);
  // The sensor on `segment`, or -1.
  int sensor_on(model::SegmentIndex segment) const { return sensor_of_segment_.at(segment.slot()); }
  const std::vector<SegmentRule>& rules() const { return rules_; }
  const SegmentRule& rule(model::SegmentIndex s) const { return rules_.at(s.slot()); }
  const std::vector<SensorLink>& links() const { return links_; }
  // The sensor whose segment anchors the root's position in forward kinematics (the root's own, or the sensor
  // nearest to the root).
  int anchor_sensor() const { return anchor_; }

  // q_GB of every segment (model order) from every sensor's q_GS (suit order). `q_GB` is resized when needed.
  void segment_orientations(std::span<const Eigen::Quaterniond> q_GS, std::vector<Eigen::Quaterniond>& q_GB) const;

  // A multi-line description ("RightToe: rigid to RightFoot", "L3: between Pelvis and T8, alpha 0.41", links).
  std::string describe() const;

 private:
  const model::SkeletonModel* model_;
  std::vector<SensorAlignment> sensors_;
  std::vector<int> sensor_of_segment_;
  std::vector<SegmentRule> rules_;
  std::vector<SensorLink> links_;
  int anchor_ = 0;
};

}  // namespace kt::body
