#pragma once
// Zero-velocity (stance) detection from the raw samples of one IMU, typically on a foot (docs/zero_velocity.md).
// The detectors of Skog, Händel, Nilsson and Rantakokko, "Zero-velocity detection - an algorithm evaluation", IEEE
// Trans. Biomed. Eng. 57(11), 2010 (the OpenShoe detectors), plus an adaptive-threshold variant for running. They
// use the IMU alone, so they are independent of any estimate (a drifting filter cannot hide its drift from them).
//
// Window. Decision n is taken over the W = 2h + 1 valid samples k = n - h .. n + h centred on n (h = W/2, integer
// division), with y_a,k = f_S (m/s^2), y_w,k = w_S (rad/s), ybar_a the window mean of y_a, g = gravity_mps2:
//   SHOE (GLRT)  T = 1/W sum_k [ |y_a,k - g ybar_a/|ybar_a||^2 / sigma_a^2 + |y_w,k|^2 / sigma_w^2 ]   (paper eq. 12)
//   ARED         T = 1/W sum_k |y_w,k|^2 / sigma_w^2                                                  (eq. 16)
//   MV           T = 1/W sum_k |y_a,k - ybar_a|^2 / sigma_a^2                                          (eq. 14)
//   MAG          T = 1/W sum_k (|y_a,k| - g)^2 / sigma_a^2                                             (eq. 15)
//   stance  <=>  T < gamma  (gamma_shoe, gamma_ared, gamma_mv, gamma_mag: dimensionless, like T)
// adaptive: the SHOE statistic with the threshold gamma_eff = clamp(adaptive_ratio * Tmin, adaptive_gamma_min,
// adaptive_gamma_max), Tmin the smallest T of the last adaptive_horizon_s (a stride holds a stance, and the stance
// is the quietest part of it: when running raises the stance's T, the threshold follows), then hysteresis (a
// stance ends only when T > adaptive_hysteresis * gamma_eff) and a minimum stance duration (stance runs shorter
// than adaptive_min_stance_s are dropped: a morphological opening).
//
// Latency: causal, fixed. The decision of sample n is available when sample n + h has been pushed: h = W/2 samples
// for SHOE/ARED/MV/MAG; h + M - 1 for adaptive, M = round(adaptive_min_stance_s * rate) samples (>= 1).
// Time base: the window is set in seconds and converted with the sample rate measured from the timestamps
// (W = 2 round(window_s * rate / 2) + 1, at least 3). Each valid sample's dt to the previous valid sample:
//   dt <= 0                         a time error: that sample is rejected (kBadTime), nothing else changes;
//   dt > max_gap_s                  a gap: the window restarts (the samples left without a full window: kNoWindow);
//   three dts in a row that agree with each other within 20 % but not with the current period (by more than 30 %):
//                                   a rate change: the window restarts with W for the new rate;
//   otherwise (jitter, a few dropped packets within max_gap_s) the window simply goes on.
// A sample with a non-finite w_S or f_S is skipped (kBadSample) and left out of every window; it does not restart
// the window (a gap of skipped samples longer than max_gap_s does, through the next valid sample's dt).
// Every pushed sample receives exactly one decision, in push order: nothing is lost silently.
#include <Eigen/Core>
#include <yaml-cpp/yaml.h>

#include <cstddef>
#include <cstdint>
#include <deque>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "config/config.h"
#include "engine/time/samples.h"
#include "engine/time/timestamp.h"

namespace kt::zupt {

enum class DetectorKind { kShoe, kAred, kMv, kMag, kAdaptive };
std::string_view to_string(DetectorKind kind);                  // "shoe" | "ared" | "mv" | "mag" | "adaptive"
std::optional<DetectorKind> parse_detector(std::string_view name);
const std::vector<std::string>& detector_names();               // in DetectorKind order

// The `zupt:` section (config::Schema below: units, defaults, ranges). Defaults tuned on the simulated CMU 02_01
// walk with 120 Hz MTx foot sensors (docs/zero_velocity.md, "Evaluation").
struct ZuptParams {
  std::string detector = "shoe";   // shoe | ared | mv | mag | adaptive
  double window_s = 0.05;          // s, window length W (converted to samples at the measured rate, >= 3, odd)
  double sigma_acc_mps2 = 0.01;    // m/s^2, accelerometer noise sigma (a weight in T; OpenShoe's default)
  double sigma_gyr_radps = 0.1 * 3.14159265358979323846 / 180.0;  // rad/s, gyroscope noise sigma (OpenShoe)
  double gravity_mps2 = 9.81;      // m/s^2, g
  double gamma_shoe = 1.0e6;       // 1, SHOE threshold
  double gamma_ared = 8.0e5;       // 1, ARED threshold
  double gamma_mv = 1.0e3;         // 1, MV threshold
  double gamma_mag = 1.0e4;        // 1, MAG threshold
  double adaptive_horizon_s = 1.5;  // s, adaptive: the trailing span of Tmin (longer than a stride)
  double adaptive_gamma_min = 8.0e5;  // 1, adaptive: the floor of gamma_eff (a stance starts below it at least)
  double adaptive_ratio = 4.0;      // 1, adaptive: gamma_eff = adaptive_ratio * Tmin (clamped)
  double adaptive_gamma_max = 3.0e6;  // 1, adaptive: the ceiling of gamma_eff
  double adaptive_hysteresis = 1.25;  // 1, adaptive: a stance ends when T > this * gamma_eff (>= 1)
  double adaptive_min_stance_s = 0.05;  // s, adaptive: shorter stance runs are dropped (adds latency)
  double max_gap_s = 0.1;          // s, a time gap longer than this restarts the window
  // The pseudo-measurements (zupt_measurements.h): sigma(rho)^2 = sigma0^2 + slope^2 * rho, rho = T / threshold.
  double velocity_sigma_mps = 0.045;       // m/s, ZUPT sigma per axis at rho = 0 (fit on the walk: 0.0445)
  double velocity_sigma_slope_mps = 0.085; // m/s, ... grows to sqrt(sigma0^2 + slope^2) at the threshold (0.0844)
  double rate_sigma_radps = 0.055;         // rad/s, ZARU sigma per axis at rho = 0 (fit on the walk: 0.056)
  double rate_sigma_slope_radps = 0.9;     // rad/s, ... grows to sqrt(sigma0^2 + slope^2) at the threshold (0.89)
  // The contact-point ZUPT (zupt_measurements.h): in stance it is the foot's contact with the floor that is still,
  // and the foot rolls about it (heel strike, heel-to-toe, toe-off), so the IMU point moves with w x r. The IMU is
  // taken pivot_height_m above its contact point, with an unknown fore-aft offset of std pivot_spread_m (heel or
  // ball). 0: the IMU point itself is still (the classic ZUPT). Default: an instep-mounted sensor (the MVN foot site;
  // human23 puts it 0.7 ankle heights = 0.048 m above the sole of a 1.75 m body); a sensor in the heel of the shoe
  // (OpenShoe) sits ~0.02-0.03 m above the floor. Spread: the heel lies ~0.15 m behind an instep IMU, the ball
  // ~0.05 m ahead of it.
  double pivot_height_m = 0.05;
  double pivot_spread_m = 0.1;
  // Apply the ZARU (a filter with a gyro-bias state) in stance. Off by default: a foot that is still in position
  // still turns (heel strike, roll-off, a pivot on the planted foot, the turn of a mocap foot carried along a path),
  // and that rate is not bias; ZARU on every stance sample pulled the z bias by 0.005-0.01 rad/s and turned the
  // heading by 15-20 deg in 70 m (docs/navigation.md, "Foot-mounted mode": the defect and its evidence). Turn it on
  // for a sensor whose bias drifts and a foot that stands truly still (quiet standing).
  bool zaru = false;
  // rad/s: the ZARU is applied only where the window's mean rate, less the filter's bias, is below this (a foot
  // still in position can still turn: heel strike, roll-off, a pivot; that motion is not bias). 0: no limit.
  double zaru_max_rate_radps = 0.02;

  // Heading aids of the foot navigator (engine/nav/zupt_aiding.h; docs/zero_velocity.md, "Heading aids"). A ZUPT
  // filter does not observe its heading (rotation about G z); these make it observable.
  // (1) The magnetometer heading of a stance: the mean field of the stance phase's last mag_window_s (carried by the
  // gyro into the frame of its last sample, engine/zupt/stance_statistics.h), levelled by the stance's accelerometer
  // vertical, pulls the heading towards the field's horizontal direction in G learnt at the start. Accepted only
  // where the field looks undisturbed: its norm and dip agree with the reference, it was stable over the window, and
  // the heading innovation passes a chi^2 gate.
  bool mag_heading = true;              // apply it (needs a magnetometer; a sample without one is left out)
  double mag_sigma_deg = 2.0;           // deg, heading noise of one stance update
  double mag_min_stance_s = 0.15;       // s, shorter stance phases give no update
  double mag_window_s = 0.5;            // s, the field is averaged over the stance's last mag_window_s
  double mag_norm_tolerance = 0.03;     // 1, accept |(|m| - ref)| / ref below this
  double mag_dip_tolerance_deg = 2.0;   // deg, accept |dip - ref dip| below this
  double mag_stability_deg = 1.0;       // deg, the compensated field's direction spread over the stance (RMS)
  double mag_norm_stability = 0.01;     // 1, the std of |m| over the stance over its mean
  double mag_gate_probability = 0.99;   // 1, chi^2 gate of the heading innovation (1 dof); 0: no gate
  double mag_reference_norm = 0.0;      // magnetometer unit (uT for a recording): 0 = learn it (with the dip)
  double mag_reference_dip_deg = 0.0;   // deg, positive down: used when mag_reference_norm > 0
  int mag_learn_stances = 3;            // stance phases whose median gives the learnt reference (consistent ones)
  // The reference's horizontal direction: "alignment" (default): when the navigator's heading was aligned on the
  // magnetometer (nav.use_magnetometer), the direction that alignment gave the field, -declination in NWU, so that a
  // heading error the filter makes before the first stances (a step right after the alignment) is pulled back
  // instead of being learnt; "learn": the oldest of the first agreeing stances (the behaviour before 2026-12-15).
  std::string mag_reference_direction = "alignment";
  // Set by the navigator (engine/nav/nav_run.cpp), not read from the file: the direction "alignment" stands for
  // (rad, NWU), when known.
  bool mag_direction_known = false;
  double mag_direction_rad = 0.0;
  // (2) Gyro bias from long stillness: a still detector on top of the ZUPT detector. Inside a stance phase that has
  // lasted still_min_s, every block of still_block_s whose gyro and accelerometer scatter stay below the limits
  // gives one bias measurement (the block's mean rate), gated against the filter's bias (chi^2, 3 dof) and limited
  // to |w_mean - b_g| < still_max_rate_radps. Walking stances are far shorter than still_min_s; a pivot has a rate
  // scatter far above still_gyr_std_radps.
  bool still_bias = true;               // apply it
  double still_min_s = 1.0;             // s, stance duration before the first block starts
  double still_block_s = 0.5;           // s, one measurement per block
  double still_gyr_std_radps = 0.03;    // rad/s, largest per-axis std of w_S over a block (MTx: 0.019 per sample)
  double still_acc_std_mps2 = 0.05;     // m/s^2, largest per-axis std of f_S over a block
  double still_max_rate_radps = 0.02;   // rad/s, |block mean - b_g| above this is motion, not bias
  double still_rate_sigma_radps = 5e-4; // rad/s, noise floor of one block (added to std / sqrt(n))
  double still_gate_probability = 0.999;  // 1, chi^2 gate (3 dof); 0: no gate
  // (3) Heuristic drift reduction (Borenstein et al. 2009): while walking straight, the foot's heading at
  // consecutive stances stays the same; a change below hdr_threshold_deg is taken for drift and pulled to zero.
  bool hdr = false;
  double hdr_threshold_deg = 4.0;       // deg, larger stance-to-stance heading changes are turns
  double hdr_sigma_deg = 2.0;           // deg, noise of the pseudo-measurement
  double hdr_max_interval_s = 3.0;      // s, only between stances this close (a stop in between: no update)
  // (4) Heuristic drift elimination (Borenstein and Ojeda 2010): the stride direction snaps to the nearest of the
  // building's dominant directions (hde_grid_deg + k * 90 deg) when within hde_threshold_deg while walking straight.
  // Opt-in only: wrong anywhere the walk does not follow a grid.
  bool hde = false;
  double hde_grid_deg = 0.0;            // deg, heading (from G x, counter-clockwise) of one dominant direction
  double hde_threshold_deg = 10.0;      // deg
  double hde_sigma_deg = 3.0;           // deg
  double hde_min_stride_m = 0.5;        // m, shorter stance-to-stance displacements have no direction
};
const config::Schema<ZuptParams>& zupt_schema();
// Reads the `zupt:` map (an undefined node gives the defaults). ConfigError naming file:line:key for an unknown
// key (with did-you-mean), a wrong type or range, an unknown detector name.
ZuptParams load_zupt_params(const YAML::Node& node, const std::string& file, const std::string& prefix = "zupt");
// Checks params built in code: the first problem as "key: message", or "" when valid.
std::string validate(const ZuptParams& params);

enum class DecisionStatus : std::uint8_t {
  kDecided,    // a full window: stance and statistic are meaningful
  kNoWindow,   // a valid sample without a full window around it (start, end, either side of a gap or rate change)
  kBadSample,  // non-finite w_S or f_S: skipped
  kBadTime,    // its time did not increase (or was invalid): skipped
};
std::string_view to_string(DecisionStatus status);

// The decision for one pushed sample.
struct ZuptDecision {
  Timestamp t;                   // the sample's time
  std::int64_t index = 0;        // its push index (0, 1, ... over the detector's life, reset() included)
  DecisionStatus status = DecisionStatus::kNoWindow;
  bool stance = false;           // zero velocity (false unless kDecided)
  double statistic = 0.0;        // T of the chosen detector (NaN unless kDecided)
  double threshold = 0.0;        // the gamma T was compared with (adaptive: gamma_eff; NaN unless kDecided)
  Eigen::Vector3d w_mean_S = Eigen::Vector3d::Zero();  // rad/s, window mean of w_S (kDecided only)
  Eigen::Vector3d f_mean_S = Eigen::Vector3d::Zero();  // m/s^2, window mean of f_S (kDecided only)
  // T / threshold: < 1 in stance (with adaptive hysteresis up to adaptive_hysteresis). The ZUPT noise grows with
  // it (zupt_measurements.h). NaN unless kDecided.
  double ratio() const { return statistic / threshold; }
};

// The four statistics of Skog et al. over one window (each sample's w_S, f_S finite): the building block of the
// detector, exposed for tests and for offline analysis. `samples` has at least one element.
struct WindowStatistics {
  double shoe = 0.0, ared = 0.0, mv = 0.0, mag = 0.0;
  Eigen::Vector3d w_mean_S = Eigen::Vector3d::Zero();
  Eigen::Vector3d f_mean_S = Eigen::Vector3d::Zero();
};
WindowStatistics window_statistics(std::span<const ImuSample> samples, const ZuptParams& params);

// Counters of one detector's life (reset() clears them).
struct ZuptSummary {
  std::int64_t samples = 0;       // pushed
  std::int64_t decided = 0;
  std::int64_t stance = 0;        // decided as stance
  std::int64_t no_window = 0;
  std::int64_t bad_samples = 0;
  std::int64_t bad_times = 0;
  std::int64_t gaps = 0;          // window restarts for a gap > max_gap_s
  std::int64_t rate_changes = 0;  // window restarts for a rate change
  std::int64_t stance_phases = 0; // stance runs started
  double rate_hz = 0.0;           // the rate the current window was sized for (0 before two valid samples)
  int window_samples = 0;         // W at that rate (0 before)
  std::string brief() const;      // one line
};

class ZeroVelocityDetector {
 public:
  // std::invalid_argument naming the field for invalid params (validate()).
  explicit ZeroVelocityDetector(ZuptParams params = {});

  // Pushes one sample; returns the decisions that became final (in push order; usually exactly one, none during
  // the first h samples, several after a gap or a rate change). The span is valid until the next call.
  std::span<const ZuptDecision> push(const ImuSample& sample);
  // The decisions of the samples still pending (the last h, or h + M - 1): call once at the end of the data.
  // The detector can go on afterwards as after a gap.
  std::span<const ZuptDecision> finish();
  // Forgets every sample and the counters.
  void reset();

  // Latency in samples at the current rate (h, or h + M - 1 for adaptive); 0 before the rate is known.
  int latency_samples() const;
  const ZuptParams& params() const { return params_; }
  DetectorKind kind() const { return kind_; }
  const ZuptSummary& summary() const { return summary_; }

 private:
  struct Pending {
    ImuSample sample;
    std::int64_t index = 0;
    DecisionStatus status = DecisionStatus::kNoWindow;  // kBadSample / kBadTime are final at push
  };
  void restart_window();                    // flush pending as kNoWindow, clear the window
  void decide_centre();                     // the window is full: decide its centre sample
  void emit_raw(const ZuptDecision& d);     // after the threshold: hysteresis / opening (adaptive), then out_
  void flush_opening();
  void output(const ZuptDecision& d);       // counts and appends to out_
  void emit_front_undecided();              // pending_.front() without a decision (no window, or skipped)
  void size_window(double period_s);
  double threshold_for(double statistic);   // adaptive: updates Tmin

  ZuptParams params_;
  DetectorKind kind_;
  ZuptSummary summary_;
  std::vector<ZuptDecision> out_;
  std::deque<Pending> pending_;     // pushed, not yet decided (valid ones and skipped ones in between), push order
  std::deque<Pending> recent_;      // the last (up to W) valid samples since the window (re)started
  std::vector<ImuSample> window_;   // scratch: their samples, for window_statistics
  int half_ = 0;                    // h (0: period unknown)
  int opening_ = 1;                 // M (adaptive), else 1
  double period_s_ = 0.0;           // the period the window is sized for
  Timestamp last_valid_t_ = Timestamp::invalid();
  std::vector<double> recent_dt_;   // the dts that disagree with period_s_ (rate-change test), at most 3
  std::int64_t next_index_ = 0;
  // adaptive
  std::deque<std::pair<std::int64_t, double>> tmin_;  // monotone deque of (index, T) over the horizon
  int horizon_samples_ = 1;
  bool in_stance_ = false;           // hysteresis state
  struct Opening {
    ZuptDecision decision;           // stance: confirmed (a run of >= M)
    bool raw_stance = false;         // the decision before the opening
  };
  std::deque<Opening> opening_queue_;
  int run_length_ = 0;               // raw stance decisions in a row
  bool in_run_ = false;              // the last emitted decision was stance (counts stance phases)
};

// The whole series at once: push every sample, then finish(). One decision per sample, in order (identical to the
// streaming decisions). `summary` (optional) receives the counters.
std::vector<ZuptDecision> detect_zero_velocity(std::span<const ImuSample> samples, const ZuptParams& params,
                                               ZuptSummary* summary = nullptr);

}  // namespace kt::zupt
