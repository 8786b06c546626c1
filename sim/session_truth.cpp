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

// The unrolled sequence is bounded (30 minutes of 2 s clips with 2 s transitions is ~450 instances).
constexpr long long kMaxInstances = 100000;

// The heading (rad, ccw from north) of a body's forward axis X_B.
double forward_heading(const Quaterniond& q_GB) {
  const Vector3d f = q_GB * Vector3d::UnitX();
  return std::atan2(f.y(), f.x());
}

Vector3d horizontal(const Vector3d& p) { return {p.x(), p.y(), 0.0}; }

// The constant placement of a clip instance: p' = R (p - pivot) + start, v, a, w_G rotated, q_GB' = q_yaw q_GB.
void place(const Eigen::Matrix3d& R, const ClipInstance& c, SegmentState& s) {
  s.p_G = R * (s.p_G - c.pivot_G) + c.start_G;
  s.v_G = R * s.v_G;
  s.a_G = R * s.a_G;
  s.q_GB = (c.q_yaw * s.q_GB).normalized();
  s.w_G = R * s.w_G;
}

// "" when b is a, else why not: the segments, parents and joint offsets (1e-9 m: loaded from the same model file
// with the same body dimensions they are equal to rounding) must match, or the joints would jump at a junction.
std::string model_mismatch(const model::SkeletonModel& a, const model::SkeletonModel& b) {
  if (&a == &b) return "";
  if (a.segment_count() != b.segment_count()) {
    return fmt::format("{} segments against {}", b.segment_count(), a.segment_count());
  }
  for (std::size_t i = 0; i < a.segments().size(); ++i) {
    const model::Segment &x = a.segments()[i], &y = b.segments()[i];
    if (x.name != y.name || x.parent != y.parent) {
      return fmt::format("segment {} is {} (parent {}) against {} (parent {})", i, y.name, y.parent.value, x.name,
                         x.parent.value);
    }
    if ((x.joint_offset_parent - y.joint_offset_parent).norm() > 1e-9) {
      return fmt::format("the joint offset of {} differs by {:.3g} m (another body size: build every clip with the "
                         "same body dimensions)",
                         x.name, (x.joint_offset_parent - y.joint_offset_parent).norm());
    }
  }
  return "";
}

std::vector<const KinematicSource*> sources_of(std::span<const MotionTruth* const> clips) {
  return {clips.begin(), clips.end()};
}
std::vector<model::LandmarkIndex> floor_of(std::span<const MotionTruth* const> clips) {
  if (clips.empty() || clips.front() == nullptr) return {};
  return clips.front()->floor_landmarks();
}
std::vector<std::string> names_of(std::span<const MotionTruth* const> clips) {
  std::vector<std::string> names;
  for (const MotionTruth* c : clips) names.push_back(c ? c->source() : "");
  return names;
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
          .add("transition_s", &O::transition_s, "s", "calibration pose to the clip's first frame, and clip to clip",
               {0.0, 1e6})
          .add("ramp_s", &O::ramp_s, "s", "the clips' time-warp ramps from rest to their own speed and back",
               {0.0, 1e6})
          .add("until", &O::until,
               "clip: the session ends with the last clip; path: the body slows to rest and holds its last pose "
               "until the path ends",
               {"clip", "path"})
          .add("repeat", &O::repeat, "passes", "times the clip sequence is played", {1.0, 1e5})
          .add("duration_s", &O::duration_s, "s",
               "0: off; else the sequence repeats until the session lasts at least this, ending at a clip's end",
               {0.0, 1e6});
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
  if (o.repeat > 1 || o.duration_s > 0.0) {
    if (!(o.transition_s > 0.0)) {
      return "transition_s: must be positive to chain clips (repeat > 1 or duration_s > 0: the next clip would jump "
             "in)";
    }
    if (!(o.ramp_s > 0.0)) {
      return "ramp_s: must be positive to chain clips (repeat > 1 or duration_s > 0: a clip must slow to rest "
             "before the next)";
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
    : SessionTruth(std::vector<const KinematicSource*>{&clip}, options, std::move(path), clip.floor_landmarks(),
                   {clip.source()}) {}

SessionTruth::SessionTruth(const KinematicSource& clip, const SessionOptions& options, std::optional<Path> path,
                           std::vector<model::LandmarkIndex> floor)
    : SessionTruth(std::vector<const KinematicSource*>{&clip}, options, std::move(path), std::move(floor)) {}

SessionTruth::SessionTruth(std::span<const MotionTruth* const> clips, const SessionOptions& options,
                           std::optional<Path> path)
    : SessionTruth(sources_of(clips), options, std::move(path), floor_of(clips), names_of(clips)) {}

SessionTruth::SessionTruth(std::vector<const KinematicSource*> clips, const SessionOptions& options,
                           std::optional<Path> path, std::vector<model::LandmarkIndex> floor,
                           std::vector<std::string> names)
    : clips_(std::move(clips)), options_(options), path_(std::move(path)) {
  if (clips_.empty()) throw std::invalid_argument("SessionTruth: no clip to play");
  for (std::size_t k = 0; k < clips_.size(); ++k) {
    if (clips_[k] == nullptr) throw std::invalid_argument(fmt::format("SessionTruth: clip {} is null", k));
  }
  if (!names.empty() && names.size() != clips_.size()) {
    throw std::invalid_argument(
        fmt::format("SessionTruth: {} names for {} clips (one per clip, or none)", names.size(), clips_.size()));
  }
  names.resize(clips_.size());
  if (const std::string problem = validate(options_); !problem.empty()) {
    throw std::invalid_argument("SessionTruth: session." + problem);
  }
  const model::SkeletonModel& m = clips_.front()->model();
  const std::size_t n = static_cast<std::size_t>(m.segment_count());
  const auto label = [&](std::size_t k) {
    return names[k].empty() ? fmt::format("clip {}", k) : fmt::format("clip {} ({})", k, names[k]);
  };

  // Per distinct clip: its first and last states, start heading, horizontal start and straight-line drift.
  struct Source {
    std::vector<SegmentState> s0, s1;
    double t_clip = 0.0, heading0 = 0.0;
    Vector3d o = Vector3d::Zero(), drift = Vector3d::Zero();
  };
  std::vector<Source> src(clips_.size());
  for (std::size_t k = 0; k < clips_.size(); ++k) {
    const KinematicSource& c = *clips_[k];
    Source& s = src[k];
    s.t_clip = c.t_end_s();
    if (!(s.t_clip > 0.0) || !std::isfinite(s.t_clip)) {
      throw std::invalid_argument(fmt::format("SessionTruth: {} lasts {} s; it needs a positive duration", label(k),
                                              s.t_clip));
    }
    if (const std::string why = model_mismatch(m, c.model()); !why.empty()) {
      throw std::invalid_argument(
          fmt::format("SessionTruth: {} has another model than clip 0 ({}): {}", label(k), m.name(), why));
    }
    c.evaluate(0.0, s.s0);
    c.evaluate(s.t_clip, s.s1);
    s.heading0 = forward_heading(s.s0[0].q_GB);
    s.o = horizontal(s.s0[0].p_G);
    s.drift = horizontal(s.s1[0].p_G - s.s0[0].p_G) / s.t_clip;
  }

  const bool calibrate = options_.calibration_pose != "none";
  if (calibrate) {
    model::ReferencePose rp;
    try {
      rp = model::calibration_pose(m, options_.calibration_pose, src[0].heading0, src[0].o);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(std::string("SessionTruth: ") + e.what());
    }
    model::PoseData pose(m);
    model::forward_kinematics(m, rp.p_G_root, rp.q_parent_child, pose);
    if (floor.empty()) floor = m.contact_candidates();
    double lowest = std::numeric_limits<double>::infinity();
    for (const model::LandmarkIndex l : floor) lowest = std::min(lowest, model::landmark_position(m, pose, l).z());
    const double shift = std::isfinite(lowest) ? -lowest : 0.0;
    cal_.assign(n, SegmentState{});
    for (std::size_t i = 0; i < n; ++i) {
      cal_[i].q_GB = pose.q_GB[i];
      cal_[i].p_G = pose.p_G[i] + Vector3d(0.0, 0.0, shift);
    }
  }

  // ---- the unrolled sequence and its times ----
  const double ramp = options_.ramp_s, T_t = options_.transition_s;
  const int pass = static_cast<int>(clips_.size());
  const long long passes = static_cast<long long>(options_.repeat) * pass;
  if (passes > kMaxInstances) {
    throw std::invalid_argument(fmt::format("SessionTruth: session.repeat: {} passes of {} clips exceed {} clip "
                                            "instances", options_.repeat, pass, kMaxInstances));
  }
  // The motion of an instance without the stop ramp lasts until tau reaches the clip's end: tau = T_r I5(u) on the
  // ramp, then t_m - T_r / 2; with the stop ramp T_clip + T_r (the start ramp lags T_r / 2, the stop ramp catches
  // up T_r / 2).
  const auto open_end = [&](double t_clip) {
    if (!(ramp > 0.0)) return t_clip;
    if (t_clip >= 0.5 * ramp) return t_clip + 0.5 * ramp;
    double lo = 0.0, hi = 1.0;  // the clip ends within the ramp: bisection on the increasing I5
    for (int it = 0; it < 100; ++it) {
      const double mid = 0.5 * (lo + hi);
      (ramp * smoothstep5_integral(mid) < t_clip ? lo : hi) = mid;
    }
    return 0.5 * (lo + hi) * ramp;
  };
  double t_m = calibrate ? options_.calibration_s + T_t : 0.0;
  for (int k = 0;; ++k) {
    ClipInstance c;
    c.index = k;
    c.source = k % pass;
    c.name = names[static_cast<std::size_t>(c.source)];
    c.t_clip_s = src[static_cast<std::size_t>(c.source)].t_clip;
    c.t_motion_s = t_m;
    c.t_transition_s = k > 0 ? t_m - T_t : (calibrate ? options_.calibration_s : t_m);
    c.t_motion_end_s = t_m + open_end(c.t_clip_s);
    instances_.push_back(c);
    const bool more = k + 1 < passes || (options_.duration_s > 0.0 && c.t_motion_end_s < options_.duration_s);
    if (!more) break;
    // Another instance follows: this one slows to rest at its last frame.
    if (!(ramp > 0.0) || !(T_t > 0.0)) {
      throw std::invalid_argument("SessionTruth: chaining clips needs positive session.ramp_s and transition_s");
    }
    if (c.t_clip_s < ramp) {
      throw std::invalid_argument(fmt::format(
          "SessionTruth: {} lasts {} s, less than session.ramp_s = {} s: it cannot slow to rest before the next clip",
          label(static_cast<std::size_t>(c.source)), c.t_clip_s, ramp));
    }
    if (k + 1 >= kMaxInstances) {
      throw std::invalid_argument(fmt::format(
          "SessionTruth: session.duration_s = {} s needs more than {} clip instances", options_.duration_s,
          kMaxInstances));
    }
    instances_.back().stop_ramp = true;
    instances_.back().t_motion_end_s = t_m + c.t_clip_s + ramp;
    t_m = instances_.back().t_motion_end_s + T_t;
  }
  ClipInstance& last = instances_.back();
  const double t_m0 = instances_.front().t_motion_s;
  t_end_ = last.t_motion_end_s;
  bool hold = false;
  if (options_.until == "path" && path_ && path_->duration_s() > t_end_ - t_m0) {
    // The last clip slows to rest with the stop ramp and holds its last frame to the path's end.
    if (!(ramp > 0.0) || last.t_clip_s < ramp) {
      throw std::invalid_argument(fmt::format(
          "SessionTruth: session.until path needs a clip of at least ramp_s = {} s to slow to rest (the clip lasts {} "
          "s)", ramp, last.t_clip_s));
    }
    last.stop_ramp = true;
    last.t_motion_end_s = last.t_motion_s + last.t_clip_s + ramp;
    t_end_ = std::max(t_m0 + path_->duration_s(), last.t_motion_end_s);
    hold = t_end_ > last.t_motion_end_s;
  }

  // ---- placements and the transitions into each instance ----
  const std::size_t count = instances_.size();
  from_q_.assign(count * n, Quaterniond::Identity());
  phi_.assign(count * n, Vector3d::Zero());
  from_root_.assign(count, Vector3d::Zero());
  root_delta_.assign(count, Vector3d::Zero());
  std::vector<SegmentState> a_end, b_start, b_end;
  for (std::size_t k = 0; k < count; ++k) {
    ClipInstance& c = instances_[k];
    const Source& s = src[static_cast<std::size_t>(c.source)];
    c.pivot_G = s.o;
    if (k == 0) {
      c.start_G = s.o;
    } else {
      a_end = b_end;  // instance k - 1's last state, placed
      c.yaw_rad = std::remainder(forward_heading(a_end[0].q_GB) - s.heading0, 2.0 * kPi);
      c.start_G = horizontal(a_end[0].p_G);
      c.q_yaw = Quaterniond(Eigen::AngleAxisd(c.yaw_rad, Vector3d::UnitZ()));
    }
    c.drift_G = c.q_yaw * s.drift;
    b_start = s.s0;
    b_end = s.s1;
    if (k > 0) {
      const Eigen::Matrix3d R = c.q_yaw.toRotationMatrix();
      for (SegmentState& x : b_start) place(R, c, x);
      for (SegmentState& x : b_end) place(R, c, x);
    }
    c.heading_start_rad = forward_heading(b_start[0].q_GB);
    c.heading_end_rad = forward_heading(b_end[0].q_GB);
    if (k == 0 && !calibrate) continue;  // no transition into the first clip
    const std::vector<SegmentState>& from = k == 0 ? cal_ : a_end;
    for (std::size_t i = 0; i < n; ++i) {
      from_q_[k * n + i] = from[i].q_GB;
      phi_[k * n + i] = math::log_quat(from[i].q_GB.conjugate() * b_start[i].q_GB);
    }
    from_root_[k] = from[0].p_G;
    root_delta_[k] = b_start[0].p_G - from[0].p_G;
  }

  // ---- phases ----
  for (std::size_t k = 0; k < count; ++k) {
    const ClipInstance& c = instances_[k];
    const int index = static_cast<int>(k);
    if (k == 0 && calibrate && options_.calibration_s > 0.0) {
      push_phase(options_.calibration_pose, 0.0, options_.calibration_s, Kind::kCalibration, 0);
    }
    if (k > 0 || calibrate) push_phase("transition", c.t_transition_s, c.t_motion_s, Kind::kTransition, index);
    push_phase("motion", c.t_motion_s, c.t_motion_end_s, Kind::kMotion, index);
  }
  if (hold) push_phase("hold", last.t_motion_end_s, t_end_, Kind::kMotion, static_cast<int>(count - 1));
}

void SessionTruth::push_phase(const std::string& label, double t0, double t1, Kind kind, int instance) {
  const bool clip = kind != Kind::kCalibration;
  phases_.push_back({label, t0, t1, clip ? instance : -1,
                     clip ? instances_[static_cast<std::size_t>(instance)].name : std::string()});
  phase_start_.push_back(t0);
  phase_ref_.push_back({kind, instance});
}

std::size_t SessionTruth::phase_at(double t_s) const {
  const auto it = std::upper_bound(phase_start_.begin(), phase_start_.end(), t_s);
  return it == phase_start_.begin() ? 0 : static_cast<std::size_t>(it - phase_start_.begin()) - 1;
}

void SessionTruth::warp(const ClipInstance& c, double t_m, double& tau, double& dtau, double& ddtau) const {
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
  const double t_stop = c.t_clip_s;
  if (c.stop_ramp && t_m > t_stop) {  // the stop ramp, then rest at the clip's end
    const double u = (t_m - t_stop) / ramp;
    smoothstep5(u, s, ds, dds);
    tau = (t_stop - 0.5 * ramp) + std::min(t_m - t_stop, ramp) - ramp * smoothstep5_integral(std::min(u, 1.0));
    dtau = 1.0 - s;
    ddtau = -ds / ramp;
    if (u >= 1.0) {
      tau = t_stop;
      dtau = ddtau = 0.0;
    }
  }
}

ClipTime SessionTruth::clip_at(double t_s) const {
  const PhaseRef& r = phase_ref_[phase_at(t_s)];
  if (r.kind != Kind::kMotion) return {r.instance, 0.0};
  const ClipInstance& c = instances_[static_cast<std::size_t>(r.instance)];
  double tau = 0.0, dtau = 0.0, ddtau = 0.0;
  warp(c, t_s - c.t_motion_s, tau, dtau, ddtau);
  return {r.instance, tau};
}

void SessionTruth::evaluate_local(double t_s, std::vector<SegmentState>& out) const {
  const model::SkeletonModel& m = model();
  const std::size_t n = static_cast<std::size_t>(m.segment_count());
  if (out.size() != n) out.resize(n);
  const PhaseRef& r = phase_ref_[phase_at(t_s)];
  const std::size_t k = static_cast<std::size_t>(r.instance);
  const ClipInstance& c = instances_[k];
  if (r.kind == Kind::kCalibration) {
    std::copy(cal_.begin(), cal_.end(), out.begin());
  } else if (r.kind == Kind::kTransition) {
    const double T = options_.transition_s;
    double s = 0.0, ds = 0.0, dds = 0.0;
    smoothstep7((t_s - c.t_transition_s) / T, s, ds, dds);
    ds /= T;
    dds /= T * T;
    for (std::size_t i = 0; i < n; ++i) {
      SegmentState& o = out[i];
      const Vector3d& phi = phi_[k * n + i];
      o.q_GB = (from_q_[k * n + i] * math::exp_quat(s * phi)).normalized();
      o.w_B = ds * phi;
      o.dw_B = dds * phi;
    }
    out[0].p_G = from_root_[k] + s * root_delta_[k];
    out[0].v_G = ds * root_delta_[k];
    out[0].a_G = dds * root_delta_[k];
    propagate_chain(m, out);
  } else {
    double tau = 0.0, dtau = 0.0, ddtau = 0.0;
    warp(c, t_s - c.t_motion_s, tau, dtau, ddtau);
    clips_[static_cast<std::size_t>(c.source)]->evaluate(tau, out);
    const double dtau2 = dtau * dtau;
    for (SegmentState& o : out) {
      o.a_G = o.a_G * dtau2 + o.v_G * ddtau;
      o.v_G *= dtau;
      o.dw_B = o.dw_B * dtau2 + o.w_B * ddtau;
      o.w_B *= dtau;
      o.w_G *= dtau;
    }
    if (k > 0) {
      const Eigen::Matrix3d R = c.q_yaw.toRotationMatrix();
      for (SegmentState& o : out) place(R, c, o);
    }
  }
}

void SessionTruth::evaluate(double t_s, std::vector<SegmentState>& out) const {
  evaluate_local(t_s, out);
  if (!path_) return;
  const PhaseRef& r = phase_ref_[phase_at(t_s)];
  const ClipInstance& c = instances_[static_cast<std::size_t>(r.instance)];
  double tau = 0.0, dtau = 0.0, ddtau = 0.0;
  if (r.kind == Kind::kMotion) warp(c, t_s - c.t_motion_s, tau, dtau, ddtau);
  PathState ps;
  path_->evaluate(t_s - motion_start_s(), ps);
  CarryMotion cm;
  cm.c_G = ps.c_G;
  cm.dc_G = ps.dc_G;
  cm.ddc_G = ps.ddc_G;
  if (path_->heading() == PathHeading::kFollow) {
    cm.yaw = ps.psi - clip_heading_rad();
    cm.dyaw = ps.dpsi;
    cm.ddyaw = ps.ddpsi;
  }
  // add: the first clip's horizontal start throughout (the placed clips continue its displacement); replace: the
  // placed straight-line progression of the instance playing, which ends where the next one starts.
  cm.o_G = clip_start_G();
  if (path_->carry() == PathCarry::kReplaceHorizontal) {
    cm.o_G = c.start_G + tau * c.drift_G;
    cm.do_G = dtau * c.drift_G;
    cm.ddo_G = ddtau * c.drift_G;
  }
  for (SegmentState& o : out) carry_state(cm, o);
}

}  // namespace kt::sim
