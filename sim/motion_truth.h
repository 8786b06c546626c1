#pragma once
// The truth kinematics of every model segment, from a motion-capture clip: the continuous-time trajectory that the
// virtual suit samples (docs/motion_truth.md gives the method, the equations and the accuracy).
//
// From a BVH clip and a SkeletonMapping:
//   1. Frames. Every source joint's global pose converts to G (NWU) at this boundary: q_GJ = q_GW q_WJ,
//      p_G = R_GW p_W (skeleton_mapping.h, rotation_G_from_source).
//   2. Subject. At the calibration frame c the clip measures the body height (head top above the lowest floor
//      point, or the hip height over the model's hip-height ratio) and the arm span (finger tip to finger tip); the
//      model is loaded scaled to them. Its arm_span is solved so that the MODEL's finger tips in the calibration
//      pose are exactly as far apart as the source's (the model's arm chain is affine in arm_span).
//   3. Orientation (MVN paper eq. 1 applied to mocap joints): q_GB(t) = q_GJ(t) q_JB, with q_GJ the mapped joint's
//      global orientation (or a slerp of two) and q_JB = q_GJ(c)^-1 q_GB_cal a constant alignment that gives every
//      segment, at the calibration frame, the model's calibration-pose orientation q_GB_cal (the reference pose at
//      the subject's heading, then the mapping's calibration_pose rotations: for a T-pose the arms abducted 90 deg).
//      The heading is that of the clip's left-right direction (hips, shoulders) at c.
//   4. Position. The MODEL's forward kinematics with those orientations: the root origin is the source root joint
//      plus a constant offset in the root segment frame (so that at c it lies at the source's hip centres), every
//      other origin p_C = p_P + R_GP o_C. The truth is a rigid-segment skeleton with exactly the model's dimensions
//      and joints connected exactly. The whole motion is shifted vertically so that the model's lowest floor
//      landmark (heel or toe tip) is at z = 0: at the calibration frame, or over all motion samples (the mapping's
//      floor_from). With floor_from stance_plane the floor is a plane fitted to the stance feet of the (filtered)
//      motion samples; when the fit is good the whole motion (root positions and every orientation sample, and the
//      calibration pose with them) is turned by one constant rotation q_GU about a horizontal axis through a point
//      of that plane, so that the plane is level, and then shifted so that it is z = 0 (fit_stance_plane).
//   5. Continuous time. Each segment's q_GB samples (motion frames) are interpolated by a C4 RotationSpline and the
//      root joint's positions by a quintic PositionSpline (sim/trajectory.h). Positions, velocities and
//      accelerations of every segment are the forward kinematics of those curves, differentiated analytically:
//        v_C = v_P + R_GP (w_P x o_C),   a_C = a_P + R_GP (dw_P x o_C + w_P x (w_P x o_C)),
//      so every derivative is exact for the one continuous trajectory and joints stay connected at every t.
// Time: t = 0 s at the mapping's motion_start_frame; sample k (BVH frame start + k) is at t = k * frame_time.
#include <Eigen/Core>
#include <Eigen/Geometry>

#include <numbers>
#include <string>
#include <utility>
#include <vector>

#include "engine/time/timestamp.h"
#include "io/body_kinematics.h"
#include "io/bvh.h"
#include "models/skeleton_model.h"
#include "sim/kinematic_source.h"
#include "sim/skeleton_mapping.h"
#include "sim/trajectory.h"

namespace kt::sim {

// SegmentState, PointState, point_state, propagate_chain: sim/kinematic_source.h.

// floor_from stance_plane: which motion samples are stance points, and when their plane is trusted.
struct StancePlaneOptions {
  // Stance points: per motion sample, each floor landmark (MotionTruth::floor_landmarks()) slower than
  // speed_threshold_mps (full 3-D speed) and at most height_band_m above that sample's lowest floor landmark.
  double speed_threshold_mps = 0.2;
  double height_band_m = 0.02;
  // The fit: least squares z = a x + b y + c, then points farther than max(rejection_sigmas * 1.4826 MAD,
  // min_rejection_m) from the plane are dropped and the plane refitted, until the inliers do not change.
  double rejection_sigmas = 3.0;
  double min_rejection_m = 0.005;
  int max_iterations = 20;
  // Acceptance (all must hold, else lowest_in_motion with a warning): at least min_points inliers, being at least
  // min_inlier_fraction of the stance points, spread over at least min_extent_m along their major horizontal axis,
  // with an inlier residual RMS below max_residual_rms_m and a tilt below max_tilt_rad.
  int min_points = 30;
  double min_inlier_fraction = 0.8;
  double min_extent_m = 0.5;
  // Inliers spread less than this across their major axis (a walk along a line) fit z = s u + c along it only:
  // the slope across a strip of two feet is the skeleton's left-right difference, not the floor's.
  double min_width_m = 0.5;
  double max_residual_rms_m = 0.01;
  double max_tilt_rad = 5.0 * std::numbers::pi / 180.0;
};

// The fitted floor plane z = a x + b y + c of a set of stance points (G before levelling).
struct StancePlaneFit {
  int points = 0;                 // stance points given
  int inliers = 0;                // those the final plane kept
  double a = 0.0, b = 0.0, c = 0.0;
  double tilt_rad = 0.0;          // angle between the plane's normal (-a, -b, 1) and z: atan(sqrt(a^2 + b^2))
  double residual_rms_m = 0.0;    // RMS distance (vertical) of the inliers from the plane
  double extent_m = 0.0;          // inliers' horizontal extent along their major axis (max - min)
  double width_m = 0.0;           // ... and along the minor axis
  double tilt_sigma_rad = 0.0;    // standard error of the slope (worst direction) from the least squares
  bool line = false;              // the inliers were a strip (width_m < min_width_m): no slope across it
  Eigen::Vector3d pivot = Eigen::Vector3d::Zero();  // on the plane, above the inliers' horizontal centroid
  bool accepted = false;
  std::string reason;             // why not accepted ("" when accepted)
};
// Fits and judges the plane (StancePlaneOptions). Fewer than 3 points, or points on a vertical line, give an
// unaccepted fit with its reason.
StancePlaneFit fit_stance_plane(const std::vector<Eigen::Vector3d>& points, const StancePlaneOptions& options = {});

struct MotionTruthOptions {
  // The subject. mass, sex, foot_length and landmarks_measured are used as given; height and arm_span are replaced
  // by the clip's estimates unless the estimates are switched off below.
  model::BodyDimensions body;
  bool estimate_height = true;
  bool estimate_arm_span = true;  // needs landmarks.finger_tips in the mapping; else arm_span is left as given
  std::string model_path;         // "": model::default_model_path(mapping.model)
  // Hz: zero-phase low-pass of the motion samples (root positions and segment orientations) before the splines
  // (sim/lowpass.h; Winter 2009: 6 Hz for gait). Marker noise of a millimetre becomes tens of m/s^2 when
  // differentiated twice at 120 Hz; 0 = the raw samples (the curves then pass through them exactly).
  double lowpass_hz = 6.0;
  StancePlaneOptions stance_plane;  // for the mapping's floor_from: stance_plane
};

// What the calibration frame gave.
struct TruthCalibration {
  int calibration_frame = 0;   // BVH frame
  int motion_start_frame = 0;  // BVH frame of t = 0
  double height_m = 0.0;             // the body height used (estimated unless switched off)
  double arm_span_measured_m = 0.0;  // source finger tip to finger tip at the calibration frame; 0 when not measured
  double arm_span_model_m = 0.0;     // BodyDimensions::arm_span given to the model (0: its regression)
  double heading_rad = 0.0;          // the subject's heading at the calibration frame (model::q_GB_reference), in
                                     // the source's G (before the stance-plane levelling, which turns it by < tilt^2)
  double vertical_shift_m = 0.0;     // added to every source height (m, after the levelling): puts the floor at
                                     // z = 0 (mapping floor_from)
  double calibration_floor_m = 0.0;  // z of the calibration pose's lowest floor landmark after the shift (0 when
                                     // floor_from is calibration_frame)
  Eigen::Vector3d root_offset_B = Eigen::Vector3d::Zero();  // m, source root joint to the model root, root frame
  std::vector<Eigen::Quaterniond> q_JB;  // per segment: the constant alignment of step 3
  model::PoseData pose;                  // the model at the calibration frame, in G: levelled and shifted with the
                                         // motion (q_GB = q_GU q_GB_cal, the model's calibration-pose orientation,
                                         // turned by the levelling q_GU)
  // The floor. floor_from is what was applied: the mapping's, or lowest_in_motion when stance_plane fell back.
  FloorFrom floor_from = FloorFrom::kCalibrationFrame;
  StancePlaneFit floor_fit;  // floor_from stance_plane: the fit (in the source's G, before levelling)
  // The levelling: v_G = q_GU v_U, with U the global frame before levelling (the BVH world converted to NWU, at the
  // source's heights plus the calibration frame's shift). Identity unless the stance plane was accepted. Positions:
  // p_G = R_GU (p_U - pivot) + pivot, then + vertical shift; q_GB = q_GU q_UB.
  Eigen::Quaterniond q_GU = Eigen::Quaterniond::Identity();
  Eigen::Vector3d level_pivot_U = Eigen::Vector3d::Zero();  // the rotation's fixed point (on the fitted plane)
};

class MotionTruth : public KinematicSource {
 public:
  // Builds the truth. Errors: the mapping's names against the clip and the model (ConfigError naming the mapping
  // file and line, bind_mapping), a clip with fewer than kMinSplineSamples motion frames, an implausible estimated
  // height (outside (0.3, 3] m: usually a wrong length unit) or an undefined heading (std::invalid_argument naming
  // the clip).
  static MotionTruth from_clip(const io::BvhClip& clip, const SkeletonMapping& mapping,
                               const MotionTruthOptions& options = {});
  // Reads the BVH with the mapping's length unit, then from_clip.
  static MotionTruth from_file(const std::string& bvh_path, const SkeletonMapping& mapping,
                               const MotionTruthOptions& options = {});

  const model::SkeletonModel& model() const override { return model_; }
  const TruthCalibration& calibration() const { return calibration_; }
  const SplineGrid& grid() const { return grid_; }
  int segment_count() const { return model_.segment_count(); }
  int sample_count() const { return grid_.sample_count(); }
  double t_end_s() const override { return grid_.t_end_s(); }  // the truth is defined on [0, t_end_s()]
  int bvh_frame(int sample) const { return calibration_.motion_start_frame + sample; }
  const std::string& source() const { return source_; }  // the clip's file name
  // The model landmarks that touch the floor (the mapping's model_landmarks.floor: heels and toe tips).
  const std::vector<model::LandmarkIndex>& floor_landmarks() const { return floor_; }

  // The data the curves interpolate: q_GB of a segment at sample k (the BVH-derived orientation, hemisphere-
  // continuous in k), and the source root joint's position (G, shifted).
  const Eigen::Quaterniond& sample_q_GB(int sample, model::SegmentIndex segment) const;
  const Eigen::Vector3d& sample_root_position(int sample) const;
  // How each segment's SO(3) interpolation converged (model order).
  const std::vector<RotationFit>& fits() const { return fits_; }
  // Recovered oddities of the clip (a very large rotation between two frames, a poor fit), one line each.
  const std::vector<std::string>& warnings() const { return warnings_; }

  // Every segment at time t_s (s): resizes `out` only when its size is not segment_count(), so a reused vector
  // makes this allocation-free.
  void evaluate(double t_s, std::vector<SegmentState>& out) const override;

 private:
  explicit MotionTruth(model::SkeletonModel model) : model_(std::move(model)) {}
  // root_, rotation_ and fits_ from root_samples_ and samples_ on grid_.
  void build_curves(int motion_start_frame);
  // The FK of the samples: per sample, the floor landmarks' positions and speeds (the curves pass through the
  // samples, so this is the truth at the sample times).
  void floor_landmarks_at_samples(std::vector<std::vector<Eigen::Vector3d>>& p,
                                  std::vector<std::vector<double>>& speed) const;

  model::SkeletonModel model_;
  TruthCalibration calibration_;
  std::string source_;
  std::vector<model::LandmarkIndex> floor_;
  SplineGrid grid_;
  PositionSpline root_;                            // the source root joint, G, shifted
  std::vector<RotationSpline> rotation_;           // per segment
  std::vector<std::vector<Eigen::Quaterniond>> samples_;  // per segment, per sample
  std::vector<Eigen::Vector3d> root_samples_;
  std::vector<RotationFit> fits_;
  std::vector<std::string> warnings_;
};

// The truth sampled at a fixed rate as body kinematics (io/body_kinematics.h: the truth file's content): sample k is
// at t[k] = k / rate_hz (rounded to the ns; the values are those at exactly t[k]) for every t[k] <= t_end_s(). The
// model name and body dimensions are the truth model's; segments in model order; w_G and dw_G = R_GB dw_B in G; the
// centre of mass (p, v, a) from the segment masses and CoM offsets (model::centre_of_mass and its exact
// derivatives through point_state). Contacts and events are left empty (they are the contact truth's and the
// session's). std::invalid_argument for a rate that is not finite and positive.
io::BodyKinematics sample_truth(const MotionTruth& truth, double rate_hz);

// Plausibility statistics of a truth, evaluated at the clip's sample times.
struct TruthStats {
  int samples = 0;
  double duration_s = 0.0;
  double height_m = 0.0;
  double arm_span_m = 0.0;  // measured, 0 when not
  // z (m) of the lowest model floor landmark (heels, toe tips) per sample: min, percentiles, max.
  double foot_floor_min_m = 0.0, foot_floor_p05_m = 0.0, foot_floor_p50_m = 0.0, foot_floor_p95_m = 0.0;
  double foot_floor_max_m = 0.0;
  double foot_floor_within_5cm = 0.0;  // fraction of samples with |z| <= 0.05 m
  double pelvis_speed_mean_mps = 0.0;  // mean horizontal speed of the root origin
  double pelvis_path_speed_mps = 0.0;  // horizontal distance between the first and last sample / duration
  double max_angular_rate_radps = 0.0;  // largest |w_B| over segments and samples
  std::string max_angular_rate_segment;
  double max_step_rad = 0.0;  // largest rotation of a segment between two frames
  double max_fit_residual_rad = 0.0;
};
TruthStats truth_stats(const MotionTruth& truth);

}  // namespace kt::sim
