#pragma once
// The full-body fusion filter (MVN paper sections II-B to II-F), on the generic ESKF core.
//
// State, per sensor s (suit order): q_GS (SO(3)), p_s (m, the sensor point in G = NWU), v_s (m/s), b_g,s (rad/s).
// Prediction (eqs. 2-4): strapdown inertial navigation of every sensor from frame to frame, trapezoidal on the
// samples at both ends (so the state belongs to the frame's time):
//   q1 = q0 Exp((w0 + w1)/2 - b_g) dt),  a_k = R_k f_k + g_G,  p += v dt + (a0/3 + a1/6) dt^2,  v += (a0 + a1)/2 dt,
// with the per-sensor error transition accumulated over the frames between two corrections (right error):
//   F_qq = Exp(-w dt), F_qb = -J_r(w dt) dt, F_vq = -R [f]x dt, F_pq = -R [f]x dt^2 / 2, F_pv = I dt,
// and the white-noise covariance of the gyroscope (angle random walk), the accelerometer (velocity random walk, which
// also stands for soft-tissue motion and model error) and the bias random walk.
// Corrections (at correction_rate_hz):
//   joint links (eqs. 6-8): every BodyLayout link, noise the summed laxities of its joints (model position_sigma
//     times laxity_scale): this is what connects 17 independent inertial navigators into one body, and what makes
//     their inclination and heading observable from accelerations;
//   contacts: for each landmark the caller reports in contact, the landmark's velocity is zero and it stays at its
//     touch-down point (position pin), or at a height only;
//   gravity: each sensor's accelerometer low-passed in its gyro-only quasi-inertial frame I, rotated back into S,
//     against the same low-pass of the estimated kinematic acceleration: R_GS f_lp_S = LP(a_G) - g_G, where for the
//     first-order low-pass y_k = y_k-1 + alpha (x_k - y_k-1), alpha = dt / (tau + dt), LP(dv/dt) = (v - LP(v)) / tau
//     exactly. Without that term (the single-IMU AHRS's assumption that external accelerations average out) a walk's
//     start from rest alone reads as Delta v / tau of tilt (1.2 m/s over 3 s: 2.3 deg) and the tilt error leaks
//     gravity into every sensor's velocity: the body drifted at 0.1 m/s per second of walking. The compensation
//     uses the estimate's velocity as known (no Jacobian in v): its error enters as dv / tau, 0.03 m/s^2 for 0.1 m/s;
//   joint rotations (joint_rotation.h, optional): per joint DOF the model marks, a soft-hinge prior on the clinical
//     angle (knee varus and axial rotation, the elbow's carrying angle: model sigma_deg times hinge_sigma_scale)
//     and a one-sided range-of-motion limit (model range_deg plus rom_margin_deg, noise rom_sigma_deg), each a
//     scalar chi^2-gated update through the parent's and child's segment orientations;
//   heading (magnetometer, optional): the horizontal field direction of each sensor whose field agrees with the
//     calibration's reference in magnitude and dip (else the sample is flagged disturbed and not used), chi^2-gated.
// Covariance: `dense` (the default) keeps every cross-sensor covariance: the joint links correlate all sensors, so
// an error common to the whole body (velocity, position, heading) is part of the covariance and every absolute
// measurement (a contact, a fix) corrects the whole body. Its cost is O(N^2) per update for N = 12 x sensors; the
// magnetometer headings are local updates (eskf::UpdateScope::kLocal) and the SO(3) resets of the unmeasured
// orientations are skipped below dense_reset_min_angle. `per_sensor` keeps the covariance block-diagonal by sensor
// (eskf::Filter::set_covariance_groups): exact per update, O(sensors) per frame, but every link then shrinks both
// sensors' marginals as if each told the other where the body is, and a common error becomes invisible.
#include <Eigen/Core>
#include <Eigen/Geometry>

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "config/config.h"
#include "engine/body/body_layout.h"
#include "engine/body/body_measurements.h"
#include "engine/core/eskf.h"
#include "engine/time/timestamp.h"

namespace kt::body {

struct BodyFilterParams {
  double gyr_noise_density = 0.002;     // rad/s/sqrt(Hz): gyroscope white noise (MTx/MTw ~ 0.0009, margin for timing)
  double acc_noise_density = 0.01;      // m/s^2/sqrt(Hz): accelerometer white noise (MTx/MTw datasheets ~0.002) with
                                        // a margin of 5x for soft tissue, vibration and timing
  double gyr_bias_random_walk = 2e-4;   // rad/s/sqrt(s)
  double correction_rate_hz = 30.0;     // Hz, joint, contact and heading corrections (<= the frame rate); 30 was as
                                        // accurate as 60 with the dense covariance on the 14 clips, at half the cost
  // Hz, at most correction_rate_hz: the joint links and the gravity updates may run slower than the corrections (the
  // contacts and headings run at every one). Each is applied round-robin (link k or sensor k at every
  // correction_rate / rate-th correction, in turn) with its variance times rate / correction_rate, so that its
  // information per second is the same; every dense update costs O(N^2) per row, and these were 80 % of the rows.
  // 15 and 15 (half the rows) were as accurate or better on the 13 clips (median sensored 0.869 -> 0.854 deg, drift
  // 2.90 -> 2.29 %, docs/body_engine.md); gravity at 10 Hz cost 1.5 deg on the uneven-terrain clip. 0: the
  // correction rate.
  double link_rate_hz = 15.0;
  double gravity_rate_hz = 15.0;
  double laxity_scale = 1.0;            // multiplies each joint's position_sigma (model YAML)
  // m, per link end: how well a sensor's position state knows where its segment's joints are, beyond the joint's
  // own laxity: skin and soft-tissue motion, the mounting lever arm's error, and the position state's own drift
  // between contacts. Each link's noise adds 2 sensor_position_sigma^2. Links tighter than the positions deserve
  // turn position errors into orientation errors through the short lever arms (a hip is 8 cm from the sacrum: 1 cm
  // is 7 deg): on the simulated clips with MTx errors 0.035 m took the sensored segments from 2.6 to ~1.2 deg.
  double sensor_position_sigma = 0.035;
  // m per m: added laxity of a link for the unsensored (interpolated or rigid) part of its path. A real spine or
  // neck does not bend uniformly: the chain's end misses the uniform bend's by a fraction of the chain's length.
  double chain_sigma_per_m = 0.1;
  // m/s: velocity links (the joint's velocity from either end agrees); what carries a foot's zero velocity in stance
  // to the whole body. 0: off. Grows by chain_velocity_sigma_per_m per m of unsensored chain.
  double link_velocity_sigma = 0.0;  // off by default: on the simulated walk it did not help yet (2.1 vs 1.6 deg)
  double chain_velocity_sigma_per_m = 0.5;
  // Rotational joint constraints (engine/body/joint_rotation.h; which DOF and how tightly is the model's: per DOF
  // sigma_deg, centre_deg and rom, docs/model_format.md). Applied after the joint links at every correction, one
  // scalar update per constrained DOF, parent and child through their segment orientations.
  bool joint_rotation = true;
  // Multiplies every DOF's sigma_deg (the soft-hinge prior's noise per correction).
  double hinge_sigma_scale = 1.0;
  // deg: the range-of-motion limit acts beyond the model's range_deg widened by this on both sides (range_deg is an
  // active range; passive motion, soft tissue and the estimate's own noise go past it). 10 deg measured better than
  // 5 (the simulated cartwheels' truth turns the ankle to 51 deg against a range of 30) and than 15.
  double rom_margin_deg = 10.0;
  double rom_sigma_deg = 2.0;  // deg, noise of the one-sided pseudo-measurement that pulls an angle to the limit
  // chi^2 gate (1 dof) of the soft-hinge prior: a joint that really moves beyond its prior (or a prior that is wrong
  // for this subject) is refused rather than torn towards it. 0: no gate.
  double hinge_gate_probability = 0.999;
  // chi^2 gate of the range-of-motion limit; 0 (off) by default: the per-sensor covariance claims a degree or two,
  // so a gate refuses exactly the large violations the limit is for (measured: on the step-down clip the gated limit
  // left the ankle's axial error at 19 deg, ungated 11); the margin is the protection against a wrong limit.
  double rom_gate_probability = 0.0;
  // deg: a joint whose middle Euler angle is within this of +-90 deg (gimbal lock: its other two angles are
  // ill-defined) is skipped and counted (joint_rotation_gimbal_skipped).
  double gimbal_guard_deg = 10.0;
  // dense (the default): every cross-covariance (a velocity, position or heading error common to the whole body is
  // seen, and the contacts correct it); per_sensor: block-diagonal by sensor, ~3x faster, blind to those common
  // errors (docs/body_engine.md, "The common-mode errors").
  std::string covariance = "dense";  // dense | per_sensor
  // Dense covariance only. The magnetometer heading updates (one scalar per sensor and correction) as
  // eskf::UpdateScope::kLocal: full gain and state correction (the correlated sensors turn with them), covariance
  // downdated on their own sensor's rows and columns only (conservative), O(N) instead of O(N^2) each. The gravity
  // updates stay full: local, they cost 0.5 deg on the stairs clip (docs/performance.md).
  bool dense_local_updates = true;
  // rad: the SO(3) reset of the orientations a dense update does not measure only beyond this correction
  // (eskf::Filter::set_reset_min_angle; 0: always).
  double dense_reset_min_angle = 1e-3;
  // Dense covariance only: the links', joint rotations', gravity and contact updates of one correction downdate the
  // covariance once, by the rank-k product of their gains (eskf::Filter::begin_deferred): exact up to rounding.
  bool deferred_downdates = true;
  // Initial uncertainty (after calibration).
  double init_orientation_sigma = 0.03;  // rad
  double init_position_sigma = 0.02;     // m
  double init_velocity_sigma = 0.05;     // m/s
  double init_gyr_bias_sigma = 0.005;    // rad/s
  // Contacts.
  double contact_velocity_sigma = 0.1;   // m/s, zero velocity of a landmark in contact (a foot rolls over its heel)
  double contact_position_sigma = 0.03;  // m, horizontal pin at the touch-down point (the roll moves it by cm)
  double contact_height_sigma = 0.005;   // m, the contact surface height
  double contact_gate_probability = 0.0;  // chi^2 gate of the contact updates (0: none)
  // Inclination from gravity (the idea of the single-sensor engine: the accelerometer low-passed in a gyro-only
  // quasi-inertial frame, where external accelerations average out; engine/ahrs/ahrs.h).
  double gravity_lp_tau_s = 3.0;         // s, the low-pass time constant
  double gravity_sigma = 0.5;            // m/s^2, noise of the low-passed specific force (0: off)
  // Magnetometer.
  bool use_magnetometer = true;
  double heading_sigma = 0.05;            // rad, per sensor and correction
  double mag_norm_tolerance = 0.08;       // relative deviation of |m| from the reference: disturbed beyond
  double mag_dip_tolerance = 0.12;        // rad, deviation of the dip angle: disturbed beyond (it includes the
                                          // estimate's own tilt error, so not tighter than a few degrees)
  double heading_gate_probability = 0.999;  // chi^2 gate of the heading update
  double gravity_mps2 = 9.81;
  // A sensor without a sample (dropout) is propagated at rest (zero rate, no acceleration) with its uncertainty
  // growing at these rates, so that the joint links carry its segment and it pushes nothing.
  double dropout_orientation_rw = 0.5;  // rad/sqrt(s)
  double dropout_velocity_rw = 0.5;     // m/s/sqrt(s)
  // Saturation (clipping). An axis is clipped when it is at or beyond the range (when known, > 0), or, the range
  // unknown, when it repeats the previous sample's value exactly above clip_detect_min (a real signal never does:
  // noise alone moves it by a few LSB): "flat-topping". A clipped gyro sample lost an unknown part of the rotation
  // (30 rad/s beyond the range over 8 ms is 0.25 rad), so its sensor's orientation uncertainty grows by
  // saturation_orientation_sigma per clipped sample and the joints and the aiding take over; a clipped accelerometer
  // sample adds saturation_velocity_sigma to its velocity.
  double gyr_range = 0.0;                     // rad/s per axis; 0: unknown (flat-top detection)
  double acc_range = 0.0;                     // m/s^2 per axis; 0: unknown
  double gyr_clip_detect_min = 5.0;           // rad/s: flat-top detection only above this
  double acc_clip_detect_min = 30.0;          // m/s^2: flat-top detection only above this
  double saturation_orientation_sigma = 0.2;  // rad per clipped gyro sample
  double saturation_velocity_sigma = 0.3;     // m/s per clipped accelerometer sample
  // Re-acquisition of a sensor whose orientation is grossly wrong (lost rotation after clipping, a bad start): a
  // linearised filter does not rotate a sensor back by 90 deg, and the heading gate then refuses the magnetometer.
  // When the low-passed gravity direction disagrees with the estimate by more than reacquire_tilt_deg for
  // reacquire_s, the sensor is levelled (the smallest rotation in S that aligns the two) and its orientation,
  // velocity and position uncertainties are reset to reacquire_*_sigma, so that the joints and the magnetometer
  // pull it back in; when its undisturbed magnetometer heading is gated for reacquire_s, its heading is set from
  // the field the same way.
  double reacquire_tilt_deg = 20.0;  // deg (0: off)
  double reacquire_s = 0.5;          // s
  double reacquire_orientation_sigma = 0.2;  // rad
  double reacquire_velocity_sigma = 0.5;     // m/s
  double reacquire_position_sigma = 0.1;     // m
  // The body's common translation (body_acc_noise_density > 0). With the per-sensor covariance every joint link
  // halves the position variance of the two sensors it joins as if each brought independent information about the
  // other's absolute position: after a few links every sensor claims centimetres about where the body is, which no
  // link can know (links see differences only). Walking, the contacts keep the real error at that level; sliding,
  // flying or skiing without contacts the real error grows to metres while the covariance stays at centimetres,
  // and a GNSS fix is then gated as an outlier. This state carries what the links cannot see: a translation error
  // dp_c and velocity error dv_c shared by every sensor (true p_s = p_s_hat + dp_s + dp_c), a covariance group of
  // its own, driven by a white acceleration error of this density (the whole body's: tilt error times g plus the
  // accelerometers' bias and noise averaged over the sensors; 0.1 m/s^2/sqrt(Hz) grows 0.3 m/s in 10 s).
  // Absolute measurements (contacts, GNSS, barometer, ...) see dp_c and dv_c, the links do not, so the body moves
  // as a whole when a fix arrives. The nominal common offset is folded into every sensor after each step.
  double body_acc_noise_density = 0.0;    // m/s^2/sqrt(Hz); 0: off (the state is not added)
  double init_body_position_sigma = 0.02;  // m, initial dp_c uncertainty
  double init_body_velocity_sigma = 0.05;  // m/s, initial dv_c uncertainty
  // The body's common heading (body_heading_rw > 0). The links see relative headings only, so each sensor's heading
  // variance shrinks through them as if they knew the body's yaw: on a straight at constant velocity nothing
  // observes it, the sensors claim 1-2 deg while the body turns away, and position fixes are gated. This state is a
  // rotation dtheta_c of the whole body about the vertical through the pivot c (the mean of the sensor positions,
  // kept fixed between two injections): true q_GS = Exp(dtheta_c) q_GS_hat, true p_s = c + Exp(dtheta_c)
  // (p_s_hat - c) (then + dp_c), true v_s = Exp(dtheta_c) v_s_hat. It is a 3-wide block (the aiding framework's
  // Jacobians are 3-wide) whose x and y components are held at zero variance: only the yaw is a state. Its yaw is
  // a random walk of density body_heading_rw (the sensors' common gyro bias instability seen as heading), seen by
  // absolute measurements (aiding positions, velocities and orientations through the lever arms, contacts, the
  // magnetometer heading) and not by the links. First order, a measurement h of sensor s's blocks gets
  //   J_theta_c = J_q R_GS^T - J_p [p_s - c]x - J_v [v_s]x,
  // (a rotation dpsi e_z about c moves a point p by dpsi e_z x (p - c), a velocity by dpsi e_z x v, and rotates each
  // orientation on the left). After every update its nominal is injected into every sensor and reset to zero.
  double body_heading_rw = 0.0;            // rad/sqrt(s); 0: off (the state is not added)
  double init_body_heading_sigma = 0.02;   // rad, initial yaw uncertainty of the whole body
  // Re-acquisition after a long gated stretch of absolute aiding (aiding_reacquire_s > 0; the tracker reports every
  // applied aiding sample's outcome, note_absolute_aiding): when every sample of an instance with gated channels
  // has been gated for aiding_reacquire_s (at least aiding_reacquire_min_gated of them, so that one outlier is no
  // stretch), the body's estimate is lost, not the fixes: the common translation's and heading's covariances are
  // widened by these sigmas so that the next fixes pass the gate and pull the whole body back. Counted
  // (aiding_reacquisitions) and warned. Needs the common states (body_acc_noise_density, body_heading_rw > 0).
  double aiding_reacquire_s = 0.0;                    // s (0: off)
  int aiding_reacquire_min_gated = 3;                 // samples
  double aiding_reacquire_position_sigma = 1.0;       // m
  double aiding_reacquire_velocity_sigma = 0.5;       // m/s
  double aiding_reacquire_heading_sigma = 0.2;        // rad
  // Common velocity consistency (a guard, off with body_velocity_reset_mps = 0). With the per-sensor covariance the
  // joint links make every sensor over-confident about the body's absolute velocity (a velocity sigma of 0.02 m/s
  // while the whole body carries a common error of 0.5 m/s: measured on a looped walk, standing with both feet
  // planted and the estimate moving): a contact's zero velocity then moves its own sensor by a few per cent per
  // update and the links pull it back. A common velocity error shows as the SAME velocity at every contact in
  // effect: the mean estimated contact-landmark velocity, low-passed over body_velocity_reset_s, beyond
  // body_velocity_reset_mps (two contact_velocity_sigma: a planted foot rolling over heel and toe moves its
  // landmarks by a few cm/s; contacts that disagree by more are no evidence of a common error) is removed from
  // every sensor at once. Counted (body_velocity_resets). Off with aiding (set_absolute_aiding) and with the
  // common translation state, which observe or model that error.
  double body_velocity_reset_mps = 0.0;  // m/s (0: off, the default: see docs/body_engine.md); 0.1-0.2 to use
  double body_velocity_reset_s = 0.25;   // s, low-pass time constant of the contacts' mean velocity
  bool body_velocity_reset_inflate = false;  // raise every velocity uncertainty to the removed magnitude (better on
                                             // loops; it drops the orientation-velocity cross-covariance)
  // Runaway guard (off with max_sensor_speed_mps = 0): no body part moves faster than max_sensor_speed_mps (a
  // sprinter's foot in swing: about 20 m/s) nor lies farther than max_sensor_spread_m from the median of the
  // sensors (a body is at most about 2.5 m across, arms raised): a sensor beyond either has diverged (an
  // unobserved flight, a lost orientation integrating gravity) and is restarted like a non-finite one, from its
  // neighbours (the median position and velocity); when the median speed itself is beyond the bound, every
  // sensor's velocity is reset to zero with the re-acquisition uncertainty. Counted (divergence_resets) and
  // reported as a warning by the processor.
  double max_sensor_speed_mps = 30.0;  // m/s (0: off)
  double max_sensor_spread_m = 3.0;    // m
  // Non-finite recovery: a sensor whose state turns non-finite (NaN/inf from a numerical failure or bad input) is
  // detected after every step, reported (counters, warning), and restarted from its neighbours: levelled from its
  // gravity low-pass, at the mean position and velocity of the finite sensors with the reacquire_* uncertainties.
};
const config::Schema<BodyFilterParams>& body_filter_schema();
std::string validate(const BodyFilterParams& p);

// One sensor's sample in a frame.
struct FrameSample {
  bool valid = false;  // false: the sensor delivered nothing for this frame (dropout): it is propagated blind
  Eigen::Vector3d w_S = Eigen::Vector3d::Zero();  // rad/s
  Eigen::Vector3d f_S = Eigen::Vector3d::Zero();  // m/s^2
  Eigen::Vector3d m_S = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());  // any unit; NaN: none
};

// A contact the caller (the contact detector) asserts for this frame.
struct ContactConstraint {
  model::LandmarkIndex landmark;
  bool pin_position = true;  // false: the height only
  Eigen::Vector3d p_G = Eigen::Vector3d::Zero();  // the touch-down point (pin) or any point at the surface height
  // Sliding (skating on ice, a ski or a sledge on flat snow): the site stays on the surface, so its height and its
  // vertical velocity are constrained, its horizontal velocity is free. pin_position is then ignored.
  bool sliding = false;
};

// The magnetic reference from the calibration: the field in G, normalised, and its magnitude in the sensors' unit.
struct MagReference {
  Eigen::Vector3d m_G = Eigen::Vector3d::UnitX();  // unit vector (north and down components)
  double magnitude = 1.0;                          // the sensors' unit
};

// The body's common translation blocks (BodyFilterParams::body_acc_noise_density).
struct CommonBlocks {
  eskf::BlockRef<eskf::Rn<3>> p, v;
};

// The body's common heading (BodyFilterParams::body_heading_rw): the rotation vector dtheta_c (rad, G) of the whole
// body about `pivot_G` (m, G). Only its z component has variance.
struct CommonHeading {
  eskf::BlockRef<eskf::Rn<3>> theta;
  Eigen::Vector3d pivot_G = Eigen::Vector3d::Zero();
};

// The Jacobian of a small rotation dtheta (G, about pivot c) of the whole body on a measurement of one sensor whose
// Jacobian blocks on that sensor's q (right error), p and v are J_q, J_p, J_v (M x 3; absent: zero), the sensor's
// nominal R_GS, p_s, v_s: J_theta = J_q R_GS^T - J_p [p_s - c]x - J_v [v_s]x.
template <int M>
Eigen::Matrix<double, M, 3> heading_jacobian(const Eigen::Matrix<double, M, 3>& J_q, const Eigen::Matrix<double, M, 3>& J_p,
                                             const Eigen::Matrix<double, M, 3>& J_v, const Eigen::Matrix3d& R_GS,
                                             const Eigen::Vector3d& p_s, const Eigen::Vector3d& v_s,
                                             const Eigen::Vector3d& pivot_G) {
  const auto skew = [](const Eigen::Vector3d& a) {
    Eigen::Matrix3d S;
    S << 0.0, -a.z(), a.y(), a.z(), 0.0, -a.x(), -a.y(), a.x(), 0.0;
    return S;
  };
  return J_q * R_GS.transpose() - J_p * skew(p_s - pivot_G) - J_v * skew(v_s);
}

struct SensorEstimate {
  Eigen::Quaterniond q_GS = Eigen::Quaterniond::Identity();
  Eigen::Vector3d p_G = Eigen::Vector3d::Zero();
  Eigen::Vector3d v_G = Eigen::Vector3d::Zero();
  Eigen::Vector3d w_S = Eigen::Vector3d::Zero();  // rad/s, bias-corrected rate of this frame
  Eigen::Vector3d a_G = Eigen::Vector3d::Zero();  // m/s^2, kinematic acceleration of the sensor point (R f + g)
  Eigen::Vector3d gyr_bias = Eigen::Vector3d::Zero();
  bool valid = true;           // this frame's sample was present
  bool mag_disturbed = false;  // the last magnetometer sample was judged disturbed
  std::uint64_t dropped = 0;   // frames without a sample so far
  std::uint64_t clipped = 0;   // samples with a clipped (saturated) gyro or accelerometer axis so far
};

struct BodyFilterCounters {
  std::uint64_t frames = 0, corrections = 0;
  std::uint64_t link_updates = 0, link_rejected = 0;
  std::uint64_t link_velocity_updates = 0, link_velocity_rejected = 0;
  std::uint64_t contact_updates = 0, contact_rejected = 0;
  std::uint64_t heading_updates = 0, heading_gated = 0, heading_disturbed = 0;
  std::uint64_t gravity_updates = 0, gravity_rejected = 0;
  std::uint64_t dropped_samples = 0;
  std::uint64_t gyr_clipped = 0, acc_clipped = 0;  // samples with a clipped axis (saturation)
  std::uint64_t tilt_reacquisitions = 0, heading_reacquisitions = 0;
  std::uint64_t non_finite_recoveries = 0;  // sensors restarted after their state turned non-finite
  std::uint64_t non_finite_resets = 0;      // whole-filter restarts (no finite sensor left)
  std::uint64_t body_velocity_resets = 0;   // common velocity errors removed from the contacts (consistency guard)
  std::uint64_t divergence_resets = 0;      // sensors restarted by the runaway guard (speed or spread)
  std::uint64_t aiding_reacquisitions = 0;  // common translation / heading widened after long gated aiding
  std::uint64_t body_speed_resets = 0;      // whole-body velocity resets (the median speed beyond the bound)
  // Rotational joint constraints (BodyFilterParams::joint_rotation): soft-hinge priors applied and gated; active
  // range-of-motion corrections (an angle beyond its widened range) applied and gated; joints skipped near gimbal lock.
  std::uint64_t hinge_updates = 0, hinge_rejected = 0;
  std::uint64_t rom_corrections = 0, rom_rejected = 0;
  std::uint64_t joint_rotation_gimbal_skipped = 0;
};

class BodyFilter {
 public:
  // `layout` must outlive the filter. rate_hz: the frame rate. std::invalid_argument for invalid parameters.
  BodyFilter(const BodyLayout& layout, const BodyFilterParams& params, double rate_hz);

  // The state at the first frame: every sensor's orientation and position (e.g. the calibration pose), at rest.
  // gyr_bias: the calibration's estimates (empty: zero).
  void initialise(std::span<const Eigen::Quaterniond> q_GS, std::span<const Eigen::Vector3d> p_G,
                  const std::optional<MagReference>& mag = std::nullopt,
                  std::span<const Eigen::Vector3d> gyr_bias = {}, std::span<const Eigen::Vector3d> v_G = {});
  bool initialised() const { return initialised_; }

  // One frame: one sample per sensor (suit order) and the contacts asserted for it. Prediction always; the
  // corrections every correction interval (contacts are kept until then: the latest set is applied).
  void step(std::span<const FrameSample> samples, std::span<const ContactConstraint> contacts);

  int sensor_count() const { return layout_->sensor_count(); }
  const SensorEstimate& sensor(int i) const { return estimates_.at(static_cast<std::size_t>(i)); }
  const std::vector<SensorEstimate>& sensors() const { return estimates_; }
  const BodyLayout& layout() const { return *layout_; }
  const BodyFilterParams& params() const { return params_; }
  const BodyFilterCounters& counters() const { return counters_; }
  const eskf::Filter& filter() const { return filter_; }
  // For a host of aiding modules (body_aiding_host.h): the state they update and add blocks to, sensor i's blocks,
  // and the per-sensor estimates re-read from the state after such an outside update.
  eskf::Filter& mutable_filter() { return filter_; }
  const SensorBlocks& blocks(int i) const { return blocks_.at(static_cast<std::size_t>(i)); }
  // The body's common translation blocks, when enabled (body_acc_noise_density > 0). A sensor's position is then
  // p_s + p_c, its velocity v_s + v_c, until the next step or refresh() folds p_c, v_c into every sensor.
  const std::optional<CommonBlocks>& common_blocks() const { return common_; }
  // The body's common heading, when enabled (body_heading_rw > 0): a sensor's state is rotated by its nominal about
  // the pivot until the next step or refresh() injects it into every sensor.
  const std::optional<CommonHeading>& common_heading() const { return heading_; }
  // Adds the common heading's Jacobian (heading_jacobian) to measurement m on sensor blocks b (its q, p, v
  // columns); a no-op when the state is off.
  template <int M>
  void add_common_heading(eskf::Measurement<M>& m, const SensorBlocks& b) const;
  // Inflates the common translation's and heading's covariance by these standard deviations (the re-acquisition
  // after a long gated stretch of absolute fixes); counted (aiding_reacquisitions). Blocks that are off are skipped.
  void widen_common(double position_sigma_m, double velocity_sigma_mps, double heading_sigma_rad);
  // One applied sample of aiding instance `instance` at t_s (s, validity), with the number of its updates accepted
  // and gated (BodyFilterParams::aiding_reacquire_s). true: this sample completed a gated stretch and the common
  // states were widened (widen_common with the aiding_reacquire_* sigmas).
  bool note_absolute_aiding(int instance, double t_s, int accepted, int gated);

  // An absolute reference (aiding: GNSS, UWB, markers) observes the body's common velocity error: the contacts'
  // common velocity guard (BodyFilterParams::body_velocity_reset_mps) is then off, so that a reset at the contacts
  // does not fight the fixes. It is off as well with the common translation state, which models that error.
  void set_absolute_aiding(bool aided) { absolute_aiding_ = aided; }
  void refresh() { refresh_estimates(); }
  // The common heading's pivot moved with a shift of the whole body's nominal positions (an anchor to the first
  // fixes): a change of the nominal values, not travel, so the covariance is not transformed (update_pivot would
  // read the jump as travel and put sigma_theta |d| of false common translation, correlated with the heading).
  void shift_pivot(const Eigen::Vector3d& d_G) {
    if (heading_) heading_->pivot_G += d_G;
  }
  double frame_dt() const { return dt_; }
  // Sensor i's marginal variances (mean of the diagonal of its 3 x 3 block): orientation (rad^2), position (m^2),
  // velocity (m^2/s^2), the common translation's variance included. What a forward-backward smoother weighs the
  // two passes by.
  Eigen::Vector3d sensor_variances(int i) const {
    const SensorBlocks& b = blocks_.at(static_cast<std::size_t>(i));
    const Eigen::MatrixXd& P = filter_.state().covariance();
    const auto mean_diag = [&](int at) { return (P(at, at) + P(at + 1, at + 1) + P(at + 2, at + 2)) / 3.0; };
    Eigen::Vector3d v(mean_diag(b.q.err_offset), mean_diag(b.p.err_offset), mean_diag(b.v.err_offset));
    if (common_) v += Eigen::Vector3d(0.0, mean_diag(common_->p.err_offset), mean_diag(common_->v.err_offset));
    return v;
  }

 private:
  struct Accumulator {
    Eigen::Matrix<double, 12, 12> Phi = Eigen::Matrix<double, 12, 12>::Identity();
    Eigen::Matrix<double, 12, 12> Q = Eigen::Matrix<double, 12, 12>::Zero();
  };
  void propagate(int i, const FrameSample& prev, const FrameSample& sample, bool dropout, bool gyr_clipped,
                 bool acc_clipped);
  bool clipped(const Eigen::Vector3d& x, const Eigen::Vector3d& previous, double range, double detect_min) const;
  void correct(std::span<const ContactConstraint> contacts);
  eskf::UpdateScope local_scope() const {
    return params_.dense_local_updates ? eskf::UpdateScope::kLocal : eskf::UpdateScope::kFull;
  }
  void correct_joint_rotations();
  void refresh_estimates();

  const BodyLayout* layout_;
  BodyFilterParams params_;
  double dt_;
  int frames_per_correction_;
  std::vector<SensorBlocks> blocks_;  // before filter_: make_state fills it while filter_ is constructed
  std::optional<CommonBlocks> common_;  // likewise
  std::optional<CommonHeading> heading_;  // likewise
  eskf::Filter filter_;
  std::vector<Accumulator> acc_;
  std::vector<SensorEstimate> estimates_;
  std::vector<FrameSample> last_;      // the last valid sample per sensor (a dropout repeats it)
  std::vector<FrameSample> previous_;  // the sample used at the previous frame
  struct GravityLowPass {
    Eigen::Quaterniond q_IS = Eigen::Quaterniond::Identity();  // gyro-only orientation in a quasi-inertial frame I
    Eigen::Vector3d f_lp_I = Eigen::Vector3d::Zero();          // low-passed specific force in I
    Eigen::Vector3d v_lp_G = Eigen::Vector3d::Zero();          // the estimated velocity through the same low-pass
    bool started = false, v_started = false;
  };
  std::vector<GravityLowPass> gravity_;
  std::vector<Eigen::Vector3d> gyro_;  // scratch: the latest rates
  struct Suspicion {
    double tilt_s = 0.0;     // s the gravity direction has disagreed beyond reacquire_tilt_deg
    double heading_s = 0.0;  // s the undisturbed heading has been gated
  };
  std::vector<Suspicion> suspicion_;
  void reset_sensor_uncertainty(int i);
  void fold_common();
  void update_pivot();
  void recover_non_finite();
  void guard_divergence();
  void restart_sensor(int i, const Eigen::Vector3d& p0, const Eigen::Vector3d& v0);
  Eigen::Vector3d contact_v_lp_ = Eigen::Vector3d::Zero();  // low-passed mean contact-landmark velocity, m/s
  double contact_lp_s_ = 0.0;                               // s of contacts in effect behind contact_v_lp_
  bool absolute_aiding_ = false;
  struct GatedStretch {
    double since_s = 0.0;  // validity time of the first gated sample of the stretch
    int gated = 0;         // samples gated in it (0: no stretch)
  };
  std::vector<GatedStretch> gated_stretch_;  // per aiding instance
  std::vector<Eigen::Vector3d> contact_v_scratch_;          // per contact in effect: the landmark velocity
  std::optional<MagReference> mag_;
  eskf::ChannelId ch_link_, ch_link_v_, ch_contact_v_, ch_contact_p_, ch_contact_h_, ch_heading_, ch_gravity_;
  eskf::ChannelId ch_contact_vz_;
  eskf::ChannelId ch_hinge_, ch_rom_;
  // The joints with a rotational constraint (model DOFs with sigma_deg or rom, relative rotation observable).
  struct RotationJoint {
    model::JointIndex joint;
    std::array<bool, 3> prior{}, rom{};  // by axis (0 = X, 1 = Y, 2 = Z)
  };
  std::vector<RotationJoint> rotation_joints_;
  std::vector<Eigen::Quaterniond> q_scratch_;  // the sensors' orientations for a joint rotation
  std::vector<std::pair<int, Eigen::Vector3d>> lever_cache_;  // per landmark: sensor and l_S (sensor -1: none)
  // Per landmark whose contact point is not the landmark itself (the toe tip's is the ball of the foot,
  // landmark_lever_arm): the landmark from its contact point, in the sensor's axes and, vertically, in the reference
  // pose (the toe flat on the floor: the tip is ball_height below the ball). The detector pins the landmark's
  // touch-down point at the surface height; the filter pins the contact point where it was at touch-down, the
  // horizontal offset taken once per contact (pin_offset_G) so that the foot rolling over the ball does not move it.
  struct ContactOffset {
    Eigen::Vector3d d_S = Eigen::Vector3d::Zero();
    double dz_ref = 0.0;
    bool any = false;
    bool active = false;  // a contact of this landmark was applied at the last correction
    bool seen = false;    // ... at this one
    Eigen::Vector3d pin_G = Eigen::Vector3d::Zero();  // the detector's pin it belongs to
    Eigen::Vector3d pin_offset_G = Eigen::Vector3d::Zero();
  };
  std::vector<ContactOffset> contact_offset_;
  // The point the filter pins for contact c, from the detector's touch-down point of its landmark.
  Eigen::Vector3d contact_target(const ContactConstraint& c, const SensorBlocks& b);
  eskf::Transition transition_;
  BodyFilterCounters counters_;
  Eigen::Vector3d g_G_;
  int frame_in_interval_ = 0;
  int links_every_ = 1, gravity_every_ = 1;  // corrections per link / gravity update (link_rate_hz, gravity_rate_hz)
  bool initialised_ = false;
  bool first_frame_ = true;
};

template <int M>
void BodyFilter::add_common_heading(eskf::Measurement<M>& m, const SensorBlocks& b) const {
  if (!heading_) return;
  using J3 = Eigen::Matrix<double, M, 3>;
  J3 Jq = J3::Zero(), Jp = J3::Zero(), Jv = J3::Zero();
  bool any = false;
  for (int k = 0; k < m.block_count(); ++k) {
    const auto& c = m.column(k);
    if (c.dim != 3) continue;
    J3* target = c.err_offset == b.q.err_offset   ? &Jq
                 : c.err_offset == b.p.err_offset ? &Jp
                 : c.err_offset == b.v.err_offset ? &Jv
                                                  : nullptr;
    if (target == nullptr) continue;
    *target += m.H().middleCols(c.col, 3);
    any = true;
  }
  if (!any) return;
  const eskf::State& s = filter_.state();
  m.add_jacobian(heading_->theta, heading_jacobian<M>(Jq, Jp, Jv, s.quat(b.q).toRotationMatrix(), s.vec(b.p),
                                                      s.vec(b.v), heading_->pivot_G));
}

}  // namespace kt::body
