#include "engine/zupt/zero_velocity.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace kt::zupt {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// A dt agrees with the period within this relative error (MEMS timing jitter is far below; a dropped packet, 2x,
// is far above).
constexpr double kPeriodTolerance = 0.3;
// Three disagreeing dts in a row that agree with each other within this relative error are a new rate.
constexpr double kRateChangeAgreement = 0.2;
constexpr int kRateChangeCount = 3;
// The running period follows the accepted dts with this weight (slow clock drift, not jitter).
constexpr double kPeriodTrackingWeight = 0.01;

bool finite(const ImuSample& s) { return s.w_S.allFinite() && s.f_S.allFinite(); }

}  // namespace

std::string_view to_string(DetectorKind kind) {
  switch (kind) {
    case DetectorKind::kShoe: return "shoe";
    case DetectorKind::kAred: return "ared";
    case DetectorKind::kMv: return "mv";
    case DetectorKind::kMag: return "mag";
    case DetectorKind::kAdaptive: return "adaptive";
  }
  return "unknown";
}

const std::vector<std::string>& detector_names() {
  static const std::vector<std::string> names = {"shoe", "ared", "mv", "mag", "adaptive"};
  return names;
}

std::optional<DetectorKind> parse_detector(std::string_view name) {
  const auto& names = detector_names();
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (names[i] == name) return static_cast<DetectorKind>(i);
  }
  return std::nullopt;
}

std::string_view to_string(DecisionStatus status) {
  switch (status) {
    case DecisionStatus::kDecided: return "decided";
    case DecisionStatus::kNoWindow: return "no_window";
    case DecisionStatus::kBadSample: return "bad_sample";
    case DecisionStatus::kBadTime: return "bad_time";
  }
  return "unknown";
}

const config::Schema<ZuptParams>& zupt_schema() {
  using P = ZuptParams;
  static const config::Schema<ZuptParams> schema =
      config::Schema<ZuptParams>("Zero-velocity (stance) detection from one IMU (docs/zero_velocity.md)")
          .add("detector", &P::detector,
               "shoe: GLRT of acc and gyro; ared: angular rate energy; mv: acc moving variance; mag: acc magnitude; "
               "adaptive: shoe with a stride-adaptive threshold, hysteresis and a minimum stance",
               detector_names())
          .add("window_s", &P::window_s, "s", "sliding window W (samples = odd round(window_s * rate), >= 3)",
               {1e-3, 2.0})
          .add("sigma_acc_mps2", &P::sigma_acc_mps2, "m/s^2", "accelerometer noise sigma (weight of acc in T)",
               {1e-6, 100.0})
          .add("sigma_gyr_radps", &P::sigma_gyr_radps, "rad/s", "gyroscope noise sigma (weight of gyro in T)",
               {1e-7, 10.0})
          .add("gravity_mps2", &P::gravity_mps2, "m/s^2", "magnitude of gravity", {9.7, 9.9})
          .add("gamma_shoe", &P::gamma_shoe, "1", "SHOE threshold: stance when T < gamma", {1e-6, 1e15})
          .add("gamma_ared", &P::gamma_ared, "1", "ARED threshold", {1e-6, 1e15})
          .add("gamma_mv", &P::gamma_mv, "1", "MV threshold", {1e-6, 1e15})
          .add("gamma_mag", &P::gamma_mag, "1", "MAG threshold", {1e-6, 1e15})
          .add("adaptive_horizon_s", &P::adaptive_horizon_s, "s",
               "adaptive: Tmin is the smallest T over this trailing span (longer than one stride)", {0.1, 60.0})
          .add("adaptive_gamma_min", &P::adaptive_gamma_min, "1", "adaptive: floor of gamma_eff", {1e-6, 1e15})
          .add("adaptive_ratio", &P::adaptive_ratio, "1", "adaptive: gamma_eff = ratio * Tmin, clamped", {1.0, 1e6})
          .add("adaptive_gamma_max", &P::adaptive_gamma_max, "1",
               "adaptive: ceiling of gamma_eff (>= adaptive_gamma_min)", {1e-6, 1e15})
          .add("adaptive_hysteresis", &P::adaptive_hysteresis, "1",
               "adaptive: a stance ends when T > hysteresis * gamma_eff", {1.0, 100.0})
          .add("adaptive_min_stance_s", &P::adaptive_min_stance_s, "s",
               "adaptive: stance runs shorter than this are dropped (adds this much latency)", {0.0, 2.0})
          .add("max_gap_s", &P::max_gap_s, "s", "a longer time between valid samples restarts the window",
               {1e-4, 3600.0})
          .add("velocity_sigma_mps", &P::velocity_sigma_mps, "m/s",
               "ZUPT noise per axis of a perfectly still window (T = 0)", {1e-6, 10.0})
          .add("velocity_sigma_slope_mps", &P::velocity_sigma_slope_mps, "m/s",
               "ZUPT noise growth: sigma^2 = sigma0^2 + slope^2 * T / threshold", {0.0, 10.0})
          .add("rate_sigma_radps", &P::rate_sigma_radps, "rad/s",
               "ZARU noise per axis of a perfectly still window (T = 0)", {1e-7, 10.0})
          .add("rate_sigma_slope_radps", &P::rate_sigma_slope_radps, "rad/s",
               "ZARU noise growth: sigma^2 = sigma0^2 + slope^2 * T / threshold", {0.0, 10.0})
          .add("pivot_height_m", &P::pivot_height_m, "m",
               "contact-point ZUPT: height of the IMU above the foot's contact point (0: the IMU point is still)",
               {0.0, 0.5})
          .add("pivot_spread_m", &P::pivot_spread_m, "m",
               "contact-point ZUPT: std of the unknown horizontal offset of the contact point (heel or ball)",
               {0.0, 1.0})
          .add("zaru", &P::zaru, "apply the zero-angular-rate update (gyro bias) in stance")
          .add("zaru_max_rate_radps", &P::zaru_max_rate_radps, "rad/s",
               "ZARU only where |window mean rate - bias| is below this (0: always)", {0.0, 10.0})
          .add("mag_heading", &P::mag_heading, "magnetometer heading update from the mean field of each stance")
          .add("mag_sigma_deg", &P::mag_sigma_deg, "deg", "heading noise of one stance update", {0.01, 90.0})
          .add("mag_min_stance_s", &P::mag_min_stance_s, "s", "shorter stance phases give no heading update",
               {0.0, 60.0})
          .add("mag_window_s", &P::mag_window_s, "s", "the field is averaged over the stance's last mag_window_s",
               {0.01, 60.0})
          .add("mag_norm_tolerance", &P::mag_norm_tolerance, "1", "accept | |m| / reference - 1 | below this",
               {1e-4, 1.0})
          .add("mag_dip_tolerance_deg", &P::mag_dip_tolerance_deg, "deg", "accept |dip - reference dip| below this",
               {0.01, 90.0})
          .add("mag_stability_deg", &P::mag_stability_deg, "deg",
               "largest RMS spread of the gyro-compensated field direction over the stance", {0.001, 90.0})
          .add("mag_norm_stability", &P::mag_norm_stability, "1", "largest std(|m|) / mean(|m|) over the stance",
               {1e-5, 1.0})
          .add("mag_gate_probability", &P::mag_gate_probability, "1",
               "chi^2 gate of the heading innovation (1 dof); 0 = no gate", {0.0, 0.999999999})
          .add("mag_reference_norm", &P::mag_reference_norm, "magnetometer unit",
               "reference |m| (with mag_reference_dip_deg); 0 = learnt from the first stances", {0.0, 1e9})
          .add("mag_reference_dip_deg", &P::mag_reference_dip_deg, "deg",
               "reference dip (positive down), with mag_reference_norm > 0", {-90.0, 90.0})
          .add("mag_learn_stances", &P::mag_learn_stances, "1",
               "consistent stance phases whose median is the learnt reference", {1, 64})
          .add("mag_reference_direction", &P::mag_reference_direction,
               "the reference field's horizontal direction: alignment (that of a magnetometer alignment, "
               "-declination) or learn (the oldest of the first agreeing stances)",
               {"alignment", "learn"})
          .add("still_bias", &P::still_bias, "gyro bias from long stillness (a still detector on the stance)")
          .add("still_min_s", &P::still_min_s, "s", "stance duration before the first still block", {0.0, 600.0})
          .add("still_block_s", &P::still_block_s, "s", "one bias measurement per block of this length",
               {0.01, 600.0})
          .add("still_gyr_std_radps", &P::still_gyr_std_radps, "rad/s",
               "largest per-axis std of the gyro over a still block", {1e-6, 10.0})
          .add("still_acc_std_mps2", &P::still_acc_std_mps2, "m/s^2",
               "largest per-axis std of the accelerometer over a still block", {1e-6, 100.0})
          .add("still_max_rate_radps", &P::still_max_rate_radps, "rad/s",
               "a block whose |mean rate - bias| is above this is motion (0: no limit)", {0.0, 10.0})
          .add("still_rate_sigma_radps", &P::still_rate_sigma_radps, "rad/s",
               "noise floor of a still block's bias measurement (added to std / sqrt(n))", {1e-7, 1.0})
          .add("still_gate_probability", &P::still_gate_probability, "1", "chi^2 gate (3 dof); 0 = no gate",
               {0.0, 0.999999999})
          .add("hdr", &P::hdr, "heuristic drift reduction: straight walking keeps the stance heading")
          .add("hdr_threshold_deg", &P::hdr_threshold_deg, "deg",
               "stance-to-stance heading changes below this are taken for drift", {0.01, 90.0})
          .add("hdr_sigma_deg", &P::hdr_sigma_deg, "deg", "noise of the HDR pseudo-measurement", {0.01, 90.0})
          .add("hdr_max_interval_s", &P::hdr_max_interval_s, "s", "only between stances this close", {0.1, 600.0})
          .add("hde", &P::hde, "heuristic drift elimination: strides snap to the building's dominant directions")
          .add("hde_grid_deg", &P::hde_grid_deg, "deg", "heading of one dominant direction (grid of 90 deg)",
               {-360.0, 360.0})
          .add("hde_threshold_deg", &P::hde_threshold_deg, "deg", "snap only within this of a direction",
               {0.01, 45.0})
          .add("hde_sigma_deg", &P::hde_sigma_deg, "deg", "noise of the HDE pseudo-measurement", {0.01, 90.0})
          .add("hde_min_stride_m", &P::hde_min_stride_m, "m", "shorter strides have no direction", {0.01, 100.0});
  return schema;
}

std::string validate(const ZuptParams& p) {
  std::string e = zupt_schema().validate(p);
  if (!e.empty()) return e;
  if (p.adaptive_gamma_max < p.adaptive_gamma_min) {
    return fmt::format("adaptive_gamma_max: {} is below adaptive_gamma_min {}", p.adaptive_gamma_max,
                       p.adaptive_gamma_min);
  }
  return "";
}

ZuptParams load_zupt_params(const YAML::Node& node, const std::string& file, const std::string& prefix) {
  ZuptParams p;
  zupt_schema().load(node, p, file, prefix);
  if (p.adaptive_gamma_max < p.adaptive_gamma_min) {
    const std::string key = "adaptive_gamma_max";
    int line = 0, column = 0;
    const YAML::Node at = node.IsMap() && node[key] ? node[key] : node;
    if (at.IsDefined() && at.Mark().line >= 0) {
      line = at.Mark().line + 1;
      column = at.Mark().column + 1;
    }
    throw config::ConfigError(file, line, column, prefix.empty() ? key : prefix + "." + key,
                              fmt::format("{} is below adaptive_gamma_min {}", p.adaptive_gamma_max,
                                          p.adaptive_gamma_min));
  }
  return p;
}

WindowStatistics window_statistics(std::span<const ImuSample> samples, const ZuptParams& p) {
  WindowStatistics s;
  const double n = static_cast<double>(samples.size());
  if (samples.empty()) return s;
  const double g = p.gravity_mps2;
  Eigen::Vector3d sum_f = Eigen::Vector3d::Zero(), sum_w = Eigen::Vector3d::Zero();
  for (const ImuSample& x : samples) {
    sum_f += x.f_S;
    sum_w += x.w_S;
  }
  s.f_mean_S = sum_f / n;
  s.w_mean_S = sum_w / n;
  const double f_mean_norm = s.f_mean_S.norm();
  // The direction of gravity in S; undefined in free fall (mean specific force 0), where the expectation over a
  // uniform direction, |y|^2 + g^2, stands in for |y - g u|^2.
  const bool has_direction = f_mean_norm > 1e-9;
  const Eigen::Vector3d g_S = has_direction ? Eigen::Vector3d(g * s.f_mean_S / f_mean_norm)
                                            : Eigen::Vector3d::Zero();
  double acc_glrt = 0.0, acc_var = 0.0, acc_mag = 0.0, gyr = 0.0;
  for (const ImuSample& x : samples) {
    acc_glrt += (x.f_S - g_S).squaredNorm() + (has_direction ? 0.0 : g * g);
    acc_var += (x.f_S - s.f_mean_S).squaredNorm();
    const double dm = x.f_S.norm() - g;
    acc_mag += dm * dm;
    gyr += x.w_S.squaredNorm();
  }
  const double inv_a2 = 1.0 / (p.sigma_acc_mps2 * p.sigma_acc_mps2);
  const double inv_w2 = 1.0 / (p.sigma_gyr_radps * p.sigma_gyr_radps);
  s.shoe = (acc_glrt * inv_a2 + gyr * inv_w2) / n;
  s.ared = gyr * inv_w2 / n;
  s.mv = acc_var * inv_a2 / n;
  s.mag = acc_mag * inv_a2 / n;
  return s;
}

std::string ZuptSummary::brief() const {
  return fmt::format(
      "{} samples: {} decided ({} stance, {} stance phases), {} without a full window, {} bad samples, {} bad times, "
      "{} gaps, {} rate changes; W = {} samples at {:.1f} Hz",
      samples, decided, stance, stance_phases, no_window, bad_samples, bad_times, gaps, rate_changes,
      window_samples, rate_hz);
}

ZeroVelocityDetector::ZeroVelocityDetector(ZuptParams params) : params_(std::move(params)) {
  const std::string e = validate(params_);
  if (!e.empty()) throw std::invalid_argument("zupt parameters: " + e);
  kind_ = *parse_detector(params_.detector);
}

void ZeroVelocityDetector::reset() {
  const ZuptParams p = params_;
  *this = ZeroVelocityDetector(p);
}

int ZeroVelocityDetector::latency_samples() const {
  if (half_ == 0) return 0;
  return half_ + opening_ - 1;
}

void ZeroVelocityDetector::size_window(double period_s) {
  period_s_ = period_s;
  const double rate = 1.0 / period_s;
  half_ = std::max(1, static_cast<int>(std::lround(params_.window_s * rate / 2.0)));
  opening_ = kind_ == DetectorKind::kAdaptive
                 ? std::max(1, static_cast<int>(std::lround(params_.adaptive_min_stance_s * rate)))
                 : 1;
  horizon_samples_ = std::max(1, static_cast<int>(std::lround(params_.adaptive_horizon_s * rate)));
  summary_.rate_hz = rate;
  summary_.window_samples = 2 * half_ + 1;
}

std::span<const ZuptDecision> ZeroVelocityDetector::push(const ImuSample& sample) {
  out_.clear();
  ++summary_.samples;
  Pending entry{sample, next_index_++, DecisionStatus::kNoWindow};
  const auto skip = [&](DecisionStatus status) {
    entry.status = status;
    pending_.push_back(entry);
  };
  if (!sample.t.is_valid() || (last_valid_t_.is_valid() && sample.t <= last_valid_t_)) {
    ++summary_.bad_times;
    skip(DecisionStatus::kBadTime);
  } else if (!finite(sample)) {
    ++summary_.bad_samples;
    skip(DecisionStatus::kBadSample);
  } else {
    if (last_valid_t_.is_valid()) {
      const double dt = to_seconds(sample.t - last_valid_t_);
      if (dt > params_.max_gap_s) {
        ++summary_.gaps;
        restart_window();
        recent_dt_.clear();
      } else if (period_s_ == 0.0) {
        size_window(dt);
      } else if (std::abs(dt / period_s_ - 1.0) <= kPeriodTolerance) {
        period_s_ += kPeriodTrackingWeight * (dt - period_s_);
        summary_.rate_hz = 1.0 / period_s_;
        recent_dt_.clear();
      } else {
        recent_dt_.push_back(dt);
        if (static_cast<int>(recent_dt_.size()) == kRateChangeCount) {
          const auto [lo, hi] = std::minmax_element(recent_dt_.begin(), recent_dt_.end());
          if (*hi <= *lo * (1.0 + kRateChangeAgreement)) {
            double mean = 0.0;
            for (double d : recent_dt_) mean += d;
            mean /= static_cast<double>(recent_dt_.size());
            ++summary_.rate_changes;
            restart_window();
            size_window(mean);
            tmin_.clear();
            recent_dt_.clear();
          } else {
            recent_dt_.erase(recent_dt_.begin());
          }
        }
      }
    }
    last_valid_t_ = sample.t;
    pending_.push_back(entry);
    recent_.push_back(entry);
    if (half_ > 0) {
      const std::size_t w = static_cast<std::size_t>(2 * half_ + 1);
      while (recent_.size() > w) recent_.pop_front();
      if (recent_.size() == w) decide_centre();
    }
  }
  // Skipped entries at the front are final: emit them (they wait only behind undecided valid entries).
  while (!pending_.empty() && pending_.front().status != DecisionStatus::kNoWindow) emit_front_undecided();
  return out_;
}

void ZeroVelocityDetector::decide_centre() {
  // The window: the last W valid samples (recent_); its centre is recent_[h].
  window_.clear();
  for (const Pending& e : recent_) window_.push_back(e.sample);
  const std::int64_t centre_index = recent_[static_cast<std::size_t>(half_)].index;
  const WindowStatistics ws = window_statistics(window_, params_);
  double t_stat = 0.0;
  switch (kind_) {
    case DetectorKind::kShoe:
    case DetectorKind::kAdaptive: t_stat = ws.shoe; break;
    case DetectorKind::kAred: t_stat = ws.ared; break;
    case DetectorKind::kMv: t_stat = ws.mv; break;
    case DetectorKind::kMag: t_stat = ws.mag; break;
  }
  // Everything before the centre is final now: skipped entries, and valid entries left without a full window (the
  // first h after a restart).
  while (!pending_.empty() && pending_.front().index != centre_index) emit_front_undecided();
  ZuptDecision d;
  d.t = pending_.front().sample.t;
  d.index = centre_index;
  d.status = DecisionStatus::kDecided;
  d.statistic = t_stat;
  d.threshold = threshold_for(t_stat);
  d.w_mean_S = ws.w_mean_S;
  d.f_mean_S = ws.f_mean_S;
  ++summary_.decided;
  pending_.pop_front();
  emit_raw(d);
}

double ZeroVelocityDetector::threshold_for(double statistic) {
  switch (kind_) {
    case DetectorKind::kShoe: return params_.gamma_shoe;
    case DetectorKind::kAred: return params_.gamma_ared;
    case DetectorKind::kMv: return params_.gamma_mv;
    case DetectorKind::kMag: return params_.gamma_mag;
    case DetectorKind::kAdaptive: break;
  }
  // Monotone deque: the minimum of T over the last horizon_samples_ decisions (push indices).
  const std::int64_t index = next_index_;  // a running sample count; gaps in indices only shorten the horizon
  while (!tmin_.empty() && tmin_.back().second >= statistic) tmin_.pop_back();
  tmin_.emplace_back(index, statistic);
  while (tmin_.front().first <= index - horizon_samples_) tmin_.pop_front();
  const double t_min = tmin_.front().second;
  return std::clamp(params_.adaptive_ratio * t_min, params_.adaptive_gamma_min, params_.adaptive_gamma_max);
}

void ZeroVelocityDetector::emit_raw(const ZuptDecision& raw) {
  ZuptDecision d = raw;
  if (d.status != DecisionStatus::kDecided) {
    d.stance = false;
    if (d.status == DecisionStatus::kNoWindow) {
      in_stance_ = false;
      run_length_ = 0;
    }
  } else if (kind_ != DetectorKind::kAdaptive) {
    d.stance = d.statistic < d.threshold;
  } else {
    const double limit = in_stance_ ? params_.adaptive_hysteresis * d.threshold : d.threshold;
    d.stance = d.statistic < limit;
    in_stance_ = d.stance;
  }
  if (opening_ <= 1) {
    output(d);
    return;
  }
  // Opening with M = opening_: a decided stance entry stays stance only within a run of >= M stance decisions.
  // Entries wait M - 1 decisions in opening_queue_ (raw_stance: the decision so far; decision.stance: confirmed).
  const bool raw_stance = d.stance;
  if (d.status == DecisionStatus::kDecided) {
    run_length_ = raw_stance ? run_length_ + 1 : 0;
  }
  d.stance = false;
  opening_queue_.push_back({d, raw_stance});
  if (raw_stance && run_length_ >= opening_) {
    // Confirm the run: walk back over its entries (decided stance, and skipped samples inside it).
    for (auto it = opening_queue_.rbegin(); it != opening_queue_.rend(); ++it) {
      if (it->decision.status == DecisionStatus::kDecided) {
        if (!it->raw_stance) break;
        if (it->decision.stance) break;  // already confirmed: the rest of the run is too
        it->decision.stance = true;
      } else if (it->decision.status == DecisionStatus::kNoWindow) {
        break;
      }
    }
  }
  while (static_cast<int>(opening_queue_.size()) > opening_ - 1) {
    output(opening_queue_.front().decision);
    opening_queue_.pop_front();
  }
}

void ZeroVelocityDetector::flush_opening() {
  while (!opening_queue_.empty()) {
    output(opening_queue_.front().decision);
    opening_queue_.pop_front();
  }
}

void ZeroVelocityDetector::output(const ZuptDecision& d) {
  if (d.stance) {
    ++summary_.stance;
    if (!in_run_) ++summary_.stance_phases;
  }
  // A skipped sample inside a stance does not split it; a sample without a window does.
  if (d.status == DecisionStatus::kDecided || d.status == DecisionStatus::kNoWindow) in_run_ = d.stance;
  out_.push_back(d);
}

void ZeroVelocityDetector::emit_front_undecided() {
  const Pending& e = pending_.front();
  ZuptDecision d;
  d.t = e.sample.t;
  d.index = e.index;
  d.status = e.status;  // kNoWindow for a valid sample, else why it was skipped
  d.statistic = kNaN;
  d.threshold = kNaN;
  if (d.status == DecisionStatus::kNoWindow) ++summary_.no_window;
  pending_.pop_front();
  emit_raw(d);
}

void ZeroVelocityDetector::restart_window() {
  while (!pending_.empty()) emit_front_undecided();
  recent_.clear();
}

std::span<const ZuptDecision> ZeroVelocityDetector::finish() {
  out_.clear();
  restart_window();
  flush_opening();
  in_stance_ = false;
  run_length_ = 0;
  in_run_ = false;
  last_valid_t_ = Timestamp::invalid();  // the next sample starts a new window without a gap count
  return out_;
}

std::vector<ZuptDecision> detect_zero_velocity(std::span<const ImuSample> samples, const ZuptParams& params,
                                               ZuptSummary* summary) {
  ZeroVelocityDetector detector(params);
  std::vector<ZuptDecision> out;
  out.reserve(samples.size());
  for (const ImuSample& s : samples) {
    for (const ZuptDecision& d : detector.push(s)) out.push_back(d);
  }
  for (const ZuptDecision& d : detector.finish()) out.push_back(d);
  if (summary != nullptr) *summary = detector.summary();
  return out;
}

}  // namespace kt::zupt
