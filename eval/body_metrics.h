#pragma once
// Accuracy of a full-body estimate against truth body kinematics (io/body_kinematics.h; docs/body_kinematics.md).
//
// Matching. Every estimate sample at time t inside the truth's span is scored against the truth interpolated to t:
// positions (and CoM) linearly, orientations by slerp, between the two truth samples around t (exact when t is a
// truth sample time; at 60 Hz the linear error is below a dt^2 / 8 = 0.3 mm for 10 m/s^2). Samples outside the
// truth's span, or between two truth samples more than max_gap_s apart, are not scored (counted). Contacts are
// binary: the truth's nearer sample is used.
// Window. phase "all" scores every matched sample; another label scores the samples inside the truth's phases of
// that label (io::pair_phases of its events; an unclosed phase runs to the end). When the truth has no phase of the
// label the whole span is scored and a note says so (the default, "motion", skips the calibration poses when the
// truth marks them).
// Per segment (segments present in both, by name):
//   orientation: eval::orientation_error(q_est, q_true) (global error q_est q_true^-1: total, heading about the
//     vertical, inclination), RMSE in degrees; also the heading error "from the start": less the root's signed
//     heading error h0 at the first scored sample (Rz(-h0) q_err), which an inertial-magnetic system shares
//     across the body from its calibration (a field turned at the calibration spot turns all of G). Orientations
//     are scored unaligned; this is an additional figure, not a replacement;
//   position: e_k = |p_est - p_true| (m), RMSE and max; relative to the root (pose shape):
//     |(p_est - p_est,root) - (p_true - p_true,root)|, RMSE and max.
// Per joint (model joints whose two segments are in both): ISB angles (models/joint_angles.h, the joint's default
//   sequence) of both, per DOF the RMSE of the difference wrapped to (-180, 180] deg.
// Drift (root segment = the model's root): with d_k = |(p_est - p_true)_xy| of the root and L the truth root's
//   horizontal path length over the scored samples (sum of |dp_xy| between consecutive scored samples):
//   end_percent = 100 d_last / L, mean_percent = 100 mean_k(d_k) / L (NaN when L < 1 mm).
// Centre of mass: from the files when both have it, else from the segment poses with the model (both alike):
//   |c_est - c_true| RMSE and max (m).
// Contacts (when both files have them; by landmark name): per contact and overall TP, FP, FN, TN, precision =
//   TP / (TP + FP), recall = TP / (TP + FN) (NaN when the denominator is 0).
// Summary: the RMSEs pooled over every (segment, sample) or (joint DOF, sample) pair: sqrt(mean of the squares).
#include <nlohmann/json.hpp>

#include <array>
#include <cstddef>
#include <limits>
#include <string>
#include <vector>

#include "io/body_kinematics.h"
#include "models/skeleton_model.h"

namespace kt::eval {

struct BodyMetricsOptions {
  std::string phase = "motion";  // the truth phase label to score, or "all"
  double max_gap_s = 0.1;        // s, truth samples further apart than this are not interpolated across
  // An inertial system knows its horizontal position only relative to its start (its origin is where the
  // calibration put it): remove the horizontal offset of the root at the first scored sample from every estimated
  // position (positions, drift, CoM). Heights and orientations are never aligned.
  bool align_start_horizontal = true;
  // Keep the per-sample errors (BodyMetrics::series): for drift plots and diagnosis.
  bool keep_series = false;
};

// Per scored sample (BodyMetricsOptions::keep_series): the root's position and velocity error (estimate - truth,
// after the start alignment; m, m/s; velocity NaN when a file has none) and every scored segment's total
// orientation error (deg, the order of BodyMetrics::segments).
struct BodyErrorSeries {
  std::vector<double> t_s;
  std::vector<Eigen::Vector3d> root_position_error_G, root_velocity_error_G;
  std::vector<double> orientation_error_deg;  // sample-major: t_s.size() x segments
};

inline constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

struct SegmentMetrics {
  std::string name;
  std::size_t samples = 0;
  double orientation_total_rmse_deg = kNaN;
  double orientation_heading_rmse_deg = kNaN;
  double orientation_heading_from_start_rmse_deg = kNaN;  // less the body's start offset (header comment)
  double orientation_inclination_rmse_deg = kNaN;
  double position_rmse_m = kNaN;
  double position_max_m = kNaN;
  double relative_position_rmse_m = kNaN;  // relative to the root segment (pose shape)
  double relative_position_max_m = kNaN;
};

struct JointMetrics {
  std::string name;
  std::string sequence;                      // "ZXY"
  std::array<char, 3> axis = {'z', 'x', 'y'};
  std::array<std::string, 3> dof_names;      // in sequence order
  std::array<double, 3> rmse_deg = {kNaN, kNaN, kNaN};
  std::size_t samples = 0;
};

struct ContactCounts {
  std::string name;  // landmark; "overall" for the sums
  std::size_t tp = 0, fp = 0, fn = 0, tn = 0;
  double precision() const { return tp + fp > 0 ? static_cast<double>(tp) / static_cast<double>(tp + fp) : kNaN; }
  double recall() const { return tp + fn > 0 ? static_cast<double>(tp) / static_cast<double>(tp + fn) : kNaN; }
};

struct BodyMetrics {
  std::string phase;  // what was scored: the label, or "all"
  double window_start_s = kNaN, window_end_s = kNaN;  // first and last scored estimate time
  std::size_t estimate_samples = 0;
  std::size_t scored_samples = 0;
  std::size_t outside_truth = 0;   // estimate samples outside the truth's span or across a truth gap
  std::size_t outside_window = 0;  // matched, but outside the scored phase

  std::vector<SegmentMetrics> segments;  // truth order, segments present in both
  std::vector<JointMetrics> joints;      // model order
  std::vector<std::string> unscored_segments;  // truth segments missing from the estimate

  Eigen::Vector3d start_offset_G = Eigen::Vector3d::Zero();  // m, removed from the estimate's positions (x, y)
  // Pooled summaries.
  double orientation_total_rmse_deg = kNaN;
  double orientation_heading_rmse_deg = kNaN;
  double orientation_heading_from_start_rmse_deg = kNaN;
  double start_heading_offset_deg = kNaN;  // h0: the root's signed heading error at the first scored sample
  double orientation_inclination_rmse_deg = kNaN;
  double position_rmse_m = kNaN;
  double relative_position_rmse_m = kNaN;
  double joint_angle_rmse_deg = kNaN;

  // Drift of the root.
  std::string root_segment;
  double root_path_length_m = kNaN;
  double root_end_error_m = kNaN;   // horizontal
  double root_mean_error_m = kNaN;  // horizontal
  double drift_end_percent = kNaN;
  double drift_mean_percent = kNaN;
  // Vertical drift of the root (issue 4's flat-floor target, <= 2 cm per minute): the least-squares slope of its
  // height error (estimate - truth; a constant offset, the calibration's standing height, does not count) against
  // time over the scored samples, and that fit's change over the window. NaN (with a note) below
  // kMinVerticalDriftWindowS of scored time.
  double vertical_drift_cm_per_min = kNaN;
  double vertical_drift_change_m = kNaN;

  // Centre of mass.
  std::string com_source;  // "files", "model" or "" (not scored)
  double com_rmse_m = kNaN;
  double com_max_m = kNaN;

  // Contacts (empty when not both files have them).
  std::vector<ContactCounts> contacts;
  ContactCounts contacts_overall{"overall"};

  std::vector<std::string> notes;  // what was skipped and why, one line each
  BodyErrorSeries series;          // empty unless options.keep_series
};

// Scores `est` against `truth` (see the header comment). std::invalid_argument when either is inconsistent
// (BodyKinematics::check), when no segment is common to both, or when no estimate sample can be scored (naming the
// spans and the window).
BodyMetrics evaluate_body(const io::BodyKinematics& truth, const io::BodyKinematics& est,
                          const model::SkeletonModel& model, const BodyMetricsOptions& options = {});

// The same numbers as JSON (docs/body_kinematics.md lists the keys; NaN is written as null).
nlohmann::json to_json(const BodyMetrics& m);

// The series as CSV: t,root_ex,root_ey,root_ez,root_evx,root_evy,root_evz,<segment>_deg... (G = NWU; m, m/s, deg).
// std::runtime_error naming the file when it cannot be written.
void write_series_csv(const std::string& path, const BodyMetrics& m);

}  // namespace kt::eval
