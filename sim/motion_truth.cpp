#include "sim/motion_truth.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <utility>

#include "sim/lowpass.h"

namespace kt::sim {

namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

// Rotations larger than this between two frames are reported: human segments at 120 Hz turn a few degrees per
// frame, and a step near 180 deg makes the shorter-way interpolation ambiguous.
constexpr double kLargeStepRad = 60.0 * std::numbers::pi / 180.0;
// The orientation curve passes through its samples to rounding (1e-15 rad); anything above this is reported.
constexpr double kFitWarnRad = 1e-9;
// The arm-span solve stops when the model's finger tips are this close (m) to the source's span.
constexpr double kSpanTolerance = 1e-9;
constexpr int kSpanIterations = 8;

// Source joint poses of one frame, in G.
struct FramePose {
  std::vector<Quaterniond> q;  // q_GJ
  std::vector<Vector3d> p;     // p_G
};

void pose_in_G(const io::BvhClip& clip, int frame, const Eigen::Matrix3d& R_GW, const Quaterniond& q_GW,
               FramePose& out) {
  clip.global_pose(frame, out.q, out.p);
  for (std::size_t j = 0; j < out.q.size(); ++j) {
    out.q[j] = (q_GW * out.q[j]).normalized();
    out.p[j] = R_GW * out.p[j];
  }
}

Quaterniond source_orientation(const FramePose& f, const BoundSegmentSource& s) {
  const Quaterniond& a = f.q[static_cast<std::size_t>(s.joint)];
  if (s.joint_b < 0) return a;
  return a.slerp(s.fraction, f.q[static_cast<std::size_t>(s.joint_b)]).normalized();  // the shorter way
}

Vector3d mean_of(const FramePose& f, const std::vector<int>& joints) {
  Vector3d m = Vector3d::Zero();
  for (const int j : joints) m += f.p[static_cast<std::size_t>(j)];
  return m / static_cast<double>(joints.size());
}

// The model's calibration pose: the reference pose at `heading`, then the mapping's joint rotations (q_PC).
std::vector<Quaterniond> calibration_rotations(const model::SkeletonModel& m, const BoundMapping& b, double heading) {
  std::vector<Quaterniond> q = model::reference_pose(m, heading).q_parent_child;
  for (const auto& [segment, r] : b.calibration_pose) q[segment.slot()] = (q[segment.slot()] * r).normalized();
  return q;
}

// Finger tip to finger tip (m) of the model in its calibration pose.
double model_span(const model::SkeletonModel& m, const BoundMapping& b) {
  model::PoseData pose(m);
  model::forward_kinematics(m, Vector3d::Zero(), calibration_rotations(m, b, 0.0), pose);
  return (model::landmark_position(m, pose, b.model_finger_tips[0]) -
          model::landmark_position(m, pose, b.model_finger_tips[1]))
      .norm();
}

// The arm_span that makes the model's calibration-pose finger tips `target` apart: secant iteration on the
// model itself (human23's arm chain is affine in arm_span, so the second step lands; the loop guards other models).
double solve_arm_span(const std::string& path, model::BodyDimensions body, const BoundMapping& b, double target,
                      std::vector<std::string>& warnings) {
  const auto span_at = [&](double s) {
    body.arm_span = s;
    return model_span(model::SkeletonModel::load(path, body), b);
  };
  double s0 = body.height, s1 = 1.1 * body.height;
  double f0 = span_at(s0) - target, f1 = span_at(s1) - target;
  for (int it = 0; it < kSpanIterations && std::abs(f1) > kSpanTolerance; ++it) {
    if (std::abs(f1 - f0) < 1e-12) {
      warnings.push_back("the model's finger tips do not move with arm_span; arm_span left to its regression");
      return 0.0;
    }
    const double s2 = std::clamp(s1 - f1 * (s1 - s0) / (f1 - f0), 0.31, 3.49);  // BodyDimensions' range
    s0 = s1;
    f0 = f1;
    s1 = s2;
    f1 = span_at(s1) - target;
  }
  if (std::abs(f1) > 1e-6) {
    warnings.push_back(fmt::format("the model's arm span reaches {:.4f} m of the measured {:.4f} m", f1 + target,
                                   target));
  }
  return s1;
}

// p, v, a of the point r_B on a body at (p, v, a, q, w, dw).
inline void lever(const Vector3d& p, const Vector3d& v, const Vector3d& a, const Quaterniond& q, const Vector3d& w,
                  const Vector3d& dw, const Vector3d& r_B, Vector3d& p_out, Vector3d& v_out, Vector3d& a_out) {
  p_out = p + q * r_B;
  v_out = v + q * w.cross(r_B);
  a_out = a + q * (dw.cross(r_B) + w.cross(w.cross(r_B)));
}

double percentile(const std::vector<double>& sorted, double p) {
  if (sorted.empty()) return 0.0;
  const double x = p * static_cast<double>(sorted.size() - 1);
  const auto i = static_cast<std::size_t>(std::floor(x));
  const std::size_t j = std::min(i + 1, sorted.size() - 1);
  return sorted[i] + (x - static_cast<double>(i)) * (sorted[j] - sorted[i]);
}

}  // namespace

PointState point_state(const SegmentState& s, const Vector3d& r_B) {
  PointState out;
  lever(s.p_G, s.v_G, s.a_G, s.q_GB, s.w_B, s.dw_B, r_B, out.p_G, out.v_G, out.a_G);
  return out;
}

void propagate_chain(const model::SkeletonModel& model, std::vector<SegmentState>& states) {
  if (states.size() != static_cast<std::size_t>(model.segment_count())) {
    throw std::invalid_argument(fmt::format("propagate_chain: {} states for a model of {} segments", states.size(),
                                            model.segment_count()));
  }
  const std::vector<model::Segment>& segs = model.segments();
  for (std::size_t i = 0; i < states.size(); ++i) {
    SegmentState& s = states[i];
    s.w_G = s.q_GB * s.w_B;
    if (i == 0) continue;
    const SegmentState& P = states[segs[i].parent.slot()];
    lever(P.p_G, P.v_G, P.a_G, P.q_GB, P.w_B, P.dw_B, segs[i].joint_offset_parent, s.p_G, s.v_G, s.a_G);
  }
}

MotionTruth MotionTruth::from_file(const std::string& bvh_path, const SkeletonMapping& mapping,
                                   const MotionTruthOptions& options) {
  return from_clip(io::read_bvh(bvh_path, mapping.bvh_options()), mapping, options);
}

MotionTruth MotionTruth::from_clip(const io::BvhClip& clip, const SkeletonMapping& mapping,
                                   const MotionTruthOptions& options) {
  const std::string path =
      options.model_path.empty() ? model::default_model_path(mapping.model.name) : options.model_path;
  model::BodyDimensions body = options.body;
  const BoundMapping b = bind_mapping(mapping, clip, model::SkeletonModel::load(path, body));
  std::vector<std::string> warnings;

  const Eigen::Matrix3d R_GW = rotation_G_from_source(mapping.up_axis);
  const Quaterniond q_GW(R_GW);
  const int cal = mapping.calibration_frame;
  FramePose fc;
  pose_in_G(clip, cal, R_GW, q_GW, fc);

  // ---- the subject, measured at the calibration frame ----
  double floor_z = std::numeric_limits<double>::infinity();
  for (const int j : b.floor) floor_z = std::min(floor_z, fc.p[static_cast<std::size_t>(j)].z());
  if (options.estimate_height) {
    if (mapping.height_from == HeightFrom::kHeadTop) {
      body.height = fc.p[static_cast<std::size_t>(b.head_top)].z() - floor_z;
    } else {
      const model::SkeletonModel probe = model::SkeletonModel::load(path, body);
      const double ratio = probe.root_position_reference().y() / probe.body().height;
      body.height = (mean_of(fc, b.hip_centres).z() - floor_z) / ratio;
    }
    if (!(body.height > 0.3 && body.height <= 3.0)) {
      throw std::invalid_argument(fmt::format(
          "{}: the calibration frame {} gives a body height of {:.3f} m, outside (0.3, 3] m (is the mapping's "
          "length_unit_m {} right, and is frame {} the {}?)",
          clip.source, cal, body.height, mapping.length_unit_m, cal, mapping.calibration_pose_name));
    }
  }
  Vector3d left = Vector3d::Zero();
  for (const int j : b.left) left += fc.p[static_cast<std::size_t>(j)];
  for (const int j : b.right) left -= fc.p[static_cast<std::size_t>(j)];
  left.z() = 0.0;
  if (!(left.norm() > 1e-6)) {
    throw std::invalid_argument(fmt::format(
        "{}: the left and right landmarks coincide horizontally at the calibration frame {}: no heading", clip.source,
        cal));
  }
  const double heading = std::atan2(left.y(), left.x()) - 0.5 * std::numbers::pi;  // facing north, left is +y

  double span_measured = 0.0;
  if (b.finger_tips.size() == 2) {
    span_measured =
        (fc.p[static_cast<std::size_t>(b.finger_tips[0])] - fc.p[static_cast<std::size_t>(b.finger_tips[1])]).norm();
    if (options.estimate_arm_span) body.arm_span = solve_arm_span(path, body, b, span_measured, warnings);
  }

  MotionTruth t(model::SkeletonModel::load(path, body));
  const model::SkeletonModel& m = t.model_;
  const std::size_t n_seg = static_cast<std::size_t>(m.segment_count());
  TruthCalibration& c = t.calibration_;
  c.calibration_frame = cal;
  c.motion_start_frame = mapping.motion_start_frame;
  c.height_m = body.height;
  c.arm_span_measured_m = span_measured;
  c.arm_span_model_m = body.arm_span;
  c.heading_rad = std::remainder(heading, 2.0 * std::numbers::pi);
  t.source_ = clip.source;
  t.floor_ = b.model_floor;

  // ---- alignment: the calibration frame in the model's calibration pose ----
  const std::vector<Quaterniond> q_pc = calibration_rotations(m, b, c.heading_rad);
  c.pose = model::PoseData(m);
  model::forward_kinematics(m, Vector3d::Zero(), q_pc, c.pose);
  c.q_JB.resize(n_seg);
  for (std::size_t i = 0; i < n_seg; ++i) {
    c.q_JB[i] = (source_orientation(fc, b.segments[i]).conjugate() * c.pose.q_GB[i]).normalized();
  }
  const Vector3d p_root_joint_c = fc.p[static_cast<std::size_t>(b.root_joint)];
  const Vector3d p_hips_c = mean_of(fc, b.hip_centres);
  c.root_offset_B = c.pose.q_GB[0].conjugate() * (p_hips_c - p_root_joint_c);
  model::forward_kinematics(m, p_hips_c, q_pc, c.pose);
  double lowest = std::numeric_limits<double>::infinity();
  for (const model::LandmarkIndex l : b.model_floor) {
    lowest = std::min(lowest, model::landmark_position(m, c.pose, l).z());
  }
  c.vertical_shift_m = -lowest;
  for (Vector3d& p : c.pose.p_G) p.z() += c.vertical_shift_m;

  // ---- the motion samples ----
  const int n = clip.frame_count() - mapping.motion_start_frame;
  t.samples_.assign(n_seg, std::vector<Quaterniond>(static_cast<std::size_t>(n)));
  t.root_samples_.resize(static_cast<std::size_t>(n));
  FramePose f;
  for (int k = 0; k < n; ++k) {
    pose_in_G(clip, mapping.motion_start_frame + k, R_GW, q_GW, f);
    const auto ks = static_cast<std::size_t>(k);
    for (std::size_t i = 0; i < n_seg; ++i) {
      Quaterniond q = (source_orientation(f, b.segments[i]) * c.q_JB[i]).normalized();
      const Quaterniond& previous = k > 0 ? t.samples_[i][ks - 1] : c.pose.q_GB[i];
      if (q.dot(previous) < 0.0) q.coeffs() = -q.coeffs();  // hemisphere continuity
      t.samples_[i][ks] = q;
    }
    t.root_samples_[ks] = f.p[static_cast<std::size_t>(b.root_joint)] + Vector3d(0.0, 0.0, c.vertical_shift_m);
  }

  // ---- smoothing: the marker noise would dominate every derivative ----
  if (options.lowpass_hz > 0.0) {
    const double rate = 1.0 / clip.frame_time_s;
    std::vector<double> channel(static_cast<std::size_t>(n));
    const auto filter = [&](auto get) {
      for (std::size_t k = 0; k < channel.size(); ++k) channel[k] = get(k);
      lowpass_zero_phase(channel, rate, options.lowpass_hz);
    };
    for (int axis = 0; axis < 3; ++axis) {
      filter([&](std::size_t k) -> double { return t.root_samples_[k][axis]; });
      for (std::size_t k = 0; k < channel.size(); ++k) t.root_samples_[k][axis] = channel[k];
    }
    for (std::size_t i = 0; i < n_seg; ++i) {  // hemisphere-continuous components, then back onto the unit sphere
      std::vector<Quaterniond>& q = t.samples_[i];
      for (int comp = 0; comp < 4; ++comp) {
        filter([&](std::size_t k) -> double { return q[k].coeffs()[comp]; });
        for (std::size_t k = 0; k < channel.size(); ++k) q[k].coeffs()[comp] = channel[k];
      }
      for (Quaterniond& x : q) x.normalize();
    }
  }

  // ---- continuous time ----
  t.grid_ = SplineGrid(0.0, clip.frame_time_s, n);
  try {
    t.build_curves(mapping.motion_start_frame);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(fmt::format("{}: {}", clip.source, e.what()));
  }

  // ---- the floor ----
  c.floor_from = mapping.floor_from;
  if (mapping.floor_from == FloorFrom::kStancePlane) {
    // Stance points: the slow floor landmarks at (or near) each sample's lowest, on the filtered samples.
    const StancePlaneOptions& so = options.stance_plane;
    std::vector<std::vector<Vector3d>> lp;
    std::vector<std::vector<double>> ls;
    t.floor_landmarks_at_samples(lp, ls);
    std::vector<Vector3d> stance;
    for (std::size_t k = 0; k < lp.size(); ++k) {
      double low = std::numeric_limits<double>::infinity();
      for (const Vector3d& p : lp[k]) low = std::min(low, p.z());
      for (std::size_t l = 0; l < lp[k].size(); ++l) {
        if (ls[k][l] < so.speed_threshold_mps && lp[k][l].z() <= low + so.height_band_m) stance.push_back(lp[k][l]);
      }
    }
    c.floor_fit = fit_stance_plane(stance, so);
    const StancePlaneFit& fit = c.floor_fit;
    if (fit.accepted) {
      // One rotation about a horizontal axis through the pivot takes the plane's normal to z; then the plane (at
      // the pivot's height) is shifted to z = 0.
      const Vector3d normal = Vector3d(-fit.a, -fit.b, 1.0).normalized();
      c.q_GU = Quaterniond::FromTwoVectors(normal, Vector3d::UnitZ()).normalized();
      c.level_pivot_U = fit.pivot;
      const Eigen::Matrix3d R = c.q_GU.toRotationMatrix();
      const Vector3d to_floor(fit.pivot.x(), fit.pivot.y(), 0.0);
      const auto move = [&](Vector3d& p) { p = R * (p - fit.pivot) + to_floor; };
      for (Vector3d& p : t.root_samples_) move(p);
      for (Vector3d& p : c.pose.p_G) move(p);
      for (Quaterniond& q : c.pose.q_GB) q = (c.q_GU * q).normalized();
      for (std::vector<Quaterniond>& seg : t.samples_) {
        for (Quaterniond& q : seg) q = (c.q_GU * q).normalized();  // a left product keeps hemisphere continuity
      }
      c.vertical_shift_m -= fit.pivot.z();
      t.build_curves(mapping.motion_start_frame);  // the same fits (a constant left rotation is an isometry)
    } else {
      c.floor_from = FloorFrom::kLowestInMotion;
      warnings.push_back(fmt::format(
          "{}: floor_from stance_plane: {} (tilt {:.2f} deg, residual RMS {:.1f} mm, {} of {} stance points over "
          "{:.2f} m); using lowest_in_motion",
          clip.source, fit.reason, fit.tilt_rad * 180.0 / std::numbers::pi, 1e3 * fit.residual_rms_m, fit.inliers,
          fit.points, fit.extent_m));
    }
  }
  if (c.floor_from == FloorFrom::kLowestInMotion) {
    std::vector<std::vector<Vector3d>> lp;
    std::vector<std::vector<double>> ls;
    t.floor_landmarks_at_samples(lp, ls);
    double low = std::numeric_limits<double>::infinity();
    for (const std::vector<Vector3d>& frame : lp) {
      for (const Vector3d& p : frame) low = std::min(low, p.z());
    }
    c.vertical_shift_m -= low;
    for (Vector3d& p : t.root_samples_) p.z() -= low;
    for (Vector3d& p : c.pose.p_G) p.z() -= low;
    t.root_ = PositionSpline(t.grid_, t.root_samples_);
  }
  for (std::size_t i = 0; i < n_seg; ++i) {
    const std::string& name = m.segments()[i].name;
    const RotationFit& fit = t.fits_[i];
    if (fit.max_step_rad > kLargeStepRad) {
      warnings.push_back(fmt::format("{}: segment {} turns {:.1f} deg between frames {} and {}", clip.source, name,
                                     fit.max_step_rad * 180.0 / std::numbers::pi, t.bvh_frame(fit.max_step_index),
                                     t.bvh_frame(fit.max_step_index + 1)));
    }
    if (fit.max_residual_rad > kFitWarnRad) {
      warnings.push_back(fmt::format("{}: segment {}: the orientation curve misses a sample by {:.3g} rad",
                                     clip.source, name, fit.max_residual_rad));
    }
  }
  c.calibration_floor_m = std::numeric_limits<double>::infinity();
  for (const model::LandmarkIndex l : b.model_floor) {
    c.calibration_floor_m = std::min(c.calibration_floor_m, model::landmark_position(m, c.pose, l).z());
  }
  t.warnings_ = std::move(warnings);
  return t;
}

void MotionTruth::build_curves(int motion_start_frame) {
  root_ = PositionSpline(grid_, root_samples_);
  rotation_.clear();
  fits_.clear();
  rotation_.reserve(samples_.size());
  for (std::size_t i = 0; i < samples_.size(); ++i) {
    try {
      rotation_.emplace_back(grid_, samples_[i]);
    } catch (const std::invalid_argument& e) {  // a flip of 180 deg between two frames: name the segment
      throw std::invalid_argument(fmt::format("segment {} (motion samples from BVH frame {}): {}",
                                              model_.segments()[i].name, motion_start_frame, e.what()));
    }
    fits_.push_back(rotation_.back().fit());
  }
}

void MotionTruth::floor_landmarks_at_samples(std::vector<std::vector<Vector3d>>& p,
                                             std::vector<std::vector<double>>& speed) const {
  const int n = grid_.sample_count();
  p.assign(static_cast<std::size_t>(n), std::vector<Vector3d>(floor_.size()));
  speed.assign(static_cast<std::size_t>(n), std::vector<double>(floor_.size()));
  std::vector<SegmentState> states;
  for (int k = 0; k < n; ++k) {
    evaluate(grid_.sample_time_s(k), states);
    for (std::size_t l = 0; l < floor_.size(); ++l) {
      const model::Landmark& lm = model_.landmark(floor_[l]);
      const PointState ps = point_state(states[lm.segment.slot()], lm.p_B);
      p[static_cast<std::size_t>(k)][l] = ps.p_G;
      speed[static_cast<std::size_t>(k)][l] = ps.v_G.norm();
    }
  }
}

StancePlaneFit fit_stance_plane(const std::vector<Vector3d>& points, const StancePlaneOptions& o) {
  StancePlaneFit f;
  f.points = static_cast<int>(points.size());
  if (points.size() < 3) {
    f.reason = fmt::format("{} stance points (a plane needs 3)", points.size());
    return f;
  }
  std::vector<char> inlier(points.size(), 1);
  std::vector<double> r(points.size());
  Eigen::Vector3d x = Eigen::Vector3d::Zero();
  Eigen::Matrix3d normal = Eigen::Matrix3d::Zero();
  double rms = 0.0;
  int count = 0;
  for (int it = 0; it < std::max(o.max_iterations, 1); ++it) {
    // The inliers' horizontal principal axes: a strip narrower than min_width_m (a walk along a line) does not
    // determine the slope across it (the left-right difference of the feet is the skeleton's, not the floor's), so
    // the plane is then z = s u + c along the major axis u, level across it.
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    count = 0;
    for (std::size_t i = 0; i < points.size(); ++i) {
      if (inlier[i]) {
        mean += points[i].head<2>();
        ++count;
      }
    }
    if (count < 3) break;
    mean /= count;
    Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
    for (std::size_t i = 0; i < points.size(); ++i) {
      if (inlier[i]) cov += (points[i].head<2>() - mean) * (points[i].head<2>() - mean).transpose();
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> axes(cov);
    const Eigen::Vector2d minor = axes.eigenvectors().col(0), major = axes.eigenvectors().col(1);
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (std::size_t i = 0; i < points.size(); ++i) {
      if (!inlier[i]) continue;
      const double v = minor.dot(points[i].head<2>() - mean);
      lo = std::min(lo, v);
      hi = std::max(hi, v);
    }
    f.line = hi - lo < o.min_width_m;
    // Least squares on the inliers, in coordinates about the centroid: [u v 1] (s_u s_v c)' = z (v dropped for a
    // strip), normal equations.
    normal.setZero();
    Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < points.size(); ++i) {
      if (!inlier[i]) continue;
      const Eigen::Vector2d d = points[i].head<2>() - mean;
      const Eigen::Vector3d row(major.dot(d), f.line ? 0.0 : minor.dot(d), 1.0);
      normal += row * row.transpose();
      rhs += row * points[i].z();
    }
    if (f.line) normal(1, 1) = 1.0;  // s_v = 0
    const Eigen::LDLT<Eigen::Matrix3d> ldlt(normal);
    if (ldlt.info() != Eigen::Success || !(normal(0, 0) > 1e-9 * count)) {
      f.reason = "the stance points do not span a plane (no horizontal spread)";
      f.inliers = count;
      return f;
    }
    const Eigen::Vector3d s = ldlt.solve(rhs);
    // Back to z = a x + b y + c.
    const Eigen::Vector2d slope = s[0] * major + s[1] * minor;
    x = Eigen::Vector3d(slope.x(), slope.y(), s[2] - slope.dot(mean));
    double ss = 0.0;
    for (std::size_t i = 0; i < points.size(); ++i) {
      r[i] = points[i].z() - (x[0] * points[i].x() + x[1] * points[i].y() + x[2]);
      if (inlier[i]) ss += r[i] * r[i];
    }
    rms = std::sqrt(ss / count);
    // The slopes' standard error, from rms^2 (A'A)^-1 (its slope block; the points are correlated in time, so
    // this is a lower bound).
    const Eigen::Matrix3d inv = normal.inverse();
    const int dof = count - (f.line ? 2 : 3);
    f.tilt_sigma_rad = dof > 0 ? rms * std::sqrt(count / static_cast<double>(dof)) *
                                     std::sqrt(std::max(f.line ? inv(0, 0) : std::max(inv(0, 0), inv(1, 1)), 0.0))
                               : 0.0;
    // Robust scale: 1.4826 x the median absolute residual of all stance points (sigma of a Gaussian bulk).
    std::vector<double> a(points.size());
    for (std::size_t i = 0; i < points.size(); ++i) a[i] = std::abs(r[i]);
    std::nth_element(a.begin(), a.begin() + static_cast<std::ptrdiff_t>(a.size() / 2), a.end());
    const double limit = std::max(o.rejection_sigmas * 1.4826 * a[a.size() / 2], o.min_rejection_m);
    bool changed = false;
    for (std::size_t i = 0; i < points.size(); ++i) {
      const char keep = std::abs(r[i]) <= limit ? 1 : 0;
      changed = changed || keep != inlier[i];
      inlier[i] = keep;
    }
    if (!changed) break;
  }
  count = 0;  // the final inliers (the last pass may have changed them when max_iterations stopped it)
  double ss = 0.0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!inlier[i]) continue;
    const double ri = points[i].z() - (x[0] * points[i].x() + x[1] * points[i].y() + x[2]);
    ss += ri * ri;
    ++count;
  }
  rms = count > 0 ? std::sqrt(ss / count) : 0.0;
  f.inliers = count;
  f.a = x[0];
  f.b = x[1];
  f.c = x[2];
  f.residual_rms_m = rms;
  f.tilt_rad = std::atan(std::hypot(f.a, f.b));
  // The inliers' horizontal spread: centroid and principal axes.
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (inlier[i]) mean += points[i].head<2>();
  }
  mean /= std::max(count, 1);
  Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (inlier[i]) cov += (points[i].head<2>() - mean) * (points[i].head<2>() - mean).transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> axes(cov);
  const Eigen::Vector2d minor = axes.eigenvectors().col(0), major = axes.eigenvectors().col(1);
  double lo_major = std::numeric_limits<double>::infinity(), hi_major = -lo_major, lo_minor = lo_major,
         hi_minor = -lo_major;
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!inlier[i]) continue;
    const double u = major.dot(points[i].head<2>() - mean), v = minor.dot(points[i].head<2>() - mean);
    lo_major = std::min(lo_major, u);
    hi_major = std::max(hi_major, u);
    lo_minor = std::min(lo_minor, v);
    hi_minor = std::max(hi_minor, v);
  }
  f.extent_m = count > 0 ? hi_major - lo_major : 0.0;
  f.width_m = count > 0 ? hi_minor - lo_minor : 0.0;
  f.pivot = Eigen::Vector3d(mean.x(), mean.y(), f.a * mean.x() + f.b * mean.y() + f.c);
  if (count < o.min_points) {
    f.reason = fmt::format("{} stance points, fewer than {}", count, o.min_points);
  } else if (count < o.min_inlier_fraction * f.points) {
    f.reason = fmt::format("the plane holds only {:.0f}% of the stance points (uneven ground or steps)",
                           100.0 * count / f.points);
  } else if (f.extent_m < o.min_extent_m) {
    f.reason = fmt::format("the stance points spread over {:.2f} m, less than {:.2f} m", f.extent_m, o.min_extent_m);
  } else if (!(f.residual_rms_m < o.max_residual_rms_m)) {
    f.reason = fmt::format("the residual RMS {:.1f} mm is not below {:.1f} mm", 1e3 * f.residual_rms_m,
                           1e3 * o.max_residual_rms_m);
  } else if (!(f.tilt_rad < o.max_tilt_rad)) {
    f.reason = fmt::format("the tilt {:.2f} deg is not below {:.2f} deg", f.tilt_rad * 180.0 / std::numbers::pi,
                           o.max_tilt_rad * 180.0 / std::numbers::pi);
  } else {
    f.accepted = true;
  }
  return f;
}

const Quaterniond& MotionTruth::sample_q_GB(int sample, model::SegmentIndex segment) const {
  return samples_.at(segment.slot()).at(static_cast<std::size_t>(sample));
}

const Vector3d& MotionTruth::sample_root_position(int sample) const {
  return root_samples_.at(static_cast<std::size_t>(sample));
}

void MotionTruth::evaluate(double t_s, std::vector<SegmentState>& out) const {
  const std::size_t n = rotation_.size();
  if (out.size() != n) out.resize(n);
  SplineKnot knot;
  grid_.locate(t_s, knot);
  Vector3d p, v, a;
  root_.evaluate(knot, p, v, a);
  const std::vector<model::Segment>& segs = model_.segments();
  for (std::size_t i = 0; i < n; ++i) {
    SegmentState& s = out[i];
    rotation_[i].evaluate(knot, s.q_GB, s.w_B, s.dw_B);
    s.w_G = s.q_GB * s.w_B;
    if (i == 0) {  // the root: the source root joint plus the constant offset
      lever(p, v, a, s.q_GB, s.w_B, s.dw_B, calibration_.root_offset_B, s.p_G, s.v_G, s.a_G);
    } else {  // parents first: the parent is done
      const SegmentState& P = out[segs[i].parent.slot()];
      lever(P.p_G, P.v_G, P.a_G, P.q_GB, P.w_B, P.dw_B, segs[i].joint_offset_parent, s.p_G, s.v_G, s.a_G);
    }
  }
}

io::BodyKinematics sample_truth(const MotionTruth& truth, double rate_hz) {
  if (!std::isfinite(rate_hz) || !(rate_hz > 0.0)) {
    throw std::invalid_argument(fmt::format("sample_truth: rate {} Hz must be finite and positive", rate_hz));
  }
  const model::SkeletonModel& m = truth.model();
  io::BodyKinematics st;
  st.model = m.name();
  st.body = m.body();
  st.rate_hz = rate_hz;
  for (const model::Segment& s : m.segments()) st.segment_names.push_back(s.name);
  const Timestamp end = Timestamp::from_seconds(truth.t_end_s());
  int n = 0;
  while (Timestamp::from_seconds(static_cast<double>(n) / rate_hz) <= end) ++n;
  st.resize(n, true);
  std::vector<SegmentState> states;
  const double total_mass = m.total_mass();
  for (int k = 0; k < n; ++k) {
    const auto ks = static_cast<std::size_t>(k);
    st.t[ks] = Timestamp::from_seconds(static_cast<double>(k) / rate_hz);
    truth.evaluate(st.t[ks].seconds(), states);
    Vector3d cp = Vector3d::Zero(), cv = Vector3d::Zero(), ca = Vector3d::Zero();
    for (int i = 0; i < st.segment_count(); ++i) {
      const SegmentState& s = states[static_cast<std::size_t>(i)];
      const std::size_t at = st.index(k, i);
      st.p_G[at] = s.p_G;
      st.v_G[at] = s.v_G;
      st.a_G[at] = s.a_G;
      st.q_GB[at] = s.q_GB;
      st.w_G[at] = s.w_G;
      st.dw_G[at] = s.q_GB * s.dw_B;
      // The segment's CoM is a point fixed on it: its exact p, v, a.
      const model::SegmentIndex si(i);
      const double mass = m.segment_mass(si);
      const PointState c = point_state(s, m.segment(si).com_B);
      cp += mass * c.p_G;
      cv += mass * c.v_G;
      ca += mass * c.a_G;
    }
    st.com_p_G[ks] = cp / total_mass;
    st.com_v_G[ks] = cv / total_mass;
    st.com_a_G[ks] = ca / total_mass;
  }
  return st;
}

TruthStats truth_stats(const MotionTruth& truth) {
  TruthStats st;
  const model::SkeletonModel& m = truth.model();
  st.samples = truth.sample_count();
  st.duration_s = truth.t_end_s();
  st.height_m = truth.calibration().height_m;
  st.arm_span_m = truth.calibration().arm_span_measured_m;
  const std::vector<model::LandmarkIndex>& floor = truth.floor_landmarks();
  std::vector<double> lowest;
  std::vector<SegmentState> s;
  model::PoseData pose(m);
  double speed_sum = 0.0;
  for (int k = 0; k < st.samples; ++k) {
    truth.evaluate(truth.grid().sample_time_s(k), s);
    for (std::size_t i = 0; i < s.size(); ++i) {
      pose.q_GB[i] = s[i].q_GB;
      pose.p_G[i] = s[i].p_G;
      const double rate = s[i].w_B.norm();
      if (rate > st.max_angular_rate_radps) {
        st.max_angular_rate_radps = rate;
        st.max_angular_rate_segment = m.segments()[i].name;
      }
    }
    double z = std::numeric_limits<double>::infinity();
    for (const model::LandmarkIndex l : floor) z = std::min(z, model::landmark_position(m, pose, l).z());
    lowest.push_back(z);
    speed_sum += s[0].v_G.head<2>().norm();
  }
  std::sort(lowest.begin(), lowest.end());
  st.foot_floor_min_m = lowest.front();
  st.foot_floor_max_m = lowest.back();
  st.foot_floor_p05_m = percentile(lowest, 0.05);
  st.foot_floor_p50_m = percentile(lowest, 0.50);
  st.foot_floor_p95_m = percentile(lowest, 0.95);
  st.foot_floor_within_5cm =
      static_cast<double>(std::count_if(lowest.begin(), lowest.end(), [](double z) { return std::abs(z) <= 0.05; })) /
      static_cast<double>(lowest.size());
  st.pelvis_speed_mean_mps = speed_sum / st.samples;
  std::vector<SegmentState> first, last;
  truth.evaluate(0.0, first);
  truth.evaluate(truth.t_end_s(), last);
  st.pelvis_path_speed_mps = (last[0].p_G - first[0].p_G).head<2>().norm() / st.duration_s;
  for (const RotationFit& f : truth.fits()) {
    st.max_step_rad = std::max(st.max_step_rad, f.max_step_rad);
    st.max_fit_residual_rad = std::max(st.max_fit_residual_rad, f.max_residual_rad);
  }
  return st;
}

}  // namespace kt::sim
