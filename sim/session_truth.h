#pragma once
// The truth of a whole capture SESSION around a sequence of clips (docs/session_truth.md): a static calibration
// pose, a smooth transition into the first clip's first frame, the clip started from rest, and, for a sequence (or
// a clip repeated), each next clip placed where the previous one ended and joined to it through rest; optionally a
// path that carries all of it.
//
// Phases (session time t, s):
//   calibration [0, T_c]            the model's calibration pose (npose: model::reference_pose; tpose: the same with
//                                    the upper arms abducted 90 deg about their X axes, RightUpperArm -90 deg,
//                                    LeftUpperArm +90 deg, as in models/mappings/cmu_to_human23.yaml), at the first
//                                    clip start's horizontal root position and heading, the lowest floor landmark at
//                                    z = 0; every velocity, acceleration and rate is zero.
//   transition  [T_c, T_c + T_t]    u = (t - T_c) / T_t, s = S7(u) = 35u^4 - 84u^5 + 70u^6 - 20u^7 (s', s'', s'''
//                                    zero at both ends), per segment phi = Log(q_from^-1 q_to) (from: the
//                                    calibration pose; to: the clip's first frame):
//                                      q_GB = q_from Exp(s phi),  w_B = phi ds/dt,  dw_B = phi d2s/dt2,
//                                    the root origin p = p_from + s (p_to - p_from) (v, a: the same with ds, d2s),
//                                    every other origin by propagate_chain (joints connected exactly).
//   motion      [T_m, t_end]        T_m = T_c + T_t; the clip at the warped time tau(t - T_m), whose rate is
//                                    tau' = S5((t - T_m) / T_r) over the ramp T_r, then 1: the clip starts from rest
//                                    (tau' = tau'' = 0) with continuous velocity and acceleration:
//                                      v = v_clip tau',  a = a_clip tau'^2 + v_clip tau'',
//                                      w_B = w_clip tau',  dw_B = dw_clip tau'^2 + w_clip tau'';
//                                    tau = T_r I5(u) during the ramp (T_r / 2 at its end), then t - T_m - T_r / 2;
//                                    t_end is where tau reaches the clip's end.
// A sequence of clips (or `repeat`, `duration_s`): every clip instance but the last ends with the stop ramp (the
// mirror of the start ramp: tau' = 1 - S5((t_m - T_clip) / T_r), at rest at its last frame at t_m = T_clip + T_r),
// then a `transition` of T_t from its last state to the next instance's first state (the same blend, both ends at
// rest), then that instance's `motion` from its start ramp. Instance k plays its clip over [clip_begin, clip_end]
// (T_clip = clip_end - clip_begin) and is PLACED by a constant rigid motion about the vertical:
//   p' = Rz(yaw_k) (p - b_k) + e_k,  v' = Rz v,  a' = Rz a,  q_GB' = Rz q_GB,  w_G' = Rz w_G,  w_B, dw_B unchanged.
// junction foot_locked (the default): the junction k - 1 -> k is cut at the pair of clip times (A's end within its
// last junction_window_s, B's start within its first) and the floor landmark L planted (below 3 cm, slower than
// 0.25 m/s) in both that minimise the RMS distance of every segment origin and floor landmark after aligning L;
// b_k = (x, y, 0) of L in B at clip_begin, e_k = (x, y, 0) of L in A's placed end, yaw_k = psi_end(L's segment, A
// placed) - psi_start(L's segment, B): the stance foot keeps its place and heading. The transition then blends
// every q_GB as below, builds the chain from a root at rest at the origin, and translates the whole body so that L
// follows P_A + s (P_B - P_A) (P_B - P_A vertical, mm): L stays planted, the root moves round it (v = s' (P_B - P_A)
// - v_L, a = s'' (P_B - P_A) - a_L, exact). Without a common planted landmark, and with junction rest: the whole
// clips, b_k = (x, y, 0) of B's own root start, e_k = (x, y, 0) of A's placed root end, yaw_k = psi_end(k - 1) -
// psi_start(k) (headings of the root's forward axis X_B), the root blended only vertically (both feet slide).
// Instance 0 is not moved (yaw 0, e_0 = b_0) and starts at clip time 0. Heights are the clips' own (each stands on
// z = 0).
// The path (sim/path.h) then carries every state at every t (carry_state): the path time is t - T_m (T_m of the
// first instance), so the calibration and the first transition happen at rest at the path's start; yaw = psi(t) -
// psi_clip for heading follow (psi_clip the first clip's start heading: the body faces the path tangent), 0 for
// fixed; o = e_0, the first clip's horizontal root start, for carry add (the placed clips continue its
// displacement); for replace_horizontal o = r_k + Rz(yaw_k) v_drift tau, the placed straight-line progression of the
// instance k playing (r_k its placed horizontal root start, v_drift its root's horizontal displacement over the
// played clip / T_clip); during the transition into k, o blends from instance k - 1's progression end to r_k with
// the transition's S7 (equal for a rest junction), so o is C2 across junctions.
// With the path's pace gait (Path::pace(), the default of replace_horizontal; docs/session_truth.md, "Pace") the
// path is not timed by its clock but by the clips' progression: during instance k's motion sigma = S_k + |v_k| tau
// (v_k = drift_G) and yaw = psi(sigma) - psi_k (psi_k the heading of v_k, unwrapped), so that c' = Rz v_k tau' = Rz o'
// and a planted foot stays planted; during the transition into k, sigma = E_{k-1} + S7 (S_k - E_{k-1}) and psi_k
// blends from psi_{k-1} with the same S7; with until path the clips repeat until they cover the path and the last one
// ends at rest (no hold).
// Hand touch (hand_touch_s = S > 0, needs a calibration pose; docs/session_truth.md, "Hand touch"): after the
// calibration pose and before the transition into the first clip, three more phases at H = 2 T_t + S:
//   transition  [T_c, T_c + T_t]        from the calibration pose to the first touch pose X(0): the S7 blend above
//                                        (q_GB = q_cal Exp(s phi), w_B = phi ds/dt, dw_B = phi d2s/dt2), clip_index -1;
//   hand_touch  [T_c + T_t, .. + S]     the palms together in front of the chest on a figure eight while the trunk
//                                        turns and leans and the elbows swivel: X(theta(t)), theta the time warp of
//                                        the clips with ramps T_h = min(1 s, S / 3) (theta' = theta'' = 0 at both
//                                        ends, theta_end = S - T_h);
//   transition  [.., .. + T_t]          from X(theta_end) back to the calibration pose (the same blend).
// The clips' times then start H later. The feet, pelvis and legs keep the calibration pose (the root does not
// move); the trunk rotation D(theta) = Rz(gamma) R_right(beta) R_fwd(alpha) (about G's vertical and the body's
// right and forward axes; +-12, +-6, +-4 deg) is shared out along the chain from the root to C (the two hands'
// lowest common segment, T8 in human23): the j-th of n segments turns by (j / n) of each angle, C and everything
// above it (neck, head, shoulders) by all of it. The palms' common point, in C's frame, is
//   P_C(theta) = c_0 + L (0.08 cos w theta, 0.18 sin 2 w theta, 0.25 sin w theta),  w = 2 pi / 4 s,
// c_0 = the shoulder joints' midpoint + L (0.55, -0.28, 0), L = upper arm + forearm length: a figure eight 0.5 L
// wide and 0.36 L high (28 x 20 cm for L = 0.55 m). Both hands take the same orientation in C's frame (fingers
// forward and up by 25 +- 10 deg, thumbs up, the palms facing each other across the sagittal plane), each wrist W =
// P - R_GH p_B(palm), and each arm is solved in closed form: the elbow E on the circle of the shoulder-wrist axis u
// at the law-of-cosines angle, its direction the down-and-out vector perpendicular to u turned about u by the
// swivel +-25 deg; the upper arm and forearm are the rotations that take their joint offsets onto S -> E and E -> W
// with their Z axes on the elbow's hinge (S -> E) x (E -> W) (the elbow a hinge about Z_B, as in ISB flexion). The
// two palm landmarks (RightPalm, LeftPalm) therefore coincide exactly (to rounding, 1e-9 m): the truth has no soft
// tissue; the calibration's closure noise (1 cm) stands for it. w_B and dw_B in the hand_touch phase are central
// differences of X in theta (step h = 1 ms of theta): w_B = theta' Log(X(theta - h)^-1 X(theta + h)) / 2h and dw_B
// = theta'' w_theta + theta'^2 (w_theta(theta + h) - w_theta(theta - h)) / 2h, truncation h^2 / 6 |d3 w / dtheta3|
// (below 1e-6 rad/s and 1e-5 rad/s^2 for this motion, tested against h / 2) and rounding 1e-14 / h^2 (1e-8 rad/s^2):
// far below any gyro's noise; positions are exact and velocities and accelerations follow from w_B, dw_B through
// propagate_chain. std::invalid_argument for a model without the two palms and arm chains, or a path out of reach.
// Every derivative is exact (the hand touch's to the bound above) and every state is continuous with its first two
// derivatives across every phase boundary, so strapdown of the synthesised signals reproduces the truth.
// Foot lock (foot_lock, on by default; docs/session_truth.md, "Foot lock"): each distinct clip is replaced, before
// anything above uses it (junction search, placements, drift, the path's pace), by the clip plus a horizontal root
// translation d(tau) (clip time tau), applied to every segment: p += d, v += d', a += d''. On a grid of h = 1/240 s:
//   w_l = W_z(z_l) W_v(|v_l|)  per floor landmark l (W_z: 1 below 3 cm, linear to 0 at 4 cm; W_v: 1 below
//                               0.25 m/s, linear to 0 at 0.35 m/s; the clip's own contact rule with a soft edge)
//   per foot f (its landmarks by name, Right* / Left*): its contact point's horizontal velocity V_f, the soft
//                               lowest of its weighted landmarks (weights alpha_l = w_l exp(-(z_l - z_low) / 5 mm):
//                               the heel, heel and toe while flat, the toe as it rolls), and W_f = max_l w_l
//   u = -sum_f W_f V_f / max(1, sum_f W_f)   (single support: the stance foot; double support: both feet's mean)
//   d' = G * u                  (a zero-phase Gaussian low-pass, sigma 30 ms: -3 dB at 4.4 Hz)
//   d'' at the nodes by central differences of d', linear between them; d' and d by exact integration of that
//   piecewise-linear d'' (d(0) = 0), so d, d', d'' are continuous and exact derivatives of each other (d''' steps).
// Leg lock (foot_lock_legs, on with foot_lock): per foot f whose landmarks hang below a foot segment with a shank and
// a thigh above it, on the root-locked clip, u_f = -W_f V_f - (1 - W_f) delta_f / 0.1 s (its residual slide in
// stance; a return to the clip's path in swing), low-passed (sigma 15 ms) and integrated as d into delta_f(tau). At every tau the
// leg is solved for its foot moved by delta_f with the foot's orientation kept: the knee angle about its hinge
// (the joint's hinge_axis_B, else the shank's Z) so that the hip-to-ankle distance is the target's (a lengthening is
// saturated softly, tanh, 1 deg short of a straight knee; the knee's share fades in over its first 0.05 rad of
// flexion, a quintic smoothstep, so a straight or hyperextended knee turns at the hip only), then the smallest
// rotation about the hip that points the leg at the target. Thigh and shank are premultiplied by those global
// rotations; their rates add the rotations' own: the solution on the states' and the offset's second-order Taylor
// curves about tau, L(s) = Log(Delta(tau + s) Delta(tau)^-1) at s = +-h, +-2h (h = 0.25 ms), omega and alpha by
// central differences combined by Richardson extrapolation (exact to O(h^4) and rounding); every position follows
// by propagate_chain.
// Stepping transition (with the leg lock and a calibration pose; docs/session_truth.md): in the transition into the
// first clip each leg (thigh and below) whose foot has more than 1 cm to go blends with its own S7 over its window
// (u in [0.1, 0.5] for the longer way, then [0.5, 0.9]; the way covered over w in [0.3, 0.7]) and is lifted by
// turning the thigh forward and the shank back by 0.5 rad x 64 (w (1 - w))^3 about the thigh's lateral axis at
// calibration (exact rates: a fixed axis), so the feet step to the clip's first stance instead of sliding there.
// Only for transition_s >= 1.5 s (a faster step would swing the leg at tens of rad/s); shorter ones slide.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <yaml-cpp/yaml.h>

#include <array>
#include <cstddef>
#include <initializer_list>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "config/config.h"
#include "models/skeleton_model.h"
#include "sim/kinematic_source.h"
#include "sim/motion_truth.h"
#include "sim/path.h"

namespace kt::sim {

struct SessionOptions {
  std::string calibration_pose = "npose";  // npose | tpose | none (none: no calibration and no first transition)
  double calibration_s = 3.0;              // s, static in the calibration pose (>= 0)
  double transition_s = 2.0;               // s, calibration pose to the clip's first frame, and clip to clip (> 0
                                           // unless none with a single clip)
  double ramp_s = 1.0;                     // s, the clips' time-warp ramps from and to rest (> 0 unless none with a
                                           // single clip)
  // clip: the session ends with the last clip. path: when a path outlasts the clips, the last clip slows to rest
  // over ramp_s at its end (the mirror of the start ramp) and the body holds its last pose while the path carries
  // it on to the path's end (a skier's tuck, a skater's glide): phase "hold". Needs a last clip of at least ramp_s.
  std::string until = "clip";
  int repeat = 1;           // passes: the clip sequence is played this many times (>= 1)
  double duration_s = 0.0;  // s, >= 0; > 0: the sequence keeps repeating (clip by clip, after `repeat` passes)
                            // until the session reaches at least this long, and ends at the end of a clip
  // How consecutive clip instances join (docs/session_truth.md, "Junctions"). foot_locked: each junction is cut at
  // a matching pose with a common planted foot landmark (searched over the last / first junction_window_s of the
  // two clips), the next clip is placed so that this landmark and its segment's heading continue, and the blend
  // keeps the landmark planted (the root moves around it). rest: the clips play whole, the next is placed on the
  // root, the blend moves the root only vertically and slides both feet (the behaviour before foot_locked). A
  // junction without a common planted landmark falls back to rest (ClipInstance::anchor < 0).
  std::string junction = "foot_locked";
  double junction_window_s = 1.5;  // s, > 0: the longest stretch cut from a clip's end or start (at most 40 % of
                                   // the clip beyond ramp_s)
  // s, >= 0: after the calibration pose, the palms held together in front of the chest while the arms move, for
  // the hand-touch calibration (phase "hand_touch", between two transitions of transition_s); 0: off. Needs a
  // calibration pose and a model with RightPalm / LeftPalm on arm chains shoulder -> upper arm -> forearm -> hand.
  double hand_touch_s = 0.0;
  // The body the operator declares for the recording's header (kinetrack simulate only; the truth keeps the clip's
  // body): m, 0 = the clip's measured height / arm span. A declared body that differs from the true one makes the
  // calibration from body dimensions imperfect, as on real subjects.
  double declared_height_m = 0.0;
  double declared_arm_span_m = 0.0;
  // Foot lock (docs/session_truth.md, "Foot lock"; on by default since 2026-12-14): every clip's root is translated
  // horizontally by a smooth correction d(t) that cancels the horizontal slide of its floor landmarks in stance (the
  // clip's own contact rule: below 3 cm, slower than 0.25 m/s), so that planted feet stay planted. The whole body
  // moves with the root: orientations, joint angles and heights are unchanged. A mocap clip on the model's segment
  // lengths skates (3.6 cm per stance on the CMU walk): a truth whose planted feet slide is not one any body can
  // produce, and it hid a 5 % stride bias of the engine's toe contacts. false: the clips as captured.
  bool foot_lock = true;
  // With foot_lock, each leg also takes its own share (docs/session_truth.md, "Leg lock"): the root's one translation
  // moves both feet alike, so in double support half of their relative slide stays on each; a two-bone solution of
  // the leg (knee angle, then hip) moves each foot by its own smooth offset, which cancels its remaining slide in
  // stance and decays in swing (time constant 0.1 s). The feet keep the clip's orientations; the thighs and shanks
  // rotate by a few degrees. With a calibration pose the feet also step into the first clip's stance instead of
  // sliding there ("Stepping transition"). false: the root translation alone (the lock before 2026-12-15).
  bool foot_lock_legs = true;
};
const config::Schema<SessionOptions>& session_options_schema();
// Reads the map `node` (e.g. `session:` of a scene file) into `out`; ConfigError at file:line:key for an unknown
// key, a bad value, a negative duration, a repeat below 1, or a zero transition_s / ramp_s with a calibration pose
// or with chaining (repeat > 1 or duration_s > 0).
void load_session_options(const YAML::Node& node, const std::string& file, SessionOptions& out);
// "" when valid, else "key: message".
std::string validate(const SessionOptions& options);

struct SessionPhase {
  std::string label;  // "npose" | "tpose" | "transition" | "hand_touch" | "motion" | "hold"
  double t_start_s = 0.0;
  double t_end_s = 0.0;
  // The clip instance the phase plays (motion, hold) or leads into (transition), 0-based over the unrolled
  // sequence; -1 for the calibration pose, the hand touch and its two transitions.
  int clip_index = -1;
  std::string clip;  // that instance's clip name ("" when unnamed, and for the calibration pose)
};

// Which clip instance plays at a session time, and at which clip time (s).
struct ClipTime {
  int index = 0;
  double t_s = 0.0;
};

// One clip of the unrolled sequence, as placed in the session (G before the path's carry).
struct ClipInstance {
  int index = 0;                   // 0-based over the unrolled sequence
  int source = 0;                  // into the constructor's clips
  std::string name;                // "" when unnamed
  double t_clip_s = 0.0;           // s, the clip time played: clip_end_s - clip_begin_s
  double clip_begin_s = 0.0;       // s, clip time of its first state (> 0 when a foot_locked junction cut its start)
  double clip_end_s = 0.0;         // s, clip time of its last state (< the clip's duration when a junction cut it)
  double t_transition_s = 0.0;     // s, session time at which its transition starts (= t_motion_s without one)
  double t_motion_s = 0.0;         // s, T_m of this instance: its motion (start ramp) begins
  double t_motion_end_s = 0.0;     // s, its motion phase ends (at rest at its last frame when stop_ramp)
  bool stop_ramp = false;          // it ends with the stop ramp (every instance but the last; the last with a hold)
  // The placement p' = Rz(yaw_rad) (p - pivot_G) + start_G (z = 0 in both: a horizontal move).
  double yaw_rad = 0.0;
  Eigen::Vector3d pivot_G = Eigen::Vector3d::Zero();  // m, the clip's own root start, horizontal
  Eigen::Vector3d start_G = Eigen::Vector3d::Zero();  // m, where it is placed: the previous instance's root end
  Eigen::Quaterniond q_yaw = Eigen::Quaterniond::Identity();  // Rz(yaw_rad)
  Eigen::Vector3d drift_G = Eigen::Vector3d::Zero();  // m/s, placed straight-line horizontal drift of the root
  double heading_start_rad = 0.0;  // rad, ccw from north: the root's forward axis at its first frame, placed
  double heading_end_rad = 0.0;    // the same at its last frame
  // The junction INTO this instance (k > 0): the floor landmark held planted through the transition (-1: none, the
  // rest blend), the pose distance of the cut (m, RMS over segment origins and floor landmarks after the
  // alignment), and the placed horizontal root at clip_begin_s (the replace_horizontal carry's o).
  int anchor = -1;                 // model::LandmarkIndex value
  double junction_cost_m = 0.0;
  Eigen::Vector3d root_start_G = Eigen::Vector3d::Zero();
  // The gait pace (a path with pace gait): the path's arc length when this instance's motion starts and ends
  // (sigma = path_sigma_start_m + |drift_G| tau), and the unwrapped heading of drift_G (the root's forward heading
  // for a clip without drift) that the carry turns onto the path's tangent. Zero without the gait pace.
  double path_sigma_start_m = 0.0, path_sigma_end_m = 0.0;
  double drift_heading_rad = 0.0;
};

struct SteppingLegs;  // the legs that step through the calibration transition (session_truth.cpp)

class SessionTruth : public KinematicSource {
 public:
  // A session over a sequence of clips, played in order (the same clip may appear many times), `repeat` times and
  // then, with duration_s > 0, further clips of the sequence until the session lasts duration_s. All clips must
  // have the same model (segments, parents, joint offsets) and outlive the session. `floor`: the landmarks the
  // calibration pose stands on (empty: every contact-candidate landmark). `names`: one per clip (phases, instances)
  // or empty. std::invalid_argument for no clip, invalid options (validate), a tpose without the arm segments, a clip
  // of zero duration, clips of different models, a chained clip shorter than ramp_s, or zero transition_s / ramp_s
  // with more than one instance.
  SessionTruth(std::vector<const KinematicSource*> clips, const SessionOptions& options,
               std::optional<Path> path = std::nullopt, std::vector<model::LandmarkIndex> floor = {},
               std::vector<std::string> names = {});
  // MotionTruth clips stand on the first clip's floor landmarks (heels and toe tips) and are named by source().
  // (A span, not a vector, so that a braced pair of pointers never matches it through the iterator-pair
  // constructor; a std::vector<const MotionTruth*> converts.)
  SessionTruth(std::span<const MotionTruth* const> clips, const SessionOptions& options,
               std::optional<Path> path = std::nullopt);
  // The same for a braced list: SessionTruth({&walk, &run}, options).
  SessionTruth(std::initializer_list<const MotionTruth*> clips, const SessionOptions& options,
               std::optional<Path> path = std::nullopt)
      : SessionTruth(std::span<const MotionTruth* const>(clips.begin(), clips.size()), options, std::move(path)) {}
  // The one-clip sessions.
  SessionTruth(const KinematicSource& clip, const SessionOptions& options, std::optional<Path> path = std::nullopt,
               std::vector<model::LandmarkIndex> floor = {});
  SessionTruth(const MotionTruth& clip, const SessionOptions& options, std::optional<Path> path = std::nullopt);

  const model::SkeletonModel& model() const override { return clips_.front()->model(); }
  double t_end_s() const override { return t_end_; }
  // Allocation-free with a reused vector, O(segments) (the phase by binary search over the phase starts).
  void evaluate(double t_s, std::vector<SegmentState>& out) const override;
  // The same before the path's carry: the body in the frame the path carries (the ground a skier or skater stands
  // on, level at z = 0). Contact truth and insole loads are defined in it. Without a path it equals evaluate().
  void evaluate_local(double t_s, std::vector<SegmentState>& out) const;
  // The body over the ground its feet stand on, where contact truth, insole loads and the skate report are
  // defined: with a replace_horizontal path the world (evaluate() less the path's height c_z, so that a walk over a
  // hill still stands on z = 0), else the carried ground (evaluate_local: a skier's snow, a skater's ice).
  void evaluate_ground(double t_s, std::vector<SegmentState>& out) const;
  // Whether the path's arc length follows the clips' progression (Path::pace() gait).
  bool gait_pace() const { return path_ && path_->pace() == PathPace::kGait; }

  const SessionOptions& options() const { return options_; }
  const std::optional<Path>& path() const { return path_; }
  const std::vector<SessionPhase>& phases() const { return phases_; }
  const std::vector<ClipInstance>& instances() const { return instances_; }
  double motion_start_s() const { return instances_.front().t_motion_s; }  // T_m of the first instance
  // The instance playing at session time t_s and its clip time: {0, 0} before the first motion, {k, 0} during the
  // transition into instance k, {k, tau_k(t_s - T_m,k)} during its motion (and the hold).
  ClipTime clip_at(double t_s) const;
  // The first clip's start heading (rad, ccw from north: the root's forward axis at clip time 0) and horizontal
  // start: the references of the path's carry.
  double clip_heading_rad() const { return instances_.front().heading_start_rad; }
  const Eigen::Vector3d& clip_start_G() const { return instances_.front().start_G; }
  // The calibration pose before the path's carry (G; at rest; empty with calibration_pose none).
  const std::vector<SegmentState>& calibration_states() const { return cal_; }
  // The hand touch's palms-together window [start, end] (s; both 0 without one).
  double hand_touch_start_s() const { return touch_ ? touch_->t_touch : 0.0; }
  double hand_touch_end_s() const { return touch_ ? touch_->t_return : 0.0; }

 private:
  enum class Kind { kCalibration, kHandTouch, kTransition, kMotion };  // kMotion also for the hold
  // One arm of the hand touch: segment slots, its palm landmark, the lengths and unit directions of the forearm's
  // offset in the upper arm and of the hand's in the forearm, the shoulder joint in C's frame, and its side.
  struct TouchArm {
    std::size_t upper = 0, fore = 0, hand = 0;
    Eigen::Vector3d palm_B = Eigen::Vector3d::Zero();
    double l_upper = 0.0, l_fore = 0.0;
    Eigen::Vector3d a_upper = Eigen::Vector3d::Zero(), a_fore = Eigen::Vector3d::Zero();
    Eigen::Vector3d shoulder_C = Eigen::Vector3d::Zero();
    double lateral = 1.0;  // +1 right (+Z of C), -1 left
  };
  struct HandTouch {
    double t0 = 0.0, t_touch = 0.0, t_return = 0.0, t1 = 0.0;  // s: approach, palms together, return, end
    double ramp = 0.0;       // s, theta's ramps T_h
    double theta_end = 0.0;  // s of theta
    double heading = 0.0;    // rad, the calibration pose's heading
    std::size_t common = 0;  // C's slot
    std::vector<std::size_t> trunk_path;  // slots from the root (excluded) to C (included)
    std::vector<double> share;            // per segment: its share of the trunk rotation
    std::array<TouchArm, 2> arm;          // right, left
    Eigen::Vector3d centre_C = Eigen::Vector3d::Zero();  // c_0
    double reach = 0.0;                   // m, L
    std::vector<Eigen::Vector3d> phi_in, phi_out;  // per segment, the two blends
  };
  void build_hand_touch(double heading_rad);
  void touch_pose(double theta, std::vector<Eigen::Quaterniond>& q) const;
  void touch_state(double t_s, std::vector<SegmentState>& out) const;
  struct PhaseRef {
    Kind kind = Kind::kMotion;
    int instance = 0;
  };
  std::size_t phase_at(double t_s) const;
  void warp(const ClipInstance& c, double t_m, double& tau, double& dtau, double& ddtau) const;
  void push_phase(const std::string& label, double t0, double t1, Kind kind, int instance);
  void carry_motion(double t_s, CarryMotion& cm) const;

  std::vector<const KinematicSource*> clips_;  // with foot_lock: the foot-locked clips (owned by locked_)
  std::vector<std::shared_ptr<const KinematicSource>> locked_;
  std::shared_ptr<const SteppingLegs> stepping_;  // with foot_lock_legs and a calibration pose; else null
  void step_feet(double u, std::vector<SegmentState>& out) const;
  SessionOptions options_;
  std::optional<Path> path_;
  std::vector<SessionPhase> phases_;
  std::vector<double> phase_start_;  // phases_[j].t_start_s
  std::vector<PhaseRef> phase_ref_;  // per phase
  std::vector<ClipInstance> instances_;
  double t_end_ = 0.0;
  std::vector<SegmentState> cal_;  // calibration pose, at rest
  std::optional<HandTouch> touch_;
  // Per instance k, the transition into it (k = 0: from the calibration pose; unused without one), flattened
  // [k * segments + i]: the start orientation and phi = Log(q_from^-1 q_to); per instance the root's start and
  // p_to - p_from.
  std::vector<Eigen::Quaterniond> from_q_;
  std::vector<Eigen::Vector3d> phi_;
  std::vector<Eigen::Vector3d> from_root_, root_delta_;
  // Per instance with an anchor: its landmark's position at the transition's start and end - start (placed).
  std::vector<Eigen::Vector3d> anchor_from_, anchor_delta_;
};

// How physically valid a session's truth is where contact-based estimates look (docs/session_truth.md, "Foot skate
// and junctions"), from evaluate_ground (the ground the feet stand on) sampled at rate_hz over the floor landmarks `floor`
// (heels and toe tips).
struct JunctionReport {
  int instance = 0;              // the instance the junction leads into (>= 1)
  double t_start_s = 0.0;        // s, the previous instance's stop ramp begins
  double t_end_s = 0.0;          // s, this instance's start ramp ends
  std::string anchor;            // the landmark held planted ("" for a rest junction)
  double cost_m = 0.0;           // the cut's pose distance (ClipInstance::junction_cost_m)
  // Over the transition phase, of every floor landmark below 3 cm at its start and at its end (a foot in stance
  // before and after): the largest horizontal speed, and the largest horizontal distance from its start position.
  double stance_speed_max_mps = 0.0;
  double stance_slide_max_m = 0.0;
  // Over [t_start_s, t_end_s]: the root origin's largest acceleration and speed.
  double root_accel_max_mps2 = 0.0;
  double root_speed_max_mps = 0.0;
  double root_accel_transition_max_mps2 = 0.0;  // the same over the transition phase only (the blend itself)
};
struct FootSkate {
  // Over the motion phases, floor landmarks in contact by the contact truth's rule (below 3 cm, slower than
  // 0.25 m/s, in the ground frame): contact time, the horizontal speed's RMS, 95th percentile and maximum, and per
  // stance (a run of contact samples of one landmark, at least 0.1 s) the horizontal distance slid.
  double contact_s = 0.0;
  int stances = 0;
  double speed_rms_mps = 0.0, speed_p95_mps = 0.0, speed_max_mps = 0.0;
  double slide_median_m = 0.0, slide_p95_m = 0.0, slide_max_m = 0.0;
  // Over the same phases, floor landmarks in stance in the clip's own frame (evaluate_local: below 3 cm, slower
  // than 0.25 m/s there): that time, and their horizontal speed over the ground (evaluate_ground): RMS, 95th
  // percentile, maximum. A carry that slides planted feet shows here (its sliding feet leave the contact above);
  // without a path, or on a carried ground (add), these equal the contact figures above.
  double clip_stance_s = 0.0;
  double stance_speed_rms_mps = 0.0, stance_speed_p95_mps = 0.0, stance_speed_max_mps = 0.0;
};
struct SkateReport {
  std::vector<JunctionReport> junctions;
  FootSkate motion;
};
SkateReport skate_report(const SessionTruth& session, const std::vector<model::LandmarkIndex>& floor,
                         double rate_hz);

}  // namespace kt::sim
