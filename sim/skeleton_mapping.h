#pragma once
// A mapping from a motion-capture skeleton (a BVH joint tree) to a skeleton model (human23): data, one YAML file per
// source skeleton (models/mappings/cmu_to_human23.yaml, mvn_to_human23.yaml; the format is docs/motion_truth.md).
//
// For each model segment it names the source joint whose global orientation drives the segment, or, for a segment
// the source lacks, an interpolation between two joints (L3 = slerp(LowerBack, Spine, 0.5) for CMU). It also states
// what the source's numbers mean: its length unit, its up axis, which frame is the calibration pose and what that
// pose is in model terms (the reference pose with the arms abducted for a T-pose), and which source points measure
// the subject (head top, floor, finger tips, hip centres, left/right for the heading).
//
// Frames. The source world W is the BVH's own (Y up for BVH). It converts to the global frame G (NWU, CONVENTIONS.md)
// at this boundary, by the proper rotation R_GW of `up_axis`:
//   y (BVH):  G.x = W.z, G.y = W.x, G.z = W.y      R_GW = [0 0 1; 1 0 0; 0 1 0], det +1 (a cyclic permutation)
//   z:        G = W                                 R_GW = I
// so v_G = R_GW v_W and q_GJ = q_GW * q_WJ. For the CMU clips W.z is the subject's forward at the calibration pose
// and W.x its left, so the subject faces north there; nothing depends on that.
//
// Every problem in a mapping file, and every name in it that the model or the clip lacks, is a
// kt::config::ConfigError naming the file, line, column and dotted key ("cmu_to_human23.yaml:55:8: segments.T12:
// joint 'Spine2' is not in the BVH 'walk.bvh'; did you mean 'Spine'?").
#include <Eigen/Core>
#include <Eigen/Geometry>

#include <string>
#include <string_view>
#include <vector>

#include "io/bvh.h"
#include "models/anthropometry.h"
#include "models/skeleton_model.h"

namespace kt::sim {

enum class UpAxis { kY, kZ };
// How the subject's height is measured at the calibration frame.
enum class HeightFrom {
  kHeadTop,    // head_top above the lowest `floor` point
  kHipHeight,  // the hip centres' height above the lowest `floor` point, divided by the model's hip height / height
};

// Where the floor (global z = 0) is.
enum class FloorFrom {
  kCalibrationFrame,  // the model's lowest floor landmark in the calibration pose is at z = 0
  kLowestInMotion,    // the lowest floor landmark over all motion samples is at z = 0 (the subject never sinks)
  kStancePlane,       // a plane fitted to the slow, lowest floor landmarks of the motion (the stance feet) is levelled
                      // (one constant rotation about a horizontal axis) and put at z = 0; when the fit is poor
                      // (stairs, uneven ground, too little travel) lowest_in_motion, with a warning
                      // (MotionTruth, docs/motion_truth.md "The floor")
};

// A name in the mapping file, with where it was written (for errors). A landmark may list alternatives
// ([LeftHandIndex1_End, LFingers_End]: the first that the clip has is used), for variants of one skeleton.
struct NameRef {
  std::string name;
  std::vector<std::string> alternatives;  // tried after `name`, in order
  model::SourceLocation where;
};

// How one model segment takes its orientation from the source: q_GJ(t) of `joint`, or
// slerp(q_GJ(joint), q_GJ(joint_b), fraction) when joint_b is set.
struct SegmentSource {
  std::string segment;  // model segment ("L3")
  NameRef joint;        // "LowerBack"
  NameRef joint_b;      // empty name: a single joint
  double fraction = 0.0;
  model::SourceLocation where;  // the entry
};

// One joint rotation of the calibration pose, relative to the model's reference pose: q_PC of `segment` is
// Exp(angle_rad * axis_B) (axis in the parent's, equally the segment's, reference axes).
struct PoseRotation {
  NameRef segment;
  Eigen::Vector3d axis_B = Eigen::Vector3d::UnitX();  // unit
  double angle_rad = 0.0;
};

struct SkeletonMapping {
  std::string name;         // "cmu_to_human23"
  std::string description;
  std::string file;         // the file it was read from (errors name it)
  NameRef model;            // the model it maps to: "human23" (models/<name>.yaml)

  // source:
  double length_unit_m = 1.0;  // m per source length unit (CMU: 0.0564444)
  UpAxis up_axis = UpAxis::kY;
  int calibration_frame = 0;   // 0-based BVH frame in the calibration pose
  int motion_start_frame = 0;  // 0-based BVH frame at truth time t = 0; the motion runs to the last frame
  HeightFrom height_from = HeightFrom::kHeadTop;
  FloorFrom floor_from = FloorFrom::kCalibrationFrame;

  // calibration_pose:
  std::string calibration_pose_name;           // "t_pose", "n_pose", ...
  std::vector<PoseRotation> calibration_pose;  // empty: the reference pose (an N-pose)

  // landmarks: source joints (End Sites are "<parent>_End", as io::BvhClip names them).
  NameRef head_top;                   // may be empty when height_from is hip_height
  std::vector<NameRef> floor;         // >= 1: the lowest of them is the floor at the calibration frame
  std::vector<NameRef> finger_tips;   // 0 or 2: their distance at the calibration frame is the arm span
  std::vector<NameRef> hip_centres;   // >= 1: their mean is the model's root origin (human23: the hip midpoint)
  std::vector<NameRef> left, right;   // >= 1 each: sum(left) - sum(right) points to the subject's left (heading)

  // model_landmarks: the model's own points for the same measurements.
  std::vector<NameRef> model_floor;        // the feet's lowest points: heels and toe tips
  std::vector<NameRef> model_finger_tips;  // 0 or 2, matching finger_tips

  // segments: one entry per model segment. The root segment's entry must be a single joint; that joint's position
  // places the model (through a constant offset to the hip centres).
  std::vector<SegmentSource> segments;

  model::SourceLocation source_where;    // the source: section (or the file's top) and
  model::SourceLocation segments_where;  // the segments: map, for errors about them as a whole

  // The BVH reader options of this source (its length unit).
  io::BvhOptions bvh_options() const;
};

// Reads a mapping file. Syntax and content errors are kt::config::ConfigError with file, line, column and key.
SkeletonMapping load_skeleton_mapping(const std::string& path);
// KINETRACK_SOURCE_DIR "/models/mappings/<name>.yaml": "cmu_to_human23", "mvn_to_human23".
std::string default_mapping_path(std::string_view name);

// R_GW of an up axis (see the header comment); always a proper rotation.
Eigen::Matrix3d rotation_G_from_source(UpAxis up_axis);

// The mapping resolved against one clip and one model: indices instead of names.
struct BoundSegmentSource {
  int joint = -1;    // index into BvhClip::joints
  int joint_b = -1;  // -1: a single joint
  double fraction = 0.0;
};
struct BoundMapping {
  std::vector<BoundSegmentSource> segments;  // indexed by model segment
  int root_joint = -1;                       // the root segment's source joint
  int head_top = -1;
  std::vector<int> floor, finger_tips, hip_centres, left, right;         // clip joints
  std::vector<model::LandmarkIndex> model_floor, model_finger_tips;     // model landmarks
  std::vector<std::pair<model::SegmentIndex, Eigen::Quaterniond>> calibration_pose;  // q_PC by segment
};

// Checks every name against the clip and the model: each model segment mapped once, every joint in the clip,
// every landmark and segment in the model, the calibration and start frames inside the clip, and at least
// kMinSplineSamples motion frames. Throws ConfigError naming the mapping's line (and the clip) on the first problem.
BoundMapping bind_mapping(const SkeletonMapping& mapping, const io::BvhClip& clip, const model::SkeletonModel& model);

}  // namespace kt::sim
