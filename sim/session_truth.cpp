#include "sim/session_truth.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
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

// ---- foot_locked junctions ----
// A floor landmark is planted at a clip frame when it is below kPlantedHeight and slower than kPlantedSpeed (the
// contact truth's thresholds, sim/aiding/contact_truth.h); the clip stands on z = 0.
constexpr double kPlantedHeight = 0.03;   // m
constexpr double kPlantedSpeed = 0.25;    // m/s
constexpr double kJunctionStep = 1.0 / 60.0;  // s, the search grid over the clips' ends and starts
// m per s of clip cut: among poses that match equally well, keep more of the clips (1 cm per s cut).
constexpr double kTrimPenalty = 0.01;
constexpr double kGrazeHeight = 0.04;     // m, the foot lock's height edge (kPlantedHeight + 1 cm)

// One candidate cut: the key points (segment origins, then floor landmarks) and per floor landmark whether it is
// planted, its position and its segment's heading.
struct JunctionFrame {
  double t = 0.0;
  std::vector<Vector3d> key;
  std::vector<char> planted;
  std::vector<Vector3d> landmark;
  std::vector<double> heading;
  // A floor landmark near the floor (below kGrazeHeight) but faster than kPlantedSpeed: a heel strike's end, a toe
  // skimming the floor in swing. A cut there freezes that foot at the floor through the transition (both ends are at
  // rest) and the next instance's ramp then plays its motion slowly: a slide along the floor at walking-stance speed
  // that no contact rule can tell from a planted foot (the CMU walk's right heel: 7 cm per junction).
  bool grazing = false;
};

JunctionFrame junction_frame(const KinematicSource& clip, const std::vector<model::LandmarkIndex>& floor, double t,
                             std::vector<SegmentState>& scratch) {
  const model::SkeletonModel& m = clip.model();
  clip.evaluate(t, scratch);
  JunctionFrame f;
  f.t = t;
  for (const SegmentState& x : scratch) f.key.push_back(x.p_G);
  for (const model::LandmarkIndex l : floor) {
    const model::Landmark& lm = m.landmark(l);
    const SegmentState& seg = scratch[lm.segment.slot()];
    const PointState ps = point_state(seg, lm.p_B);
    f.key.push_back(ps.p_G);
    f.landmark.push_back(ps.p_G);
    f.planted.push_back(ps.p_G.z() < kPlantedHeight && ps.v_G.norm() < kPlantedSpeed ? 1 : 0);
    f.heading.push_back(forward_heading(seg.q_GB));
    if (ps.p_G.z() < kGrazeHeight && ps.v_G.norm() >= kPlantedSpeed) f.grazing = true;
  }
  return f;
}

struct Junction {
  double t_a = 0.0;  // clip time where A stops
  double t_b = 0.0;  // clip time where B starts
  int anchor = -1;   // index into floor; -1: none planted in both (the rest junction)
  double cost_m = 0.0;
};

// The best cut between A's last window_a seconds and B's first window_b seconds: a floor landmark planted at both
// frames, B turned about the vertical so that the landmark's segment keeps its heading and moved so that the
// landmark stays where it is; the cost is the RMS distance of every key point after that alignment plus
// kTrimPenalty per second cut. Frames where a foot grazes the floor (JunctionFrame::grazing) are cut only when no
// other pair has a common planted landmark. No common planted landmark anywhere: {T_A, 0, -1}.
Junction find_junction(const KinematicSource& a, const KinematicSource& b,
                       const std::vector<model::LandmarkIndex>& floor, double window_a, double window_b) {
  const double T_a = a.t_end_s();
  Junction best{T_a, 0.0, -1, std::numeric_limits<double>::infinity()};
  std::vector<SegmentState> scratch;
  std::vector<JunctionFrame> fa, fb;
  const int na = std::max(0, static_cast<int>(std::floor(window_a / kJunctionStep)));
  const int nb = std::max(0, static_cast<int>(std::floor(window_b / kJunctionStep)));
  for (int i = 0; i <= na; ++i) fa.push_back(junction_frame(a, floor, T_a - i * kJunctionStep, scratch));
  for (int j = 0; j <= nb; ++j) fb.push_back(junction_frame(b, floor, j * kJunctionStep, scratch));
  for (const bool clear : {true, false}) {
  if (!clear && best.anchor >= 0) break;
  for (const JunctionFrame& x : fa) {
    if (clear && x.grazing) continue;
    for (const JunctionFrame& y : fb) {
      if (clear && y.grazing) continue;
      const double trim = kTrimPenalty * ((T_a - x.t) + y.t);
      if (trim >= best.cost_m) continue;
      for (std::size_t l = 0; l < floor.size(); ++l) {
        if (!x.planted[l] || !y.planted[l]) continue;
        const Eigen::Matrix3d R = Eigen::AngleAxisd(x.heading[l] - y.heading[l], Vector3d::UnitZ()).toRotationMatrix();
        const Vector3d pa = horizontal(x.landmark[l]), pb = horizontal(y.landmark[l]);
        double sum = 0.0;
        for (std::size_t j = 0; j < x.key.size(); ++j) sum += (R * (y.key[j] - pb) + pa - x.key[j]).squaredNorm();
        const double cost = std::sqrt(sum / static_cast<double>(x.key.size())) + trim;
        if (cost < best.cost_m) best = {x.t, y.t, static_cast<int>(l), cost};
      }
    }
  }
  }
  if (best.anchor < 0) best = {T_a, 0.0, -1, 0.0};
  else best.cost_m -= kTrimPenalty * ((T_a - best.t_a) + best.t_b);
  return best;
}

// ---- foot lock (header comment, "Foot lock") ----
constexpr double kLockStep = 1.0 / 240.0;       // s, the correction's grid
constexpr double kLockHeightEdge = 0.01;        // m, W_z falls from 1 at kPlantedHeight to 0 this much higher
constexpr double kLockSpeedEdge = 0.10;         // m/s, W_v falls from 1 at kPlantedSpeed to 0 this much faster
constexpr double kLockSigma = 0.030;            // s, the Gaussian low-pass (-3 dB at 0.1325 / sigma = 4.4 Hz)
constexpr double kLockPivotBand = 0.005;        // m, the soft minimum that picks a foot's lowest landmark
constexpr double kStepMin = 0.01;               // m, a foot with less to go in the calibration transition slides
constexpr double kStepFlex = 0.5;               // rad, the stepping thigh's forward turn at mid-step
constexpr double kStepMinTransition = 1.5;      // s: a shorter transition slides (each step would take < 0.6 s)
constexpr double kLegReturn = 0.10;             // s, a leg's offset decays with this time constant off the ground
constexpr double kLegSigma = 0.015;             // s, the legs' low-pass (-3 dB at 8.8 Hz: a heel strike's stop)
constexpr double kLegStencil = 2.5e-4;          // s, the central differences of the legs' rotations
constexpr double kKneeStraightest = 0.99985;    // cos(1 deg): the leg lock never straightens a knee further
constexpr double kKneeFade = 0.05;              // rad, the knee's share of the leg lock fades in over this flexion

// A smooth horizontal offset d(t) from its raw velocity u on the grid j h: the zero-phase Gaussian low-pass of u
// (truncated at 4 sigma, renormalised at the ends) is d' at the nodes, d'' there by central differences (one-sided
// at the ends), and d', d by exact integration of the piecewise-linear d'' (d(0) = 0): d, d', d'' are continuous and
// exact derivatives of each other (d''' steps at the nodes).
class SmoothOffset {
 public:
  SmoothOffset() = default;
  SmoothOffset(const std::vector<Vector3d>& u, double h, double sigma = kLockSigma) : h_(h) {
    const std::size_t nodes = u.size();
    const int half = static_cast<int>(std::ceil(4.0 * sigma / h_));
    std::vector<double> kernel(static_cast<std::size_t>(2 * half + 1));
    for (int i = -half; i <= half; ++i) {
      const double r = i * h_ / sigma;
      kernel[static_cast<std::size_t>(i + half)] = std::exp(-0.5 * r * r);
    }
    std::vector<Vector3d> f(nodes, Vector3d::Zero());
    for (std::size_t j = 0; j < nodes; ++j) {
      double norm = 0.0;
      for (int i = -half; i <= half; ++i) {
        const long long k = static_cast<long long>(j) + i;
        if (k < 0 || k >= static_cast<long long>(nodes)) continue;
        const double kw = kernel[static_cast<std::size_t>(i + half)];
        f[j] += kw * u[static_cast<std::size_t>(k)];
        norm += kw;
      }
      f[j] /= norm;
    }
    a_.assign(nodes, Vector3d::Zero());
    for (std::size_t j = 0; j < nodes; ++j) {
      const std::size_t lo = j == 0 ? 0 : j - 1, hi = std::min(nodes - 1, j + 1);
      a_[j] = (f[hi] - f[lo]) / (static_cast<double>(hi - lo) * h_);
    }
    v_.assign(nodes, Vector3d::Zero());
    d_.assign(nodes, Vector3d::Zero());
    v_[0] = f[0];
    for (std::size_t j = 0; j + 1 < nodes; ++j) {
      v_[j + 1] = v_[j] + 0.5 * h_ * (a_[j] + a_[j + 1]);
      d_[j + 1] = d_[j] + h_ * v_[j] + h_ * h_ * (a_[j] / 3.0 + a_[j + 1] / 6.0);
    }
  }
  const Vector3d& d_node(std::size_t j) const { return d_[j]; }
  const Vector3d& v_node(std::size_t j) const { return v_[j]; }
  // d, d', d'' at t_s (clamped to the grid: before 0 and after its end the offset holds still).
  void at(double t_s, Vector3d& d, Vector3d& v, Vector3d& a) const {
    const std::size_t nodes = d_.size();
    const double t_end = h_ * static_cast<double>(nodes - 1);
    if (!(t_s > 0.0) || t_s >= t_end) {  // NaN lands here too (the clip's own evaluate decides what NaN gives)
      const std::size_t j = t_s >= t_end ? nodes - 1 : 0;
      d = d_[j];
      v = t_s == 0.0 || t_s == t_end ? v_[j] : Vector3d::Zero();
      a = t_s == 0.0 || t_s == t_end ? a_[j] : Vector3d::Zero();
      return;
    }
    const std::size_t j = std::min(nodes - 2, static_cast<std::size_t>(t_s / h_));
    const double r = t_s - static_cast<double>(j) * h_;
    const Vector3d jerk = (a_[j + 1] - a_[j]) / h_;
    a = a_[j] + jerk * r;
    v = v_[j] + a_[j] * r + 0.5 * jerk * r * r;
    d = d_[j] + v_[j] * r + 0.5 * a_[j] * r * r + jerk * r * r * r / 6.0;
  }

 private:
  double h_ = kLockStep;
  std::vector<Vector3d> d_, v_, a_;  // at the nodes j h_
};

// One leg of the leg lock: the foot segment that carries a foot's floor landmarks, the two segments above it (the
// shank, whose origin is the knee, and the thigh, whose origin is the hip) and the knee's hinge axis.
struct LockLeg {
  int foot = -1;                                // the foot group (Right*, Left*)
  model::SegmentIndex thigh, shank, foot_segment;
  Vector3d hinge_B = Vector3d::UnitZ();         // the knee's flexion axis in the shank frame
  double bend = 1.0;                            // the sign of the knee's flexion in the solver's angle (the clip's)
  SmoothOffset delta;                           // the foot's horizontal offset from the root-locked clip
};

// The two-bone solution for a leg whose foot segment must move by delta (the foot keeps its orientation): a change
// beta of the knee angle about its hinge makes the hip-to-ankle distance the target's (reach capped softly below a
// knee 1 deg from straight), then one rotation about the hip, the smallest, points the leg at the target. Returns
// the global rotations that premultiply the thigh's and the shank's orientations; `phi0` gets the clip's knee angle
// in the solver's terms (its sign is the flexion side).
// The leg's joint centres (hip H, knee K, ankle A) and the shank's orientation: what the solution depends on.
struct LegPose {
  Vector3d H, K, A;
  Quaterniond q_shank;
};
LegPose leg_pose(const std::vector<SegmentState>& x, const LockLeg& leg) {
  return {x[leg.thigh.slot()].p_G, x[leg.shank.slot()].p_G, x[leg.foot_segment.slot()].p_G,
          x[leg.shank.slot()].q_GB};
}
// The pose tau seconds on by the states' own Taylor terms to second order (p + v tau + a tau^2 / 2,
// q Exp(w_B tau + dw_B tau^2 / 2)): a smooth curve with the states' exact first and second derivatives at tau = 0.
LegPose leg_pose(const std::vector<SegmentState>& x, const LockLeg& leg, double tau) {
  const auto p = [&](model::SegmentIndex i) {
    const SegmentState& s = x[i.slot()];
    return Vector3d(s.p_G + s.v_G * tau + 0.5 * s.a_G * tau * tau);
  };
  const SegmentState& sh = x[leg.shank.slot()];
  return {p(leg.thigh), p(leg.shank), p(leg.foot_segment),
          (sh.q_GB * math::exp_quat(sh.w_B * tau + 0.5 * sh.dw_B * tau * tau)).normalized()};
}

void solve_leg(const LegPose& x, const LockLeg& leg, const Vector3d& delta, Quaterniond& d_thigh,
               Quaterniond& d_shank, double* phi0_out = nullptr) {
  const Vector3d a = x.K - x.H, b = x.A - x.K, c = a + b, target = c + delta;
  const Vector3d n = (x.q_shank * leg.hinge_B).normalized();
  const Vector3d b_par = n.dot(b) * n, b_perp = b - b_par, nb = n.cross(b);
  const double P = a.dot(b_perp), Q = a.dot(nb), M = std::hypot(P, Q);
  const double phi0 = std::atan2(Q, P);
  if (phi0_out != nullptr) *phi0_out = phi0;
  double beta = 0.0;
  const double flexion = leg.bend * phi0;  // > 0: the knee flexed the clip's usual way
  if (M > 1e-9 && flexion > 0.0) {
    // In y = 1 - cos(beta - phi0), computed so that a knee near straight (y -> 0) loses no precision (the rates are
    // differences of this solution, docs: rounding here is what they carry): y_orig = 1 - P / M = Q^2 / (M (M + P)),
    // the change dy = -(|target|^2 - |c|^2) / 2M with |target|^2 - |c|^2 = (2 c + delta) . delta, and the angle
    // acos(1 - y) = 2 asin(sqrt(y / 2)).
    const double y_orig = P > 0.0 ? Q * Q / (M * (M + P)) : 1.0 - P / M;
    const double dx = (2.0 * c + delta).dot(delta) / (2.0 * M);
    double y_eff = y_orig - dx;
    if (dx > 0.0) {  // lengthening: tanh saturation below the straightest knee (C2 at dx = 0)
      const double room = std::max(0.0, y_orig - (1.0 - kKneeStraightest));
      y_eff = room > 1e-12 ? y_orig - room * std::tanh(dx / room) : y_orig;
    }
    y_eff = std::clamp(y_eff, 0.0, 2.0);
    // The branch that continues the clip's knee (beta = 0 at delta = 0), faded in over the first kKneeFade of
    // flexion (a quintic smoothstep, C2): a straight or hyperextended knee is not bent, only turned at the hip.
    const double r = std::min(1.0, flexion / kKneeFade);
    beta = (phi0 - leg.bend * 2.0 * std::asin(std::sqrt(0.5 * y_eff))) * r * r * r * (10.0 - 15.0 * r + 6.0 * r * r);
  }
  const Quaterniond knee(Eigen::AngleAxisd(beta, n));
  const Vector3d c_new = a + knee * b;
  const Quaterniond hip = Quaterniond::FromTwoVectors(c_new, target);
  d_thigh = hip;
  d_shank = hip * knee;
}

// The legs of a model: for each foot (its floor landmarks, grouped as `foot`), the segment that is (or is above)
// every one of its landmarks' segments, and the two above it. A foot without such a chain (a model without legs)
// has no leg.
std::vector<LockLeg> find_legs(const model::SkeletonModel& m, const std::vector<model::LandmarkIndex>& floor,
                               const std::vector<int>& foot, int feet) {
  std::vector<LockLeg> legs;
  for (int f = 0; f < feet; ++f) {
    std::vector<model::SegmentIndex> segs;
    for (std::size_t l = 0; l < floor.size(); ++l) {
      if (foot[l] == f) segs.push_back(m.landmark(floor[l]).segment);
    }
    const auto above_or_is = [&](model::SegmentIndex up, model::SegmentIndex s) {
      for (; s.valid(); s = m.segment(s).parent) {
        if (s == up) return true;
      }
      return false;
    };
    model::SegmentIndex top;
    for (const model::SegmentIndex s : segs) {
      if (std::all_of(segs.begin(), segs.end(), [&](model::SegmentIndex o) { return above_or_is(s, o); })) top = s;
    }
    if (!top.valid()) continue;
    LockLeg leg;
    leg.foot = f;
    leg.foot_segment = top;
    leg.shank = m.segment(top).parent;
    if (!leg.shank.valid()) continue;
    leg.thigh = m.segment(leg.shank).parent;
    if (!leg.thigh.valid()) continue;
    if (const auto knee = m.proximal_joint(leg.shank); knee && m.joint(*knee).type == model::JointType::kHinge) {
      leg.hinge_B = m.joint(*knee).hinge_axis_B.normalized();
    }
    legs.push_back(leg);
  }
  return legs;
}

// The floor landmarks grouped into feet by their name's side (Right*, Left*; any other landmark is a foot of its
// own): foot[l] per landmark, and the number of feet.
int foot_groups(const model::SkeletonModel& m, const std::vector<model::LandmarkIndex>& floor, std::vector<int>& foot) {
  std::vector<std::string> sides;
  foot.assign(floor.size(), 0);
  for (std::size_t l = 0; l < floor.size(); ++l) {
    const std::string& name = m.landmark(floor[l]).name;
    std::string side = name.rfind("Right", 0) == 0 ? "Right" : name.rfind("Left", 0) == 0 ? "Left" : name;
    const auto it = std::find(sides.begin(), sides.end(), side);
    foot[l] = static_cast<int>(it - sides.begin());
    if (it == sides.end()) sides.push_back(side);
  }
  return static_cast<int>(sides.size());
}

// Moves one leg's foot segment by the offset d (with its first two derivatives dv, da) through the two-bone
// solution, the foot keeping its orientation: premultiplies the thigh's and the shank's orientations and adds the
// rotations' rates. The rates: the solution on the states' and the offset's second-order Taylor curves about t (so
// they carry exactly the first and second derivatives of what the solution depends on), by central differences
// over kLegStencil and twice it, combined by Richardson extrapolation: what is left is the solution's own O(h^4)
// (below 1e-9 rad/s), rounding 1e-16 / h^2 ~ 2e-9 rad/s^2. Positions are the caller's (propagate_chain after all
// legs: every leg reads its own segments only).
void offset_leg(std::vector<SegmentState>& out, const LockLeg& leg, const Vector3d& dd, const Vector3d& dv,
                const Vector3d& da) {
  const double h = kLegStencil;
  constexpr double kOffsets[4] = {-2.0, -1.0, 1.0, 2.0};
  Quaterniond rot[2], at[4][2];
  solve_leg(leg_pose(out, leg), leg, dd, rot[0], rot[1]);
  for (int k = 0; k < 4; ++k) {
    const double tau = kOffsets[k] * h;
    solve_leg(leg_pose(out, leg, tau), leg, dd + dv * tau + 0.5 * da * tau * tau, at[k][0], at[k][1]);
  }
  Vector3d omega[2], alpha[2];
  for (int i = 0; i < 2; ++i) {
    Vector3d phi[4];
    for (int k = 0; k < 4; ++k) phi[k] = math::log_quat(at[k][i] * rot[i].conjugate());
    const Vector3d w1 = (phi[2] - phi[1]) / (2.0 * h), w2 = (phi[3] - phi[0]) / (4.0 * h);
    const Vector3d a1 = (phi[2] + phi[1]) / (h * h), a2 = (phi[3] + phi[0]) / (4.0 * h * h);
    omega[i] = (4.0 * w1 - w2) / 3.0;
    alpha[i] = (4.0 * a1 - a2) / 3.0;
  }
  const model::SegmentIndex seg[2] = {leg.thigh, leg.shank};
  for (int i = 0; i < 2; ++i) {
    SegmentState& s = out[seg[i].slot()];
    const Eigen::Matrix3d R0 = s.q_GB.toRotationMatrix();
    const Vector3d w_G0 = rot[i] * (R0 * s.w_B), dw_G0 = rot[i] * (R0 * s.dw_B);
    s.q_GB = (rot[i] * s.q_GB).normalized();
    const Eigen::Matrix3d Rt = s.q_GB.toRotationMatrix().transpose();
    s.w_B = Rt * (w_G0 + omega[i]);
    s.dw_B = Rt * (dw_G0 + alpha[i] + omega[i].cross(w_G0));
  }
}

// A clip with its root (and so the whole body) translated horizontally by d(t), and each leg's foot moved by its
// own offset delta_f(t) through a two-bone solution of the leg (docs/session_truth.md, "Foot lock").
class FootLockedClip final : public KinematicSource {
 public:
  FootLockedClip(const KinematicSource& clip, const std::vector<model::LandmarkIndex>& floor, bool legs)
      : clip_(clip) {
    const double T = clip.t_end_s();
    const std::size_t nodes = std::max<std::size_t>(2, static_cast<std::size_t>(std::ceil(T / kLockStep)) + 1);
    h_ = T / static_cast<double>(nodes - 1);
    const model::SkeletonModel& m = clip.model();
    std::vector<SegmentState> x;
    const auto ramp = [](double value, double full, double edge) {
      return std::clamp(1.0 - (value - full) / edge, 0.0, 1.0);
    };
    // The feet: floor landmarks grouped by their name's side (Right*, Left*; any other landmark is a foot of its
    // own).
    std::vector<int> foot;
    const int feet = foot_groups(m, floor, foot);
    std::vector<PointState> ps(floor.size());
    std::vector<double> w(floor.size());
    std::vector<model::LandmarkIndex> candidates;  // the other contact candidates (hands, knees)
    for (int l = 0; l < m.landmark_count(); ++l) {
      const model::LandmarkIndex li(l);
      if (m.landmark(li).contact_candidate && std::find(floor.begin(), floor.end(), li) == floor.end()) {
        candidates.push_back(li);
      }
    }
    // Per foot at one node: W_f (its stance weight, 0 off the ground) and V_f (its contact point's horizontal
    // velocity), from the states x.
    std::vector<double> W(static_cast<std::size_t>(feet));
    std::vector<Vector3d> V(static_cast<std::size_t>(feet));
    const auto contacts = [&]() {
      // Off the floor (no floor landmark within kPlantedHeight + edge of z = 0: the subject on a step, a stair or
      // raised ground, or in flight) the ground is the lowest floor landmark: heights count from it, so that a foot
      // planted on a step is locked too. Not while another contact candidate is down (the hands of a cartwheel, a
      // knee): the body then rests on those. On the floor, and so on every flat-floor clip, nothing changes.
      double z_low = std::numeric_limits<double>::infinity();
      for (std::size_t l = 0; l < floor.size(); ++l) {
        const model::Landmark& lm = m.landmark(floor[l]);
        ps[l] = point_state(x[lm.segment.slot()], lm.p_B);
        if (ps[l].p_G.allFinite()) z_low = std::min(z_low, ps[l].p_G.z());
      }
      double ground = std::isfinite(z_low) && z_low > kPlantedHeight + kLockHeightEdge ? z_low : 0.0;
      for (const model::LandmarkIndex c : candidates) {
        if (ground == 0.0) break;
        const model::Landmark& lm = m.landmark(c);
        const double z = point_state(x[lm.segment.slot()], lm.p_B).p_G.z();
        if (z < kPlantedHeight + kLockHeightEdge) ground = 0.0;
      }
      for (std::size_t l = 0; l < floor.size(); ++l) {
        const bool finite = ps[l].p_G.allFinite() && ps[l].v_G.allFinite();  // a degenerate frame: no lock from it
        w[l] = finite ? ramp(ps[l].p_G.z() - ground, kPlantedHeight, kLockHeightEdge) *
                            ramp(ps[l].v_G.norm(), kPlantedSpeed, kLockSpeedEdge)
                      : 0.0;
      }
      for (int f = 0; f < feet; ++f) {
        // The foot's contact point: its lowest landmark in stance, softly (alpha = exp(-(z - z_low) / 5 mm), so
        // that heel and toe share while both are down and the pivot passes smoothly from heel to toe).
        W[static_cast<std::size_t>(f)] = 0.0;
        V[static_cast<std::size_t>(f)].setZero();
        double low = std::numeric_limits<double>::infinity();
        for (std::size_t l = 0; l < floor.size(); ++l) {
          if (foot[l] == f && w[l] > 0.0) low = std::min(low, ps[l].p_G.z());
        }
        if (!std::isfinite(low)) continue;
        Vector3d v = Vector3d::Zero();
        double a_sum = 0.0, wf = 0.0;
        for (std::size_t l = 0; l < floor.size(); ++l) {
          if (foot[l] != f || w[l] <= 0.0) continue;
          const double alpha = std::exp(-(ps[l].p_G.z() - low) / kLockPivotBand) * w[l];
          v += alpha * horizontal(ps[l].v_G);
          a_sum += alpha;
          wf = std::max(wf, w[l]);
        }
        W[static_cast<std::size_t>(f)] = wf;
        V[static_cast<std::size_t>(f)] = v / a_sum;
      }
    };
    // The root: u = -sum_f W_f V_f / max(1, sum_f W_f) (single support: the stance foot; double support: both
    // feet's mean).
    std::vector<Vector3d> u(nodes, Vector3d::Zero());
    for (std::size_t j = 0; j < nodes; ++j) {
      clip.evaluate(static_cast<double>(j) * h_, x);
      contacts();
      Vector3d sum = Vector3d::Zero();
      double weight = 0.0;
      for (int f = 0; f < feet; ++f) {
        sum += W[static_cast<std::size_t>(f)] * V[static_cast<std::size_t>(f)];
        weight += W[static_cast<std::size_t>(f)];
      }
      u[j] = -sum / std::max(1.0, weight);
    }
    root_ = SmoothOffset(u, h_);
    if (!legs) return;
    legs_ = find_legs(m, floor, foot, feet);
    if (legs_.empty()) return;
    // Per leg: delta_f' = -W_f V_f on the root-locked clip (the foot's residual slide: the other foot's share in
    // double support, the root low-pass's lag) and -(1 - W_f) delta_f / kLegReturn off the ground (the swing foot
    // comes back to the clip's path), then the root's low-pass at half its width and the same integration.
    std::vector<std::vector<Vector3d>> du(legs_.size(), std::vector<Vector3d>(nodes, Vector3d::Zero()));
    std::vector<Vector3d> raw(legs_.size(), Vector3d::Zero());
    std::vector<double> flexed(legs_.size(), 0.0);
    for (std::size_t j = 0; j < nodes; ++j) {
      clip.evaluate(static_cast<double>(j) * h_, x);
      for (SegmentState& s : x) {
        s.p_G += root_.d_node(j);
        s.v_G += root_.v_node(j);
      }
      contacts();
      for (std::size_t k = 0; k < legs_.size(); ++k) {
        const std::size_t f = static_cast<std::size_t>(legs_[k].foot);
        du[k][j] = -W[f] * V[f] - (1.0 - W[f]) * raw[k] / kLegReturn;
        raw[k] += h_ * du[k][j];
        Quaterniond qa, qb;
        double phi0 = 0.0;
        solve_leg(leg_pose(x, legs_[k]), legs_[k], Vector3d::Zero(), qa, qb, &phi0);
        if (std::isfinite(phi0)) flexed[k] += phi0 > 0.0 ? 1.0 : phi0 < 0.0 ? -1.0 : 0.0;
      }
    }
    for (std::size_t k = 0; k < legs_.size(); ++k) {
      legs_[k].bend = flexed[k] < 0.0 ? -1.0 : 1.0;
      legs_[k].delta = SmoothOffset(du[k], h_, kLegSigma);
    }
  }
  const model::SkeletonModel& model() const override { return clip_.model(); }
  double t_end_s() const override { return clip_.t_end_s(); }
  void evaluate(double t_s, std::vector<SegmentState>& out) const override {
    root_locked(t_s, out);
    if (legs_.empty() || !std::isfinite(t_s)) return;
    Vector3d dd, dv, da;
    for (const LockLeg& leg : legs_) {
      leg.delta.at(t_s, dd, dv, da);
      offset_leg(out, leg, dd, dv, da);
    }
    const model::SkeletonModel& m = clip_.model();
    propagate_chain(m, out);
  }

 private:
  // The clip translated by the root's offset.
  void root_locked(double t_s, std::vector<SegmentState>& out) const {
    clip_.evaluate(t_s, out);
    Vector3d d, v, a;
    root_.at(t_s, d, v, a);
    for (SegmentState& o : out) {
      o.p_G += d;
      o.v_G += v;
      o.a_G += a;
    }
  }

  const KinematicSource& clip_;
  double h_ = kLockStep;
  SmoothOffset root_;
  std::vector<LockLeg> legs_;
};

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

// The legs that step through the transition from the calibration pose into the first clip (header comment,
// "Stepping transition"): per segment, the leg it belongs to (the thigh and everything below it; -1: none).
struct SteppingLegs {
  std::vector<LockLeg> legs;
  std::vector<int> leg_of;
};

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
               {0.0, 1e6})
          .add("junction", &O::junction,
               "foot_locked: clips join at a matching pose with a planted foot kept planted; rest: whole clips, "
               "joined on the root (both feet slide)",
               {"foot_locked", "rest"})
          .add("junction_window_s", &O::junction_window_s, "s",
               "the longest stretch a foot_locked junction may cut from a clip's end or start", {1e-3, 1e3})
          .add("hand_touch_s", &O::hand_touch_s, "s",
               "0: off; else after the calibration pose the palms held together in front of the chest while the "
               "arms move, this long (phase hand_touch, for the hand-touch calibration)",
               {0.0, 1e4})
          .add("declared_height_m", &O::declared_height_m, "m",
               "0: the clip's; else the height the recording's header declares (the truth keeps the clip's body)",
               {0.0, 3.0})
          .add("declared_arm_span_m", &O::declared_arm_span_m, "m",
               "0: the clip's; else the arm span the recording's header declares (the truth keeps the clip's body)",
               {0.0, 3.5})
          .add("foot_lock", &O::foot_lock,
               "false: the clips as captured (their planted feet skate); true: each clip's root moves horizontally "
               "so that its feet in stance do not slide (orientations and heights unchanged)")
          .add("foot_lock_legs", &O::foot_lock_legs,
               "with foot_lock: each leg's foot also moves by its own offset through the knee and hip (both feet "
               "planted in double support), and the feet step out of the calibration pose instead of sliding; "
               "false: the root translation alone");
  return s;
}

std::string validate(const SessionOptions& o) {
  if (std::string problem = session_options_schema().validate(o); !problem.empty()) return problem;
  if (o.hand_touch_s > 0.0 && o.calibration_pose == "none") {
    return "hand_touch_s: needs a calibration pose (the hand touch starts and ends in it)";
  }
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
  if (floor.empty()) floor = m.contact_candidates();
  std::vector<Source> src(clips_.size());
  std::vector<const KinematicSource*> given;  // foot_lock: the clips as given, parallel to locked_
  for (std::size_t k = 0; k < clips_.size(); ++k) {
    Source& s = src[k];
    s.t_clip = clips_[k]->t_end_s();
    if (!(s.t_clip > 0.0) || !std::isfinite(s.t_clip)) {
      throw std::invalid_argument(fmt::format("SessionTruth: {} lasts {} s; it needs a positive duration", label(k),
                                              s.t_clip));
    }
    if (const std::string why = model_mismatch(m, clips_[k]->model()); !why.empty()) {
      throw std::invalid_argument(
          fmt::format("SessionTruth: {} has another model than clip 0 ({}): {}", label(k), m.name(), why));
    }
    if (options_.foot_lock) {  // one foot-locked clip per distinct clip
      const auto it = std::find(given.begin(), given.end(), clips_[k]);
      if (it == given.end()) {
        given.push_back(clips_[k]);
        locked_.push_back(std::make_shared<const FootLockedClip>(*clips_[k], floor, options_.foot_lock_legs));
        clips_[k] = locked_.back().get();
      } else {
        clips_[k] = locked_[static_cast<std::size_t>(it - given.begin())].get();
      }
    }
    const KinematicSource& c = *clips_[k];
    c.evaluate(0.0, s.s0);
    c.evaluate(s.t_clip, s.s1);
    s.heading0 = forward_heading(s.s0[0].q_GB);
    s.o = horizontal(s.s0[0].p_G);
    s.drift = horizontal(s.s1[0].p_G - s.s0[0].p_G) / s.t_clip;
  }

  const bool calibrate = options_.calibration_pose != "none";
  if (calibrate && options_.foot_lock && options_.foot_lock_legs && options_.transition_s >= kStepMinTransition) {
    std::vector<int> foot;
    const int feet = foot_groups(m, floor, foot);
    auto legs = std::make_shared<SteppingLegs>();
    legs->legs = find_legs(m, floor, foot, feet);
    legs->leg_of.assign(static_cast<std::size_t>(m.segment_count()), -1);
    for (int i = 0; i < m.segment_count(); ++i) {
      for (model::SegmentIndex sgi(i); sgi.valid(); sgi = m.segment(sgi).parent) {
        for (std::size_t l = 0; l < legs->legs.size(); ++l) {
          if (legs->legs[l].thigh == sgi) legs->leg_of[static_cast<std::size_t>(i)] = static_cast<int>(l);
        }
        if (legs->leg_of[static_cast<std::size_t>(i)] >= 0) break;
      }
    }
    if (legs->legs.size() == 2) stepping_ = legs;  // two legs: one steps while the other stands
  }
  if (calibrate) {
    model::ReferencePose rp;
    try {
      rp = model::calibration_pose(m, options_.calibration_pose, src[0].heading0, src[0].o);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(std::string("SessionTruth: ") + e.what());
    }
    model::PoseData pose(m);
    model::forward_kinematics(m, rp.p_G_root, rp.q_parent_child, pose);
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
  // foot_locked: the junction from each clip of the sequence into the next (every junction of the unrolled sequence
  // is one of these), searched once.
  const bool locked = options_.junction == "foot_locked";
  const bool chained = passes > 1 || options_.duration_s > 0.0;
  std::vector<Junction> junction(clips_.size());
  for (std::size_t k = 0; k < clips_.size(); ++k) {
    const std::size_t next = (k + 1) % clips_.size();
    junction[k] = {src[k].t_clip, 0.0, -1, 0.0};
    if (!locked || !chained || !(ramp > 0.0)) continue;
    const auto window = [&](double t_clip) {
      return std::max(0.0, std::min(options_.junction_window_s, 0.4 * (t_clip - ramp)));
    };
    junction[k] = find_junction(*clips_[k], *clips_[next], floor, window(src[k].t_clip), window(src[next].t_clip));
  }
  // The gait pace with until path: the clips repeat until their progression covers the path (the session ends with
  // the path, at rest), whatever repeat / duration_s ask beyond that.
  const bool gait_to_end = gait_pace() && options_.until == "path";
  double progress = 0.0;
  std::vector<SegmentState> scratch;
  if (calibrate && options_.hand_touch_s > 0.0) build_hand_touch(src[0].heading0);
  // The calibration pose, then the hand touch (H = 2 T_t + S), then the transition into the first clip.
  const double t_pre = calibrate ? (touch_ ? touch_->t1 : options_.calibration_s) : 0.0;
  double t_m = calibrate ? t_pre + T_t : 0.0;
  for (int k = 0;; ++k) {
    ClipInstance c;
    c.index = k;
    c.source = k % pass;
    c.name = names[static_cast<std::size_t>(c.source)];
    c.clip_end_s = src[static_cast<std::size_t>(c.source)].t_clip;
    if (k > 0) c.clip_begin_s = junction[static_cast<std::size_t>((k - 1) % pass)].t_b;
    c.t_clip_s = c.clip_end_s - c.clip_begin_s;
    c.t_motion_s = t_m;
    c.t_transition_s = k > 0 ? t_m - T_t : (calibrate ? t_pre : t_m);
    c.t_motion_end_s = t_m + open_end(c.t_clip_s);
    instances_.push_back(c);
    if (gait_to_end) {  // this instance's progression if another follows (cut at its junction)
      const KinematicSource& clip = *clips_[static_cast<std::size_t>(c.source)];
      clip.evaluate(c.clip_begin_s, scratch);
      const Vector3d root0 = horizontal(scratch[0].p_G);
      clip.evaluate(junction[static_cast<std::size_t>(c.source)].t_a, scratch);
      progress += (horizontal(scratch[0].p_G) - root0).norm();
      if (k + 1 == pass && progress < 0.01) {
        throw std::invalid_argument(fmt::format(
            "SessionTruth: the clips progress {:.3g} m per pass: a path with pace gait cannot be covered (use pace "
            "clock for a clip in place)", progress));
      }
    }
    const bool more = k + 1 < passes || (gait_to_end ? progress < path_->length_m()
                                                     : options_.duration_s > 0.0 &&
                                                           c.t_motion_end_s < options_.duration_s);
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
    instances_.back().clip_end_s = junction[static_cast<std::size_t>(c.source)].t_a;
    instances_.back().t_clip_s = instances_.back().clip_end_s - c.clip_begin_s;
    instances_.back().t_motion_end_s = t_m + instances_.back().t_clip_s + ramp;
    t_m = instances_.back().t_motion_end_s + T_t;
  }
  ClipInstance& last = instances_.back();
  const double t_m0 = instances_.front().t_motion_s;
  t_end_ = last.t_motion_end_s;
  bool hold = false;
  if (gait_to_end) {
    // The session ends with the path: the last instance slows to rest at its last frame (no hold).
    if (ramp > 0.0 && last.t_clip_s >= ramp) {
      last.stop_ramp = true;
      last.t_motion_end_s = last.t_motion_s + last.t_clip_s + ramp;
      t_end_ = last.t_motion_end_s;
    }
  } else if (options_.until == "path" && path_ && path_->duration_s() > t_end_ - t_m0) {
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
  anchor_from_.assign(count, Vector3d::Zero());
  anchor_delta_.assign(count, Vector3d::Zero());
  std::vector<SegmentState> a_end, b_start, b_end;
  for (std::size_t k = 0; k < count; ++k) {
    ClipInstance& c = instances_[k];
    const Source& s = src[static_cast<std::size_t>(c.source)];
    const KinematicSource& clip = *clips_[static_cast<std::size_t>(c.source)];
    // The instance's own first and last states (the clip's ends unless a junction cut it).
    if (c.clip_begin_s == 0.0) {
      b_start = s.s0;
    } else {
      clip.evaluate(c.clip_begin_s, b_start);
    }
    a_end = b_end;  // instance k - 1's last state, placed
    if (c.clip_end_s == s.t_clip) {
      b_end = s.s1;
    } else {
      clip.evaluate(c.clip_end_s, b_end);
    }
    const int anchor = k > 0 ? junction[static_cast<std::size_t>(instances_[k - 1].source)].anchor : -1;
    c.pivot_G = c.clip_begin_s == 0.0 ? s.o : horizontal(b_start[0].p_G);
    if (k == 0) {
      c.start_G = c.pivot_G;
    } else if (anchor >= 0) {
      // foot_locked: the anchor landmark keeps its place and its segment its heading.
      const model::LandmarkIndex l = floor[static_cast<std::size_t>(anchor)];
      const model::Landmark& lm = m.landmark(l);
      const std::size_t seg = lm.segment.slot();
      c.anchor = l.value;
      c.junction_cost_m = junction[static_cast<std::size_t>(instances_[k - 1].source)].cost_m;
      c.yaw_rad = std::remainder(forward_heading(a_end[seg].q_GB) - forward_heading(b_start[seg].q_GB), 2.0 * kPi);
      c.pivot_G = horizontal(point_state(b_start[seg], lm.p_B).p_G);
      c.start_G = horizontal(point_state(a_end[seg], lm.p_B).p_G);
      c.q_yaw = Quaterniond(Eigen::AngleAxisd(c.yaw_rad, Vector3d::UnitZ()));
    } else {
      c.yaw_rad = std::remainder(forward_heading(a_end[0].q_GB) - forward_heading(b_start[0].q_GB), 2.0 * kPi);
      c.start_G = horizontal(a_end[0].p_G);
      c.q_yaw = Quaterniond(Eigen::AngleAxisd(c.yaw_rad, Vector3d::UnitZ()));
    }
    c.drift_G = c.q_yaw * (horizontal(b_end[0].p_G - b_start[0].p_G) / c.t_clip_s);
    if (k > 0) {
      const Eigen::Matrix3d R = c.q_yaw.toRotationMatrix();
      for (SegmentState& x : b_start) place(R, c, x);
      for (SegmentState& x : b_end) place(R, c, x);
    }
    c.root_start_G = k == 0 ? c.start_G : horizontal(b_start[0].p_G);
    if (c.anchor >= 0) {
      const model::Landmark& lm = m.landmark(model::LandmarkIndex(c.anchor));
      anchor_from_[k] = point_state(a_end[lm.segment.slot()], lm.p_B).p_G;
      anchor_delta_[k] = point_state(b_start[lm.segment.slot()], lm.p_B).p_G - anchor_from_[k];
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

  // ---- the gait pace: the path's arc length at each instance's start and end ----
  if (gait_pace()) {
    double sigma = 0.0, psi_d = 0.0;
    for (std::size_t k = 0; k < count; ++k) {
      ClipInstance& c = instances_[k];
      const double v = c.drift_G.norm();
      const double raw = v > 1e-3 ? std::atan2(c.drift_G.y(), c.drift_G.x()) : c.heading_start_rad;
      psi_d = k == 0 ? raw : psi_d + std::remainder(raw - psi_d, 2.0 * kPi);
      if (k > 0) {
        // The transition moves the root from the previous progression's end to this start (round a planted foot):
        // the path advances by that move along the previous drift.
        const ClipInstance& p = instances_[k - 1];
        const Vector3d from = p.root_start_G + p.t_clip_s * p.drift_G;
        sigma += (c.root_start_G - from).dot(Vector3d(std::cos(p.drift_heading_rad), std::sin(p.drift_heading_rad),
                                                      0.0));
      }
      c.drift_heading_rad = psi_d;
      c.path_sigma_start_m = sigma;
      sigma += v * c.t_clip_s;
      c.path_sigma_end_m = sigma;
    }
  }

  // ---- phases ----
  for (std::size_t k = 0; k < count; ++k) {
    const ClipInstance& c = instances_[k];
    const int index = static_cast<int>(k);
    if (k == 0 && calibrate && options_.calibration_s > 0.0) {
      push_phase(options_.calibration_pose, 0.0, options_.calibration_s, Kind::kCalibration, 0);
    }
    if (k == 0 && touch_) {
      push_phase("transition", touch_->t0, touch_->t_touch, Kind::kHandTouch, 0);
      push_phase("hand_touch", touch_->t_touch, touch_->t_return, Kind::kHandTouch, 0);
      push_phase("transition", touch_->t_return, touch_->t1, Kind::kHandTouch, 0);
    }
    if (k > 0 || calibrate) push_phase("transition", c.t_transition_s, c.t_motion_s, Kind::kTransition, index);
    push_phase("motion", c.t_motion_s, c.t_motion_end_s, Kind::kMotion, index);
  }
  if (hold) push_phase("hold", last.t_motion_end_s, t_end_, Kind::kMotion, static_cast<int>(count - 1));
}

void SessionTruth::push_phase(const std::string& label, double t0, double t1, Kind kind, int instance) {
  const bool clip = kind != Kind::kCalibration && kind != Kind::kHandTouch;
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
  return {r.instance, c.clip_begin_s + tau};
}

void SessionTruth::step_feet(double u, std::vector<SegmentState>& out) const {
  // The blend moves every foot along the floor from the calibration pose's place to the clip's first; a subject
  // steps there instead. Each leg (its thigh and everything below) blends with its own S7 over its window of u, one
  // leg after the other, the one whose foot has the longer way first (u in [0.1, 0.5], then [0.5, 0.9]; its way in
  // the middle of the window, w in [0.3, 0.7]), and is lifted meanwhile: the thigh turned forward and the shank back
  // by theta = kStepFlex 64 (w (1 - w))^3 about the thigh's lateral axis at calibration (a knee flexion of 2 theta:
  // the foot up by ~4 cm at w = 0.3 and 0.7, ~11 cm at mid-step). Outside its
  // window a leg stands as the calibration pose (before) or the clip (after) has it, and since the calibration pose
  // stands at the clip root's horizontal start, its foot moves only by the pelvis's turn. A foot with less than
  // kStepMin to go keeps the common blend. Only for transitions of kStepMinTransition or more (the constructor):
  // each step takes 0.4 of the transition, and a faster one would swing the leg at tens of rad/s.
  const model::SkeletonModel& m = model();
  const std::size_t n = static_cast<std::size_t>(m.segment_count());
  const double T = options_.transition_s;
  const SteppingLegs& st = *stepping_;
  // The feet's ways: foot segment origins at s = 0 (the calibration pose) and at s = 1 (the clip's first state).
  thread_local std::vector<SegmentState> end;
  end.resize(n);
  double way[2] = {0.0, 0.0};
  Vector3d at0[2];
  for (int e = 0; e < 2; ++e) {
    for (std::size_t i = 0; i < n; ++i) {
      end[i].q_GB = e == 0 ? from_q_[i] : (from_q_[i] * math::exp_quat(phi_[i])).normalized();
      end[i].w_B.setZero();
      end[i].dw_B.setZero();
    }
    end[0].p_G = from_root_[0] + (e == 0 ? 0.0 : 1.0) * root_delta_[0];
    end[0].v_G.setZero();
    end[0].a_G.setZero();
    propagate_chain(m, end);
    for (int l = 0; l < 2; ++l) {
      const Vector3d p = end[st.legs[static_cast<std::size_t>(l)].foot_segment.slot()].p_G;
      if (e == 0) at0[l] = p;
      else way[l] = horizontal(p - at0[l]).norm();
    }
  }
  const int first = way[1] > way[0] ? 1 : 0;
  for (int l = 0; l < 2; ++l) {
    if (way[l] < kStepMin) continue;
    const double u0 = l == first ? 0.1 : 0.5, u1 = u0 + 0.4;
    const double w = std::clamp((u - u0) / (u1 - u0), 0.0, 1.0);
    const double dw = u > u0 && u < u1 ? 1.0 / ((u1 - u0) * T) : 0.0;
    // The way is covered while the foot is up: S7 over the middle of the window (w in [0.3, 0.7], the lift above
    // ~4 cm there).
    double sl = 0.0, dsl = 0.0, ddsl = 0.0;
    smoothstep7((w - 0.3) / 0.4, sl, dsl, ddsl);
    dsl *= dw / 0.4;
    ddsl *= dw * dw / 0.16;
    const double g = w * (1.0 - w);
    const double th = kStepFlex * 64.0 * g * g * g;
    const double th1 = kStepFlex * 192.0 * g * g * (1.0 - 2.0 * w) * dw;
    const double th2 = kStepFlex * 384.0 * g * (5.0 * w * w - 5.0 * w + 1.0) * dw * dw;
    const LockLeg& leg = st.legs[static_cast<std::size_t>(l)];
    const Vector3d axis = (from_q_[leg.thigh.slot()] * Vector3d::UnitZ()).normalized();
    for (std::size_t i = 0; i < n; ++i) {
      if (st.leg_of[i] != l) continue;
      SegmentState& o = out[i];
      const Vector3d& phi = phi_[i];
      o.q_GB = (from_q_[i] * math::exp_quat(sl * phi)).normalized();
      o.w_B = dsl * phi;
      o.dw_B = ddsl * phi;
      const double sign = i == leg.thigh.slot() ? 1.0 : i == leg.shank.slot() ? -1.0 : 0.0;
      if (sign == 0.0) continue;
      // Premultiplied by E = Exp(sign th axis) (a fixed axis): w_G' = th' axis + E w_G, dw_G' = th'' axis +
      // th' axis x (E w_G) + E dw_G.
      const Eigen::Matrix3d R0 = o.q_GB.toRotationMatrix();
      const Quaterniond E(Eigen::AngleAxisd(sign * th, axis));
      const Vector3d w_G = E * (R0 * o.w_B), dw_G = E * (R0 * o.dw_B);
      o.q_GB = (E * o.q_GB).normalized();
      const Eigen::Matrix3d Rt = o.q_GB.toRotationMatrix().transpose();
      o.w_B = Rt * (sign * th1 * axis + w_G);
      o.dw_B = Rt * (sign * th2 * axis + sign * th1 * axis.cross(w_G) + dw_G);
    }
  }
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
  } else if (r.kind == Kind::kHandTouch) {
    touch_state(t_s, out);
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
    if (stepping_ && k == 0 && c.anchor < 0) step_feet((t_s - c.t_transition_s) / T, out);
    if (c.anchor < 0) {
      out[0].p_G = from_root_[k] + s * root_delta_[k];
      out[0].v_G = ds * root_delta_[k];
      out[0].a_G = dds * root_delta_[k];
      propagate_chain(m, out);
    } else {
      // foot_locked: the chain from a root at rest at the origin, then the whole body translated so that the anchor
      // landmark follows P(s) = P_A + s (P_B - P_A) (P_B - P_A is vertical: the clips' floor heights differ by mm).
      out[0].p_G.setZero();
      out[0].v_G.setZero();
      out[0].a_G.setZero();
      propagate_chain(m, out);
      const model::Landmark& lm = m.landmark(model::LandmarkIndex(c.anchor));
      const PointState rel = point_state(out[lm.segment.slot()], lm.p_B);
      const Vector3d dp = anchor_from_[k] + s * anchor_delta_[k] - rel.p_G;
      const Vector3d dv = ds * anchor_delta_[k] - rel.v_G;
      const Vector3d da = dds * anchor_delta_[k] - rel.a_G;
      for (SegmentState& o : out) {
        o.p_G += dp;
        o.v_G += dv;
        o.a_G += da;
      }
    }
  } else {
    double tau = 0.0, dtau = 0.0, ddtau = 0.0;
    warp(c, t_s - c.t_motion_s, tau, dtau, ddtau);
    clips_[static_cast<std::size_t>(c.source)]->evaluate(c.clip_begin_s + tau, out);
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

void SessionTruth::carry_motion(double t_s, CarryMotion& cm) const {
  const PhaseRef& r = phase_ref_[phase_at(t_s)];
  const ClipInstance& c = instances_[static_cast<std::size_t>(r.instance)];
  double tau = 0.0, dtau = 0.0, ddtau = 0.0;
  if (r.kind == Kind::kMotion) warp(c, t_s - c.t_motion_s, tau, dtau, ddtau);
  const bool between = r.kind == Kind::kTransition && r.instance > 0;
  const ClipInstance& p = instances_[static_cast<std::size_t>(between ? r.instance - 1 : r.instance)];
  const double T = options_.transition_s;
  double s = 0.0, ds = 0.0, dds = 0.0;
  if (between) {
    smoothstep7((t_s - c.t_transition_s) / T, s, ds, dds);
    ds /= T;
    dds /= T * T;
  }
  PathState ps;
  double ref = clip_heading_rad(), dref = 0.0, ddref = 0.0;
  if (!gait_pace()) {
    path_->evaluate(t_s - motion_start_s(), ps);
  } else {
    // gait: sigma = S_k + |v_k| tau during a motion; across a junction it advances by the root's move with the
    // transition's S7 while the drift heading turns from the previous instance's to this one's.
    double sigma = c.path_sigma_start_m, dsigma = 0.0, ddsigma = 0.0;
    ref = c.drift_heading_rad;
    if (r.kind == Kind::kMotion) {
      const double v = c.drift_G.norm();
      sigma += v * tau;
      dsigma = v * dtau;
      ddsigma = v * ddtau;
    } else if (between) {
      const double dsig = c.path_sigma_start_m - p.path_sigma_end_m, dpsi = c.drift_heading_rad - p.drift_heading_rad;
      sigma = p.path_sigma_end_m + s * dsig;
      dsigma = ds * dsig;
      ddsigma = dds * dsig;
      ref = p.drift_heading_rad + s * dpsi;
      dref = ds * dpsi;
      ddref = dds * dpsi;
    }
    path_->evaluate_at(sigma, dsigma, ddsigma, ps);
  }
  cm.c_G = ps.c_G;
  cm.dc_G = ps.dc_G;
  cm.ddc_G = ps.ddc_G;
  if (path_->heading() == PathHeading::kFollow) {
    cm.yaw = ps.psi - ref;
    cm.dyaw = ps.dpsi - dref;
    cm.ddyaw = ps.ddpsi - ddref;
  }
  // add: the first clip's horizontal start throughout (the placed clips continue its displacement); replace: the
  // placed straight-line progression of the instance playing, which ends where the next one starts.
  cm.o_G = clip_start_G();
  if (path_->carry() == PathCarry::kReplaceHorizontal) {
    if (between) {
      // Between instances: from the previous one's progression end to this one's start (equal for a rest junction;
      // a foot_locked one moves the root round the anchor), with the transition's smoothstep.
      const Vector3d from = p.root_start_G + p.t_clip_s * p.drift_G, delta = c.root_start_G - from;
      cm.o_G = from + s * delta;
      cm.do_G = ds * delta;
      cm.ddo_G = dds * delta;
    } else {
      cm.o_G = c.root_start_G + tau * c.drift_G;
      cm.do_G = dtau * c.drift_G;
      cm.ddo_G = ddtau * c.drift_G;
    }
  }
}

void SessionTruth::evaluate(double t_s, std::vector<SegmentState>& out) const {
  evaluate_local(t_s, out);
  if (!path_) return;
  CarryMotion cm;
  carry_motion(t_s, cm);
  for (SegmentState& o : out) carry_state(cm, o);
}

void SessionTruth::evaluate_ground(double t_s, std::vector<SegmentState>& out) const {
  evaluate_local(t_s, out);
  if (!path_ || path_->carry() != PathCarry::kReplaceHorizontal) return;
  CarryMotion cm;
  carry_motion(t_s, cm);
  cm.c_G.z() = cm.dc_G.z() = cm.ddc_G.z() = 0.0;  // the ground under the path: its height removed
  for (SegmentState& o : out) carry_state(cm, o);
}

// ---- the hand touch (header comment, "Hand touch") ----
namespace {
constexpr double kTouchPeriod = 4.0;        // s of theta, one figure eight
constexpr double kTouchStep = 1e-3;         // s of theta, the central differences' step h
constexpr double kTouchFingerPitch = 25.0 * kPi / 180.0;  // rad, fingers above the forward direction
// The palms' path about c_0 in C's frame, in units of L (upper arm + forearm): forward-back, up-down, sideways
// amplitudes. The forward-back stroke (0.3 L) flexes and extends the elbows, which is what separates the upper arm's
// length from the forearm's alignment in the closure.
constexpr double kTouchForward = 0.12, kTouchUp = 0.18, kTouchSide = 0.25;
// The rotation taking unit a1 onto unit b1 and the unit a2 (perpendicular to a1) onto the unit b2 (perpendicular to
// b1): [b1 b2 b1 x b2] [a1 a2 a1 x a2]^T.
Eigen::Matrix3d triad(const Vector3d& a1, const Vector3d& a2, const Vector3d& b1, const Vector3d& b2) {
  Eigen::Matrix3d A, B;
  A << a1, a2, a1.cross(a2);
  B << b1, b2, b1.cross(b2);
  return B * A.transpose();
}
// theta(t) over [0, S] with ramps T_h from and to rest (the clips' time warp): theta', theta'' zero at both ends.
void touch_warp(double t, double S, double ramp, double& theta, double& dtheta, double& ddtheta) {
  double s = 0.0, ds = 0.0, dds = 0.0;
  if (t < ramp) {
    smoothstep5(t / ramp, s, ds, dds);
    theta = ramp * smoothstep5_integral(t / ramp);
    dtheta = s;
    ddtheta = ds / ramp;
  } else if (t <= S - ramp) {
    theta = t - 0.5 * ramp;
    dtheta = 1.0;
    ddtheta = 0.0;
  } else {
    const double u = std::min(1.0, (t - (S - ramp)) / ramp);
    smoothstep5(u, s, ds, dds);
    theta = (S - 1.5 * ramp) + u * ramp - ramp * smoothstep5_integral(u);
    dtheta = 1.0 - s;
    ddtheta = -ds / ramp;
  }
}
}  // namespace

void SessionTruth::build_hand_touch(double heading_rad) {
  const model::SkeletonModel& m = model();
  const std::size_t n = static_cast<std::size_t>(m.segment_count());
  HandTouch h;
  const double S = options_.hand_touch_s, T_t = options_.transition_s;
  h.t0 = options_.calibration_s;
  h.t_touch = h.t0 + T_t;
  h.t_return = h.t_touch + S;
  h.t1 = h.t_return + T_t;
  h.ramp = std::min(1.0, S / 3.0);
  h.theta_end = S - h.ramp;
  h.heading = heading_rad;
  const auto need = [&](const std::string& what) {
    return std::invalid_argument("SessionTruth: session.hand_touch_s: the model " + m.name() + " has no " + what +
                                 " (the hand touch needs RightPalm and LeftPalm on arm chains shoulder -> upper arm "
                                 "-> forearm -> hand)");
  };
  const auto ancestors = [&](std::size_t i) {
    std::vector<std::size_t> a;
    for (model::SegmentIndex p = m.segments()[i].parent; p.valid(); p = m.segments()[p.slot()].parent) {
      a.push_back(p.slot());
    }
    return a;
  };
  std::array<std::size_t, 2> hands{};
  for (int side = 0; side < 2; ++side) {
    const std::string prefix = side == 0 ? "Right" : "Left";
    const auto palm = m.find_landmark(prefix + "Palm");
    if (!palm) throw need(prefix + "Palm landmark");
    TouchArm& a = h.arm[static_cast<std::size_t>(side)];
    a.hand = m.landmark(*palm).segment.slot();
    a.palm_B = m.landmark(*palm).p_B;
    a.lateral = side == 0 ? 1.0 : -1.0;
    const std::vector<std::size_t> up = ancestors(a.hand);
    if (up.size() < 4) throw need(prefix + " arm chain of four segments above the palm");
    a.fore = up[0];
    a.upper = up[1];
    const Vector3d o_fore = m.segments()[a.fore].joint_offset_parent, o_hand = m.segments()[a.hand].joint_offset_parent;
    a.l_upper = o_fore.norm();
    a.l_fore = o_hand.norm();
    if (!(a.l_upper > 0.05) || !(a.l_fore > 0.05)) throw need(prefix + " upper arm and forearm of at least 5 cm");
    a.a_upper = o_fore / a.l_upper;
    a.a_fore = o_hand / a.l_fore;
    hands[static_cast<std::size_t>(side)] = a.hand;
  }
  // C: the hands' lowest common segment, above the shoulders (the shoulders follow it rigidly).
  const std::vector<std::size_t> up_r = ancestors(hands[0]), up_l = ancestors(hands[1]);
  bool found = false;
  for (const std::size_t c : up_r) {
    if (std::find(up_l.begin(), up_l.end(), c) != up_l.end()) {
      h.common = c;
      found = true;
      break;
    }
  }
  if (!found) throw need("common segment of the two hands");
  for (const TouchArm& a : h.arm) {
    const std::vector<std::size_t> up = ancestors(a.hand);
    if (up.size() < 4 || up[3] != h.common) throw need("shoulder between the trunk and each upper arm");
  }
  h.trunk_path = ancestors(h.common);
  std::reverse(h.trunk_path.begin(), h.trunk_path.end());
  h.trunk_path.erase(h.trunk_path.begin());  // the root does not turn
  h.trunk_path.push_back(h.common);
  h.share.assign(n, 0.0);
  for (std::size_t j = 0; j < h.trunk_path.size(); ++j) {
    h.share[h.trunk_path[j]] = static_cast<double>(j + 1) / static_cast<double>(h.trunk_path.size());
  }
  for (std::size_t i = 0; i < n; ++i) {
    const std::vector<std::size_t> up = ancestors(i);
    if (std::find(up.begin(), up.end(), h.common) != up.end()) h.share[i] = 1.0;
  }
  // The shoulder joints in C's frame (constant: the shoulders keep their calibration pose relative to C).
  const Eigen::Matrix3d R_C = cal_[h.common].q_GB.toRotationMatrix();
  Vector3d mid = Vector3d::Zero();
  for (TouchArm& a : h.arm) {
    a.shoulder_C = R_C.transpose() * (cal_[a.upper].p_G - cal_[h.common].p_G);
    mid += 0.5 * a.shoulder_C;
  }
  h.reach = h.arm[0].l_upper + h.arm[0].l_fore;
  h.centre_C = mid + h.reach * Vector3d(0.5, -0.28, 0.0);
  touch_ = std::move(h);
  // Reachability along the whole path (sampled every 20 ms of theta): the wrist stays between the fully bent and
  // the straight arm, with margins, so the closed-form elbow is defined and smooth.
  const HandTouch& t = *touch_;
  std::vector<Quaterniond> q;
  for (double theta = -2.0 * kTouchStep; theta <= t.theta_end + 2.0 * kTouchStep; theta += 0.02) {
    touch_pose(theta, q);
    for (const TouchArm& a : t.arm) {
      if (!q[a.upper].coeffs().allFinite() || !q[a.fore].coeffs().allFinite()) {
        throw std::invalid_argument(fmt::format(
            "SessionTruth: session.hand_touch_s: the palms' path leaves the {} arm's reach at theta = {:.2f} s",
            a.lateral > 0 ? "right" : "left", theta));
      }
    }
  }
  // The blends from the calibration pose into X(0) and from X(theta_end) back.
  std::vector<Quaterniond> q0, q1;
  touch_pose(0.0, q0);
  touch_pose(t.theta_end, q1);
  touch_->phi_in.resize(n);
  touch_->phi_out.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    touch_->phi_in[i] = math::log_quat(cal_[i].q_GB.conjugate() * q0[i]);
    touch_->phi_out[i] = math::log_quat(q1[i].conjugate() * cal_[i].q_GB);
  }
}

void SessionTruth::touch_pose(double theta, std::vector<Quaterniond>& q) const {
  const HandTouch& h = *touch_;
  const model::SkeletonModel& m = model();
  const std::size_t n = cal_.size();
  q.resize(n);
  // The trunk's turn, forward lean and side lean (rad), shared out along the root -> C chain.
  const double gamma = 12.0 * kPi / 180.0 * std::sin(2.0 * kPi * theta / 7.0);
  const double beta = 6.0 * kPi / 180.0 * std::sin(2.0 * kPi * theta / 5.0 + 0.5);
  const double alpha = 4.0 * kPi / 180.0 * std::sin(2.0 * kPi * theta / 9.0);
  const Vector3d fwd(std::cos(h.heading), std::sin(h.heading), 0.0);
  const Vector3d right(std::sin(h.heading), -std::cos(h.heading), 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    const double f = h.share[i];
    q[i] = f == 0.0 ? cal_[i].q_GB
                    : (math::exp_quat(f * gamma * Vector3d::UnitZ()) * math::exp_quat(f * beta * right) *
                       math::exp_quat(f * alpha * fwd) * cal_[i].q_GB)
                          .normalized();
  }
  // C's origin by forward kinematics from the root at rest.
  Vector3d p = cal_[0].p_G;
  for (const std::size_t j : h.trunk_path) {
    p += q[m.segments()[j].parent.slot()] * m.segments()[j].joint_offset_parent;
  }
  const Eigen::Matrix3d R_C = q[h.common].toRotationMatrix();
  // The palms' common point and the hands' orientation (the same for both, in C's frame).
  const double w = 2.0 * kPi / kTouchPeriod;
  const Vector3d P = p + R_C * (h.centre_C + h.reach * Vector3d(kTouchForward * std::cos(w * theta),
                                                                 kTouchUp * std::sin(2.0 * w * theta),
                                                                 kTouchSide * std::sin(w * theta)));
  const double eps = kTouchFingerPitch + 10.0 * kPi / 180.0 * std::sin(2.0 * kPi * theta / 5.0);
  Eigen::Matrix3d M;  // columns: the hand's X, Y, Z in C's frame
  M.col(0) = Vector3d(-std::sin(eps), std::cos(eps), 0.0);
  M.col(1) = Vector3d(-std::cos(eps), -std::sin(eps), 0.0);
  M.col(2) = Vector3d::UnitZ();
  const Eigen::Matrix3d R_H = R_C * M;
  // The elbows swivel independently (right and left at different rates), so that the two arms' configurations
  // differ and the closure can tell the upper arm from the forearm and from the shoulder width.
  const double swivel[2] = {40.0 * kPi / 180.0 * std::sin(2.0 * kPi * theta / 3.0),
                            40.0 * kPi / 180.0 * std::sin(2.0 * kPi * theta / 3.7 + 1.0)};
  for (const TouchArm& a : h.arm) {
    q[a.hand] = Quaterniond(R_H).normalized();
    const Vector3d S = p + R_C * a.shoulder_C;
    const Vector3d W = P - R_H * a.palm_B;
    const Vector3d d_vec = W - S;
    const double d = d_vec.norm();
    const double l1 = a.l_upper, l2 = a.l_fore;
    if (!(d > std::abs(l1 - l2) + 0.02) || !(d < 0.97 * (l1 + l2))) {  // out of reach: flagged as NaN
      q[a.upper] = q[a.fore] = Quaterniond(std::numeric_limits<double>::quiet_NaN(), 0.0, 0.0, 0.0);
      continue;
    }
    const Vector3d u = d_vec / d;
    const double ca = std::clamp((l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d), -1.0, 1.0);
    const Vector3d g = R_C * Vector3d(0.0, -1.0, 0.5 * a.lateral);  // down and out
    const Vector3d n0 = (g - g.dot(u) * u).normalized();
    const Vector3d nv = Eigen::AngleAxisd(a.lateral * swivel[a.lateral > 0 ? 0 : 1], u) * n0;
    const Vector3d E = S + l1 * (ca * u + std::sqrt(1.0 - ca * ca) * nv);
    const Vector3d b_up = (E - S) / l1, b_fore = (W - E) / l2;
    const Vector3d hinge = b_up.cross(b_fore).normalized();
    const auto perp_z = [](const Vector3d& a1) { return Vector3d(Vector3d::UnitZ() - a1.z() * a1).normalized(); };
    q[a.upper] = Quaterniond(triad(a.a_upper, perp_z(a.a_upper), b_up, hinge)).normalized();
    q[a.fore] = Quaterniond(triad(a.a_fore, perp_z(a.a_fore), b_fore, hinge)).normalized();
  }
}

void SessionTruth::touch_state(double t_s, std::vector<SegmentState>& out) const {
  const HandTouch& h = *touch_;
  const std::size_t n = cal_.size();
  if (t_s < h.t_touch || t_s >= h.t_return) {
    // The blends: q_GB = q_from Exp(s phi) from the calibration pose into X(0), and from X(theta_end) back.
    const bool in = t_s < h.t_touch;
    const double T = options_.transition_s;
    double s = 0.0, ds = 0.0, dds = 0.0;
    smoothstep7((t_s - (in ? h.t0 : h.t_return)) / T, s, ds, dds);
    ds /= T;
    dds /= T * T;
    thread_local std::vector<Quaterniond> from;  // scratch: allocation-free after the first call per thread
    if (!in) touch_pose(h.theta_end, from);
    for (std::size_t i = 0; i < n; ++i) {
      const Vector3d& phi = in ? h.phi_in[i] : h.phi_out[i];
      out[i].q_GB = ((in ? cal_[i].q_GB : from[i]) * math::exp_quat(s * phi)).normalized();
      out[i].w_B = ds * phi;
      out[i].dw_B = dds * phi;
    }
  } else {
    double theta = 0.0, dtheta = 0.0, ddtheta = 0.0;
    touch_warp(t_s - h.t_touch, options_.hand_touch_s, h.ramp, theta, dtheta, ddtheta);
    const double st = kTouchStep;
    thread_local std::array<std::vector<Quaterniond>, 5> x;  // X at theta - 2h .. theta + 2h (scratch)
    for (int j = 0; j < 5; ++j) touch_pose(theta + (j - 2) * st, x[static_cast<std::size_t>(j)]);
    for (std::size_t i = 0; i < n; ++i) {
      const Vector3d w_m = math::log_quat(x[0][i].conjugate() * x[2][i]) / (2.0 * st);  // at theta - h
      const Vector3d w_0 = math::log_quat(x[1][i].conjugate() * x[3][i]) / (2.0 * st);
      const Vector3d w_p = math::log_quat(x[2][i].conjugate() * x[4][i]) / (2.0 * st);  // at theta + h
      out[i].q_GB = x[2][i];
      out[i].w_B = dtheta * w_0;
      out[i].dw_B = ddtheta * w_0 + dtheta * dtheta * (w_p - w_m) / (2.0 * st);
    }
  }
  out[0].p_G = cal_[0].p_G;
  out[0].v_G.setZero();
  out[0].a_G.setZero();
  propagate_chain(model(), out);
}

SkateReport skate_report(const SessionTruth& session, const std::vector<model::LandmarkIndex>& floor,
                         double rate_hz) {
  if (!(rate_hz > 0.0) || !std::isfinite(rate_hz)) throw std::invalid_argument("skate_report: rate_hz must be > 0");
  const model::SkeletonModel& m = session.model();
  const double dt = 1.0 / rate_hz;
  const std::size_t nl = floor.size();
  std::vector<SegmentState> x;
  const auto landmark = [&](std::size_t l) {
    const model::Landmark& lm = m.landmark(floor[l]);
    return point_state(x[lm.segment.slot()], lm.p_B);
  };
  const auto hspeed = [](const Vector3d& v) { return std::hypot(v.x(), v.y()); };
  SkateReport report;
  const std::vector<ClipInstance>& inst = session.instances();
  for (std::size_t k = 1; k < inst.size(); ++k) {
    const ClipInstance &a = inst[k - 1], &b = inst[k];
    JunctionReport j;
    j.instance = static_cast<int>(k);
    j.t_start_s = a.t_motion_end_s - session.options().ramp_s;
    j.t_end_s = std::min(b.t_motion_s + session.options().ramp_s, b.t_motion_end_s);
    j.anchor = b.anchor >= 0 ? m.landmark(model::LandmarkIndex(b.anchor)).name : "";
    j.cost_m = b.junction_cost_m;
    for (double t = j.t_start_s; t <= j.t_end_s + 1e-12; t += dt) {
      session.evaluate_ground(t, x);
      j.root_accel_max_mps2 = std::max(j.root_accel_max_mps2, x[0].a_G.norm());
      j.root_speed_max_mps = std::max(j.root_speed_max_mps, x[0].v_G.norm());
    }
    const double t0 = b.t_transition_s, t1 = b.t_motion_s;
    std::vector<char> stance(nl, 0);
    std::vector<Vector3d> start(nl);
    session.evaluate_ground(t0, x);
    for (std::size_t l = 0; l < nl; ++l) {
      start[l] = landmark(l).p_G;
      stance[l] = start[l].z() < kPlantedHeight;
    }
    session.evaluate_ground(t1, x);
    for (std::size_t l = 0; l < nl; ++l) stance[l] = stance[l] && landmark(l).p_G.z() < kPlantedHeight;
    for (double t = t0; t <= t1 + 1e-12; t += dt) {
      session.evaluate_ground(t, x);
      j.root_accel_transition_max_mps2 = std::max(j.root_accel_transition_max_mps2, x[0].a_G.norm());
      for (std::size_t l = 0; l < nl; ++l) {
        if (!stance[l]) continue;
        const PointState p = landmark(l);
        j.stance_speed_max_mps = std::max(j.stance_speed_max_mps, hspeed(p.v_G));
        j.stance_slide_max_m = std::max(j.stance_slide_max_m, horizontal(p.p_G - start[l]).norm());
      }
    }
    report.junctions.push_back(j);
  }
  // Foot skate over the motion phases.
  std::vector<double> speeds, slides;
  std::vector<int> run(nl, 0);
  std::vector<Vector3d> run_start(nl);
  std::vector<Vector3d> last(nl);
  const auto close = [&](std::size_t l) {
    if (run[l] * dt >= 0.1) slides.push_back(horizontal(last[l] - run_start[l]).norm());
    run[l] = 0;
  };
  std::vector<double> stance_speeds;
  std::vector<SegmentState> local;
  for (const SessionPhase& ph : session.phases()) {
    if (ph.label != "motion") continue;
    for (double t = ph.t_start_s; t < ph.t_end_s; t += dt) {
      session.evaluate_local(t, local);
      session.evaluate_ground(t, x);
      for (std::size_t l = 0; l < nl; ++l) {
        const model::Landmark& lm = m.landmark(floor[l]);
        const PointState own = point_state(local[lm.segment.slot()], lm.p_B);
        const PointState p = landmark(l);
        if (own.p_G.z() < kPlantedHeight && own.v_G.norm() < kPlantedSpeed) stance_speeds.push_back(hspeed(p.v_G));
        if (p.p_G.z() < kPlantedHeight && p.v_G.norm() < kPlantedSpeed) {
          if (run[l] == 0) run_start[l] = p.p_G;
          ++run[l];
          last[l] = p.p_G;
          speeds.push_back(hspeed(p.v_G));
        } else if (run[l] > 0) {
          close(l);
        }
      }
    }
    for (std::size_t l = 0; l < nl; ++l) {
      if (run[l] > 0) close(l);
    }
  }
  const auto quantile = [](std::vector<double> v, double q) {
    if (v.empty()) return 0.0;
    const std::size_t i = std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size())));
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(i), v.end());
    return v[i];
  };
  FootSkate& f = report.motion;
  f.contact_s = static_cast<double>(speeds.size()) * dt;
  f.stances = static_cast<int>(slides.size());
  double ss = 0.0;
  for (const double v : speeds) {
    ss += v * v;
    f.speed_max_mps = std::max(f.speed_max_mps, v);
  }
  f.speed_rms_mps = speeds.empty() ? 0.0 : std::sqrt(ss / static_cast<double>(speeds.size()));
  f.speed_p95_mps = quantile(speeds, 0.95);
  f.slide_median_m = quantile(slides, 0.5);
  f.slide_p95_m = quantile(slides, 0.95);
  for (const double d : slides) f.slide_max_m = std::max(f.slide_max_m, d);
  f.clip_stance_s = static_cast<double>(stance_speeds.size()) * dt;
  double sq = 0.0;
  for (const double v : stance_speeds) {
    sq += v * v;
    f.stance_speed_max_mps = std::max(f.stance_speed_max_mps, v);
  }
  f.stance_speed_rms_mps = stance_speeds.empty() ? 0.0 : std::sqrt(sq / static_cast<double>(stance_speeds.size()));
  f.stance_speed_p95_mps = quantile(stance_speeds, 0.95);
  return report;
}

}  // namespace kt::sim
