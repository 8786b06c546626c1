#include "engine/body/body_filter.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>

#include "engine/ahrs/ahrs_measurements.h"
#include "engine/body/joint_rotation.h"
#include "engine/math/so3.h"

namespace kt::body {

using Eigen::Matrix3d;
using Eigen::Quaterniond;
using Eigen::Vector3d;
using Mat12 = Eigen::Matrix<double, 12, 12>;

const config::Schema<BodyFilterParams>& body_filter_schema() {
  using P = BodyFilterParams;
  static const auto s =
      config::Schema<P>("full-body fusion filter")
          .add("gyr_noise_density", &P::gyr_noise_density, "rad/s/sqrt(Hz)", "gyroscope white noise", {0.0, 1.0})
          .add("acc_noise_density", &P::acc_noise_density, "m/s^2/sqrt(Hz)",
               "accelerometer white noise, soft tissue and model error", {0.0, 10.0})
          .add("gyr_bias_random_walk", &P::gyr_bias_random_walk, "rad/s/sqrt(s)", "gyroscope bias random walk",
               {0.0, 1.0})
          .add("correction_rate_hz", &P::correction_rate_hz, "Hz", "joint, contact and heading corrections",
               {1.0, 2000.0})
          .add("link_rate_hz", &P::link_rate_hz, "Hz",
               "joint links, round-robin at this rate with the same information per second (0: correction rate)",
               {0.0, 2000.0})
          .add("gravity_rate_hz", &P::gravity_rate_hz, "Hz",
               "gravity updates, round-robin at this rate with the same information per second (0: correction rate)",
               {0.0, 2000.0})
          .add("laxity_scale", &P::laxity_scale, "1", "multiplies every joint's position_sigma", {0.01, 100.0})
          .add("sensor_position_sigma", &P::sensor_position_sigma, "m",
               "per link end: soft tissue, lever-arm error and position drift of a sensor (added to every link)",
               {0.0, 1.0})
          .add("chain_sigma_per_m", &P::chain_sigma_per_m, "m/m",
               "added link laxity per metre of unsensored chain (non-uniform bending of spine and neck)", {0.0, 10.0})
          .add("link_velocity_sigma", &P::link_velocity_sigma, "m/s", "velocity link noise (0: off)", {0.0, 100.0})
          .add("chain_velocity_sigma_per_m", &P::chain_velocity_sigma_per_m, "m/s/m",
               "added velocity link noise per metre of unsensored chain", {0.0, 100.0})
          .add("joint_rotation", &P::joint_rotation,
               "rotational joint constraints: the model's soft hinges (sigma_deg) and ranges of motion (rom)")
          .add("hinge_sigma_scale", &P::hinge_sigma_scale, "1", "multiplies every DOF's sigma_deg", {0.01, 100.0})
          .add("rom_margin_deg", &P::rom_margin_deg, "deg",
               "the range-of-motion limit acts this far beyond the model's range_deg", {0.0, 90.0})
          .add("rom_sigma_deg", &P::rom_sigma_deg, "deg", "noise of the range-of-motion pseudo-measurement",
               {0.01, 90.0})
          .add("hinge_gate_probability", &P::hinge_gate_probability, "1",
               "chi^2 gate of the soft-hinge prior (0: no gate)", {0.0, 0.999999})
          .add("rom_gate_probability", &P::rom_gate_probability, "1",
               "chi^2 gate of the range-of-motion limit (0: no gate)", {0.0, 0.999999})
          .add("gimbal_guard_deg", &P::gimbal_guard_deg, "deg",
               "skip a joint whose middle Euler angle is within this of +-90 deg", {0.1, 45.0})
          .add("covariance", &P::covariance,
               "dense: every cross-covariance (sees errors common to the body); per_sensor: block-diagonal (fast)",
               {"dense", "per_sensor"})
          .add("dense_local_updates", &P::dense_local_updates,
               "dense: the magnetometer heading updates downdate their own sensor's rows and columns only")
          .add("dense_reset_min_angle", &P::dense_reset_min_angle, "rad",
               "dense: SO(3) reset of the unmeasured orientations only beyond this correction (0: always)",
               {0.0, 0.1})
          .add("deferred_downdates", &P::deferred_downdates,
               "dense: one rank-k covariance downdate per correction for the links, rotations, gravity and contacts")
          .add("init_orientation_sigma", &P::init_orientation_sigma, "rad", "initial orientation uncertainty",
               {1e-6, 3.2})
          .add("init_position_sigma", &P::init_position_sigma, "m", "initial position uncertainty", {1e-6, 100.0})
          .add("init_velocity_sigma", &P::init_velocity_sigma, "m/s", "initial velocity uncertainty", {1e-6, 100.0})
          .add("init_gyr_bias_sigma", &P::init_gyr_bias_sigma, "rad/s", "initial gyroscope bias uncertainty",
               {1e-9, 1.0})
          .add("contact_velocity_sigma", &P::contact_velocity_sigma, "m/s", "zero velocity of a contact landmark",
               {1e-4, 10.0})
          .add("contact_position_sigma", &P::contact_position_sigma, "m", "horizontal pin at the touch-down point",
               {1e-4, 10.0})
          .add("contact_gate_probability", &P::contact_gate_probability, "1",
               "chi^2 gate of the contact updates (0: no gate)", {0.0, 0.999999})
          .add("contact_height_sigma", &P::contact_height_sigma, "m", "height of the contact surface", {1e-4, 10.0})
          .add("gravity_lp_tau_s", &P::gravity_lp_tau_s, "s", "low-pass of the accelerometer for inclination",
               {0.01, 100.0})
          .add("gravity_sigma", &P::gravity_sigma, "m/s^2", "noise of the low-passed specific force (0: off)",
               {0.0, 100.0})
          .add("use_magnetometer", &P::use_magnetometer, "heading from the magnetometers")
          .add("heading_sigma", &P::heading_sigma, "rad", "heading noise per sensor and correction", {1e-4, 3.2})
          .add("mag_norm_tolerance", &P::mag_norm_tolerance, "1",
               "relative field magnitude deviation beyond which a sample is disturbed", {0.0, 10.0})
          .add("mag_dip_tolerance", &P::mag_dip_tolerance, "rad", "dip deviation beyond which a sample is disturbed",
               {0.0, 3.2})
          .add("heading_gate_probability", &P::heading_gate_probability, "1", "chi^2 gate of the heading update",
               {0.0, 0.999999})
          .add("gravity_mps2", &P::gravity_mps2, "m/s^2", "gravity magnitude", {9.7, 9.9})
          .add("dropout_orientation_rw", &P::dropout_orientation_rw, "rad/sqrt(s)",
               "orientation uncertainty growth of a sensor without samples", {0.0, 100.0})
          .add("dropout_velocity_rw", &P::dropout_velocity_rw, "m/s/sqrt(s)",
               "velocity uncertainty growth of a sensor without samples", {0.0, 100.0})
          .add("gyr_range", &P::gyr_range, "rad/s", "gyroscope range per axis (0: unknown, detect flat-topping)",
               {0.0, 1000.0})
          .add("acc_range", &P::acc_range, "m/s^2", "accelerometer range per axis (0: unknown, detect flat-topping)",
               {0.0, 10000.0})
          .add("gyr_clip_detect_min", &P::gyr_clip_detect_min, "rad/s",
               "flat-top detection of a clipped gyro axis only above this", {0.0, 1000.0})
          .add("acc_clip_detect_min", &P::acc_clip_detect_min, "m/s^2",
               "flat-top detection of a clipped accelerometer axis only above this", {0.0, 10000.0})
          .add("saturation_orientation_sigma", &P::saturation_orientation_sigma, "rad",
               "orientation uncertainty added per clipped gyro sample", {0.0, 3.2})
          .add("saturation_velocity_sigma", &P::saturation_velocity_sigma, "m/s",
               "velocity uncertainty added per clipped accelerometer sample", {0.0, 100.0})
          .add("reacquire_tilt_deg", &P::reacquire_tilt_deg, "deg",
               "gravity direction disagreement that, sustained, re-levels a sensor (0: off)", {0.0, 180.0})
          .add("reacquire_s", &P::reacquire_s, "s", "how long a disagreement must last before re-acquisition",
               {0.0, 100.0})
          .add("reacquire_orientation_sigma", &P::reacquire_orientation_sigma, "rad",
               "orientation uncertainty after a re-acquisition", {1e-4, 3.2})
          .add("reacquire_velocity_sigma", &P::reacquire_velocity_sigma, "m/s",
               "velocity uncertainty after a re-acquisition", {1e-4, 100.0})
          .add("reacquire_position_sigma", &P::reacquire_position_sigma, "m",
               "position uncertainty after a re-acquisition", {1e-4, 100.0})
          .add("body_acc_noise_density", &P::body_acc_noise_density, "m/s^2/sqrt(Hz)",
               "common translation state of the whole body: its acceleration error density (0: off)", {0.0, 100.0})
          .add("init_body_position_sigma", &P::init_body_position_sigma, "m",
               "initial uncertainty of the common translation", {1e-6, 1000.0})
          .add("init_body_velocity_sigma", &P::init_body_velocity_sigma, "m/s",
               "initial uncertainty of the common velocity", {1e-6, 100.0})
          .add("body_heading_rw", &P::body_heading_rw, "rad/sqrt(s)",
               "common heading state of the whole body: its yaw random walk (0: off)", {0.0, 1.0})
          .add("init_body_heading_sigma", &P::init_body_heading_sigma, "rad",
               "initial yaw uncertainty of the whole body", {1e-6, 3.2})
          .add("aiding_reacquire_s", &P::aiding_reacquire_s, "s",
               "every sample of an aiding instance gated this long widens the common translation and heading (0: off)",
               {0.0, 1000.0})
          .add("aiding_reacquire_min_gated", &P::aiding_reacquire_min_gated, "1",
               "gated samples needed for a stretch", {1, 100000})
          .add("aiding_reacquire_position_sigma", &P::aiding_reacquire_position_sigma, "m",
               "common translation widening on re-acquisition", {0.0, 1000.0})
          .add("aiding_reacquire_velocity_sigma", &P::aiding_reacquire_velocity_sigma, "m/s",
               "common velocity widening on re-acquisition", {0.0, 100.0})
          .add("aiding_reacquire_heading_sigma", &P::aiding_reacquire_heading_sigma, "rad",
               "common heading widening on re-acquisition", {0.0, 3.2})
          .add("body_velocity_reset_mps", &P::body_velocity_reset_mps, "m/s",
               "mean velocity of the contacts in effect beyond which it is removed from the whole body (0: off)",
               {0.0, 100.0})
          .add("body_velocity_reset_s", &P::body_velocity_reset_s, "s",
               "low-pass time constant of the contacts' mean velocity", {0.01, 100.0})
          .add("body_velocity_reset_inflate", &P::body_velocity_reset_inflate,
               "raise every sensor's velocity uncertainty to the removed common velocity")
          .add("max_sensor_speed_mps", &P::max_sensor_speed_mps, "m/s",
               "a sensor faster than this has diverged and is restarted (0: runaway guard off)", {0.0, 1000.0})
          .add("max_sensor_spread_m", &P::max_sensor_spread_m, "m",
               "a sensor farther than this from the sensors' median has diverged and is restarted", {0.1, 1000.0});
  return s;
}

std::string validate(const BodyFilterParams& p) {
  std::string problem = body_filter_schema().validate(p);
  if (problem.empty() && p.body_heading_rw > 0.0 && !(p.body_acc_noise_density > 0.0)) {
    problem = "body_heading_rw: the common heading needs the common translation (body_acc_noise_density > 0), which "
              "carries its position effect as the pivot follows the body";
  }
  return problem;
}

namespace {

eskf::State make_state(int sensors, const BodyFilterParams& p, std::vector<SensorBlocks>& blocks,
                       std::optional<CommonBlocks>& common, std::optional<CommonHeading>& heading) {
  eskf::State s;
  blocks.clear();
  common.reset();
  heading.reset();
  for (int i = 0; i < sensors; ++i) {
    SensorBlocks b;
    const std::string n = std::to_string(i);
    b.q = s.add_so3("q_GS" + n, Quaterniond::Identity(), p.init_orientation_sigma);
    b.p = s.add_vector<3>("p" + n, Vector3d::Zero(), p.init_position_sigma);
    b.v = s.add_vector<3>("v" + n, Vector3d::Zero(), p.init_velocity_sigma);
    b.bg = s.add_vector<3>("b_g" + n, Vector3d::Zero(), p.init_gyr_bias_sigma);
    blocks.push_back(b);
  }
  if (p.body_acc_noise_density > 0.0) {
    CommonBlocks c;
    c.p = s.add_vector<3>("p_body", Vector3d::Zero(), std::max(1e-6, p.init_body_position_sigma));
    c.v = s.add_vector<3>("v_body", Vector3d::Zero(), std::max(1e-6, p.init_body_velocity_sigma));
    common = c;
  }
  if (p.body_heading_rw > 0.0) {  // right after the translation: one covariance group with it
    CommonHeading h;
    h.theta = s.add_vector<3>("theta_body", Vector3d::Zero(), 1.0);
    Matrix3d var = Matrix3d::Zero();
    var(2, 2) = p.init_body_heading_sigma * p.init_body_heading_sigma;
    s.reset_block_covariance(h.theta, var);
    heading = h;
  }
  return s;
}

// Adds the common translation's Jacobian to an absolute measurement of sensor b's point: the one on b's position
// (velocity) block, since true p = p_s + dp_s + dp_c.
template <int M>
eskf::Measurement<M> add_common(eskf::Measurement<M> m, const std::optional<CommonBlocks>& common,
                                const SensorBlocks& b, bool velocity) {
  if (!common) return m;
  Eigen::Matrix<double, M, 3> Jc = Eigen::Matrix<double, M, 3>::Zero();
  const int at = velocity ? b.v.err_offset : b.p.err_offset;
  for (int k = 0; k < m.block_count(); ++k) {
    if (m.column(k).err_offset == at) Jc = m.H().middleCols(m.column(k).col, 3);
  }
  m.add_jacobian(velocity ? common->v : common->p, Jc);
  return m;
}

bool finite_estimate(const eskf::State& s, const SensorBlocks& b) {
  const Eigen::MatrixXd& P = s.covariance();
  for (int k = 0; k < 12; ++k) {
    const double d = P(b.q.err_offset + k, b.q.err_offset + k);
    if (!std::isfinite(d)) return false;
  }
  return s.quat(b.q).coeffs().allFinite() && s.vec(b.p).allFinite() && s.vec(b.v).allFinite() &&
         s.vec(b.bg).allFinite();
}

double dip_of(const Vector3d& m_G) { return std::atan2(-m_G.z(), m_G.head<2>().norm()); }

}  // namespace

BodyFilter::BodyFilter(const BodyLayout& layout, const BodyFilterParams& params, double rate_hz)
    : layout_(&layout),
      params_(params),
      dt_(1.0 / rate_hz),
      frames_per_correction_(1),
      filter_(make_state(layout.sensor_count(), params, blocks_, common_, heading_)),
      g_G_(0.0, 0.0, -params.gravity_mps2) {
  if (const std::string problem = validate(params_); !problem.empty()) {
    throw std::invalid_argument("BodyFilter: body." + problem);
  }
  if (!(rate_hz > 0.0) || !std::isfinite(rate_hz)) {
    throw std::invalid_argument(fmt::format("BodyFilter: frame rate {} Hz must be positive", rate_hz));
  }
  frames_per_correction_ = std::max(1, static_cast<int>(std::lround(rate_hz / params_.correction_rate_hz)));
  const auto every = [&](double r) {
    return r > 0.0 ? std::max(1, static_cast<int>(std::lround(params_.correction_rate_hz / r))) : 1;
  };
  links_every_ = every(params_.link_rate_hz);
  gravity_every_ = every(params_.gravity_rate_hz);
  const int n = layout.sensor_count();
  acc_.assign(static_cast<std::size_t>(n), Accumulator{});
  estimates_.assign(static_cast<std::size_t>(n), SensorEstimate{});
  last_.assign(static_cast<std::size_t>(n), FrameSample{});
  previous_.assign(static_cast<std::size_t>(n), FrameSample{});
  gravity_.assign(static_cast<std::size_t>(n), GravityLowPass{});
  suspicion_.assign(static_cast<std::size_t>(n), Suspicion{});
  if (params_.covariance == "per_sensor") {
    std::vector<eskf::Filter::CovarianceGroup> groups;
    for (int i = 0; i < n; ++i) groups.push_back({12 * i, 12});
    const int common_width = (common_ ? 6 : 0) + (heading_ ? 3 : 0);
    if (common_width > 0) groups.push_back({12 * n, common_width});
    filter_.set_covariance_groups(std::move(groups));
  } else {
    filter_.set_reset_min_angle(params_.dense_reset_min_angle);
  }
  ch_link_ = filter_.add_channel("joint_link", 3, 0.0);
  ch_link_v_ = filter_.add_channel("joint_link_velocity", 3, 0.0);
  const double cg = params_.contact_gate_probability;
  ch_contact_v_ = filter_.add_channel("contact_velocity", 3, cg);
  ch_contact_p_ = filter_.add_channel("contact_position", 3, cg);
  ch_contact_h_ = filter_.add_channel("contact_height", 1, cg);
  ch_contact_vz_ = filter_.add_channel("contact_vertical_velocity", 1, cg);
  ch_heading_ = filter_.add_channel("heading", 1, params_.heading_gate_probability);
  ch_gravity_ = filter_.add_channel("gravity", 2, 0.0);
  ch_hinge_ = filter_.add_channel("joint_hinge", 1, params_.hinge_gate_probability);
  ch_rom_ = filter_.add_channel("joint_range", 1, params_.rom_gate_probability);
  const model::SkeletonModel& m = layout.model();
  if (params_.joint_rotation) {
    for (int j = 0; j < m.joint_count(); ++j) {
      const model::JointIndex ji(j);
      if (!joint_rotation_observable(layout, ji)) continue;
      RotationJoint rj{ji, {}, {}};
      bool any = false;
      for (std::size_t a = 0; a < 3; ++a) {
        const model::JointDof& d = m.joint(ji).dofs[a];
        rj.prior[a] = d.sigma_rad.has_value();
        rj.rom[a] = d.rom;
        any = any || rj.prior[a] || rj.rom[a];
      }
      if (any) rotation_joints_.push_back(rj);
    }
  }
  lever_cache_.assign(static_cast<std::size_t>(m.landmark_count()), {-1, Vector3d::Zero()});
  contact_offset_.assign(static_cast<std::size_t>(m.landmark_count()), ContactOffset{});
  for (int l = 0; l < m.landmark_count(); ++l) {
    int sensor = -1;
    Vector3d l_S, d_B;
    if (landmark_lever_arm(layout, model::LandmarkIndex(l), sensor, l_S, &d_B)) {
      lever_cache_[static_cast<std::size_t>(l)] = {sensor, l_S};
      if (d_B.squaredNorm() > 0.0) {
        ContactOffset& o = contact_offset_[static_cast<std::size_t>(l)];
        o.d_S = layout.sensor(sensor).q_BS.conjugate() * d_B;
        o.dz_ref = (model::q_GB_reference() * d_B).z();
        o.any = true;
      }
    }
  }
}

void BodyFilter::initialise(std::span<const Quaterniond> q_GS, std::span<const Vector3d> p_G,
                            const std::optional<MagReference>& mag, std::span<const Vector3d> gyr_bias,
                            std::span<const Vector3d> v_G) {
  const int n = sensor_count();
  if (static_cast<int>(q_GS.size()) != n || static_cast<int>(p_G.size()) != n) {
    throw std::invalid_argument(fmt::format("BodyFilter::initialise: {} orientations and {} positions for {} sensors",
                                            q_GS.size(), p_G.size(), n));
  }
  eskf::State& s = filter_.state();
  for (int i = 0; i < n; ++i) {
    const SensorBlocks& b = blocks_[static_cast<std::size_t>(i)];
    s.set_quat(b.q, q_GS[static_cast<std::size_t>(i)].normalized());
    s.vec(b.p) = p_G[static_cast<std::size_t>(i)];
    if (v_G.size() == static_cast<std::size_t>(n)) s.vec(b.v) = v_G[static_cast<std::size_t>(i)];
    else s.vec(b.v).setZero();
    s.vec(b.bg) =
        gyr_bias.size() == static_cast<std::size_t>(n) ? gyr_bias[static_cast<std::size_t>(i)] : Vector3d::Zero();
  }
  if (common_) {
    s.vec(common_->p).setZero();
    s.vec(common_->v).setZero();
  }
  if (heading_) {
    s.vec(heading_->theta).setZero();
    // The pivot starts at the body (the mean of the valid positions), without the travel transform of update_pivot.
    Vector3d sum = Vector3d::Zero();
    int valid = 0;
    for (const Vector3d& p : p_G) {
      if (!p.allFinite()) continue;
      sum += p;
      ++valid;
    }
    if (valid > 0) heading_->pivot_G = sum / valid;
  }
  mag_ = mag;
  for (Accumulator& a : acc_) a = Accumulator{};
  frame_in_interval_ = 0;
  first_frame_ = true;
  initialised_ = true;
  refresh_estimates();
}

bool BodyFilter::clipped(const Vector3d& x, const Vector3d& previous, double range, double detect_min) const {
  for (int k = 0; k < 3; ++k) {
    const double a = std::abs(x(k));
    if (range > 0.0 && a >= 0.999 * range) return true;
    if (range <= 0.0 && a > detect_min && x(k) == previous(k)) return true;
  }
  return false;
}

void BodyFilter::propagate(int i, const FrameSample& prev, const FrameSample& sample, bool dropout, bool gyr_clipped,
                           bool acc_clipped) {
  // From the previous frame's time to this one's, with the two samples at its ends (trapezoidal, second order):
  // the state then belongs to this frame's time. (Integrating each sample forward over the period after it would
  // put every output one sample late: 8 ms at 120 Hz, degrees on a swinging foot.)
  eskf::State& s = filter_.state();
  const SensorBlocks& b = blocks_[static_cast<std::size_t>(i)];
  const double dt = dt_;
  const Quaterniond q = s.quat(b.q);
  const Matrix3d R0 = q.toRotationMatrix();
  const Vector3d bias = s.vec(b.bg);
  const Vector3d w = 0.5 * (prev.w_S + sample.w_S) - bias;
  const Vector3d wdt = w * dt;
  const Quaterniond q1 = (q * math::exp_quat(wdt)).normalized();
  const Matrix3d R1 = q1.toRotationMatrix();
  const Vector3d a0 = R0 * prev.f_S + g_G_, a1 = R1 * sample.f_S + g_G_;
  s.set_quat(b.q, q1);
  s.vec(b.p) += Vector3d(s.vec(b.v)) * dt + (a0 / 3.0 + a1 / 6.0) * dt * dt;  // exact for a linear in time
  {
    GravityLowPass& g = gravity_[static_cast<std::size_t>(i)];
    g.q_IS = (g.q_IS * math::exp_quat(wdt)).normalized();
    const Vector3d f_I = g.q_IS * sample.f_S;
    if (!g.started) {
      // Start the low-pass at the specific force of the initial state at rest-or-steady motion, -g_G in S (the
      // velocity low-pass starts at v: LP(a) = 0), not at this sample: a start in motion (the backward pass of the
      // smoother, a recording that starts moving) would otherwise read its instantaneous acceleration as tilt for
      // the low-pass's time constant.
      g.f_lp_I = g.q_IS * (q1.conjugate() * Vector3d(-g_G_));
      g.started = true;
    } else {
      g.f_lp_I += (dt / (params_.gravity_lp_tau_s + dt)) * (f_I - g.f_lp_I);
    }
  }
  s.vec(b.v) += 0.5 * (a0 + a1) * dt;
  {
    GravityLowPass& g = gravity_[static_cast<std::size_t>(i)];
    const Vector3d v = s.vec(b.v);
    if (!g.v_started) {
      g.v_lp_G = v;
      g.v_started = true;
    } else {
      g.v_lp_G += (dt / (params_.gravity_lp_tau_s + dt)) * (v - g.v_lp_G);
    }
  }
  // Error transition of this step (blocks: theta 0, p 3, v 6, b_g 9), at the interval's mean specific force:
  //   F = [ A  0  0   B ]   A = Exp(-w dt), B = -J_r(w dt) dt,
  //       [ C  I  dtI 0 ]   C = -R [f]x dt^2 / 2,
  //       [ D  0  I   0 ]   D = -R [f]x dt,
  //       [ 0  0  0   I ]
  // Phi <- F Phi and Q <- F Q F^T + Q_k are applied by these blocks (a dense 12 x 12 product multiplies by 104
  // zeros and ones of 144: the blocked product cost 20 000 instructions per sensor and frame; the block form is
  // the same sums without the zero terms, so it differs from the dense product by summation order only).
  const Vector3d f = 0.5 * (prev.f_S + sample.f_S);
  const Matrix3d R = R0 * math::exp_mat(0.5 * wdt);
  const Matrix3d Rf = R * math::skew(f);
  const Matrix3d A = math::exp_mat(wdt).transpose();
  const Matrix3d B = -math::right_jacobian(wdt) * dt;
  const Matrix3d C = -0.5 * Rf * dt * dt;
  const Matrix3d D = -Rf * dt;
  Accumulator& acc = acc_[static_cast<std::size_t>(i)];
  // Rows: X <- F X for a 12-column X (Phi, and Q as the first half of F Q F^T). Row blocks 1 and 2 read the old
  // row block 0, and row block 1 the old row block 2, so they are written first.
  const auto left = [&](auto& X) {
    using Strip = Eigen::Matrix<double, 3, 12>;
    const Strip X0 = X.template middleRows<3>(0);
    X.template middleRows<3>(3) += C.lazyProduct(X0) + dt * X.template middleRows<3>(6);
    X.template middleRows<3>(6) += D.lazyProduct(X0);
    X.template middleRows<3>(0) = A.lazyProduct(X0) + B.lazyProduct(X.template middleRows<3>(9));
  };
  left(acc.Phi);
  left(acc.Q);
  // Columns: Q <- (F Q) F^T, the same structure transposed.
  {
    Mat12& Q = acc.Q;
    using Strip = Eigen::Matrix<double, 12, 3>;
    const Strip Q0 = Q.middleCols<3>(0);
    Q.middleCols<3>(3) += Q0.lazyProduct(C.transpose()) + dt * Q.middleCols<3>(6);
    Q.middleCols<3>(6) += Q0.lazyProduct(D.transpose());
    Q.middleCols<3>(0) = Q0.lazyProduct(A.transpose()) + Q.middleCols<3>(9).lazyProduct(B.transpose());
  }
  // + Q_k: white noise over the step (gyro: angle random walk; accelerometer: velocity random walk integrated into
  // position; bias random walk), plus the dropout and saturation terms.
  const double sg2 = params_.gyr_noise_density * params_.gyr_noise_density;
  const double sa2 = params_.acc_noise_density * params_.acc_noise_density;
  const double sb2 = params_.gyr_bias_random_walk * params_.gyr_bias_random_walk;
  double q_theta = sg2 * dt, q_v = sa2 * dt;
  if (dropout) {
    q_theta += params_.dropout_orientation_rw * params_.dropout_orientation_rw * dt;
    q_v += params_.dropout_velocity_rw * params_.dropout_velocity_rw * dt;
  }
  if (gyr_clipped) q_theta += params_.saturation_orientation_sigma * params_.saturation_orientation_sigma;
  if (acc_clipped) q_v += params_.saturation_velocity_sigma * params_.saturation_velocity_sigma;
  const double q_p = sa2 * dt * dt * dt / 3.0, q_pv = sa2 * dt * dt / 2.0, q_b = sb2 * dt;
  for (int k = 0; k < 3; ++k) {
    acc.Q(k, k) += q_theta;
    acc.Q(3 + k, 3 + k) += q_p;
    acc.Q(3 + k, 6 + k) += q_pv;
    acc.Q(6 + k, 3 + k) += q_pv;
    acc.Q(6 + k, 6 + k) += q_v;
    acc.Q(9 + k, 9 + k) += q_b;
  }
}

void BodyFilter::step(std::span<const FrameSample> samples, std::span<const ContactConstraint> contacts) {
  if (!initialised_) throw std::logic_error("BodyFilter::step before initialise");
  const int n = sensor_count();
  if (static_cast<int>(samples.size()) != n) {
    throw std::invalid_argument(fmt::format("BodyFilter::step: {} samples for {} sensors", samples.size(), n));
  }
  fold_common();  // an outside update (aiding) since the last step may have moved the common translation
  for (int i = 0; i < n; ++i) {
    const FrameSample& in = samples[static_cast<std::size_t>(i)];
    SensorEstimate& e = estimates_[static_cast<std::size_t>(i)];
    const bool usable = in.valid && in.w_S.allFinite() && in.f_S.allFinite();
    if (usable) {
      last_[static_cast<std::size_t>(i)] = in;
    } else {
      ++e.dropped;
      ++counters_.dropped_samples;
    }
    e.valid = usable;
    FrameSample held = last_[static_cast<std::size_t>(i)];
    if (!usable) {  // propagated at rest: zero rate (the bias estimate), no acceleration, no heading
      const SensorBlocks& b = blocks_[static_cast<std::size_t>(i)];
      held.w_S = filter_.state().vec(b.bg);
      held.f_S = filter_.state().quat(b.q).conjugate() * (-g_G_);
      held.m_S.setConstant(std::numeric_limits<double>::quiet_NaN());
    }
    FrameSample& prev = previous_[static_cast<std::size_t>(i)];
    bool gyr_clip = false, acc_clip = false;
    if (usable && !first_frame_) {
      gyr_clip = clipped(in.w_S, prev.w_S, params_.gyr_range, params_.gyr_clip_detect_min);
      acc_clip = clipped(in.f_S, prev.f_S, params_.acc_range, params_.acc_clip_detect_min);
      if (gyr_clip) ++counters_.gyr_clipped;
      if (acc_clip) ++counters_.acc_clipped;
      if (gyr_clip || acc_clip) ++e.clipped;
    }
    if (!first_frame_) {  // the first frame: the initial state's time
      propagate(i, usable ? prev : held, held, !usable, gyr_clip, acc_clip);
    }
    prev = held;
  }
  ++counters_.frames;
  first_frame_ = false;
  if (++frame_in_interval_ >= frames_per_correction_) {
    correct(contacts);
    frame_in_interval_ = 0;
  }
  recover_non_finite();
  guard_divergence();
  refresh_estimates();
}

void BodyFilter::guard_divergence() {
  if (params_.max_sensor_speed_mps <= 0.0) return;
  eskf::State& s = filter_.state();
  const int n = sensor_count();
  // The median position and velocity of the sensors, per axis (robust to the diverged ones).
  std::vector<double> axis(static_cast<std::size_t>(n));
  Vector3d p_med, v_med;
  const auto median = [&](auto get) {
    for (int i = 0; i < n; ++i) axis[static_cast<std::size_t>(i)] = get(blocks_[static_cast<std::size_t>(i)]);
    std::nth_element(axis.begin(), axis.begin() + n / 2, axis.end());
    return axis[static_cast<std::size_t>(n / 2)];
  };
  for (int k = 0; k < 3; ++k) {
    p_med(k) = median([&](const SensorBlocks& b) { return s.vec(b.p)(k); });
    v_med(k) = median([&](const SensorBlocks& b) { return s.vec(b.v)(k); });
  }
  if (!p_med.allFinite() || !v_med.allFinite()) return;  // recover_non_finite handles those
  if (v_med.norm() > params_.max_sensor_speed_mps) {
    // The body as a whole runs away: its velocity is unknown; restart it at rest with the re-acquisition
    // uncertainty, and let the contacts and the aiding find it.
    for (int i = 0; i < n; ++i) {
      const SensorBlocks& b = blocks_[static_cast<std::size_t>(i)];
      s.vec(b.v).setZero();
      gravity_[static_cast<std::size_t>(i)].v_lp_G.setZero();
      s.reset_block_covariance(b.v, std::pow(params_.reacquire_velocity_sigma, 2) * Matrix3d::Identity());
    }
    v_med.setZero();
    ++counters_.body_speed_resets;
  }
  for (int i = 0; i < n; ++i) {
    const SensorBlocks& b = blocks_[static_cast<std::size_t>(i)];
    const bool fast = Vector3d(s.vec(b.v)).norm() > params_.max_sensor_speed_mps;
    const bool far = (Vector3d(s.vec(b.p)) - p_med).norm() > params_.max_sensor_spread_m;
    if (!fast && !far) continue;
    restart_sensor(i, p_med, v_med);
    ++counters_.divergence_resets;
  }
}

void BodyFilter::restart_sensor(int i, const Vector3d& p0, const Vector3d& v0) {
  eskf::State& s = filter_.state();
  const SensorBlocks& b = blocks_[static_cast<std::size_t>(i)];
  GravityLowPass& g = gravity_[static_cast<std::size_t>(i)];
  Quaterniond q = s.quat(b.q);
  if (!q.coeffs().allFinite() || q.norm() < 1e-6) q = Quaterniond::Identity();
  q.normalize();
  if (!g.q_IS.coeffs().allFinite() || !g.f_lp_I.allFinite()) g = GravityLowPass{};
  const Vector3d f_lp_S = g.q_IS.conjugate() * g.f_lp_I;
  if (g.started && f_lp_S.norm() > 1.0) {  // level: the smallest rotation taking the estimated up to the measured
    const Vector3d h = (q.conjugate() * Vector3d(-g_G_)).normalized();
    q = (q * Quaterniond::FromTwoVectors(h, f_lp_S.normalized()).conjugate()).normalized();
  }
  s.set_quat(b.q, q);
  s.vec(b.p) = p0;
  s.vec(b.v) = v0;
  s.vec(b.bg).setZero();
  // Every covariance entry of the sensor's group: a non-finite one would spread through the next update.
  Eigen::MatrixXd& P = s.covariance();
  P.middleRows(b.q.err_offset, 12).setZero();
  P.middleCols(b.q.err_offset, 12).setZero();
  s.reset_block_covariance(b.bg, Matrix3d::Identity() * std::pow(params_.init_gyr_bias_sigma, 2));
  reset_sensor_uncertainty(i);
  g.v_lp_G = v0;
  acc_[static_cast<std::size_t>(i)] = Accumulator{};
  last_[static_cast<std::size_t>(i)] = FrameSample{};
  previous_[static_cast<std::size_t>(i)] = FrameSample{};
  suspicion_[static_cast<std::size_t>(i)] = Suspicion{};
}

void BodyFilter::fold_common() {
  eskf::State& s = filter_.state();
  if (heading_) {  // first the rotation about the pivot, then the translation (the model's order)
    const Vector3d th = s.vec(heading_->theta);
    if (!th.allFinite()) {
      s.vec(heading_->theta).setZero();
    } else if (!th.isZero(0.0)) {
      const Quaterniond Rq = math::exp_quat(th);
      const Matrix3d R = Rq.toRotationMatrix();
      const Vector3d& c = heading_->pivot_G;
      for (int i = 0; i < sensor_count(); ++i) {
        const SensorBlocks& b = blocks_[static_cast<std::size_t>(i)];
        s.set_quat(b.q, (Rq * s.quat(b.q)).normalized());
        s.vec(b.p) = c + R * (Vector3d(s.vec(b.p)) - c);
        s.vec(b.v) = R * Vector3d(s.vec(b.v));
        // A turn of the estimate is no kinematic acceleration: the gravity low-pass's velocity turns with it.
        gravity_[static_cast<std::size_t>(i)].v_lp_G = R * gravity_[static_cast<std::size_t>(i)].v_lp_G;
      }
      s.vec(heading_->theta).setZero();
    }
  }
  if (!common_) return;
  const Vector3d dp = s.vec(common_->p), dv = s.vec(common_->v);
  if (dp.isZero(0.0) && dv.isZero(0.0)) return;
  if (!dp.allFinite() || !dv.allFinite()) {  // never spread a non-finite offset over the body
    s.vec(common_->p).setZero();
    s.vec(common_->v).setZero();
    return;
  }
  for (int i = 0; i < sensor_count(); ++i) {
    const SensorBlocks& b = blocks_[static_cast<std::size_t>(i)];
    s.vec(b.p) += dp;
    // The gravity low-pass's velocity does not move with it: a velocity correction that the aiding makes is what
    // (v - LP(v)) / tau turns into the tilt information of the gravity update (an error of the estimated
    // acceleration, R f with a tilt error, shows up as corrections of v only).
    s.vec(b.v) += dv;
  }
  s.vec(common_->p).setZero();
  s.vec(common_->v).setZero();
}

void BodyFilter::recover_non_finite() {
  eskf::State& s = filter_.state();
  const int n = sensor_count();
  Vector3d p_sum = Vector3d::Zero(), v_sum = Vector3d::Zero();
  int good = 0;
  std::vector<int> bad;
  for (int i = 0; i < n; ++i) {
    const SensorBlocks& b = blocks_[static_cast<std::size_t>(i)];
    if (finite_estimate(s, b)) {
      p_sum += s.vec(b.p);
      v_sum += s.vec(b.v);
      ++good;
    } else {
      bad.push_back(i);
    }
  }
  if (common_) {
    const Eigen::MatrixXd& P = s.covariance();
    bool ok = s.vec(common_->p).allFinite() && s.vec(common_->v).allFinite();
    for (int k = 0; k < 6; ++k) ok = ok && std::isfinite(P(common_->p.err_offset + k, common_->p.err_offset + k));
    if (!ok) {
      s.vec(common_->p).setZero();
      s.vec(common_->v).setZero();
      s.reset_block_covariance(common_->p, Matrix3d::Identity() * std::pow(params_.reacquire_position_sigma, 2));
      s.reset_block_covariance(common_->v, Matrix3d::Identity() * std::pow(params_.reacquire_velocity_sigma, 2));
      ++counters_.non_finite_recoveries;
    }
  }
  if (heading_) {
    const Eigen::MatrixXd& P = s.covariance();
    const int at = heading_->theta.err_offset;
    bool ok = s.vec(heading_->theta).allFinite();
    for (int k = 0; k < 3; ++k) ok = ok && std::isfinite(P(at + k, at + k));
    if (!ok) {
      s.vec(heading_->theta).setZero();
      Matrix3d var = Matrix3d::Zero();
      var(2, 2) = params_.reacquire_orientation_sigma * params_.reacquire_orientation_sigma;
      s.reset_block_covariance(heading_->theta, var);
      ++counters_.non_finite_recoveries;
    }
  }
  if (bad.empty()) return;
  // Restart each non-finite sensor: levelled from its gravity low-pass (the heading kept when finite), at the
  // finite sensors' mean position and velocity (none left: the last finite place is unknown, so the origin at rest),
  // its bias zero, with the re-acquisition uncertainties; the joint links pull it back into the body.
  const Vector3d p0 = good > 0 ? Vector3d(p_sum / good) : Vector3d::Zero();
  const Vector3d v0 = good > 0 ? Vector3d(v_sum / good) : Vector3d::Zero();
  if (good == 0) ++counters_.non_finite_resets;
  for (const int i : bad) {
    restart_sensor(i, p0, v0);
    ++counters_.non_finite_recoveries;
  }
}

void BodyFilter::reset_sensor_uncertainty(int i) {
  eskf::State& st = filter_.state();
  const SensorBlocks& b = blocks_[static_cast<std::size_t>(i)];
  const auto var = [](double s) { return s * s * Matrix3d::Identity(); };
  st.reset_block_covariance(b.q, var(params_.reacquire_orientation_sigma));
  st.reset_block_covariance(b.v, var(params_.reacquire_velocity_sigma));
  st.reset_block_covariance(b.p, var(params_.reacquire_position_sigma));
}

void BodyFilter::correct(std::span<const ContactConstraint> contacts) {
  ++counters_.corrections;
  const int n = sensor_count();
  const double interval_s = dt_ * frames_per_correction_;
  // Prediction of the covariance over the interval.
  transition_.clear();
  for (int i = 0; i < n; ++i) {
    const SensorBlocks& b = blocks_[static_cast<std::size_t>(i)];
    const Accumulator& a = acc_[static_cast<std::size_t>(i)];
    const auto put = [&](auto row, int r, auto col, int c) {
      // An exact identity diagonal block (p, v, b_g) is left out: the Transition treats F as the identity there and
      // copies those rows instead of multiplying them by I (3 of the 10 products per sensor).
      const Matrix3d block = a.Phi.block<3, 3>(3 * r, 3 * c);
      if (r == c ? block != Matrix3d::Identity() : !block.isZero(0.0)) transition_.set(row, col, block);
      if (r <= c) {
        const Matrix3d qb = a.Q.block<3, 3>(3 * r, 3 * c);
        if (!qb.isZero(0.0)) transition_.add_noise(row, col, qb);
      }
    };
    const auto row = [&](auto rb, int r) {
      put(rb, r, b.q, 0);
      put(rb, r, b.p, 1);
      put(rb, r, b.v, 2);
      put(rb, r, b.bg, 3);
    };
    row(b.q, 0);
    row(b.p, 1);
    row(b.v, 2);
    row(b.bg, 3);
  }
  if (common_) {  // the common translation: dp_c' = dv_c, dv_c' = white acceleration error
    const double T = interval_s, q = params_.body_acc_noise_density * params_.body_acc_noise_density;
    transition_.set(common_->p, common_->v, Matrix3d(T * Matrix3d::Identity()));
    transition_.add_noise(common_->p, common_->p, Matrix3d(q * T * T * T / 3.0 * Matrix3d::Identity()));
    transition_.add_noise(common_->p, common_->v, Matrix3d(q * T * T / 2.0 * Matrix3d::Identity()));
    transition_.add_noise(common_->v, common_->v, Matrix3d(q * T * Matrix3d::Identity()));
  }
  if (heading_) {  // the common yaw: a random walk (x and y stay at zero variance)
    Matrix3d Qh = Matrix3d::Zero();
    Qh(2, 2) = params_.body_heading_rw * params_.body_heading_rw * interval_s;
    transition_.add_noise(heading_->theta, heading_->theta, Qh);
  }
  filter_.predict(transition_);
  for (Accumulator& a : acc_) a = Accumulator{};
  // Links, joint rotations, gravity and contacts: their covariance downdates are applied at once, before the
  // headings (eskf::Filter::begin_deferred; exact, and ~3x cheaper than one rank-3 downdate of P per link).
  if (params_.deferred_downdates) filter_.begin_deferred();

  // Joint links.
  const model::SkeletonModel& m = layout_->model();
  const auto due = [&](std::size_t k, int every) {  // round-robin: item k's turn at this correction
    return every <= 1 || static_cast<int>((counters_.corrections + k) % static_cast<std::uint64_t>(every)) == 0;
  };
  for (std::size_t li = 0; li < layout_->links().size(); ++li) {
    if (!due(li, links_every_)) continue;
    const SensorLink& link = layout_->links()[li];
    double var = 0.0;
    double unsensored_m = 0.0;  // the path's length through unsensored segments
    for (std::size_t k = 0; k < link.joints.size(); ++k) {
      const double s = m.joint(link.joints[k]).position_sigma * params_.laxity_scale;
      var += s * s;
      if (layout_->sensor_on(link.steps[k].segment) < 0) unsensored_m += link.steps[k].offset_B.norm();
    }
    var += std::pow(params_.chain_sigma_per_m * unsensored_m, 2);
    var += 2.0 * params_.sensor_position_sigma * params_.sensor_position_sigma;
    var /= links_every_;
    const eskf::Measurement<3> meas = link_measurement(*layout_, link, filter_.state(), blocks_, std::sqrt(var));
    if (filter_.update(ch_link_, meas).accepted()) ++counters_.link_updates;
    else ++counters_.link_rejected;
    if (params_.link_velocity_sigma > 0.0) {
      gyro_.resize(static_cast<std::size_t>(n));
      for (int i = 0; i < n; ++i) gyro_[static_cast<std::size_t>(i)] = last_[static_cast<std::size_t>(i)].w_S;
      const double sv = std::hypot(params_.link_velocity_sigma, params_.chain_velocity_sigma_per_m * unsensored_m);
      const eskf::Measurement<3> mv = link_velocity_measurement(*layout_, link, filter_.state(), blocks_, gyro_, sv);
      if (filter_.update(ch_link_v_, mv).accepted()) ++counters_.link_velocity_updates;
      else ++counters_.link_velocity_rejected;
    }
  }

  correct_joint_rotations();

  // Inclination from gravity.
  if (params_.gravity_sigma > 0.0) {
    for (int i = 0; i < n; ++i) {
      const GravityLowPass& g = gravity_[static_cast<std::size_t>(i)];
      if (!g.started || !estimates_[static_cast<std::size_t>(i)].valid) continue;
      const SensorBlocks& b = blocks_[static_cast<std::size_t>(i)];
      const Vector3d f_lp_S = g.q_IS.conjugate() * g.f_lp_I;
      const Vector3d a_lp_G = (Vector3d(filter_.state().vec(b.v)) - g.v_lp_G) / params_.gravity_lp_tau_s;
      const Vector3d f_e_G = a_lp_G - g_G_;
      if (params_.reacquire_tilt_deg > 0.0 && f_lp_S.norm() > 0.0) {
        // Gross disagreement, sustained: re-level (see BodyFilterParams::reacquire_tilt_deg).
        const Vector3d h = (filter_.state().quat(b.q).conjugate() * f_e_G).normalized();
        const Vector3d f = f_lp_S.normalized();
        const double angle = std::acos(std::clamp(h.dot(f), -1.0, 1.0));
        Suspicion& su = suspicion_[static_cast<std::size_t>(i)];
        su.tilt_s = angle > params_.reacquire_tilt_deg * std::numbers::pi / 180.0 ? su.tilt_s + interval_s : 0.0;
        if (su.tilt_s >= params_.reacquire_s) {
          // C h = f (in S): R_SG_new = C R_SG, q_GS_new = q_GS C^T.
          const Quaterniond C = Quaterniond::FromTwoVectors(h, f);
          filter_.state().set_quat(b.q, (filter_.state().quat(b.q) * C.conjugate()).normalized());
          filter_.flush_deferred();
          reset_sensor_uncertainty(i);
          su = Suspicion{};
          ++counters_.tilt_reacquisitions;
          continue;
        }
      }
      if (!due(static_cast<std::size_t>(i), gravity_every_)) continue;
      const eskf::Measurement<2> meas = gravity_measurement(filter_.state(), b.q, f_lp_S, f_e_G,
                                                            params_.gravity_sigma / std::sqrt(gravity_every_));
      if (filter_.update(ch_gravity_, meas).accepted()) ++counters_.gravity_updates;
      else ++counters_.gravity_rejected;
    }
  }

  // Common velocity consistency (BodyFilterParams::body_velocity_reset_mps): the mean estimated velocity of the
  // contact landmarks in effect (non-sliding), low-passed; beyond the bound it is a common error of the body.
  if (params_.body_velocity_reset_mps > 0.0 && !absolute_aiding_ && !common_) {
    Vector3d sum = Vector3d::Zero();
    int count = 0;
    contact_v_scratch_.clear();
    for (const ContactConstraint& c : contacts) {
      if (c.sliding || !c.landmark.valid() || c.landmark.slot() >= lever_cache_.size()) continue;
      const auto& [sensor, l_S] = lever_cache_[c.landmark.slot()];
      if (sensor < 0 || !estimates_[static_cast<std::size_t>(sensor)].valid) continue;
      const SensorBlocks& b = blocks_[static_cast<std::size_t>(sensor)];
      const Vector3d w = last_[static_cast<std::size_t>(sensor)].w_S - filter_.state().vec(b.bg);
      contact_v_scratch_.push_back(Vector3d(filter_.state().vec(b.v)) + filter_.state().quat(b.q) * w.cross(l_S));
      sum += contact_v_scratch_.back();
      ++count;
    }
    // A common error is the same at every contact: contacts that disagree (one of them not really planted, a
    // false detection that moves) are no evidence of it, and the low-pass restarts.
    bool agree = count > 0 && sum.allFinite();
    if (agree) {
      const Vector3d mean = sum / count;
      const double tolerance = std::max(params_.body_velocity_reset_mps, 0.5 * mean.norm());
      for (const Vector3d& v : contact_v_scratch_) agree = agree && (v - mean).norm() <= tolerance;
    }
    if (!agree) {
      contact_v_lp_.setZero();
      contact_lp_s_ = 0.0;
    } else {
      const Vector3d mean = sum / count;
      contact_v_lp_ += (interval_s / (params_.body_velocity_reset_s + interval_s)) * (mean - contact_v_lp_);
      contact_lp_s_ += interval_s;
      if (contact_lp_s_ >= params_.body_velocity_reset_s && contact_v_lp_.norm() > params_.body_velocity_reset_mps) {
        // Sustained: remove the low-passed mean (the contacts' current velocity is already pulled towards zero on
        // the feet's own sensors by the contact updates, while the rest of the body keeps the error: measured, the
        // current mean removed less and tracked worse on the 70 s chain and the jumps).
        filter_.flush_deferred();
        eskf::State& st = filter_.state();
        const Vector3d common = contact_v_lp_;
        const double var = common.squaredNorm();
        for (int i = 0; i < n; ++i) {
          const SensorBlocks& b = blocks_[static_cast<std::size_t>(i)];
          st.vec(b.v) -= common;
          gravity_[static_cast<std::size_t>(i)].v_lp_G -= common;  // not a kinematic acceleration
          const Matrix3d Pv = st.covariance().block<3, 3>(b.v.err_offset, b.v.err_offset);
          if (params_.body_velocity_reset_inflate && Pv.trace() / 3.0 < var) st.reset_block_covariance(b.v, var * Matrix3d::Identity());
        }
        contact_v_lp_.setZero();
        contact_lp_s_ = 0.0;
        ++counters_.body_velocity_resets;
      }
    }
  }

  // Contacts.
  for (ContactOffset& o : contact_offset_) o.seen = false;
  for (const ContactConstraint& c : contacts) {
    if (!c.landmark.valid() || c.landmark.slot() >= lever_cache_.size()) continue;
    const auto& [sensor, l_S] = lever_cache_[c.landmark.slot()];
    if (sensor < 0) continue;
    const SensorBlocks& b = blocks_[static_cast<std::size_t>(sensor)];
    const Vector3d target = contact_target(c, b);
    const Vector3d gyro = last_[static_cast<std::size_t>(sensor)].w_S;
    // Absolute measurements also see the common translation (true p = p_s + dp_s + dp_c): its Jacobian is the
    // sensor position's (velocity's), and the update's common offset is folded into every sensor at once.
    const auto with_common = [&](auto meas, bool velocity) {
      add_common_heading(meas, b);
      return add_common(std::move(meas), common_, b, velocity);
    };
    bool ok = true;
    if (c.sliding) {
      ok &= filter_.update(ch_contact_vz_,
                           with_common(contact_vertical_velocity_measurement(filter_.state(), b, gyro, l_S,
                                                                             params_.contact_velocity_sigma),
                                       true))
                .accepted();
      fold_common();
      ok &= filter_.update(ch_contact_h_, with_common(contact_height_measurement(filter_.state(), b, l_S, target.z(),
                                                                                 params_.contact_height_sigma),
                                                      false))
                .accepted();
      fold_common();
    } else {
      ok &= filter_.update(ch_contact_v_, with_common(contact_velocity_measurement(filter_.state(), b, gyro, l_S,
                                                                                   params_.contact_velocity_sigma),
                                                      true))
                .accepted();
      fold_common();
      if (c.pin_position) {
        ok &= filter_.update(ch_contact_p_, with_common(contact_position_measurement(filter_.state(), b, l_S, target,
                                                                                     params_.contact_position_sigma,
                                                                                     params_.contact_height_sigma),
                                                        false))
                  .accepted();
      } else {
        ok &= filter_.update(ch_contact_h_, with_common(contact_height_measurement(filter_.state(), b, l_S,
                                                                                   target.z(),
                                                                                   params_.contact_height_sigma),
                                                        false))
                  .accepted();
      }
      fold_common();
    }
    if (ok) ++counters_.contact_updates;
    else ++counters_.contact_rejected;
  }
  for (ContactOffset& o : contact_offset_) o.active = o.seen;

  filter_.end_deferred();

  // Heading.
  if (!params_.use_magnetometer) return;
  if (!mag_) {  // no calibration reference: the first field every sensor agrees on
    Vector3d sum = Vector3d::Zero();
    std::vector<double> norms;
    for (int i = 0; i < n; ++i) {
      const FrameSample& s = last_[static_cast<std::size_t>(i)];
      if (!s.valid || !s.m_S.allFinite() || s.m_S.norm() <= 0.0) continue;
      sum += filter_.state().quat(blocks_[static_cast<std::size_t>(i)].q) * s.m_S.normalized();
      norms.push_back(s.m_S.norm());
    }
    if (norms.empty()) return;
    std::nth_element(norms.begin(), norms.begin() + static_cast<std::ptrdiff_t>(norms.size() / 2), norms.end());
    mag_ = MagReference{sum.normalized(), norms[norms.size() / 2]};
    return;
  }
  const double beta_ref = std::atan2(mag_->m_G.y(), mag_->m_G.x());
  const double dip_ref = dip_of(mag_->m_G);
  const double horizontal = std::max(0.1, mag_->m_G.head<2>().norm());
  for (int i = 0; i < n; ++i) {
    const FrameSample& s = last_[static_cast<std::size_t>(i)];
    SensorEstimate& e = estimates_[static_cast<std::size_t>(i)];
    if (!e.valid || !s.m_S.allFinite()) continue;
    const SensorBlocks& b = blocks_[static_cast<std::size_t>(i)];
    const Vector3d m_G = filter_.state().quat(b.q) * s.m_S;
    const double norm_dev = std::abs(m_G.norm() / mag_->magnitude - 1.0);
    const double dip_dev = std::abs(dip_of(m_G) - dip_ref);
    e.mag_disturbed = norm_dev > params_.mag_norm_tolerance || dip_dev > params_.mag_dip_tolerance;
    if (e.mag_disturbed) {
      ++counters_.heading_disturbed;
      continue;
    }
    eskf::Measurement<1> hm =
        heading_measurement(filter_.state(), b, s.m_S, beta_ref, params_.heading_sigma / horizontal);
    add_common_heading(hm, b);
    const eskf::UpdateResult r = filter_.update(ch_heading_, hm, true, local_scope());
    fold_common();
    Suspicion& su = suspicion_[static_cast<std::size_t>(i)];
    if (r.accepted()) {
      ++counters_.heading_updates;
      su.heading_s = 0.0;
    } else {
      ++counters_.heading_gated;
      su.heading_s += interval_s;
      if (params_.reacquire_tilt_deg > 0.0 && su.heading_s >= params_.reacquire_s) {
        // The undisturbed field has disagreed for reacquire_s: the estimate, not the field, is wrong. Turn the
        // sensor about the vertical of G by the heading residual (q_GS_new = Rz(r) q_GS).
        const Quaterniond turn(Eigen::AngleAxisd(hm.residual(0), Vector3d::UnitZ()));
        filter_.state().set_quat(b.q, (turn * filter_.state().quat(b.q)).normalized());
        reset_sensor_uncertainty(i);
        su.heading_s = 0.0;
        ++counters_.heading_reacquisitions;
      }
    }
  }
}

Vector3d BodyFilter::contact_target(const ContactConstraint& c, const SensorBlocks& b) {
  ContactOffset& o = contact_offset_[c.landmark.slot()];
  if (!o.any) return c.p_G;
  // A new contact (or a moved pin): the contact point's horizontal offset from the landmark as it is now, at
  // touch-down; kept while the contact lasts (the foot then rolls over the contact point, which stays).
  if (!o.active || o.pin_G != c.p_G) {
    o.pin_offset_G = filter_.state().quat(b.q) * o.d_S;
    o.pin_G = c.p_G;
  }
  o.seen = true;
  return Vector3d(c.p_G.x() - o.pin_offset_G.x(), c.p_G.y() - o.pin_offset_G.y(), c.p_G.z() - o.dz_ref);
}

void BodyFilter::correct_joint_rotations() {
  if (rotation_joints_.empty()) return;
  constexpr double kDeg = std::numbers::pi / 180.0;
  const double guard = params_.gimbal_guard_deg * kDeg;
  const model::SkeletonModel& m = layout_->model();
  // The joint's rotation from the current state (every accepted update moves it: re-read before the next DOF).
  const auto rotation = [&](const RotationJoint& rj) {
    read_orientations(filter_.state(), blocks_, q_scratch_);
    return joint_rotation(*layout_, rj.joint, q_scratch_, guard);
  };
  for (const RotationJoint& rj : rotation_joints_) {
    const model::Joint& joint = m.joint(rj.joint);
    JointRotation jr = rotation(rj);
    // One scalar update of an axis towards a target; an accepted one moves the state, so the joint is re-read.
    const auto apply = [&](eskf::ChannelId channel, int axis, double target, double sigma) {
      const eskf::Measurement<1> meas = joint_angle_measurement(jr, axis, target, sigma, blocks_);
      const bool accepted = filter_.update(channel, meas).accepted();
      if (accepted) jr = rotation(rj);
      return accepted;
    };
    for (int a = 0; a < 3 && !jr.near_gimbal_lock; ++a) {
      const model::JointDof& d = joint.dofs[static_cast<std::size_t>(a)];
      // Soft hinge: the prior of the DOF.
      if (rj.prior[static_cast<std::size_t>(a)]) {
        const bool ok = apply(ch_hinge_, a, d.centre_rad, *d.sigma_rad * params_.hinge_sigma_scale);
        ++(ok ? counters_.hinge_updates : counters_.hinge_rejected);
      }
      // Range of motion: one-sided, only where the angle lies beyond its widened range.
      if (rj.rom[static_cast<std::size_t>(a)] && !jr.near_gimbal_lock) {
        const std::optional<double> limit =
            range_of_motion_target(jr.angle_rad(a), d.min_rad, d.max_rad, params_.rom_margin_deg * kDeg);
        if (!limit) continue;
        const bool ok = apply(ch_rom_, a, *limit, params_.rom_sigma_deg * kDeg);
        ++(ok ? counters_.rom_corrections : counters_.rom_rejected);
      }
    }
    if (jr.near_gimbal_lock) ++counters_.joint_rotation_gimbal_skipped;
  }
}

void BodyFilter::update_pivot() {
  if (!heading_) return;
  eskf::State& s = filter_.state();
  Vector3d sum = Vector3d::Zero();
  int n = 0;
  for (const SensorBlocks& b : blocks_) {
    const Vector3d p = s.vec(b.p);
    if (!p.allFinite()) continue;
    sum += p;
    ++n;
  }
  if (n == 0) return;
  const Vector3d c_new = sum / n;
  // The same error about the new pivot: dtheta x (p - c) = dtheta x (p - c') + dtheta x (c' - c), the second term a
  // common translation: dp_c' = dp_c - [c' - c]x dtheta (P <- T P T^T; the nominal dtheta is zero here). Without
  // this a heading error's growing cross-track position error (dtheta x the distance travelled) would be lost each
  // time the pivot follows the body.
  const Matrix3d A = -math::skew(Vector3d(c_new - heading_->pivot_G));
  if (common_ && A.allFinite()) {
    Eigen::MatrixXd& P = s.covariance();
    const int pc = common_->p.err_offset, th = heading_->theta.err_offset;
    P.middleRows<3>(pc) += A * P.middleRows<3>(th);
    P.middleCols<3>(pc) += P.middleCols<3>(th) * A.transpose();
  }
  heading_->pivot_G = c_new;
}

void BodyFilter::widen_common(double position_sigma_m, double velocity_sigma_mps, double heading_sigma_rad) {
  fold_common();
  eskf::State& s = filter_.state();
  Eigen::MatrixXd& P = s.covariance();
  const auto widen = [&P](int at, const Vector3d& var) {
    for (int k = 0; k < 3; ++k) P(at + k, at + k) += var(k);
  };
  if (common_) {
    widen(common_->p.err_offset, Vector3d::Constant(position_sigma_m * position_sigma_m));
    widen(common_->v.err_offset, Vector3d::Constant(velocity_sigma_mps * velocity_sigma_mps));
  }
  if (heading_) widen(heading_->theta.err_offset, Vector3d(0.0, 0.0, heading_sigma_rad * heading_sigma_rad));
  ++counters_.aiding_reacquisitions;
}

bool BodyFilter::note_absolute_aiding(int instance, double t_s, int accepted, int gated) {
  if (params_.aiding_reacquire_s <= 0.0 || instance < 0 || (!common_ && !heading_)) return false;
  if (gated_stretch_.size() <= static_cast<std::size_t>(instance))
    gated_stretch_.resize(static_cast<std::size_t>(instance) + 1);
  GatedStretch& g = gated_stretch_[static_cast<std::size_t>(instance)];
  if (accepted > 0) {
    g = GatedStretch{};
    return false;
  }
  if (gated <= 0) return false;  // nothing tested (no update made): no evidence either way
  if (g.gated == 0) g.since_s = t_s;
  g.gated += gated;
  if (t_s - g.since_s < params_.aiding_reacquire_s || g.gated < params_.aiding_reacquire_min_gated) return false;
  widen_common(params_.aiding_reacquire_position_sigma, params_.aiding_reacquire_velocity_sigma,
               params_.aiding_reacquire_heading_sigma);
  g = GatedStretch{};
  return true;
}

void BodyFilter::refresh_estimates() {
  fold_common();
  update_pivot();
  const eskf::State& s = filter_.state();
  for (int i = 0; i < sensor_count(); ++i) {
    const SensorBlocks& b = blocks_[static_cast<std::size_t>(i)];
    SensorEstimate& e = estimates_[static_cast<std::size_t>(i)];
    e.q_GS = s.quat(b.q);
    e.p_G = s.vec(b.p);
    e.v_G = s.vec(b.v);
    e.gyr_bias = s.vec(b.bg);
    const FrameSample& last = last_[static_cast<std::size_t>(i)];
    e.w_S = last.valid ? Vector3d(last.w_S - e.gyr_bias) : Vector3d::Zero();
    e.a_G = last.valid ? Vector3d(e.q_GS * last.f_S + g_G_) : Vector3d::Zero();
  }
}

}  // namespace kt::body
