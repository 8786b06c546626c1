#include "sim/session_truth.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <utility>

#include "engine/math/so3.h"

namespace kt::sim {

using Eigen::Quaterniond;
using Eigen::Vector3d;

namespace {

constexpr double kPi = std::numbers::pi;

// The septic smoothstep S7(u) = 35u^4 - 84u^5 + 70u^6 - 20u^7 and its first two derivatives in u; S7', S7'' and S7'''
// vanish at u = 0 and 1.
void smoothstep7(double u, double& s, double& ds, double& dds) {
  if (u <= 0.0 || u >= 1.0) {
    s = u <= 0.0 ? 0.0 : 1.0;
    ds = dds = 0.0;
    return;
  }
  const double v = 1.0 - u, u2 = u * u, u3 = u2 * u;
  s = u2 * u2 * (35.0 - 84.0 * u + 70.0 * u2 - 20.0 * u3);
  ds = 140.0 * u3 * v * v * v;
  dds = 420.0 * u2 * v * v * (1.0 - 2.0 * u);
}

}  // namespace

const config::Schema<SessionOptions>& session_options_schema() {
  using O = SessionOptions;
  static const auto s =
      config::Schema<O>("capture session")
          .add("calibration_pose", &O::calibration_pose,
               "npose: standing, arms beside the body; tpose: arms horizontal sideways; none: the clip only",
               {"npose", "tpose", "none"})
          .add("calibration_s", &O::calibration_s, "s", "static time in the calibration pose", {0.0, 1e6})
          .add("transition_s", &O::transition_s, "s", "calibration pose to the clip's first frame", {0.0, 1e6})
          .add("ramp_s", &O::ramp_s, "s", "the clip's time-warp ramp from rest to its own speed", {0.0, 1e6})
          .add("until", &O::until,
               "clip: the session ends with the clip; path: the body slows to rest and holds its last pose until "
               "the path ends",
               {"clip", "path"});
  return s;
}

std::string validate(const SessionOptions& o) {
  if (std::string problem = session_options_schema().validate(o); !problem.empty()) return problem;
  if (o.calibration_pose != "none") {
    if (!(o.transition_s > 0.0)) {
      return "transition_s: must be positive with a calibration pose (the pose would jump into the clip)";
    }
    if (!(o.ramp_s > 0.0)) {
      return "ramp_s: must be positive with a calibration pose (the clip would start with a jump in velocity)";
    }
  }
  return "";
}

void load_session_options(const YAML::Node& node, const std::string& file, SessionOptions& out) {
  session_options_schema().load(node, out, file);
  if (const std::string problem = validate(out); !problem.empty()) {
    const std::string key = problem.substr(0, problem.find(':'));
    const YAML::Node at = node[key] ? node[key] : node;
    const YAML::Mark m = at.Mark();
    throw config::ConfigError(file, m.is_null() ? 0 : m.line + 1, m.is_null() ? 0 : m.column + 1, key,
                              problem.substr(std::min(problem.size(), key.size() + 2)));
  }
}

SessionTruth::SessionTruth(const MotionTruth& clip, const SessionOptions& options, std::optional<Path> path)
    : SessionTruth(static_cast<const KinematicSource&>(clip), options, std::move(path), clip.floor_landmarks()) {}

SessionTruth::SessionTruth(const KinematicSource& clip, const SessionOptions& options, std::optional<Path> path,
                           std::vector<model::LandmarkIndex> floor)
    : clip_(clip), options_(options), path_(std::move(path)) {
  if (const std::string problem = validate(options_); !problem.empty()) {
    throw std::invalid_argument("SessionTruth: session." + problem);
  }
  const double t_clip = clip_.t_end_s();
  if (!(t_clip > 0.0) || !std::isfinite(t_clip)) {
    throw std::invalid_argument(fmt::format("SessionTruth: the clip lasts {} s; it needs a positive duration", t_clip));
  }
  const model::SkeletonModel& m = clip_.model();
  const std::size_t n = static_cast<std::size_t>(m.segment_count());
  std::vector<SegmentState> s0, s1;
  clip_.evaluate(0.0, s0);
  clip_.evaluate(t_clip, s1);
  const Vector3d forward = s0[0].q_GB * Vector3d::UnitX();
  heading_ = std::atan2(forward.y(), forward.x());
  o_G_ = Vector3d(s0[0].p_G.x(), s0[0].p_G.y(), 0.0);
  drift_G_ = (s1[0].p_G - s0[0].p_G) / t_clip;
  drift_G_.z() = 0.0;

  const bool calibrate = options_.calibration_pose != "none";
  if (calibrate) {
    model::ReferencePose rp = model::reference_pose(m, heading_, o_G_);
    if (options_.calibration_pose == "tpose") {
      // Abduction of the upper arms about their X (forward) axes: right -90 deg, left +90 deg (the arm's -Y axis
      // turns to +Z, the right, and to -Z, the left): cmu_to_human23.yaml's calibration_pose.
      for (const auto& [name, angle] : {std::pair{"RightUpperArm", -0.5 * kPi}, std::pair{"LeftUpperArm", 0.5 * kPi}}) {
        const std::optional<model::SegmentIndex> seg = m.find_segment(name);
        if (!seg) {
          throw std::invalid_argument(
              fmt::format("SessionTruth: a tpose needs the segment {}, which model {} lacks", name, m.name()));
        }
        Quaterniond& q = rp.q_parent_child[seg->slot()];
        q = (q * Quaterniond(Eigen::AngleAxisd(angle, Vector3d::UnitX()))).normalized();
      }
    }
    model::PoseData pose(m);
    model::forward_kinematics(m, rp.p_G_root, rp.q_parent_child, pose);
    if (floor.empty()) floor = m.contact_candidates();
    double lowest = std::numeric_limits<double>::infinity();
    for (const model::LandmarkIndex l : floor) lowest = std::min(lowest, model::landmark_position(m, pose, l).z());
    const double shift = std::isfinite(lowest) ? -lowest : 0.0;
    cal_.assign(n, SegmentState{});
    phi_.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      cal_[i].q_GB = pose.q_GB[i];
      cal_[i].p_G = pose.p_G[i] + Vector3d(0.0, 0.0, shift);
      phi_[i] = math::log_quat(cal_[i].q_GB.conjugate() * s0[i].q_GB);
    }
    root_delta_ = s0[0].p_G - cal_[0].p_G;
    t_cal_ = options_.calibration_s;
    t_motion_ = t_cal_ + options_.transition_s;
    if (t_cal_ > 0.0) phases_.push_back({options_.calibration_pose, 0.0, t_cal_});
    phases_.push_back({"transition", t_cal_, t_motion_});
  }
  // The motion lasts until tau reaches the clip's end: tau = T_r I5(u) on the ramp, then t_m - T_r / 2.
  const double ramp = options_.ramp_s;
  double t_m = t_clip;
  if (ramp > 0.0 && t_clip >= 0.5 * ramp) {
    t_m = t_clip + 0.5 * ramp;
  } else if (ramp > 0.0) {  // the clip ends within the ramp: bisection on the increasing I5
    double lo = 0.0, hi = 1.0;
    for (int it = 0; it < 100; ++it) {
      const double mid = 0.5 * (lo + hi);
      (ramp * smoothstep5_integral(mid) < t_clip ? lo : hi) = mid;
    }
    t_m = 0.5 * (lo + hi) * ramp;
  }
  t_end_ = t_motion_ + t_m;
  if (options_.until == "path" && path_ && path_->duration_s() > t_m) {
    // The stop ramp mirrors the start ramp: tau' = 1 - S5((t_m - t_clip) / T_r) reaches tau = t_clip at rest at
    // t_m = t_clip + T_r (the start ramp lags T_r / 2, the stop ramp catches up T_r / 2).
    if (!(ramp > 0.0) || t_clip < ramp) {
      throw std::invalid_argument(fmt::format(
          "SessionTruth: session.until path needs a clip of at least ramp_s = {} s to slow to rest (the clip lasts {} "
          "s)", ramp, t_clip));
    }
    t_hold_ = t_clip;
    phases_.push_back({"motion", t_motion_, t_motion_ + t_clip + ramp});
    t_end_ = t_motion_ + std::max(path_->duration_s(), t_clip + ramp);
    if (t_end_ > t_motion_ + t_clip + ramp) phases_.push_back({"hold", t_motion_ + t_clip + ramp, t_end_});
    return;
  }
  phases_.push_back({"motion", t_motion_, t_end_});
}

void SessionTruth::warp(double t_m, double& tau, double& dtau, double& ddtau) const {
  const double ramp = options_.ramp_s;
  if (ramp <= 0.0) {
    tau = t_m;
    dtau = 1.0;
    ddtau = 0.0;
    return;
  }
  double s = 0.0, ds = 0.0, dds = 0.0;
  smoothstep5(t_m / ramp, s, ds, dds);
  tau = ramp * smoothstep5_integral(t_m / ramp);
  dtau = s;
  ddtau = ds / ramp;
  if (t_hold_ >= 0.0 && t_m > t_hold_) {  // the stop ramp, then rest at the clip's end
    const double u = (t_m - t_hold_) / ramp;
    smoothstep5(u, s, ds, dds);
    tau = (t_hold_ - 0.5 * ramp) + std::min(t_m - t_hold_, ramp) - ramp * smoothstep5_integral(std::min(u, 1.0));
    dtau = 1.0 - s;
    ddtau = -ds / ramp;
    if (u >= 1.0) {
      tau = t_hold_;
      dtau = ddtau = 0.0;
    }
  }
}

double SessionTruth::clip_time(double t_s) const {
  if (t_s < t_motion_) return 0.0;
  double tau = 0.0, dtau = 0.0, ddtau = 0.0;
  warp(t_s - t_motion_, tau, dtau, ddtau);
  return tau;
}

void SessionTruth::evaluate_local(double t_s, std::vector<SegmentState>& out) const {
  const model::SkeletonModel& m = clip_.model();
  const std::size_t n = static_cast<std::size_t>(m.segment_count());
  if (out.size() != n) out.resize(n);
  double tau = 0.0, dtau = 0.0, ddtau = 0.0;
  const bool calibrate = !cal_.empty();
  if (calibrate && t_s < t_cal_) {
    std::copy(cal_.begin(), cal_.end(), out.begin());
  } else if (calibrate && t_s < t_motion_) {
    const double T = options_.transition_s;
    double s = 0.0, ds = 0.0, dds = 0.0;
    smoothstep7((t_s - t_cal_) / T, s, ds, dds);
    ds /= T;
    dds /= T * T;
    for (std::size_t i = 0; i < n; ++i) {
      SegmentState& o = out[i];
      o.q_GB = (cal_[i].q_GB * math::exp_quat(s * phi_[i])).normalized();
      o.w_B = ds * phi_[i];
      o.dw_B = dds * phi_[i];
    }
    out[0].p_G = cal_[0].p_G + s * root_delta_;
    out[0].v_G = ds * root_delta_;
    out[0].a_G = dds * root_delta_;
    propagate_chain(m, out);
  } else {
    warp(t_s - t_motion_, tau, dtau, ddtau);
    clip_.evaluate(tau, out);
    const double dtau2 = dtau * dtau;
    for (SegmentState& o : out) {
      o.a_G = o.a_G * dtau2 + o.v_G * ddtau;
      o.v_G *= dtau;
      o.dw_B = o.dw_B * dtau2 + o.w_B * ddtau;
      o.w_B *= dtau;
      o.w_G *= dtau;
    }
  }
}

void SessionTruth::evaluate(double t_s, std::vector<SegmentState>& out) const {
  evaluate_local(t_s, out);
  if (!path_) return;
  double tau = 0.0, dtau = 0.0, ddtau = 0.0;
  if (t_s >= t_motion_) warp(t_s - t_motion_, tau, dtau, ddtau);
  PathState ps;
  path_->evaluate(t_s - t_motion_, ps);
  CarryMotion c;
  c.c_G = ps.c_G;
  c.dc_G = ps.dc_G;
  c.ddc_G = ps.ddc_G;
  if (path_->heading() == PathHeading::kFollow) {
    c.yaw = ps.psi - heading_;
    c.dyaw = ps.dpsi;
    c.ddyaw = ps.ddpsi;
  }
  c.o_G = o_G_;
  if (path_->carry() == PathCarry::kReplaceHorizontal) {
    c.o_G += tau * drift_G_;
    c.do_G = dtau * drift_G_;
    c.ddo_G = ddtau * drift_G_;
  }
  for (SegmentState& o : out) carry_state(c, o);
}

}  // namespace kt::sim
