#pragma once
// The truth of a whole capture SESSION around a clip (docs/session_truth.md): a static calibration pose, a smooth
// transition into the clip's first frame, the clip started from rest, and optionally a path that carries all of it.
//
// Phases (session time t, s):
//   calibration [0, T_c]            the model's calibration pose (npose: model::reference_pose; tpose: the same with
//                                    the upper arms abducted 90 deg about their X axes, RightUpperArm -90 deg,
//                                    LeftUpperArm +90 deg, as in models/mappings/cmu_to_human23.yaml), at the clip
//                                    start's horizontal root position and heading, the lowest floor landmark at z = 0;
//                                    every velocity, acceleration and rate is zero.
//   transition  [T_c, T_c + T_t]    u = (t - T_c) / T_t, s = S7(u) = 35u^4 - 84u^5 + 70u^6 - 20u^7 (s', s'', s'''
//                                    zero at both ends), per segment phi = Log(q_cal^-1 q_clip(0)):
//                                      q_GB = q_cal Exp(s phi),  w_B = phi ds/dt,  dw_B = phi d2s/dt2,
//                                    the root origin p = p_cal + s (p_clip(0) - p_cal) (v, a: the same with ds, d2s),
//                                    every other origin by propagate_chain (joints connected exactly).
//   motion      [T_m, t_end]        T_m = T_c + T_t; the clip at the warped time tau(t - T_m), whose rate is
//                                    tau' = S5((t - T_m) / T_r) over the ramp T_r, then 1: the clip starts from rest
//                                    (tau' = tau'' = 0) with continuous velocity and acceleration:
//                                      v = v_clip tau',  a = a_clip tau'^2 + v_clip tau'',
//                                      w_B = w_clip tau',  dw_B = dw_clip tau'^2 + w_clip tau'';
//                                    tau = T_r I5(u) during the ramp (T_r / 2 at its end), then t - T_m - T_r / 2;
//                                    t_end is where tau reaches the clip's end.
// The path (sim/path.h) then carries every state at every t (carry_state): the path time is t - T_m, so the
// calibration and the transition happen at rest at the path's start; yaw = psi(t) - psi_clip for heading follow
// (psi_clip the clip's start heading: the body faces the path tangent), 0 for fixed; o = the root's horizontal start
// (carry add) plus, for replace_horizontal, the clip's straight-line drift v_drift tau (v_drift = the root's
// horizontal displacement over the clip / its duration).
// Every derivative is exact and every state is continuous with its first two derivatives across every phase
// boundary, so strapdown of the synthesised signals reproduces the truth.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <yaml-cpp/yaml.h>

#include <optional>
#include <string>
#include <vector>

#include "config/config.h"
#include "models/skeleton_model.h"
#include "sim/kinematic_source.h"
#include "sim/motion_truth.h"
#include "sim/path.h"

namespace kt::sim {

struct SessionOptions {
  std::string calibration_pose = "npose";  // npose | tpose | none (none: no calibration and no transition)
  double calibration_s = 3.0;              // s, static in the calibration pose (>= 0)
  double transition_s = 2.0;               // s, calibration pose to the clip's first frame (> 0 unless none)
  double ramp_s = 1.0;                     // s, the clip's time-warp ramp from rest (> 0 unless none)
  // clip: the session ends with the clip. path: when a path outlasts the clip, the clip slows to rest over ramp_s
  // at its end (the mirror of the start ramp) and the body holds its last pose while the path carries it on to the
  // path's end (a skier's tuck, a skater's glide): phase "hold". Needs a clip of at least ramp_s.
  std::string until = "clip";
};
const config::Schema<SessionOptions>& session_options_schema();
// Reads the map `node` (e.g. `session:` of a scene file) into `out`; ConfigError at file:line:key for an unknown
// key, a bad value, a negative duration, or a zero transition_s / ramp_s with a calibration pose.
void load_session_options(const YAML::Node& node, const std::string& file, SessionOptions& out);
// "" when valid, else "key: message".
std::string validate(const SessionOptions& options);

struct SessionPhase {
  std::string label;  // "npose" | "tpose" | "transition" | "motion" | "hold"
  double t_start_s = 0.0;
  double t_end_s = 0.0;
};

class SessionTruth : public KinematicSource {
 public:
  // `clip` (a human23-like model: a tpose needs RightUpperArm and LeftUpperArm) must outlive the session. `floor`:
  // the landmarks the calibration pose stands on (empty: every contact-candidate landmark). std::invalid_argument
  // for invalid options (validate), a tpose without the arm segments, or a clip of zero duration.
  SessionTruth(const KinematicSource& clip, const SessionOptions& options, std::optional<Path> path = std::nullopt,
               std::vector<model::LandmarkIndex> floor = {});
  // A MotionTruth stands on its mapping's floor landmarks (heels and toe tips).
  SessionTruth(const MotionTruth& clip, const SessionOptions& options, std::optional<Path> path = std::nullopt);

  const model::SkeletonModel& model() const override { return clip_.model(); }
  double t_end_s() const override { return t_end_; }
  void evaluate(double t_s, std::vector<SegmentState>& out) const override;
  // The same before the path's carry: the body in the frame the path carries (the ground a skier or skater stands
  // on, level at z = 0). Contact truth and insole loads are defined in it. Without a path it equals evaluate().
  void evaluate_local(double t_s, std::vector<SegmentState>& out) const;

  const SessionOptions& options() const { return options_; }
  const std::optional<Path>& path() const { return path_; }
  const std::vector<SessionPhase>& phases() const { return phases_; }
  double motion_start_s() const { return t_motion_; }  // T_m
  // The clip time played at session time t_s: 0 before the motion phase, tau(t_s - T_m) during it.
  double clip_time(double t_s) const;
  // The clip's start heading (rad, ccw from north: the root's forward axis at clip time 0) and horizontal start.
  double clip_heading_rad() const { return heading_; }
  const Eigen::Vector3d& clip_start_G() const { return o_G_; }
  // The calibration pose before the path's carry (G; at rest).
  const std::vector<SegmentState>& calibration_states() const { return cal_; }

 private:
  void warp(double t_m, double& tau, double& dtau, double& ddtau) const;

  const KinematicSource& clip_;
  SessionOptions options_;
  std::optional<Path> path_;
  std::vector<SessionPhase> phases_;
  double t_cal_ = 0.0, t_motion_ = 0.0, t_end_ = 0.0;
  double t_hold_ = -1.0;  // motion time at which the stop ramp starts (the clip's end); < 0: no stop ramp
  double heading_ = 0.0;
  Eigen::Vector3d o_G_ = Eigen::Vector3d::Zero();      // the root's horizontal start (z = 0)
  Eigen::Vector3d drift_G_ = Eigen::Vector3d::Zero();  // m/s, the clip's straight-line horizontal drift
  std::vector<SegmentState> cal_;                      // calibration pose, at rest
  std::vector<Eigen::Vector3d> phi_;                   // per segment, Log(q_cal^-1 q_clip(0))
  Eigen::Vector3d root_delta_ = Eigen::Vector3d::Zero();  // p_clip(0) - p_cal of the root
};

}  // namespace kt::sim
