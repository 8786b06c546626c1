#include "engine/body/calibration.h"

#include <fmt/format.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>

#include "engine/ahrs/ahrs.h"
#include "engine/ahrs/ahrs_params_schema.h"
#include "engine/math/so3.h"
#include "io/body_kinematics.h"

namespace kt::body {

namespace {

using Eigen::Matrix3d;
using Eigen::Matrix4d;
using Eigen::Quaterniond;
using Eigen::Vector3d;

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180.0;
const Vector3d kUp_G = Vector3d::UnitZ();

double wrap_pi(double a) {
  a = std::remainder(a, 2.0 * kPi);
  return a <= -kPi ? a + 2.0 * kPi : a;
}

Quaterniond rot_z(double a) { return Quaterniond(Eigen::AngleAxisd(a, Vector3d::UnitZ())); }

// Tukey's biweight: 1 at 0, 0 beyond c.
double tukey(double e, double c) {
  const double u = e / c;
  return std::abs(u) < 1.0 ? (1.0 - u * u) * (1.0 - u * u) : 0.0;
}

int grade_rank(const std::string& g) { return g == "poor" ? 2 : g == "acceptable" ? 1 : 0; }
void downgrade(std::string& grade, const char* to) {
  if (grade_rank(to) > grade_rank(grade)) grade = to;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 == 1 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace

// ---------------------------------------------------------------------------------------------------------------
// Parameters

const config::Schema<CalibrationParams>& calibration_schema() {
  using P = CalibrationParams;
  static const config::Schema<CalibrationParams> schema =
      config::Schema<CalibrationParams>("Sensor-to-segment calibration")
          .add("phase", &P::phase, "calibration phase: auto (the first npose or tpose phase), npose or tpose",
               {"auto", "npose", "tpose"})
          .add("still_window_s", &P::still_window_s, "s", "the pose's last seconds that are averaged", {0.1, 60.0})
          .add("still_gyr_good", &P::still_gyr_good, "rad/s", "bias-free gyro RMS in the window for a good grade",
               {1e-4, 10.0})
          .add("still_gyr_poor", &P::still_gyr_poor, "rad/s",
               "gyro RMS above this: the sensor moved (poor; no heading from it)", {1e-4, 10.0})
          .add("still_acc_good", &P::still_acc_good, "m/s^2", "accelerometer std in the window for a good grade",
               {1e-4, 50.0})
          .add("still_acc_poor", &P::still_acc_poor, "m/s^2", "accelerometer std above this is poor", {1e-4, 50.0})
          .add("gravity_warn_deg", &P::gravity_warn_deg, "deg",
               "measured gravity against the nominal mounting's: acceptable above this", {0.0, 180.0})
          .add("gravity_poor_deg", &P::gravity_poor_deg, "deg",
               "the same: poor above this (upside down or on the wrong segment)", {0.0, 180.0})
          .add("heading_sigma_tilt_deg", &P::heading_sigma_tilt_deg, "deg",
               "tilt floor of the heading weights 1 / (sigma^2 + tilt^2)", {0.01, 90.0})
          .add("heading_max_tilt_deg", &P::heading_max_tilt_deg, "deg",
               "sensors tilted more than this against their nominal mounting give no heading", {0.0, 180.0})
          .add("heading_outlier_deg", &P::heading_outlier_deg, "deg",
               "Tukey cut-off of the robust circular mean of the sensors' headings", {0.1, 180.0})
          .add("heading_warn_deg", &P::heading_warn_deg, "deg", "a sensor's heading residual: acceptable above this",
               {0.0, 180.0})
          .add("heading_poor_deg", &P::heading_poor_deg, "deg", "a sensor's heading residual: poor above this",
               {0.0, 180.0})
          .add("heading_spread_warn_deg", &P::heading_spread_warn_deg, "deg",
               "weighted RMS of the heading residuals: acceptable above this", {0.0, 180.0})
          .add("mag_norm_tolerance", &P::mag_norm_tolerance, "relative",
               "field magnitude against the median of the sensors: acceptable above this, poor above 4x",
               {1e-4, 10.0})
          .add("mag_dip_tolerance_deg", &P::mag_dip_tolerance_deg, "deg",
               "field dip against the median of the sensors: acceptable above this, poor above 4x", {0.01, 90.0})
          .add("forearm_min_rate", &P::forearm_min_rate, "rad/s",
               "functional forearm axis: RMS relative rate along the axis needed", {0.0, 100.0})
          .add("forearm_min_dominance", &P::forearm_min_dominance, "ratio",
               "functional forearm axis: share of the relative-rate energy along the axis needed", {0.34, 1.0})
          .add("forearm_max_correction_deg", &P::forearm_max_correction_deg, "deg",
               "functional forearm axis: a larger correction is refused", {0.0, 180.0})
          .add("hand_touch", &P::hand_touch,
               "hand-touch calibration: auto (on the recording's hand_touch_phase when it has one) or off",
               {"auto", "off"})
          .add("hand_touch_lengths", &P::hand_touch_lengths,
               "hand touch: apply the accepted length corrections to the model, or only report them",
               {"apply", "report"})
          .add("hand_touch_alignments", &P::hand_touch_alignments,
               "hand touch: the arm sensors' alignment corrections estimated with the lengths and applied, estimated "
               "and only reported, or held at the pose's (keep)",
               {"apply", "report", "keep"})
          .add("hand_touch_phase", &P::hand_touch_phase, "phase label of the palms-together window")
          .add("hand_touch_right", &P::hand_touch_right, "landmark of the right hand that touches (model name)")
          .add("hand_touch_left", &P::hand_touch_left, "landmark of the left hand that touches (model name)")
          .add("hand_touch_sigma_closure_m", &P::hand_touch_sigma_closure_m, "m",
               "hand touch: noise of the palm closure per sample", {1e-4, 1.0})
          .add("hand_touch_sigma_length_m", &P::hand_touch_sigma_length_m, "m",
               "hand touch: prior std of each length correction", {1e-4, 1.0})
          .add("hand_touch_sigma_rotation_deg", &P::hand_touch_sigma_rotation_deg, "deg",
               "hand touch: prior std of each alignment correction component", {0.01, 90.0})
          .add("hand_touch_max_length_change_m", &P::hand_touch_max_length_change_m, "m",
               "hand touch: a larger length correction is refused", {0.0, 1.0})
          .add("hand_touch_max_rotation_deg", &P::hand_touch_max_rotation_deg, "deg",
               "hand touch: a larger alignment correction is refused", {0.0, 180.0})
          .add("hand_touch_max_initial_residual_m", &P::hand_touch_max_initial_residual_m, "m",
               "hand touch: RMS palm distance before above this: the palms do not touch", {1e-3, 10.0})
          .add("hand_touch_max_residual_m", &P::hand_touch_max_residual_m, "m",
               "hand touch: RMS palm distance after above this: refused", {1e-4, 10.0})
          .add("hand_touch_min_motion_deg", &P::hand_touch_min_motion_deg, "deg",
               "hand touch: RMS rotation of the upper arms relative to the trunk needed", {0.0, 180.0})
          .add("hand_touch_max_samples", &P::hand_touch_max_samples, "samples",
               "hand touch: the window is thinned evenly to at most this many frames", {20, 100000});
  return schema;
}

std::string_view to_string(FunctionalKind kind) {
  return kind == FunctionalKind::kHandTouch ? "hand_touch" : "forearm_axis";
}

void load_calibration_params(const YAML::Node& node, CalibrationParams& out, const std::string& file,
                             const std::string& prefix) {
  if (!node.IsDefined()) return;
  if (!node.IsMap()) {
    calibration_schema().load(node, out, file, prefix);  // the schema's error for a non-map
    return;
  }
  const auto error = [&](const YAML::Node& at, const std::string& key, const std::string& message) {
    return config::ConfigError(file, at.Mark().line + 1, at.Mark().column + 1, key, message);
  };
  YAML::Node rest(YAML::NodeType::Map);
  YAML::Node functional;
  for (auto it = node.begin(); it != node.end(); ++it) {
    if (it->first.as<std::string>() == "functional") {
      functional = it->second;
    } else {
      rest.force_insert(it->first, it->second);
    }
  }
  calibration_schema().load(rest, out, file, prefix);
  if (!functional.IsDefined() || functional.IsNull()) return;
  const std::string key = prefix.empty() ? "functional" : prefix + ".functional";
  if (!functional.IsSequence()) throw error(functional, key, "must be a list of {type: ..., phase: ...} entries");
  std::vector<FunctionalSpec> specs;
  std::size_t i = 0;
  for (auto entry = functional.begin(); entry != functional.end(); ++entry, ++i) {
    const YAML::Node e = *entry;
    const std::string ek = fmt::format("{}[{}]", key, i);
    if (!e.IsMap()) throw error(e, ek, "must be a map {type: forearm_axis | hand_touch, phase: LABEL}");
    FunctionalSpec spec;
    spec.where = fmt::format("{}:{}", file, e.Mark().line + 1);
    bool have_type = false, have_window = false;
    for (auto it = e.begin(); it != e.end(); ++it) {
      const std::string k = it->first.as<std::string>();
      const YAML::Node v = it->second;
      const std::string vk = ek + "." + k;
      try {
        if (k == "type") {
          const std::string t = v.as<std::string>();
          if (t == "forearm_axis") spec.kind = FunctionalKind::kForearmAxis;
          else if (t == "hand_touch") spec.kind = FunctionalKind::kHandTouch;
          else throw error(v, vk, fmt::format("unknown type '{}'{} (forearm_axis, hand_touch)", t,
                                             config::did_you_mean(t, {"forearm_axis", "hand_touch"})));
          have_type = true;
        } else if (k == "phase") {
          spec.phase = v.as<std::string>();
          if (spec.phase.empty()) throw error(v, vk, "an empty phase label");
        } else if (k == "side") {
          spec.side = v.as<std::string>();
          if (spec.side != "right" && spec.side != "left" && spec.side != "both") {
            throw error(v, vk, fmt::format("unknown side '{}'{} (right, left, both)", spec.side,
                                           config::did_you_mean(spec.side, {"right", "left", "both"})));
          }
        } else if (k == "window_s") {
          if (!v.IsSequence() || v.size() != 2) throw error(v, vk, "must be [start, end] in seconds");
          auto w = v.begin();
          spec.start_s = w->as<double>();
          ++w;
          spec.end_s = w->as<double>();
          if (!std::isfinite(spec.start_s) || !std::isfinite(spec.end_s) || !(spec.start_s < spec.end_s)) {
            throw error(v, vk, fmt::format("[{}, {}] is not a window (finite, start < end)", spec.start_s,
                                           spec.end_s));
          }
          have_window = true;
        } else {
          throw error(it->first, vk, fmt::format("unknown key{} (type, phase, window_s, side)",
                                                 config::did_you_mean(k, {"type", "phase", "window_s", "side"})));
        }
      } catch (const YAML::Exception&) {
        throw error(v, vk, "wrong type");
      }
    }
    if (!have_type) throw error(e, ek + ".type", "missing (forearm_axis or hand_touch)");
    if (have_window == !spec.phase.empty()) {
      throw error(e, ek, "give exactly one of phase (a phase label) and window_s ([start, end] s)");
    }
    if (spec.kind == FunctionalKind::kHandTouch && spec.side != "both") {
      throw error(e, ek + ".side", "hand_touch closes both arms: no side");
    }
    specs.push_back(std::move(spec));
  }
  out.functional = std::move(specs);
}

std::string validate(const CalibrationParams& p) {
  if (std::string e = calibration_schema().validate(p); !e.empty()) return e;
  if (p.still_gyr_poor < p.still_gyr_good) return "still_gyr_poor: must be >= still_gyr_good";
  if (p.still_acc_poor < p.still_acc_good) return "still_acc_poor: must be >= still_acc_good";
  if (p.gravity_poor_deg < p.gravity_warn_deg) return "gravity_poor_deg: must be >= gravity_warn_deg";
  if (p.heading_poor_deg < p.heading_warn_deg) return "heading_poor_deg: must be >= heading_warn_deg";
  for (std::size_t i = 0; i < p.functional.size(); ++i) {
    const FunctionalSpec& f = p.functional[i];
    if (f.phase.empty() && !(std::isfinite(f.start_s) && std::isfinite(f.end_s) && f.start_s < f.end_s)) {
      return fmt::format("functional[{}]: no phase and no valid window", i);
    }
    if (f.side != "right" && f.side != "left" && f.side != "both") {
      return fmt::format("functional[{}].side: '{}' (right, left, both)", i, f.side);
    }
  }
  return "";
}

std::string_view to_string(CalibrationPose pose) { return pose == CalibrationPose::kTPose ? "tpose" : "npose"; }

std::optional<CalibrationPose> parse_calibration_pose(std::string_view text) {
  if (text == "npose") return CalibrationPose::kNPose;
  if (text == "tpose") return CalibrationPose::kTPose;
  return std::nullopt;
}

// ---------------------------------------------------------------------------------------------------------------
// Pose, window, mean

std::vector<Quaterniond> pose_orientations(const model::SkeletonModel& model, CalibrationPose pose,
                                           double heading_rad) {
  model::ReferencePose rp;
  try {
    rp = model::calibration_pose(model, to_string(pose), heading_rad);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(std::string("calibration: ") + e.what());
  }
  model::PoseData data(model);
  model::forward_kinematics(model, rp.p_G_root, rp.q_parent_child, data);
  return data.q_GB;
}

CalibrationWindow find_calibration_window(const std::vector<io::RecordingEvent>& events, std::string_view phase) {
  if (phase != "auto" && !parse_calibration_pose(phase)) {
    throw CalibrationError(fmt::format("calibration.phase: unknown pose '{}' (auto, npose or tpose)", phase));
  }
  const std::vector<io::Phase> phases = io::pair_phases(events);
  std::vector<std::string> seen;
  for (const io::Phase& p : phases) {
    seen.push_back(p.label);
    const bool wanted = phase == "auto" ? parse_calibration_pose(p.label).has_value() : p.label == phase;
    if (!wanted) continue;
    if (!p.end.is_valid()) {
      throw CalibrationError(fmt::format("calibration: the {} phase starting at {:.3f} s was never closed "
                                         "(no phase_end event)", p.label, p.start.seconds()));
    }
    if (!(p.start < p.end)) {
      throw CalibrationError(fmt::format("calibration: the {} phase at {:.3f} s is empty", p.label,
                                         p.start.seconds()));
    }
    return {*parse_calibration_pose(p.label), p.start, p.end};
  }
  std::string list;
  for (const std::string& s : seen) list += (list.empty() ? "" : ", ") + s;
  throw CalibrationError(fmt::format(
      "calibration: the recording has no {} calibration phase (phases found: {}); mark one (phase events npose or "
      "tpose) or give the calibration window explicitly",
      phase == "auto" ? "npose or tpose" : std::string(phase), list.empty() ? "none" : list));
}

Quaterniond chordal_mean(std::span<const Quaterniond> q) {
  Matrix4d M = Matrix4d::Zero();
  int n = 0;
  for (const Quaterniond& qi : q) {
    if (!qi.coeffs().allFinite() || qi.norm() == 0.0) continue;
    const Eigen::Vector4d v = math::to_wxyz(qi.normalized());
    M += v * v.transpose();
    ++n;
  }
  if (n == 0) return Quaterniond::Identity();
  const Eigen::SelfAdjointEigenSolver<Matrix4d> es(M);
  const Eigen::Vector4d v = es.eigenvectors().col(3);  // eigenvalues ascending
  return math::canonical(Quaterniond(v(0), v(1), v(2), v(3)));
}

std::vector<model::DimensionValue> dimension_report(const model::SkeletonModel& model) { return model.dimensions(); }

model::SkeletonModel model_for_recording(const io::RecordingHeader& header, const std::string& model_path) {
  return model::SkeletonModel::load(model_path, io::body_dimensions_from_json(header.body, "recording header body"));
}

std::vector<SensorAlignment> CalibrationResult::alignments() const {
  std::vector<SensorAlignment> out;
  for (const SensorCalibration& s : sensors) {
    if (s.calibrated) out.push_back(s.alignment);
  }
  return out;
}

// ---------------------------------------------------------------------------------------------------------------
// Pose calibration

namespace {

// What the still window gives for one sensor.
struct WindowStats {
  int n = 0;
  std::vector<Quaterniond> q;
  Vector3d f_mean = Vector3d::Zero();
  double gyr_rms = 0.0;  // rad/s, BlockSpread of w_S
  double acc_std = 0.0;  // m/s^2, BlockSpread of f_S
  Vector3d m_mean = Vector3d::Zero();
  int n_mag = 0;
  Vector3d gyr_bias = Vector3d::Zero();  // the AHRS's at the window's end
  Vector3d gyr_mean = Vector3d::Zero();
  Vector3d mag_bias = Vector3d::Zero();  // the AHRS's hard-iron estimate at the window's end (input unit)
  int n_mag_disturbed = 0;
};

bool stream_has_mag(std::span<const ImuSample> s, Timestamp from, Timestamp to) {
  for (const ImuSample& x : s) {
    if (x.t < from) continue;
    if (x.t > to) break;
    if (x.has_mag && x.m_S.allFinite() && x.m_S.norm() > 0.0) return true;
  }
  return false;
}

// The spread of the 0.1 s block means of a vector signal about their mean: movement below about 5 Hz, with white
// sensor noise reduced by the block averaging (so that the numbers do not depend on the sample rate).
class BlockSpread {
 public:
  void add(Timestamp t, const Vector3d& v) {
    const std::int64_t block = t.ns / kBlockNs;
    if (n_ > 0 && block != block_) flush();
    block_ = block;
    sum_ += v;
    ++n_;
  }
  // sqrt(trace(covariance of the block means)); 0 with fewer than two blocks.
  double value() {
    if (n_ > 0) flush();
    if (blocks_ < 2) return 0.0;
    const Vector3d mean = means_sum_ / blocks_;
    return std::sqrt(std::max(0.0, (means_sq_ / blocks_ - mean * mean.transpose()).trace()));
  }

 private:
  static constexpr std::int64_t kBlockNs = 100'000'000;  // 0.1 s
  void flush() {
    const Vector3d m = sum_ / n_;
    means_sum_ += m;
    means_sq_ += m * m.transpose();
    ++blocks_;
    sum_.setZero();
    n_ = 0;
  }
  std::int64_t block_ = 0;
  Vector3d sum_ = Vector3d::Zero(), means_sum_ = Vector3d::Zero();
  Matrix3d means_sq_ = Matrix3d::Zero();
  int n_ = 0, blocks_ = 0;
};

WindowStats run_window(std::span<const ImuSample> samples, Timestamp still_start, Timestamp end,
                       const ahrs::AhrsParams& params, bool use_mag) {
  ahrs::Ahrs engine(params, use_mag);
  WindowStats w;
  Vector3d f_sum = Vector3d::Zero(), w_sum = Vector3d::Zero();
  BlockSpread gyr_spread, acc_spread;
  for (const ImuSample& s : samples) {
    if (s.t > end) break;
    const ahrs::AhrsOutput o = engine.update(s);
    if (s.t < still_start || !o.initialised()) continue;
    if ((o.flags & (ahrs::kFlagTimeBackwards | ahrs::kFlagGyrInvalid | ahrs::kFlagAccInvalid)) != 0) continue;
    if (!s.w_S.allFinite() || !s.f_S.allFinite() || !o.q_GS.coeffs().allFinite()) continue;
    w.q.push_back(o.q_GS);
    f_sum += s.f_S;
    w_sum += s.w_S;
    gyr_spread.add(s.t, s.w_S);
    acc_spread.add(s.t, s.f_S);
    if (use_mag && s.has_mag && s.m_S.allFinite()) {
      w.m_mean += s.m_S;
      ++w.n_mag;
      if (o.mag_disturbed()) ++w.n_mag_disturbed;
    }
    w.gyr_bias = o.gyr_bias;
    w.mag_bias = o.mag_bias;
    ++w.n;
  }
  if (w.n > 0) {
    w.f_mean = f_sum / w.n;
    w.gyr_mean = w_sum / w.n;
    w.gyr_rms = gyr_spread.value();
    w.acc_std = acc_spread.value();
  }
  if (w.n_mag > 0) w.m_mean /= w.n_mag;
  return w;
}

// Robust weighted circular mean (see the header): returns psi and fills the final weights.
double robust_heading(const std::vector<double>& psi, const std::vector<double>& w0, double c,
                      std::vector<double>& w) {
  const std::size_t n = psi.size();
  w.assign(n, 0.0);
  int best = -1;
  double best_support = -1.0;
  for (std::size_t i = 0; i < n; ++i) {
    if (w0[i] <= 0.0) continue;
    double support = 0.0;
    for (std::size_t j = 0; j < n; ++j) support += w0[j] * tukey(wrap_pi(psi[j] - psi[i]), c);
    if (support > best_support) best_support = support, best = static_cast<int>(i);
  }
  if (best < 0) return 0.0;
  double h = psi[static_cast<std::size_t>(best)];
  for (int it = 0; it < 50; ++it) {
    double s = 0.0, co = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      w[i] = w0[i] * tukey(wrap_pi(psi[i] - h), c);
      s += w[i] * std::sin(psi[i]);
      co += w[i] * std::cos(psi[i]);
    }
    if (s == 0.0 && co == 0.0) break;
    const double next = std::atan2(s, co);
    const double step = std::abs(wrap_pi(next - h));
    h = next;
    if (step < 1e-12) break;
  }
  for (std::size_t i = 0; i < n; ++i) w[i] = w0[i] * tukey(wrap_pi(psi[i] - h), c);
  return h;
}

}  // namespace

CalibrationResult calibrate_pose(const model::SkeletonModel& model, std::span<const SensorInput> sensors,
                                 const CalibrationWindow& window, const CalibrationParams& params,
                                 const ahrs::AhrsParams& ahrs_params) {
  if (const std::string e = validate(params); !e.empty()) throw std::invalid_argument("calibration." + e);
  if (!window.start.is_valid() || !window.end.is_valid() || !(window.start < window.end)) {
    throw CalibrationError("calibration: the calibration window is invalid or empty");
  }
  const Timestamp still_start =
      std::max(window.start, window.end - duration_from_seconds(params.still_window_s));

  CalibrationResult result;
  result.window = window;
  CalibrationQuality& quality = result.quality;
  quality.pose = std::string(to_string(window.pose));
  quality.window_start_s = still_start.seconds();
  quality.window_end_s = window.end.seconds();
  quality.dimensions = dimension_report(model);

  // Which inputs are usable (a known site), and 9D or 6D.
  struct Entry {
    const SensorInput* in;
    model::SensorSiteIndex site;
  };
  std::vector<Entry> entries;
  for (const SensorInput& s : sensors) {
    const std::optional<model::SensorSiteIndex> site = model.find_sensor_site(s.site);
    if (!site) {
      quality.missing.push_back(s.name);
      quality.reasons.push_back(fmt::format("{}: site '{}' is not a sensor site of model {}; not calibrated", s.name,
                                            s.site, model.name()));
      downgrade(quality.grade, "poor");
      continue;
    }
    entries.push_back({&s, *site});
  }
  if (entries.empty()) {
    throw CalibrationError(fmt::format("calibration: none of the {} sensors is on a sensor site of model {}",
                                       sensors.size(), model.name()));
  }
  bool all_mag = ahrs_params.mode != "6d";
  for (const Entry& e : entries) all_mag = all_mag && stream_has_mag(e.in->samples, still_start, window.end);
  if (ahrs_params.mode == "9d" && !all_mag) {
    throw CalibrationError("calibration: ahrs.mode is 9d but not every sensor has magnetometer data in the pose");
  }
  result.magnetometer = all_mag;
  quality.magnetometer = all_mag;
  if (!all_mag) {
    quality.notes.push_back("6D (no magnetometer on every sensor): the subject's heading is arbitrary but common; "
                            "each sensor's rotation about the vertical is its nominal mounting's");
  }

  const std::vector<Quaterniond> q_GB_pose0 = pose_orientations(model, window.pose, 0.0);
  const std::size_t n = entries.size();
  std::vector<WindowStats> stats(n);
  std::vector<double> psi_i(n, 0.0), w0(n, 0.0);
  std::vector<Quaterniond> q_GS(n, Quaterniond::Identity());
  for (std::size_t i = 0; i < n; ++i) {
    const Entry& e = entries[i];
    const model::SensorSite& site = model.sensor_site(e.site);
    SensorQuality sq;
    sq.name = e.in->name;
    sq.site = e.in->site;
    sq.has_mag = all_mag;
    WindowStats& w = stats[i];
    w = run_window(e.in->samples, still_start, window.end, ahrs_params, all_mag);
    sq.samples = w.n;
    sq.present = w.n >= 2;
    SensorCalibration sc;
    sc.alignment = {e.in->name, e.in->site, site.segment, site.q_BS_nominal, site.p_B};
    if (!sq.present) {
      quality.missing.push_back(sq.name);
      sq.grade = "poor";
      sq.reasons.push_back(fmt::format("{}: no valid samples in the pose window {:.2f}-{:.2f} s; nominal alignment "
                                       "kept", sq.name, still_start.seconds(), window.end.seconds()));
      quality.sensors.push_back(std::move(sq));
      result.sensors.push_back(std::move(sc));
      continue;
    }
    sq.gyr_rms = w.gyr_rms;
    sq.acc_std = w.acc_std;
    sq.acc_norm = w.f_mean.norm();
    const bool still = sq.gyr_rms <= params.still_gyr_poor && sq.acc_std <= params.still_acc_poor;
    // At rest the window's mean rate is the gyro bias (better than the AHRS's, which may not have converged yet).
    sc.gyr_bias_S = still ? w.gyr_mean : w.gyr_bias;

    // Mean orientation. At rest the mean accelerometer is gravity: the inclination comes from it; in 9D with a
    // field the AHRS judged undisturbed in most of the window, the heading comes from the mean field (hard iron
    // removed) by TRIAD, as the AHRS initialises; otherwise the AHRS's heading stays (a disturbed field is bridged
    // by its gyro integration; in 6D it is arbitrary anyway).
    Quaterniond q = chordal_mean(w.q);
    const bool acc_usable = sq.acc_norm > 0.5 * ahrs_params.gravity && sq.acc_norm < 1.5 * ahrs_params.gravity &&
                            sq.acc_std <= params.still_acc_poor;
    bool triad = false;
    if (acc_usable && all_mag && w.n_mag > 0 && 2 * w.n_mag_disturbed < w.n_mag) {
      const Vector3d up = w.f_mean.normalized(), m = w.m_mean - w.mag_bias;
      const Vector3d north = m - m.dot(up) * up;
      if (north.norm() > 0.05 * m.norm()) {
        Matrix3d R_GS;
        R_GS.row(0) = north.normalized().transpose();
        R_GS.row(1) = up.cross(north.normalized()).transpose();
        R_GS.row(2) = up.transpose();
        q = math::canonical(Quaterniond(R_GS));
        triad = true;
      }
    }
    if (acc_usable && !triad) q = (math::from_two_vectors(q * w.f_mean, kUp_G) * q).normalized();
    q_GS[i] = q;

    // Gravity check against the nominal mounting.
    const Vector3d up_S_meas = sq.acc_norm > 0.0 ? Vector3d(w.f_mean / sq.acc_norm) : Vector3d::Zero();
    const Quaterniond& q_GB0 = q_GB_pose0[site.segment.slot()];
    const Vector3d up_S_pred = site.q_BS_nominal.conjugate() * (q_GB0.conjugate() * kUp_G);
    sq.gravity_angle = std::acos(std::clamp(up_S_meas.dot(up_S_pred), -1.0, 1.0));

    // Heading prior from the nominal mounting: D = q_GS q_BS_nominal^-1 q_GB_pose(0)^-1 = Rz(psi_i) Incl.
    const Quaterniond D = q * site.q_BS_nominal.conjugate() * q_GB0.conjugate();
    const math::HeadingInclination hi = math::split_heading_inclination(D);
    psi_i[i] = hi.heading;
    sq.heading = hi.heading;
    const double st = params.heading_sigma_tilt_deg * kDeg;
    w0[i] = (still && hi.inclination <= params.heading_max_tilt_deg * kDeg)
                ? 1.0 / (st * st + hi.inclination * hi.inclination)
                : 0.0;

    if (w.n_mag > 0) {
      sq.mag_norm = w.m_mean.norm();
      if (sq.mag_norm > 0.0 && up_S_meas.norm() > 0.0) {
        sq.mag_dip = std::asin(std::clamp(-(w.m_mean / sq.mag_norm).dot(up_S_meas), -1.0, 1.0));
      }
    }
    sc.calibrated = true;
    quality.sensors.push_back(std::move(sq));
    result.sensors.push_back(std::move(sc));
  }

  // Magnetic consistency across sensors: each field's magnitude and dip against the medians over the sensors.
  if (all_mag) {
    std::vector<double> norms, dips;
    for (const SensorQuality& sq : quality.sensors) {
      if (sq.present && sq.mag_norm > 0.0) norms.push_back(sq.mag_norm), dips.push_back(sq.mag_dip);
    }
    quality.mag_norm_median = median(norms);
    const double dip_median = median(dips);
    for (SensorQuality& sq : quality.sensors) {
      if (!sq.present || sq.mag_norm <= 0.0 || quality.mag_norm_median <= 0.0) continue;
      sq.mag_norm_ratio = sq.mag_norm / quality.mag_norm_median;
      sq.mag_dip_deviation = sq.mag_dip - dip_median;
    }
  }
  // A sensor whose field disagrees with the others' in magnitude or dip (beyond the "acceptable" tolerances) is in a
  // disturbed field (steel in the floor under the feet, a hard-iron source on the sensor): its field's direction is
  // not north, so it gives no heading to the body, and its own heading about the vertical is the body's (its
  // mounting heading is the nominal one: a disturbed field cannot tell it). Only with at least 3 consistent sensors
  // that give a heading, else nothing is left out (the medians are then no reference).
  std::vector<char> field_ok(n, 1);
  if (all_mag) {
    int consistent = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const SensorQuality& sq = quality.sensors[i];
      if (!result.sensors[i].calibrated || sq.mag_norm <= 0.0) continue;
      field_ok[i] = std::abs(sq.mag_norm_ratio - 1.0) <= params.mag_norm_tolerance &&
                    std::abs(sq.mag_dip_deviation) <= params.mag_dip_tolerance_deg * kDeg;
      if (field_ok[i] && w0[i] > 0.0) ++consistent;
    }
    if (consistent >= 3) {
      for (std::size_t i = 0; i < n; ++i) {
        if (!field_ok[i]) w0[i] = 0.0;
      }
    } else {
      std::fill(field_ok.begin(), field_ok.end(), 1);
    }
  }

  // The heading psi.
  std::vector<double> w(n, 0.0);
  double psi = 0.0;
  bool any_weight = std::any_of(w0.begin(), w0.end(), [](double x) { return x > 0.0; });
  std::vector<double> offset(n, 0.0);
  if (all_mag) {
    if (any_weight) {
      psi = robust_heading(psi_i, w0, params.heading_outlier_deg * kDeg, w);
    } else {
      // No sensor agrees with its nominal mounting: equal weights over the present sensors.
      double s = 0.0, c = 0.0;
      for (std::size_t i = 0; i < n; ++i) {
        if (!result.sensors[i].calibrated) continue;
        s += std::sin(psi_i[i]);
        c += std::cos(psi_i[i]);
      }
      psi = std::atan2(s, c);
    }
  } else {
    // 6D: the common frame is the reference sensor's AHRS frame (the root segment's sensor, else the heaviest).
    int ref = -1;
    for (std::size_t i = 0; i < n; ++i) {
      if (w0[i] <= 0.0) continue;
      const bool root = model.sensor_site(entries[i].site).segment == model::SegmentIndex(0);
      if (root) {
        ref = static_cast<int>(i);
        break;
      }
      if (ref < 0 || w0[i] > w0[static_cast<std::size_t>(ref)]) ref = static_cast<int>(i);
    }
    if (ref < 0) {
      for (std::size_t i = 0; i < n && ref < 0; ++i) {
        if (result.sensors[i].calibrated) ref = static_cast<int>(i);
      }
    }
    if (ref >= 0) psi = psi_i[static_cast<std::size_t>(ref)];
    for (std::size_t i = 0; i < n; ++i) {
      offset[i] = wrap_pi(psi - psi_i[i]);
      w[i] = w0[i];
    }
  }
  result.heading = psi;
  quality.heading = psi;
  for (std::size_t i = 0; i < n; ++i) {
    if (field_ok[i] || !result.sensors[i].calibrated) continue;
    offset[i] = wrap_pi(psi - psi_i[i]);  // the body's heading: the nominal mounting about the vertical
    result.sensors[i].field_consistent = false;
  }

  // Alignments: q_BS = q_GB_pose(psi)^-1 Rz(d_i) q_GS.
  const std::vector<Quaterniond> q_GB_pose = pose_orientations(model, window.pose, psi);
  double sw = 0.0, swe2 = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    SensorCalibration& sc = result.sensors[i];
    SensorQuality& sq = quality.sensors[i];
    if (!sc.calibrated) continue;
    sc.heading_offset = offset[i];
    sc.q_GS_pose = math::canonical(rot_z(offset[i]) * q_GS[i]);
    sc.alignment.q_BS = math::canonical(q_GB_pose[sc.alignment.segment.slot()].conjugate() * sc.q_GS_pose);
    sq.heading_weight = w[i];
    sq.heading_residual = all_mag ? wrap_pi(psi_i[i] - psi) : 0.0;
    if (w[i] > 0.0) {
      sw += w[i];
      swe2 += w[i] * sq.heading_residual * sq.heading_residual;
      ++quality.heading_sensors;
    }
  }
  quality.heading_spread = sw > 0.0 ? std::sqrt(swe2 / sw) : 0.0;
  // The alignment and its uncertainty proxy (SensorQuality::alignment_sigma_B).
  const double sigma_psi2 =
      quality.heading_sensors > 0 ? quality.heading_spread * quality.heading_spread / quality.heading_sensors : 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    SensorCalibration& sc = result.sensors[i];
    SensorQuality& sq = quality.sensors[i];
    sq.q_BS = sc.alignment.q_BS;
    if (!sc.calibrated) continue;
    sq.alignment_source = quality.pose;
    const double tilt = sq.acc_norm > 0.0 ? sq.acc_std / sq.acc_norm : 1.0;
    const double st = params.heading_sigma_tilt_deg * kDeg;
    const double s_tilt2 = tilt * tilt + st * st;
    const double s_head2 = all_mag ? sq.heading_residual * sq.heading_residual + sigma_psi2 + st * st
                                   : std::numeric_limits<double>::infinity();
    const Vector3d v_B = q_GB_pose[sc.alignment.segment.slot()].conjugate() * kUp_G;  // the vertical in B
    for (int j = 0; j < 3; ++j) {
      const double c2 = v_B(j) * v_B(j);
      sq.alignment_sigma_B(j) = c2 > 1e-9 && !all_mag ? std::numeric_limits<double>::infinity()
                                                      : std::sqrt(s_tilt2 * (1.0 - c2) + (all_mag ? s_head2 * c2 : 0.0));
    }
  }
  double wmax = 0.0;
  for (const SensorQuality& sq : quality.sensors) wmax = std::max(wmax, sq.heading_weight);
  for (SensorQuality& sq : quality.sensors) sq.heading_weight = wmax > 0.0 ? sq.heading_weight / wmax : 0.0;

  // Grades and reasons.
  for (std::size_t i = 0; i < quality.sensors.size(); ++i) {
    SensorQuality& sq = quality.sensors[i];
    if (!sq.present) continue;
    const auto flag = [&](const char* level, std::string why) {
      downgrade(sq.grade, level);
      sq.reasons.push_back(sq.name + ": " + std::move(why));
    };
    if (sq.gyr_rms > params.still_gyr_poor) {
      flag("poor", fmt::format("moved during the pose (gyro RMS {:.1f} deg/s)", sq.gyr_rms / kDeg));
    } else if (sq.gyr_rms > params.still_gyr_good) {
      flag("acceptable", fmt::format("not quite still (gyro RMS {:.1f} deg/s)", sq.gyr_rms / kDeg));
    }
    if (sq.acc_std > params.still_acc_poor) {
      flag("poor", fmt::format("accelerometer unsteady in the pose (std {:.2f} m/s^2)", sq.acc_std));
    } else if (sq.acc_std > params.still_acc_good) {
      flag("acceptable", fmt::format("accelerometer not quite steady (std {:.2f} m/s^2)", sq.acc_std));
    }
    const double g_deg = sq.gravity_angle / kDeg;
    if (g_deg > params.gravity_poor_deg) {
      flag("poor", fmt::format("measured gravity is {:.0f} deg from where the nominal mounting puts it: mounted "
                               "upside down or rotated, on the wrong segment, or the segment not in the {}",
                               g_deg, quality.pose));
    } else if (g_deg > params.gravity_warn_deg) {
      flag("acceptable", fmt::format("measured gravity is {:.0f} deg from the nominal mounting's (strap rotated or "
                                     "the segment not quite in the {})", g_deg, quality.pose));
    }
    if (all_mag) {
      const double h_deg = std::abs(sq.heading_residual) / kDeg;
      if (!result.sensors[i].field_consistent) {
        flag("acceptable", fmt::format("left out of the body's heading (its field disagrees with the other sensors'; "
                                       "its field's heading is {:.0f} deg from the body's): mounting heading taken as "
                                       "nominal", sq.heading_residual / kDeg));
      } else if (h_deg > params.heading_poor_deg) {
        flag("poor", fmt::format("its heading is {:.0f} deg from the body's: mounted rotated or facing backwards, or "
                                 "on the wrong segment", h_deg));
      } else if (h_deg > params.heading_warn_deg) {
        flag("acceptable", fmt::format("its heading is {:.0f} deg from the body's (strap rotated about the skin "
                                       "normal, or the segment turned in the pose)", h_deg));
      }
      const double dn = std::abs(sq.mag_norm_ratio - 1.0);
      if (dn > 4.0 * params.mag_norm_tolerance) {
        flag("poor", fmt::format("magnetic field magnitude {:.0f}% off the other sensors': disturbed or hard iron",
                                 100.0 * (sq.mag_norm_ratio - 1.0)));
      } else if (dn > params.mag_norm_tolerance) {
        flag("acceptable", fmt::format("magnetic field magnitude {:.1f}% off the other sensors'",
                                       100.0 * (sq.mag_norm_ratio - 1.0)));
      }
      const double dd = std::abs(sq.mag_dip_deviation) / kDeg;
      if (dd > 4.0 * params.mag_dip_tolerance_deg) {
        flag("poor", fmt::format("magnetic dip {:.1f} deg off the other sensors': disturbed field", dd));
      } else if (dd > params.mag_dip_tolerance_deg) {
        flag("acceptable", fmt::format("magnetic dip {:.1f} deg off the other sensors'", dd));
      }
    }
  }
  for (const SensorQuality& sq : quality.sensors) {
    downgrade(quality.grade, sq.grade.c_str());
    quality.reasons.insert(quality.reasons.end(), sq.reasons.begin(), sq.reasons.end());
  }
  if (quality.heading_sensors == 0) {
    downgrade(quality.grade, "poor");
    quality.reasons.push_back("no sensor agrees with its nominal mounting and was still: the subject's heading is "
                              "unreliable");
  } else if (all_mag && quality.heading_spread > params.heading_spread_warn_deg * kDeg) {
    downgrade(quality.grade, "acceptable");
    quality.reasons.push_back(fmt::format("the sensors' headings spread {:.1f} deg (RMS) around the body's",
                                          quality.heading_spread / kDeg));
  }
  // Sites of the model's default set that the suit does not have: informative (any subset is allowed).
  if (!model.default_sensor_set().empty()) {
    std::string absent;
    for (const model::SensorSiteIndex s : model.sensor_set(model.default_sensor_set())) {
      const std::string& name = model.sensor_site(s).name;
      const bool have =
          std::any_of(sensors.begin(), sensors.end(), [&](const SensorInput& x) { return x.site == name; });
      if (!have) absent += (absent.empty() ? "" : ", ") + name;
    }
    if (!absent.empty()) {
      quality.notes.push_back(fmt::format("not in the suit ({} set of {}): {}", model.default_sensor_set(),
                                          model.name(), absent));
    }
  }
  return result;
}

namespace {
// Every imu stream of a recording as a calibration input, by its site (its name when it has none).
std::vector<SensorInput> sensor_inputs(const io::RecordingContents& recording) {
  std::vector<SensorInput> inputs;
  for (const io::ImuStreamSamples& s : recording.imu) {
    inputs.push_back({s.stream.name, s.stream.site.empty() ? s.stream.name : s.stream.site,
                      std::span<const ImuSample>(s.samples)});
  }
  return inputs;
}
}  // namespace

CalibrationResult calibrate_recording(const model::SkeletonModel& model, const io::RecordingContents& recording,
                                      const CalibrationParams& params, const ahrs::AhrsParams& ahrs,
                                      std::optional<CalibrationWindow> window) {
  const CalibrationWindow w = window ? *window : find_calibration_window(recording.events, params.phase);
  const std::vector<SensorInput> inputs = sensor_inputs(recording);
  if (inputs.empty()) throw CalibrationError("calibration: the recording has no imu stream");
  return calibrate_pose(model, inputs, w, params, ahrs);
}

// ---------------------------------------------------------------------------------------------------------------
// Report

std::string CalibrationQuality::text() const {
  std::ostringstream os;
  os << fmt::format("Calibration quality: {} ({}, {}, still window {:.2f}-{:.2f} s)\n", grade, pose,
                    magnetometer ? "9D" : "6D", window_start_s, window_end_s);
  if (magnetometer) {
    os << fmt::format("  heading {:.1f} deg from {} sensors, spread {:.1f} deg RMS; field median {:.2f}\n",
                      heading / kDeg, heading_sensors, heading_spread / kDeg, mag_norm_median);
  } else {
    os << fmt::format("  heading {:.1f} deg (arbitrary, common: 6D) from {} sensors\n", heading / kDeg,
                      heading_sensors);
  }
  os << fmt::format("  {:<16} {:>5} {:>8} {:>8} {:>8} {:>8} {:>6} {:>7} {:>7}  {}\n", "sensor", "n", "gyr d/s",
                    "acc std", "grav deg", "head deg", "weight", "|m| %", "dip deg", "grade");
  for (const SensorQuality& s : sensors) {
    if (!s.present) {
      os << fmt::format("  {:<16} {:>5}  missing\n", s.name, s.samples);
      continue;
    }
    os << fmt::format("  {:<16} {:>5} {:>8.2f} {:>8.3f} {:>8.1f} {:>8.1f} {:>6.2f} {:>7.1f} {:>7.1f}  {}\n", s.name,
                      s.samples, s.gyr_rms / kDeg, s.acc_std, s.gravity_angle / kDeg, s.heading_residual / kDeg,
                      s.heading_weight, s.has_mag ? 100.0 * (s.mag_norm_ratio - 1.0) : 0.0,
                      s.has_mag ? s.mag_dip_deviation / kDeg : 0.0, s.grade);
  }
  os << "  alignment q_BS (w, x, y, z) and its 1-sigma proxy about X_B/Y_B/Z_B in deg (- unobserved):\n";
  const auto sig = [](double v) { return std::isfinite(v) ? fmt::format("{:5.1f}", v / kDeg) : std::string("    -"); };
  for (const SensorQuality& s : sensors) {
    if (!s.present) continue;
    os << fmt::format("  {:<16} ({:+.4f}, {:+.4f}, {:+.4f}, {:+.4f})  {} {} {}  {}\n", s.name, s.q_BS.w(), s.q_BS.x(),
                      s.q_BS.y(), s.q_BS.z(), sig(s.alignment_sigma_B(0)), sig(s.alignment_sigma_B(1)),
                      sig(s.alignment_sigma_B(2)), s.alignment_source);
  }
  for (const ForearmAxisReport& f : forearm_axis) {
    const ForearmAxisResult& r = f.result;
    os << fmt::format("  forearm axis {} ({:.2f}-{:.2f} s): {}; correction {:.1f} deg, {:.0f}% along the axis, "
                      "{:.2f} rad/s RMS, {} pairs{}\n", f.sensor, f.start_s, f.end_s,
                      r.accepted ? "accepted" : "refused", r.correction / kDeg, 100.0 * r.dominance, r.rate_rms,
                      r.samples, r.accepted ? "" : ": " + r.reason);
  }
  if (hand_touch) {
    const HandTouchResult& h = *hand_touch;
    os << fmt::format("  hand touch ({:.2f}-{:.2f} s, {} frames, arm motion {:.0f} deg RMS): {}; palm closure RMS "
                      "{:.1f} mm before, {:.1f} mm after (max {:.1f} mm){}\n", h.window_start_s, h.window_end_s,
                      h.samples, h.motion / kDeg, h.accepted ? "accepted" : "refused", 1e3 * h.residual_before,
                      1e3 * h.residual_after, 1e3 * h.residual_after_max, h.accepted ? "" : ": " + h.reason);
    for (const HandTouchLength& l : h.lengths) {
      os << fmt::format("    {:<16} {:.3f} m {:+.1f} mm (sigma {:.1f} mm){}\n", l.name, l.before, 1e3 * l.correction,
                        1e3 * l.sigma, l.observed ? "" : " unobserved: not applied");
    }
    for (const HandTouchSensor& t : h.sensors) {
      const auto comp = [&](int j) {
        return t.observed[static_cast<std::size_t>(j)]
                   ? fmt::format("{:+5.1f}+-{:.1f}", t.delta_B(j) / kDeg, t.sigma_B(j) / kDeg)
                   : std::string("    unobserved");
      };
      os << fmt::format("    {:<16} correction about X_B/Y_B/Z_B deg: {}  {}  {}\n", t.name, comp(0), comp(1), comp(2));
    }
  }
  for (const std::string& r : reasons) os << "  - " << r << "\n";
  for (const std::string& r : notes) os << "  note: " << r << "\n";
  if (!dimensions.empty()) {
    std::string measured, regressed;
    for (const model::DimensionValue& d : dimensions) {
      if (d.measured_by.empty()) {
        regressed += (regressed.empty() ? "" : ", ") + d.name;
      } else {
        measured += fmt::format("{}{} {:.3f} m ({})", measured.empty() ? "" : ", ", d.name, d.value, d.measured_by);
      }
    }
    os << "  body dimensions measured: " << (measured.empty() ? "none" : measured) << "\n";
    os << "  body dimensions regressed on height: " << (regressed.empty() ? "none" : regressed) << "\n";
  }
  return os.str();
}

namespace {
// A sigma vector for JSON: +inf (unobserved) as null.
nlohmann::json sigma_json(const Vector3d& v) {
  nlohmann::json a = nlohmann::json::array();
  for (int j = 0; j < 3; ++j) a.push_back(std::isfinite(v(j)) ? nlohmann::json(v(j)) : nlohmann::json(nullptr));
  return a;
}
}  // namespace

nlohmann::json CalibrationQuality::to_json() const {
  nlohmann::json j;
  j["grade"] = grade;
  j["reasons"] = reasons;
  j["notes"] = notes;
  j["pose"] = pose;
  j["window_start_s"] = window_start_s;
  j["window_end_s"] = window_end_s;
  j["magnetometer"] = magnetometer;
  j["mode"] = magnetometer ? "9d" : "6d";
  j["heading_rad"] = heading;
  j["heading_spread_rad"] = heading_spread;
  j["heading_sensors"] = heading_sensors;
  j["mag_norm_median"] = mag_norm_median;
  j["missing"] = missing;
  nlohmann::json list = nlohmann::json::array();
  for (const SensorQuality& s : sensors) {
    list.push_back({{"name", s.name},
                    {"site", s.site},
                    {"present", s.present},
                    {"samples", s.samples},
                    {"gyr_rms_radps", s.gyr_rms},
                    {"acc_std_mps2", s.acc_std},
                    {"acc_norm_mps2", s.acc_norm},
                    {"gravity_angle_rad", s.gravity_angle},
                    {"heading_rad", s.heading},
                    {"heading_residual_rad", s.heading_residual},
                    {"heading_weight", s.heading_weight},
                    {"has_mag", s.has_mag},
                    {"mag_norm", s.mag_norm},
                    {"mag_norm_ratio", s.mag_norm_ratio},
                    {"mag_dip_rad", s.mag_dip},
                    {"mag_dip_deviation_rad", s.mag_dip_deviation},
                    {"grade", s.grade},
                    {"reasons", s.reasons},
                    {"q_BS", {s.q_BS.w(), s.q_BS.x(), s.q_BS.y(), s.q_BS.z()}},
                    {"alignment_source", s.alignment_source},
                    {"alignment_sigma_rad", sigma_json(s.alignment_sigma_B)}});
  }
  j["sensors"] = std::move(list);
  nlohmann::json dims = nlohmann::json::array();
  for (const model::DimensionValue& d : dimensions) {
    dims.push_back({{"name", d.name}, {"value", d.value}, {"measured_by", d.measured_by},
                    {"source", d.measured_by.empty() ? "regression" : "measured"}});
  }
  j["dimensions"] = std::move(dims);
  nlohmann::json fa = nlohmann::json::array();
  for (const ForearmAxisReport& f : forearm_axis) {
    const ForearmAxisResult& r = f.result;
    fa.push_back({{"sensor", f.sensor}, {"upper_arm", f.upper_arm}, {"start_s", f.start_s}, {"end_s", f.end_s},
                  {"accepted", r.accepted}, {"reason", r.reason},
                  {"q_BS", {r.q_BS.w(), r.q_BS.x(), r.q_BS.y(), r.q_BS.z()}},
                  {"axis_S", {r.axis_S.x(), r.axis_S.y(), r.axis_S.z()}}, {"correction_rad", r.correction},
                  {"dominance", r.dominance}, {"rate_rms_radps", r.rate_rms}, {"samples", r.samples}});
  }
  j["forearm_axis"] = std::move(fa);
  if (hand_touch) {
    const HandTouchResult& h = *hand_touch;
    nlohmann::json ht = {{"accepted", h.accepted}, {"reason", h.reason}, {"window_start_s", h.window_start_s},
                         {"window_end_s", h.window_end_s}, {"samples", h.samples}, {"motion_rad", h.motion},
                         {"residual_before_m", h.residual_before}, {"residual_after_m", h.residual_after},
                         {"residual_after_max_m", h.residual_after_max}, {"iterations", h.iterations}};
    nlohmann::json ls = nlohmann::json::array();
    for (const HandTouchLength& l : h.lengths) {
      ls.push_back({{"name", l.name}, {"before_m", l.before}, {"correction_m", l.correction}, {"sigma_m", l.sigma},
                    {"observed", l.observed}});
    }
    ht["lengths"] = std::move(ls);
    nlohmann::json ss = nlohmann::json::array();
    for (const HandTouchSensor& t : h.sensors) {
      ss.push_back({{"name", t.name}, {"site", t.site},
                    {"delta_B_rad", {t.delta_B.x(), t.delta_B.y(), t.delta_B.z()}},
                    {"sigma_B_rad", {t.sigma_B.x(), t.sigma_B.y(), t.sigma_B.z()}},
                    {"observed", {t.observed[0], t.observed[1], t.observed[2]}},
                    {"q_BS", {t.q_BS.w(), t.q_BS.x(), t.q_BS.y(), t.q_BS.z()}}});
    }
    ht["sensors"] = std::move(ss);
    nlohmann::json ds = nlohmann::json::array();
    for (const model::DimensionValue& d : h.dimensions) ds.push_back({{"name", d.name}, {"value", d.value}});
    ht["dimensions"] = std::move(ds);
    j["hand_touch"] = std::move(ht);
  } else {
    j["hand_touch"] = nullptr;
  }
  return j;
}

// ---------------------------------------------------------------------------------------------------------------
// Functional forearm axis

namespace {

struct Track {
  Timestamp t;
  Quaterniond q_GS;
  Vector3d w_S;  // bias-corrected
};

std::vector<Track> track(std::span<const ImuSample> samples, Timestamp start, Timestamp end,
                         const ahrs::AhrsParams& params, bool use_mag) {
  ahrs::Ahrs engine(params, use_mag);
  std::vector<Track> out;
  for (const ImuSample& s : samples) {
    if (s.t > end) break;
    const ahrs::AhrsOutput o = engine.update(s);
    if (s.t < start || !o.initialised() || !s.w_S.allFinite()) continue;
    if ((o.flags & (ahrs::kFlagTimeBackwards | ahrs::kFlagGyrInvalid | ahrs::kFlagGap)) != 0) continue;
    out.push_back({s.t, o.q_GS, s.w_S - o.gyr_bias});
  }
  return out;
}

double median_dt(const std::vector<Track>& tr) {
  std::vector<double> dt;
  for (std::size_t i = 1; i < tr.size(); ++i) dt.push_back((tr[i].t.ns - tr[i - 1].t.ns) * 1e-9);
  return median(dt);
}

}  // namespace

ForearmAxisResult calibrate_forearm_axis(std::span<const ImuSample> forearm, std::span<const ImuSample> upper_arm,
                                         Timestamp start, Timestamp end, const Quaterniond& q_BS_forearm,
                                         double relative_heading, const CalibrationParams& params,
                                         const ahrs::AhrsParams& ahrs_params) {
  ForearmAxisResult r;
  r.q_BS = q_BS_forearm;
  if (const std::string e = validate(params); !e.empty()) {
    r.reason = "invalid parameters: calibration." + e;
    return r;
  }
  if (!start.is_valid() || !end.is_valid() || !(start < end)) {
    r.reason = "the window is invalid or empty";
    return r;
  }
  const bool use_mag = ahrs_params.mode != "6d" && stream_has_mag(forearm, start, end) &&
                       stream_has_mag(upper_arm, start, end);
  if (ahrs_params.mode == "9d" && !use_mag) {
    r.reason = "ahrs.mode is 9d but a sensor lacks magnetometer data in the window";
    return r;
  }
  const std::vector<Track> f = track(forearm, start, end, ahrs_params, use_mag);
  const std::vector<Track> u = track(upper_arm, start, end, ahrs_params, use_mag);
  const double dt = std::min(median_dt(f), median_dt(u));
  const std::int64_t tol = static_cast<std::int64_t>(0.5 * (dt > 0.0 ? dt : 0.01) * 1e9);
  const Quaterniond q_rel = rot_z(relative_heading);  // Rz(d_u - d_f): upper arm's AHRS frame -> forearm's
  Matrix3d M = Matrix3d::Zero();
  std::size_t j = 0;
  for (const Track& a : f) {
    while (j < u.size() && u[j].t.ns < a.t.ns - tol) ++j;
    if (j >= u.size()) break;
    if (std::llabs(u[j].t.ns - a.t.ns) > tol) continue;
    const Quaterniond q_SfSu = a.q_GS.conjugate() * q_rel * u[j].q_GS;
    const Vector3d w_rel = a.w_S - q_SfSu * u[j].w_S;
    if (!w_rel.allFinite()) continue;
    M += w_rel * w_rel.transpose();
    ++r.samples;
  }
  if (r.samples < 10) {
    r.reason = fmt::format("only {} sample pairs of the two sensors in the window", r.samples);
    return r;
  }
  const Eigen::SelfAdjointEigenSolver<Matrix3d> es(M);
  const double trace = M.trace();
  Vector3d a = es.eigenvectors().col(2).normalized();
  const Vector3d y_S = q_BS_forearm.conjugate() * Vector3d::UnitY();
  if (a.dot(y_S) < 0.0) a = -a;
  r.axis_S = a;
  r.dominance = trace > 0.0 ? es.eigenvalues()(2) / trace : 0.0;
  r.rate_rms = std::sqrt(std::max(0.0, es.eigenvalues()(2)) / r.samples);
  r.correction = std::acos(std::clamp(a.dot(y_S.normalized()), -1.0, 1.0));
  if (r.rate_rms < params.forearm_min_rate) {
    r.reason = fmt::format("too little pronation/supination: {:.2f} rad/s RMS along the axis, {:.2f} needed",
                           r.rate_rms, params.forearm_min_rate);
    return r;
  }
  if (r.dominance < params.forearm_min_dominance) {
    r.reason = fmt::format("the relative rotation has no dominant axis ({:.0f}% along it, {:.0f}% needed): not a "
                           "pure pronation/supination", 100.0 * r.dominance, 100.0 * params.forearm_min_dominance);
    return r;
  }
  if (r.correction > params.forearm_max_correction_deg * kDeg) {
    r.reason = fmt::format("the measured axis is {:.0f} deg from the segment's Y axis (at most {:.0f}): refused",
                           r.correction / kDeg, params.forearm_max_correction_deg);
    return r;
  }
  // q_BS' = q_BS q_c^-1 with q_c y_S = a: then q_BS'^-1 Y_B = q_c y_S = a.
  const Quaterniond q_c = math::from_two_vectors(y_S, a);
  r.q_BS = math::canonical(q_BS_forearm * q_c.conjugate());
  r.accepted = true;
  return r;
}

// ---------------------------------------------------------------------------------------------------------------
// Hand-touch calibration

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// One arm: the segments from the common segment's child to the palm's segment, and the palm in the last one.
struct ArmChain {
  std::vector<model::SegmentIndex> segments;  // shoulder, upper arm, forearm, hand
  Vector3d palm_B = Vector3d::Zero();
};

std::vector<model::SegmentIndex> ancestors(const model::SkeletonModel& m, model::SegmentIndex s) {
  std::vector<model::SegmentIndex> out;
  for (model::SegmentIndex i = s; i.valid(); i = m.segment(i).parent) out.push_back(i);
  return out;  // s, parent, ..., root
}

// theta = [delta_i (3 per arm sensor) ..., dL_upper, dL_fore, dW_shoulder].
class ClosureProblem {
 public:
  ClosureProblem(const model::SkeletonModel& model, std::span<const SensorAlignment> alignments,
                 model::SegmentIndex common, ArmChain right, ArmChain left, std::vector<int> arm_sensors)
      : model_(&model),
        layout_(model, std::vector<SensorAlignment>(alignments.begin(), alignments.end())),
        base_(alignments.begin(), alignments.end()),
        common_(common),
        chains_{std::move(right), std::move(left)},
        arm_sensors_(std::move(arm_sensors)) {}

  int size() const { return 3 * static_cast<int>(arm_sensors_.size()) + 3; }
  int length_index() const { return 3 * static_cast<int>(arm_sensors_.size()); }
  const std::vector<int>& arm_sensors() const { return arm_sensors_; }
  const ArmChain& chain(int side) const { return chains_[side]; }

  // The corrected alignment of arm sensor k.
  Quaterniond corrected(int k, const Eigen::VectorXd& theta) const {
    const SensorAlignment& a = base_[static_cast<std::size_t>(arm_sensors_[static_cast<std::size_t>(k)])];
    return math::canonical(math::exp_quat(theta.segment<3>(3 * k)) * a.q_BS);
  }
  // Joint offsets of one chain with the length corrections.
  std::array<Vector3d, 4> offsets(int side, const Eigen::VectorXd& theta) const {
    const ArmChain& c = chains_[side];
    std::array<Vector3d, 4> o;
    for (std::size_t j = 0; j < 4; ++j) o[j] = model_->segment(c.segments[j]).joint_offset_parent;
    const int l = length_index();
    const double side_sign = o[1].z() >= 0.0 ? 1.0 : -1.0;
    o[1].z() += side_sign * 0.5 * theta(l + 2);
    if (o[2].norm() > 0.0) o[2] += theta(l) * o[2].normalized();
    if (o[3].norm() > 0.0) o[3] += theta(l + 1) * o[3].normalized();
    return o;
  }
  // Palm-to-palm vectors of every frame (3 per frame), m.
  Eigen::VectorXd residuals(const Eigen::VectorXd& theta, std::span<const OrientationFrame> frames) {
    for (std::size_t k = 0; k < arm_sensors_.size(); ++k) {
      const int i = arm_sensors_[k];
      layout_.set_alignment(i, corrected(static_cast<int>(k), theta), base_[static_cast<std::size_t>(i)].r_B);
    }
    const std::array<std::array<Vector3d, 4>, 2> o = {offsets(0, theta), offsets(1, theta)};
    Eigen::VectorXd r(3 * static_cast<Eigen::Index>(frames.size()));
    for (std::size_t f = 0; f < frames.size(); ++f) {
      layout_.segment_orientations(frames[f].q_GS, q_GB_);
      Vector3d p[2];
      for (int side = 0; side < 2; ++side) {
        const ArmChain& c = chains_[side];
        Vector3d x = q_GB_[common_.slot()] * o[side][0];
        for (std::size_t j = 1; j < 4; ++j) x += q_GB_[c.segments[j - 1].slot()] * o[side][j];
        x += q_GB_[c.segments[3].slot()] * c.palm_B;
        p[side] = x;
      }
      r.segment<3>(3 * static_cast<Eigen::Index>(f)) = p[0] - p[1];
    }
    return r;
  }
  // q_GB of every segment at one frame with the input alignments.
  void orientations(const OrientationFrame& frame, std::vector<Quaterniond>& q_GB) {
    for (const int i : arm_sensors_) layout_.set_alignment(i, base_[static_cast<std::size_t>(i)].q_BS,
                                                           base_[static_cast<std::size_t>(i)].r_B);
    layout_.segment_orientations(frame.q_GS, q_GB);
  }

 private:
  const model::SkeletonModel* model_;
  BodyLayout layout_;
  std::vector<SensorAlignment> base_;
  model::SegmentIndex common_;
  std::array<ArmChain, 2> chains_;
  std::vector<int> arm_sensors_;
  std::vector<Quaterniond> q_GB_;
};

double rms_distance(const Eigen::VectorXd& r) {
  const Eigen::Index n = r.size() / 3;
  return n > 0 ? std::sqrt(r.squaredNorm() / static_cast<double>(n)) : 0.0;
}
double max_distance(const Eigen::VectorXd& r) {
  double m = 0.0;
  for (Eigen::Index k = 0; 3 * k < r.size(); ++k) m = std::max(m, r.segment<3>(3 * k).norm());
  return m;
}

}  // namespace

HandTouchResult solve_hand_touch(const model::SkeletonModel& model, std::span<const SensorAlignment> alignments,
                                 std::span<const OrientationFrame> frames_in, const CalibrationParams& params) {
  if (const std::string e = validate(params); !e.empty()) throw std::invalid_argument("calibration." + e);
  HandTouchResult r;
  if (!frames_in.empty()) {
    r.window_start_s = frames_in.front().t.seconds();
    r.window_end_s = frames_in.back().t.seconds();
  }
  // The two chains.
  const std::optional<model::LandmarkIndex> lr = model.find_landmark(params.hand_touch_right);
  const std::optional<model::LandmarkIndex> ll = model.find_landmark(params.hand_touch_left);
  if (!lr || !ll) {
    r.reason = fmt::format("model {} has no landmark '{}'", model.name(),
                           !lr ? params.hand_touch_right : params.hand_touch_left);
    return r;
  }
  const std::vector<model::SegmentIndex> ar = ancestors(model, model.landmark(*lr).segment);
  const std::vector<model::SegmentIndex> al = ancestors(model, model.landmark(*ll).segment);
  std::size_t ir = 0, il = 0;
  bool found = false;
  for (ir = 0; ir < ar.size() && !found; ++ir) {
    for (il = 0; il < al.size(); ++il) {
      if (ar[ir] == al[il]) {
        found = true;
        break;
      }
    }
    if (found) break;
  }
  if (!found || ir != 4 || il != 4) {
    r.reason = fmt::format("the landmarks {} and {} are not at the ends of two arm chains common segment -> "
                           "shoulder -> upper arm -> forearm -> hand", params.hand_touch_right, params.hand_touch_left);
    return r;
  }
  const model::SegmentIndex common = ar[ir];
  ArmChain chain[2];
  for (int side = 0; side < 2; ++side) {
    const std::vector<model::SegmentIndex>& a = side == 0 ? ar : al;
    for (int j = 3; j >= 0; --j) chain[side].segments.push_back(a[static_cast<std::size_t>(j)]);
    chain[side].palm_B = model.landmark(side == 0 ? *lr : *ll).p_B;
  }
  // The arm chains' sensors are the unknowns.
  std::vector<int> arm;
  for (std::size_t i = 0; i < alignments.size(); ++i) {
    for (int side = 0; side < 2; ++side) {
      const auto& segs = chain[side].segments;
      if (std::find(segs.begin(), segs.end(), alignments[i].segment) != segs.end()) arm.push_back(static_cast<int>(i));
    }
  }
  if (arm.empty()) {
    r.reason = "no sensor on either arm: the closure has nothing to correct";
    return r;
  }
  // Usable frames (every orientation finite), thinned evenly.
  std::vector<OrientationFrame> frames;
  std::vector<std::size_t> usable;
  for (std::size_t f = 0; f < frames_in.size(); ++f) {
    bool ok = frames_in[f].q_GS.size() == alignments.size();
    for (const Quaterniond& q : frames_in[f].q_GS) ok = ok && q.coeffs().allFinite() && q.norm() > 0.5;
    if (ok) usable.push_back(f);
  }
  const std::size_t cap = static_cast<std::size_t>(params.hand_touch_max_samples);
  const std::size_t stride = usable.size() > cap ? (usable.size() + cap - 1) / cap : 1;
  for (std::size_t k = 0; k < usable.size(); k += stride) frames.push_back(frames_in[usable[k]]);
  r.samples = static_cast<int>(frames.size());
  if (frames.size() < 20) {
    r.reason = fmt::format("only {} frames with every sensor's orientation in the window (at least 20 needed)",
                           frames.size());
    return r;
  }
  std::optional<ClosureProblem> problem;
  try {
    problem.emplace(model, alignments, common, chain[0], chain[1], arm);
  } catch (const std::invalid_argument& e) {
    r.reason = std::string("the sensors do not form a body layout: ") + e.what();
    return r;
  }
  ClosureProblem& P = *problem;
  const int n = P.size();
  const int li = P.length_index();
  for (const int i : arm) {
    HandTouchSensor t;
    t.name = alignments[static_cast<std::size_t>(i)].name;
    t.site = alignments[static_cast<std::size_t>(i)].site;
    t.q_BS = alignments[static_cast<std::size_t>(i)].q_BS;
    r.sensors.push_back(t);
  }
  {
    const std::array<Vector3d, 4> o = P.offsets(0, Eigen::VectorXd::Zero(n));
    const std::array<Vector3d, 4> o_l = P.offsets(1, Eigen::VectorXd::Zero(n));
    r.lengths = {{"upper_arm_length", o[2].norm()},
                 {"forearm_length", o[3].norm()},
                 {"shoulder_width", std::abs(o[1].z()) + std::abs(o_l[1].z())}};
  }
  // Motion: RMS rotation of each upper arm relative to the common segment about its mean; the smaller side.
  {
    double motion = kInf;
    std::vector<Quaterniond> q_GB;
    for (int side = 0; side < 2; ++side) {
      std::vector<Quaterniond> rel;
      for (const OrientationFrame& f : frames) {
        P.orientations(f, q_GB);
        rel.push_back(q_GB[common.slot()].conjugate() * q_GB[chain[side].segments[1].slot()]);
      }
      const Quaterniond mean = chordal_mean(rel);
      double s2 = 0.0;
      for (const Quaterniond& q : rel) s2 += std::pow(math::angle(mean.conjugate() * q), 2);
      motion = std::min(motion, std::sqrt(s2 / static_cast<double>(rel.size())));
    }
    r.motion = motion;
  }
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(n);
  const Eigen::VectorXd r0 = P.residuals(zero, frames);
  r.residual_before = rms_distance(r0);
  r.residual_after = r.residual_before;
  r.residual_after_max = max_distance(r0);
  if (r.motion < params.hand_touch_min_motion_deg * kDeg) {
    r.reason = fmt::format("too little arm motion: the upper arms turned {:.1f} deg RMS relative to the trunk, "
                           "{:.0f} needed (move the touching hands around: up, down, sideways)",
                           r.motion / kDeg, params.hand_touch_min_motion_deg);
    return r;
  }
  if (r.residual_before > params.hand_touch_max_initial_residual_m) {
    r.reason = fmt::format("the palms are {:.0f} mm apart (RMS) with the pose calibration, more than {:.0f}: they "
                           "do not touch in this window, or the pose calibration is far off",
                           1e3 * r.residual_before, 1e3 * params.hand_touch_max_initial_residual_m);
    return r;
  }
  // Levenberg-Marquardt with Huber reweighting.
  const double sc = params.hand_touch_sigma_closure_m;
  Eigen::VectorXd prior_info(n);
  const double srot = params.hand_touch_sigma_rotation_deg * kDeg, slen = params.hand_touch_sigma_length_m;
  for (int j = 0; j < n; ++j) prior_info(j) = j < li ? 1.0 / (srot * srot) : 1.0 / (slen * slen);
  // keep: the alignments held at the pose calibration's (a huge information: unobserved, applied as zero).
  if (params.hand_touch_alignments == "keep") prior_info.head(li).setConstant(1e16);
  const Eigen::Index nf = static_cast<Eigen::Index>(frames.size());
  const auto huber = [&](const Eigen::VectorXd& rr) {
    Eigen::VectorXd w(nf);
    for (Eigen::Index k = 0; k < nf; ++k) {
      const double u = rr.segment<3>(3 * k).norm() / sc;
      w(k) = u <= 2.0 ? 1.0 : 2.0 / u;
    }
    return w;
  };
  // One Levenberg-Marquardt run from zero under the prior information `info` (a huge value fixes a component).
  Eigen::MatrixXd A(n, n);
  const auto solve = [&](const Eigen::VectorXd& info, Eigen::VectorXd& theta, Eigen::VectorXd& res) {
    theta = zero;
    res = r0;
    double lambda = 1e-3;
    constexpr double kStep = 1e-6;
    const auto cost_of = [&](const Eigen::VectorXd& rr, const Eigen::VectorXd& th, const Eigen::VectorXd& w) {
      double c = 0.0;
      for (Eigen::Index k = 0; k < nf; ++k) c += w(k) * rr.segment<3>(3 * k).squaredNorm() / (sc * sc);
      return c + th.dot(info.cwiseProduct(th));
    };
    for (int it = 0; it < 40; ++it) {
      r.iterations = it + 1;
      const Eigen::VectorXd wts = huber(res);
      Eigen::MatrixXd J(3 * nf, n);
      for (int j = 0; j < n; ++j) {
        Eigen::VectorXd tp = theta;
        tp(j) += kStep;
        J.col(j) = (P.residuals(tp, frames) - res) / kStep;
      }
      Eigen::VectorXd w3(3 * nf);
      for (Eigen::Index k = 0; k < nf; ++k) w3.segment<3>(3 * k).setConstant(wts(k) / (sc * sc));
      A = J.transpose() * w3.asDiagonal() * J;
      A.diagonal() += info;
      const Eigen::VectorXd g = J.transpose() * w3.cwiseProduct(res) + info.cwiseProduct(theta);
      const double c0 = cost_of(res, theta, wts);
      bool improved = false;
      Eigen::VectorXd step;
      for (int tries = 0; tries < 10 && !improved; ++tries) {
        Eigen::MatrixXd Al = A;
        Al.diagonal() += lambda * A.diagonal();
        step = -Al.ldlt().solve(g);
        const Eigen::VectorXd tn = theta + step;
        const Eigen::VectorXd rn = P.residuals(tn, frames);
        if (step.allFinite() && cost_of(rn, tn, wts) < c0) {
          theta = tn;
          res = rn;
          lambda = std::max(1e-9, lambda / 3.0);
          improved = true;
        } else {
          lambda *= 4.0;
        }
      }
      if (!improved || step.norm() < 1e-8) break;
    }
  };
  Eigen::VectorXd theta, res;
  solve(prior_info, theta, res);
  // Posterior std, observability, and the correction applied (unobserved components stay at the prior: zero).
  const Eigen::MatrixXd cov = A.ldlt().solve(Eigen::MatrixXd::Identity(n, n));
  Eigen::VectorXd fixed_info = prior_info;
  bool any_unobserved = false;
  for (int j = 0; j < n; ++j) {
    const double sigma = std::sqrt(std::max(0.0, cov(j, j)));
    const double prior = 1.0 / std::sqrt(prior_info(j));
    const bool observed = sigma < 0.5 * prior;
    if (!observed) fixed_info(j) = 1e16, any_unobserved = true;
    if (j < li) {
      HandTouchSensor& t = r.sensors[static_cast<std::size_t>(j / 3)];
      t.delta_B(j % 3) = theta(j);
      t.sigma_B(j % 3) = sigma;
      t.observed[static_cast<std::size_t>(j % 3)] = observed;
    } else {
      HandTouchLength& l = r.lengths[static_cast<std::size_t>(j - li)];
      l.correction = theta(j);
      l.sigma = sigma;
      l.observed = observed;
    }
  }
  // The correction applied: the solution with the unobserved components held at the prior (zero), so that the
  // observed ones absorb nothing the data could not tell apart.
  Eigen::VectorXd applied = theta, ra = res;
  if (any_unobserved) {
    solve(fixed_info, applied, ra);
    for (int j = 0; j < n; ++j) {
      if (fixed_info(j) > 1e15) applied(j) = 0.0;
    }
    ra = P.residuals(applied, frames);
  }
  // Reported: the applied values; the std of an observed component conditional on the unobserved ones held.
  const Eigen::MatrixXd cov_fixed =
      any_unobserved ? Eigen::MatrixXd(A.ldlt().solve(Eigen::MatrixXd::Identity(n, n))) : cov;
  for (int j = 0; j < n; ++j) {
    const bool fixed = fixed_info(j) > 1e15;
    const double sigma = std::sqrt(std::max(0.0, (fixed ? cov : cov_fixed)(j, j)));
    if (j < li) {
      r.sensors[static_cast<std::size_t>(j / 3)].delta_B(j % 3) = applied(j);
      r.sensors[static_cast<std::size_t>(j / 3)].sigma_B(j % 3) = sigma;
    } else {
      r.lengths[static_cast<std::size_t>(j - li)].correction = applied(j);
      r.lengths[static_cast<std::size_t>(j - li)].sigma = sigma;
    }
  }
  r.residual_after = rms_distance(ra);
  r.residual_after_max = max_distance(ra);
  // Bounds.
  if (r.residual_after > params.hand_touch_max_residual_m) {
    r.reason = fmt::format("the palms stay {:.0f} mm apart (RMS) after the correction, more than {:.0f}: they did "
                           "not touch throughout the window, or the model does not fit this subject",
                           1e3 * r.residual_after, 1e3 * params.hand_touch_max_residual_m);
    return r;
  }
  for (int j = li; j < n; ++j) {
    const HandTouchLength& l = r.lengths[static_cast<std::size_t>(j - li)];
    if (std::abs(applied(j)) > params.hand_touch_max_length_change_m) {
      r.reason = fmt::format("the {} correction {:+.0f} mm exceeds {:.0f} mm: refused", l.name, 1e3 * applied(j),
                             1e3 * params.hand_touch_max_length_change_m);
      return r;
    }
  }
  for (std::size_t k = 0; k < r.sensors.size(); ++k) {
    const double a = applied.segment<3>(3 * static_cast<Eigen::Index>(k)).norm();
    if (a > params.hand_touch_max_rotation_deg * kDeg) {
      r.reason = fmt::format("the alignment correction of {} is {:.1f} deg, more than {:.0f}: refused",
                             r.sensors[k].name, a / kDeg, params.hand_touch_max_rotation_deg);
      return r;
    }
  }
  r.accepted = true;
  for (std::size_t k = 0; k < r.sensors.size(); ++k) r.sensors[k].q_BS = P.corrected(static_cast<int>(k), applied);
  // The model dimensions (human23 names) the lengths set.
  const auto dim = [&](const char* name, double delta) {
    if (const std::optional<double> v = model.dimension(name)) r.dimensions.push_back({name, *v + delta, "hand_touch"});
  };
  if (r.lengths[0].observed) dim("upper_arm_length", applied(li));
  if (r.lengths[1].observed) dim("forearm_length", applied(li + 1));
  if (r.lengths[2].observed) dim("shoulder_half_width", 0.5 * applied(li + 2));
  return r;
}

HandTouchResult calibrate_hand_touch(const model::SkeletonModel& model, std::span<const SensorInput> sensors,
                                     const CalibrationResult& cal, Timestamp start, Timestamp end,
                                     const CalibrationParams& params, const ahrs::AhrsParams& ahrs_params) {
  if (const std::string e = validate(params); !e.empty()) throw std::invalid_argument("calibration." + e);
  HandTouchResult r;
  r.window_start_s = start.is_valid() ? start.seconds() : 0.0;
  r.window_end_s = end.is_valid() ? end.seconds() : 0.0;
  if (!start.is_valid() || !end.is_valid() || !(start < end)) {
    r.reason = "the window is invalid or empty";
    return r;
  }
  std::vector<SensorAlignment> alignments;
  std::vector<std::vector<Track>> tracks;
  for (const SensorCalibration& sc : cal.sensors) {
    if (!sc.calibrated) continue;
    const auto it = std::find_if(sensors.begin(), sensors.end(),
                                 [&](const SensorInput& s) { return s.name == sc.alignment.name; });
    if (it == sensors.end()) continue;
    std::vector<Track> t = track(it->samples, start, end, ahrs_params, cal.magnetometer);
    const Quaterniond d = rot_z(sc.heading_offset);
    for (Track& x : t) x.q_GS = d * x.q_GS;
    alignments.push_back(sc.alignment);
    tracks.push_back(std::move(t));
  }
  if (tracks.empty() || tracks.front().empty()) {
    r.reason = "no calibrated sensor has samples in the window";
    return r;
  }
  double dt = kInf;
  for (const std::vector<Track>& t : tracks) {
    const double d = median_dt(t);
    if (d > 0.0) dt = std::min(dt, d);
  }
  const std::int64_t tol = static_cast<std::int64_t>(0.5 * (std::isfinite(dt) ? dt : 0.01) * 1e9);
  std::vector<std::size_t> cursor(tracks.size(), 0);
  std::vector<OrientationFrame> frames;
  for (const Track& ref : tracks.front()) {
    OrientationFrame f;
    f.t = ref.t;
    bool ok = true;
    for (std::size_t i = 0; i < tracks.size() && ok; ++i) {
      const std::vector<Track>& t = tracks[i];
      std::size_t& c = cursor[i];
      while (c < t.size() && t[c].t.ns < ref.t.ns - tol) ++c;
      ok = c < t.size() && std::llabs(t[c].t.ns - ref.t.ns) <= tol;
      if (ok) f.q_GS.push_back(t[c].q_GS);
    }
    if (ok) frames.push_back(std::move(f));
  }
  HandTouchResult out = solve_hand_touch(model, alignments, frames, params);
  out.window_start_s = r.window_start_s;
  out.window_end_s = r.window_end_s;
  return out;
}

// ---------------------------------------------------------------------------------------------------------------
// Functional calibrations after the pose

namespace {

// The window of a functional spec: its phase's (CalibrationError when absent or unclosed) or its window_s.
std::pair<Timestamp, Timestamp> functional_window(const FunctionalSpec& f, const std::vector<io::Phase>& phases) {
  if (f.phase.empty()) return {Timestamp::from_seconds(f.start_s), Timestamp::from_seconds(f.end_s)};
  std::string seen;
  for (const io::Phase& p : phases) {
    seen += (seen.empty() ? "" : ", ") + p.label;
    if (p.label != f.phase) continue;
    if (!p.end.is_valid()) {
      throw CalibrationError(fmt::format("calibration.functional{}: the {} phase starting at {:.3f} s was never "
                                         "closed", f.where.empty() ? "" : " (" + f.where + ")", p.label,
                                         p.start.seconds()));
    }
    return {p.start, p.end};
  }
  throw CalibrationError(fmt::format("calibration.functional{}: the recording has no '{}' phase (phases found: {})",
                                     f.where.empty() ? "" : " (" + f.where + ")", f.phase,
                                     seen.empty() ? "none" : seen));
}

}  // namespace

std::vector<model::DimensionValue> apply_functional_calibrations(const model::SkeletonModel& model,
                                                                 const io::RecordingContents& recording,
                                                                 CalibrationResult& cal,
                                                                 const CalibrationParams& params,
                                                                 const ahrs::AhrsParams& ahrs_params) {
  if (const std::string e = validate(params); !e.empty()) throw std::invalid_argument("calibration." + e);
  const std::vector<SensorInput> inputs = sensor_inputs(recording);
  const std::vector<io::Phase> phases = io::pair_phases(recording.events);
  std::vector<FunctionalSpec> specs = params.functional;
  const bool listed = std::any_of(specs.begin(), specs.end(),
                                  [](const FunctionalSpec& f) { return f.kind == FunctionalKind::kHandTouch; });
  if (params.hand_touch == "auto" && !listed &&
      std::any_of(phases.begin(), phases.end(), [&](const io::Phase& p) { return p.label == params.hand_touch_phase; })) {
    FunctionalSpec f;
    f.kind = FunctionalKind::kHandTouch;
    f.phase = params.hand_touch_phase;
    specs.push_back(f);
  }
  CalibrationQuality& quality = cal.quality;
  const auto find_sensor = [&](const std::string& site) -> int {
    for (std::size_t i = 0; i < cal.sensors.size(); ++i) {
      if (cal.sensors[i].calibrated && cal.sensors[i].alignment.site == site) return static_cast<int>(i);
    }
    return -1;
  };
  const auto samples_of = [&](const std::string& name) -> std::span<const ImuSample> {
    for (const SensorInput& s : inputs) {
      if (s.name == name) return s.samples;
    }
    return {};
  };
  const auto quality_of = [&](const std::string& name) -> SensorQuality* {
    for (SensorQuality& q : quality.sensors) {
      if (q.name == name) return &q;
    }
    return nullptr;
  };
  const auto refused = [&](const std::string& why) {
    downgrade(quality.grade, "acceptable");
    quality.reasons.push_back(why);
  };
  std::vector<model::DimensionValue> dims;
  for (const FunctionalSpec& f : specs) {
    const auto [start, end] = functional_window(f, phases);
    if (f.kind == FunctionalKind::kForearmAxis) {
      std::vector<std::string> sides;
      if (f.side != "left") sides.push_back("Right");
      if (f.side != "right") sides.push_back("Left");
      for (const std::string& side : sides) {
        ForearmAxisReport rep;
        rep.start_s = start.seconds();
        rep.end_s = end.seconds();
        const int fi = find_sensor(side + "ForeArm"), ui = find_sensor(side + "UpperArm");
        if (fi < 0 || ui < 0) {
          rep.sensor = side + "ForeArm";
          rep.result.reason = fmt::format("no calibrated {} sensor", fi < 0 ? side + "ForeArm" : side + "UpperArm");
          refused(fmt::format("forearm axis {}: {}", rep.sensor, rep.result.reason));
          quality.forearm_axis.push_back(std::move(rep));
          continue;
        }
        SensorCalibration& fc = cal.sensors[static_cast<std::size_t>(fi)];
        const SensorCalibration& uc = cal.sensors[static_cast<std::size_t>(ui)];
        rep.sensor = fc.alignment.name;
        rep.upper_arm = uc.alignment.name;
        rep.result = calibrate_forearm_axis(samples_of(fc.alignment.name), samples_of(uc.alignment.name), start, end,
                                            fc.alignment.q_BS, wrap_pi(uc.heading_offset - fc.heading_offset),
                                            params, ahrs_params);
        if (rep.result.accepted) {
          fc.alignment.q_BS = rep.result.q_BS;
          if (SensorQuality* q = quality_of(fc.alignment.name)) {
            q->q_BS = rep.result.q_BS;
            q->alignment_source += "+forearm_axis";
            const double d = std::max(rep.result.dominance, 1e-9);
            const double s = std::sqrt((1.0 - d) / (d * std::max(1, rep.result.samples)));
            q->alignment_sigma_B(0) = s;
            q->alignment_sigma_B(2) = s;
          }
        } else {
          refused(fmt::format("forearm axis {}: refused: {}", rep.sensor, rep.result.reason));
        }
        quality.forearm_axis.push_back(std::move(rep));
      }
      continue;
    }
    HandTouchResult h = calibrate_hand_touch(model, inputs, cal, start, end, params, ahrs_params);
    if (h.accepted && params.hand_touch_alignments != "apply") {
      // Estimated (or held), not applied: the pose calibration's alignments stay; the report keeps the estimates.
      dims = h.dimensions;
    } else if (h.accepted) {
      for (const HandTouchSensor& t : h.sensors) {
        for (SensorCalibration& sc : cal.sensors) {
          if (sc.alignment.name == t.name) sc.alignment.q_BS = t.q_BS;
        }
        if (SensorQuality* q = quality_of(t.name)) {
          q->q_BS = t.q_BS;
          q->alignment_source += "+hand_touch";
          for (int j = 0; j < 3; ++j) {
            if (t.observed[static_cast<std::size_t>(j)]) {
              q->alignment_sigma_B(j) = std::min(q->alignment_sigma_B(j), t.sigma_B(j));
            }
          }
        }
      }
      dims = h.dimensions;
    } else {
      refused("hand touch: refused: " + h.reason);
    }
    quality.hand_touch = std::move(h);
  }
  return dims;
}

model::SkeletonModel apply_measured_dimensions(const model::SkeletonModel& model,
                                               const std::vector<model::DimensionValue>& measured,
                                               CalibrationResult& cal, std::vector<std::string>& warnings) {
  model::BodyDimensions body = model.body();
  // What the model accepts: a trial build per name (resolve_dimensions names the accepted ones when it refuses).
  std::vector<const model::DimensionValue*> used;
  for (const model::DimensionValue& d : measured) {
    if (!(std::isfinite(d.value) && d.value > 0.0)) {
      warnings.push_back(fmt::format("calibration: {} = {} m from {} is not a length: kept the model's", d.name,
                                     d.value, d.measured_by));
      continue;
    }
    model::BodyDimensions trial = body;
    trial.landmarks_measured[d.name] = d.value;
    try {
      (void)model::SkeletonModel::load(model.source_file(), trial);
    } catch (const std::exception& e) {
      warnings.push_back(fmt::format("calibration: {} from {} not applied: {}", d.name, d.measured_by, e.what()));
      continue;
    }
    body = trial;
    used.push_back(&d);
  }
  model::SkeletonModel out = model::SkeletonModel::load(model.source_file(), body);
  for (SensorCalibration& sc : cal.sensors) {
    if (const std::optional<model::SensorSiteIndex> i = out.find_sensor_site(sc.alignment.site)) {
      sc.alignment.r_B = out.sensor_site(*i).p_B;
    }
  }
  cal.quality.dimensions = dimension_report(out);
  for (model::DimensionValue& d : cal.quality.dimensions) {
    for (const model::DimensionValue* u : used) {
      if (u->name == d.name && !u->measured_by.empty()) d.measured_by = u->measured_by;
    }
  }
  return out;
}

}  // namespace kt::body
