#pragma once
// Sensor-to-segment calibration of a body-worn suit (issue 4, deliverable 1; docs/calibration.md).
//
// Pose calibration (MVN paper eq. 1, q_GB = q_GS q_BS^-1, solved for q_BS):
//   1. Orientation of every sensor in the pose. kt::ahrs::Ahrs runs on each stream from the recording's start
//      through the pose window [t0, t1] (9D with a magnetometer, else 6D). Over the still part of the pose, the
//      last `still_window_s` of it, the outputs are averaged by the chordal L2 mean (Markley et al. 2007: the
//      eigenvector of the largest eigenvalue of M = sum_k q_k q_k^T, sign-free). At rest the mean accelerometer
//      f_mean_S is gravity and the mean magnetometer m_mean_S (less the AHRS's hard-iron estimate) the field: in 9D,
//      when the AHRS judged the field undisturbed in most of the window, q_GS_pose = TRIAD(f_mean_S, m_mean_S) (as
//      the AHRS initialises: X_G the horizontal field, Z_G up); otherwise (6D, a disturbed field) the AHRS mean with
//      its inclination corrected: q_GS_pose = FromTwoVectors(R_GS f_mean_S, Z_G) q_GS_mean. (When the pose opens the
//      recording, the AHRS's 3 s gravity low-pass and its gyro bias have not settled yet.)
//   2. The subject's heading psi, one unknown shared by every segment. With the NOMINAL mounting as the prior,
//      each sensor gives the rotation D_i = q_GS_i q_BS_nominal_i^-1 q_GB_pose_i(0)^-1, ideally Rz(psi).
//      D_i = Rz(psi_i) Incl_i (math::split_heading_inclination); the tilt tau_i = angle(Incl_i) says how well the
//      sensor agrees with its nominal mounting and the pose. Weights w0_i = 1 / (sigma_tilt^2 + tau_i^2), zero for
//      tau_i > heading_max_tilt_deg or a sensor that was not still. psi = the robust weighted circular mean: the
//      candidate psi_j with the largest Tukey-kernel support, then iteratively reweighted circular means
//      psi = atan2(sum w_i sin psi_i, sum w_i cos psi_i), w_i = w0_i (1 - (e_i / c)^2)^2 for |e_i| < c, else 0,
//      e_i = wrap(psi_i - psi), c = heading_outlier_deg.
//      9D: every psi_i is in the one magnetic frame G. 6D: each sensor's AHRS frame G_i has its own arbitrary
//      heading; the common frame is the AHRS frame of the reference sensor (the root segment's, else the most
//      reliable), psi = its psi_i, and every other sensor's frame is brought into it by the heading offset
//      d_i = psi - psi_i (q_GS_i = Rz(d_i) q_GiS_i): the subject's heading is arbitrary but common.
//      9D, a disturbed field: a sensor whose mean field's magnitude or dip is off the sensors' medians by more than
//      mag_norm_tolerance / mag_dip_tolerance_deg (the feet on a steel floor) is left out of psi (w0_i = 0) and
//      takes the body's heading, d_i = psi - psi_i (its mounting heading is the nominal one), when at least 3
//      consistent sensors give a heading; SensorCalibration::field_consistent = false, and the tracker's magnetic
//      reference leaves it out too.
//   3. Alignment: q_BS_i = q_GB_pose_i(psi)^-1 q_GS_i, with q_GB_pose the model's reference pose (npose,
//      model::reference_pose) or the T-pose (the same with the upper arms abducted 90 deg about their X axes:
//      RightUpperArm -90 deg, LeftUpperArm +90 deg, children following). 3 DOF per sensor; the rotation of a
//      segment about the vertical is known only through psi (9D) and, in 6D, is the nominal mounting's.
//      Position: r_B = the model's nominal site p_B (a static pose cannot see it).
// Functional forearm axis (pronation/supination): in a window where the subject pro/supinates, the relative rate
//   w_rel_S = (w_f - b_f) - R_SfSu (w_u - b_u),  R_SfSu = R_GSf^T R_GSu (AHRS orientations, biases b),
//   has its dominant direction along the forearm's long axis Y_B: a_S = the principal eigenvector of
//   sum w_rel w_rel^T (sign: towards the current Y axis y_S = R_BS^T e_y). q_BS <- q_BS q_c^-1 with
//   q_c = FromTwoVectors(y_S, a_S), the smallest correction that maps the current Y axis onto a_S.
// Hand-touch calibration (closing the kinematic chain through the palms; MVN's hand touch): in a window where the
//   palms touch while the arms move, the two palm landmarks computed through the two arms from their lowest common
//   segment C (T8 in human23) must coincide:
//     r_k(theta) = p_CR_G(k) - p_CL_G(k),   p_CX_G = sum over the path C -> X's segment of R_GB(parent) o_child
//                                                   + R_GB(X's segment) p_B(palm X)          (m, per sample k),
//   segment orientations from the AHRS of every sensor through its alignment (MVN eq. 5, q_GB = q_GS q_BS^-1, the
//   BodyLayout's rules for unsensored segments). Unknowns theta: per sensor on the two arm chains a rotation
//   delta_i in B, q_BS_i <- Exp(delta_i) q_BS_i (3 DOF), and three lengths shared by both sides: dL_upper (the
//   forearm's joint offset in the upper arm, scaled along itself), dL_fore (the hand's offset in the forearm) and
//   dW_shoulder (each upper arm's joint offset in its shoulder moved by dW/2 along its lateral Z component: the
//   shoulder width changes by dW). Levenberg-Marquardt on
//     sum_k rho(|r_k| / sigma_c) + sum_i |delta_i|^2 / sigma_rot^2 + sum_j dL_j^2 / sigma_len^2
//   (rho: Huber at 2 sigma_c, by reweighting; forward-difference Jacobians). Posterior std of every unknown:
//   sqrt(diag(H^-1)), H = J^T W J + the prior's information: a component whose std is not well below its prior
//   std (ratio > 0.5) is reported unobserved, and the problem is solved again with it held at zero (so that the
//   observed ones absorb nothing the data cannot tell apart); the reported std of an observed one is conditional
//   on that. What a position closure sees: the lengths, and per segment where the line from its proximal joint to
//   the next point of the chain points (2 DOF), never the rotation about that line. A rotation about a limb's long
//   axis shows only as the small tilt it gives that line through off-axis offsets (the palm's 2 cm for a hand, or
//   for a forearm whose hand has no sensor: 0.05 rad per rad, inseparable from a rotation about Z_B), so it is
//   reported unobserved; the functional forearm axis measures the forearm's. A shoulder width error and a
//   constant palm offset fixed in the trunk's frame are the same thing to the closure.
// Units: SI inside (rad, rad/s, m/s^2); degrees only in the YAML keys named _deg and in the report's text.
// Bad input never throws from the numerics: NaN samples are skipped (the AHRS flags them), a sensor without valid
// data in the window is reported missing and keeps its nominal alignment. Only a recording without a calibration
// phase (or a bad window or pose name) is an error: CalibrationError naming what is missing.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <array>
#include <limits>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "config/config.h"
#include "engine/ahrs/ahrs_params.h"
#include "engine/body/body_layout.h"
#include "engine/time/samples.h"
#include "io/recording.h"
#include "models/skeleton_model.h"

namespace kt::body {

// A calibration that cannot be done: no calibration phase, an unclosed or empty window, an unknown pose name.
class CalibrationError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// One entry of the YAML list `calibration.functional`:
//   - {type: forearm_axis, phase: pronation, side: right}     (side: right | left | both; default both)
//   - {type: forearm_axis, window_s: [12.0, 16.5]}            (s on the session clock)
//   - {type: hand_touch, phase: hand_touch}
enum class FunctionalKind { kForearmAxis, kHandTouch };
std::string_view to_string(FunctionalKind kind);  // "forearm_axis" | "hand_touch"
struct FunctionalSpec {
  FunctionalKind kind = FunctionalKind::kForearmAxis;
  std::string phase;                         // a phase label of the recording; "" when window_s is given
  double start_s = 0.0, end_s = 0.0;         // s, the window when phase is ""
  std::string side = "both";                 // forearm_axis: right | left | both
  std::string where;                         // "file:line" of the entry, for messages ("" when built in code)
};
// Parameters (YAML section `calibration:`; calibration_schema()). Defaults serve all data; nothing is per recording.
struct CalibrationParams {
  std::string phase = "auto";       // which phase: auto (the first npose or tpose phase), npose or tpose
  double still_window_s = 1.5;      // s, the pose's last seconds that are averaged (0.1..60)
  // Stillness per sensor in that window: the spread of the 0.1 s means of w_S and f_S about their window means
  // (sqrt of the trace of their covariance): movement below about 5 Hz, white noise averaged down. A constant rate
  // cannot be told from the gyro bias.
  double still_gyr_good = 0.05;     // rad/s (about 3 deg/s): at most this for "good"
  double still_gyr_poor = 0.25;     // rad/s: above this the sensor moved: poor, and left out of the heading
  double still_acc_good = 0.15;     // m/s^2: accelerometer std for "good"
  double still_acc_poor = 0.6;      // m/s^2
  // Gravity check: angle between the measured up direction in S and the one the nominal mounting predicts.
  double gravity_warn_deg = 20.0;   // deg: acceptable above this (a strap rotated, an imperfect pose)
  double gravity_poor_deg = 45.0;   // deg: poor above this (upside down, on the wrong segment)
  // Heading estimation and check.
  double heading_sigma_tilt_deg = 3.0;   // deg, sigma_tilt of the weights (mounting misalignment floor)
  double heading_max_tilt_deg = 30.0;    // deg: a sensor tilted more than this against its nominal mounting gives
                                         // no heading (its yaw is unrelated to the body's)
  double heading_outlier_deg = 30.0;     // deg, c of the Tukey weights: farther from psi is an outlier
  double heading_warn_deg = 20.0;        // deg: a sensor's heading residual above this is acceptable with a warning
  double heading_poor_deg = 60.0;        // deg: above this poor (rotated on the segment, on the wrong segment)
  double heading_spread_warn_deg = 10.0; // deg: weighted RMS of the residuals above this: acceptable
  // Magnetic field (9D): per sensor, its mean |m| against the median over the sensors, and its dip.
  double mag_norm_tolerance = 0.05;      // relative: |ratio - 1| above this is acceptable; 4x this is poor
  double mag_dip_tolerance_deg = 5.0;    // deg: dip against the median dip; 4x this is poor
  // Functional forearm axis.
  double forearm_min_rate = 0.5;         // rad/s: RMS relative rate along the axis needed to accept it
  double forearm_min_dominance = 0.8;    // the axis's share of the relative rate energy (largest eigenvalue / trace)
  double forearm_max_correction_deg = 45.0;  // deg: a larger correction is refused (not a pro/supination)
  // Hand-touch calibration.
  std::string hand_touch = "auto";       // auto: on the recording's `hand_touch_phase` when it has one; off
  std::string hand_touch_phase = "hand_touch";  // phase label of the palms-together window
  std::string hand_touch_right = "RightPalm";   // the two landmarks that touch
  std::string hand_touch_left = "LeftPalm";
  // What the accepted length corrections do: apply (the model is rebuilt with them as measurements, so the filter's
  // joint offsets and sensor positions use them) or report (calibration.txt only; the regressed model is kept).
  std::string hand_touch_lengths = "apply";
  // The arm sensors' alignment corrections: apply (estimated beside the lengths and applied to the sensors), report
  // (estimated beside the lengths, so that the lengths are not biased by held alignments, but only reported: the
  // pose calibration's alignments are kept) or keep (held at the pose calibration's; only the lengths are
  // estimated). The default is report because on the virtual suit's end-to-end runs the applied corrections made the
  // arms worse (single-sensor orientations during the arm motion carry errors correlated over seconds, which the
  // solver takes for mounting errors: docs/calibration.md, "End to end on the virtual suit").
  std::string hand_touch_alignments = "report";
  double hand_touch_sigma_closure_m = 0.01;     // m, noise of the closure per sample (soft tissue, palm contact)
  double hand_touch_sigma_length_m = 0.03;      // m, prior std of each length correction (regression error)
  double hand_touch_sigma_rotation_deg = 10.0;  // deg, prior std of each alignment correction component
  double hand_touch_max_length_change_m = 0.08; // m: a larger length correction is refused
  double hand_touch_max_rotation_deg = 25.0;    // deg: a larger alignment correction is refused
  double hand_touch_max_initial_residual_m = 0.15;  // m: RMS closure before above this: palms not touching
  double hand_touch_max_residual_m = 0.025;     // m: RMS closure after above this: refused (the palms moved apart,
                                                // or the model does not fit)
  double hand_touch_min_motion_deg = 15.0;      // deg: RMS rotation of the upper arms about their means needed
  int hand_touch_max_samples = 600;             // the window is thinned evenly to at most this many samples
  // Functional calibrations to run after the pose (YAML list `functional:`; load_calibration_params).
  std::vector<FunctionalSpec> functional;
};
const config::Schema<CalibrationParams>& calibration_schema();

// Reads the YAML section `calibration:` into `out`: every schema key, plus the list `functional` (each entry a map
// with the keys above). config::ConfigError naming file:line:column and the dotted key (calibration.functional[1].
// type) with did-you-mean for unknown keys and values.
void load_calibration_params(const YAML::Node& node, CalibrationParams& out, const std::string& file,
                             const std::string& prefix = "calibration");
// The first problem as "key: message" (ranges, and good <= poor for every pair), or "".
std::string validate(const CalibrationParams& params);

enum class CalibrationPose { kNPose, kTPose };
std::string_view to_string(CalibrationPose pose);                  // "npose" | "tpose"
std::optional<CalibrationPose> parse_calibration_pose(std::string_view text);

// q_GB of every segment (model order) in the pose for a body facing `heading_rad` (ccw from north). The T-pose
// needs RightUpperArm and LeftUpperArm: std::invalid_argument otherwise.
std::vector<Eigen::Quaterniond> pose_orientations(const model::SkeletonModel& model, CalibrationPose pose,
                                                  double heading_rad);

// The time window of the pose.
struct CalibrationWindow {
  CalibrationPose pose = CalibrationPose::kNPose;
  Timestamp start = Timestamp::invalid();
  Timestamp end = Timestamp::invalid();
};
// The calibration phase of a recording's events (io::pair_phases): the first phase labelled npose or tpose
// (`phase` "auto"), or the first with that label. CalibrationError when there is none, it was never closed, or it
// is empty; the message lists the phases found.
CalibrationWindow find_calibration_window(const std::vector<io::RecordingEvent>& events,
                                          std::string_view phase = "auto");

// The chordal L2 mean of unit quaternions (sign-free; Markley 2007). Non-finite entries are skipped; identity for
// none.
Eigen::Quaterniond chordal_mean(std::span<const Eigen::Quaterniond> q);

// One sensor's input: the stream name, the model's sensor site and its samples in time order (from the
// recording's start, through at least the window).
struct SensorInput {
  std::string name;
  std::string site;
  std::span<const ImuSample> samples;
};

// Per sensor, what the pose says about it.
struct SensorQuality {
  std::string name, site;
  bool present = false;          // valid samples in the still window
  int samples = 0;               // samples used in the still window
  double gyr_rms = 0.0;          // rad/s, spread of the 0.1 s means of w_S in the window (see still_gyr_good)
  double acc_std = 0.0;          // m/s^2, the same of f_S
  double acc_norm = 0.0;         // m/s^2, |mean f_S| (gravity at rest)
  double gravity_angle = 0.0;    // rad, measured up in S against the nominal mounting's prediction
  double heading = 0.0;          // rad, psi_i (in the sensor's own frame in 6D)
  double heading_residual = 0.0; // rad, wrap(psi_i - psi) (0 for the reference sensor in 6D)
  double heading_weight = 0.0;   // relative weight in psi (0: not used)
  bool has_mag = false;
  double mag_norm = 0.0;         // input unit, |mean m_S|
  double mag_norm_ratio = 1.0;   // mag_norm / the median over the sensors
  double mag_dip = 0.0;          // rad, dip (positive down) of the mean field against the measured gravity
  double mag_dip_deviation = 0.0;  // rad, mag_dip - the median dip
  std::string grade = "good";    // good | acceptable | poor
  std::vector<std::string> reasons;
  // The final alignment and an uncertainty proxy for it (not a covariance: what the data could and could not see).
  Eigen::Quaterniond q_BS = Eigen::Quaterniond::Identity();  // v_B = q_BS v_S
  std::string alignment_source = "nominal";  // npose | tpose, then "+forearm_axis", "+hand_touch" as applied
  // rad, 1-sigma proxy of the alignment about X_B, Y_B, Z_B; +inf: not observed (the nominal mounting's).
  // Pose: about the horizontal axes sqrt((acc_std/|f|)^2 + sigma_tilt^2) (sigma_tilt = heading_sigma_tilt_deg, the
  // pose's imperfection floor), about the vertical (9D) sqrt(heading_residual^2 + (heading_spread/sqrt(n))^2),
  // projected on the B axes; forearm axis: the axis direction's sqrt((1 - dominance) / (dominance samples)) about
  // X_B and Z_B; hand touch: the posterior std of the observed components.
  Eigen::Vector3d alignment_sigma_B = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
};

// Functional calibration of the forearm's long axis (see the header comment).
struct ForearmAxisResult {
  bool accepted = false;
  std::string reason;                  // why not accepted ("" when accepted)
  Eigen::Quaterniond q_BS = Eigen::Quaterniond::Identity();  // corrected (the input when not accepted)
  Eigen::Vector3d axis_S = Eigen::Vector3d::Zero();  // unit, the measured axis in S
  double correction = 0.0;             // rad, angle between the previous Y axis and axis_S
  double dominance = 0.0;              // largest eigenvalue / trace of sum w_rel w_rel^T
  double rate_rms = 0.0;               // rad/s, RMS of w_rel along the axis
  int samples = 0;                     // sample pairs used
};
// One functional forearm-axis run, as the quality report lists it.
struct ForearmAxisReport {
  std::string sensor;                  // the forearm sensor's stream name
  std::string upper_arm;               // the upper arm sensor's
  double start_s = 0.0, end_s = 0.0;   // s, the window
  ForearmAxisResult result;
};

// Hand-touch calibration (see the header comment).
struct HandTouchSensor {
  std::string name, site;
  Eigen::Vector3d delta_B = Eigen::Vector3d::Zero();  // rad, the estimated correction (q_BS <- Exp(delta_B) q_BS)
  Eigen::Vector3d sigma_B = Eigen::Vector3d::Zero();  // rad, posterior std per component
  std::array<bool, 3> observed{};      // sigma_B below half the prior's
  Eigen::Quaterniond q_BS = Eigen::Quaterniond::Identity();  // corrected with the observed components (the input
                                                              // when refused)
};
struct HandTouchLength {
  std::string name;                    // upper_arm_length | forearm_length | shoulder_width (both sides)
  double before = 0.0;                 // m, the model's
  double correction = 0.0;             // m, estimated
  double sigma = 0.0;                  // m, posterior std
  bool observed = false;
};
struct HandTouchResult {
  bool accepted = false;
  std::string reason;                  // why refused ("" when accepted)
  double window_start_s = 0.0, window_end_s = 0.0;  // s
  int samples = 0;                     // frames used
  double motion = 0.0;                 // rad, RMS rotation of the upper arms about their mean orientation
  double residual_before = 0.0;        // m, RMS palm-to-palm distance with the input calibration
  double residual_after = 0.0;         // m, the same after the correction (estimated, before the bounds)
  double residual_after_max = 0.0;     // m, its largest sample
  int iterations = 0;
  std::vector<HandTouchSensor> sensors;  // the arm chains' sensors
  std::vector<HandTouchLength> lengths;  // the three lengths
  // The model dimensions the accepted lengths set (human23: upper_arm_length, forearm_length, shoulder_half_width),
  // measured_by "hand_touch"; empty when refused.
  std::vector<model::DimensionValue> dimensions;
};

struct CalibrationQuality {
  std::string grade = "good";          // the worst of the sensors' and the session's: good | acceptable | poor
  std::vector<std::string> reasons;    // every reason below good, naming the sensor
  std::vector<std::string> notes;      // informative: 6D, sites of the model's default set not in the suit
  std::string pose;                    // npose | tpose
  double window_start_s = 0.0, window_end_s = 0.0;  // s, the still window averaged
  bool magnetometer = false;           // 9D
  double heading = 0.0;                // rad, psi
  double heading_spread = 0.0;         // rad, weighted RMS of the heading residuals of the sensors used
  int heading_sensors = 0;             // sensors with a non-zero weight in psi
  double mag_norm_median = 0.0;        // input unit
  std::vector<SensorQuality> sensors;  // input order
  std::vector<std::string> missing;    // sensors without valid data in the window (or with an unknown site)
  std::vector<model::DimensionValue> dimensions;  // the model's body dimensions, measured or regressed
  std::vector<ForearmAxisReport> forearm_axis;    // functional forearm-axis runs, in order
  std::optional<HandTouchResult> hand_touch;      // the hand-touch run, when one was done

  std::string text() const;            // multi-line report, degrees
  nlohmann::json to_json() const;      // SI (rad), keys as the fields
};

// The body dimensions of a scaled model with what set them (measured_by: a measurement, "" regressed).
std::vector<model::DimensionValue> dimension_report(const model::SkeletonModel& model);

struct SensorCalibration {
  SensorAlignment alignment;         // q_BS calibrated (nominal when !calibrated), r_B = the nominal site p_B
  bool calibrated = false;
  Eigen::Quaterniond q_GS_pose = Eigen::Quaterniond::Identity();  // mean in the still window, common frame G
  double heading_offset = 0.0;       // rad, d_i: Rz(d_i) maps the sensor's AHRS frame into G (0 in 9D, except
                                     // a sensor in a disturbed field: then the body's heading minus its field's)
  // 9D: the field agreed with the other sensors' in magnitude and dip (calibration "Magnetic consistency"); false:
  // left out of the body's heading and of the tracker's magnetic reference, mounting heading nominal.
  bool field_consistent = true;
  Eigen::Vector3d gyr_bias_S = Eigen::Vector3d::Zero();  // rad/s, the AHRS's estimate at the window's end
};

struct CalibrationResult {
  CalibrationWindow window;
  bool magnetometer = false;  // 9D
  double heading = 0.0;       // rad, psi in G
  std::vector<SensorCalibration> sensors;  // input order (sensors with an unknown site are left out)
  CalibrationQuality quality;
  // The alignments of the calibrated sensors, for BodyLayout.
  std::vector<SensorAlignment> alignments() const;
};

// Pose calibration of `sensors` (any subset of the model's sites). Every sensor runs in 9D if all of them carry a
// magnetometer in the window (and ahrs.mode allows it), else all in 6D. CalibrationError for an invalid window or
// an unknown site for every sensor; std::invalid_argument for invalid params.
CalibrationResult calibrate_pose(const model::SkeletonModel& model, std::span<const SensorInput> sensors,
                                 const CalibrationWindow& window, const CalibrationParams& params = {},
                                 const ahrs::AhrsParams& ahrs = {});
// The same for a whole recording: every imu stream, by its site; the window from the events unless given.
CalibrationResult calibrate_recording(const model::SkeletonModel& model, const io::RecordingContents& recording,
                                      const CalibrationParams& params = {}, const ahrs::AhrsParams& ahrs = {},
                                      std::optional<CalibrationWindow> window = std::nullopt);
// The model scaled to a recording's subject: header.body -> io::body_dimensions_from_json -> SkeletonModel::load.
model::SkeletonModel model_for_recording(const io::RecordingHeader& header, const std::string& model_path);

// `forearm`, `upper_arm`: each sensor's samples in time order from the recording's start (or any earlier time)
// through `end`: both AHRS run over all of them; pairs within half a sample period of each other in [start, end]
// are used. `relative_heading` (rad): d_upper_arm - d_forearm of CalibrationResult (6D), 0 in 9D. Never throws for
// bad data: an unusable window gives accepted = false and the reason.
ForearmAxisResult calibrate_forearm_axis(std::span<const ImuSample> forearm, std::span<const ImuSample> upper_arm,
                                         Timestamp start, Timestamp end, const Eigen::Quaterniond& q_BS_forearm,
                                         double relative_heading = 0.0, const CalibrationParams& params = {},
                                         const ahrs::AhrsParams& ahrs = {});


// Orientations of every sensor at one instant, in the common frame G (the pose calibration's).
struct OrientationFrame {
  Timestamp t = Timestamp::invalid();
  std::vector<Eigen::Quaterniond> q_GS;  // per sensor, in the order of the alignments given with it
};
// The hand-touch solver on given orientations (what the recording-level call feeds it, and what tests synthesise):
// `alignments` = every sensor the body layout needs (the calibrated ones), `frames` the palms-together window.
// Never throws for bad data: a refusal has accepted = false and the reason (too few frames, too little motion, the
// palms apart, a residual or a correction out of bounds, a model without the two landmarks or an arm chain
// C -> shoulder -> upper arm -> forearm -> hand, no sensor on the arms). std::invalid_argument for invalid params.
HandTouchResult solve_hand_touch(const model::SkeletonModel& model, std::span<const SensorAlignment> alignments,
                                 std::span<const OrientationFrame> frames, const CalibrationParams& params = {});
// The same on recorded samples: every calibrated sensor of `cal` runs its AHRS over its samples (from their
// start, as calibrate_pose; 6D: turned into G by cal's heading offsets), frames where every sensor has a sample
// within half a period in [start, end].
HandTouchResult calibrate_hand_touch(const model::SkeletonModel& model, std::span<const SensorInput> sensors,
                                     const CalibrationResult& cal, Timestamp start, Timestamp end,
                                     const CalibrationParams& params = {}, const ahrs::AhrsParams& ahrs = {});

// Everything after the pose, in one call for the processor: runs params.functional in order (forearm_axis on the
// named side(s), with the upper arm of the same side; hand_touch), and, when hand_touch is "auto" and the list
// has no hand_touch entry, the hand touch on the recording's `hand_touch_phase` if it has one. Each accepted
// correction updates cal.sensors[i].alignment.q_BS; every run is recorded in cal.quality (forearm_axis,
// hand_touch, the per-sensor alignment and its sigma; a refused run makes the grade at least acceptable, with the
// reason). Returns the dimensions an accepted hand touch corrected (to rebuild the model with; empty otherwise).
// CalibrationError when a listed phase is not in the recording (the message lists those found) or never closed.
std::vector<model::DimensionValue> apply_functional_calibrations(const model::SkeletonModel& model,
                                                                 const io::RecordingContents& recording,
                                                                 CalibrationResult& cal,
                                                                 const CalibrationParams& params = {},
                                                                 const ahrs::AhrsParams& ahrs = {});

// The model rebuilt with `measured` (name and value, m) as body measurements on top of the ones it was built with
// (the model must accept each name under a regression's `measured:`; human23 accepts upper_arm_length,
// forearm_length and shoulder_half_width, the lengths a hand touch estimates), every dimension derived from them
// recomputed. Every sensor of `cal` then takes its position r_B from the new model's site (segment indices are the
// model's and do not change), and cal.quality.dimensions is the new model's, with measured_by as given in
// `measured`. Names the model does not accept are skipped and named in the returned warnings; the alignments'
// rotations are kept.
model::SkeletonModel apply_measured_dimensions(const model::SkeletonModel& model,
                                               const std::vector<model::DimensionValue>& measured,
                                               CalibrationResult& cal, std::vector<std::string>& warnings);

}  // namespace kt::body
