#pragma once
// One navigation run, as `kinetrack navigate` does it (docs/navigation.md): inputs (an IMU CSV or a .ktr
// recording's IMU stream, GNSS and barometer CSVs or the recording's streams), the YAML configuration, the event
// loop in arrival order (IMU samples at their time, aiding samples at t_valid + latency), nav.csv, and, with a truth
// file, the accuracy report.
//
// Configuration YAML (every section optional; unknown sections are an error with file:line):
//   nav:     NavParams (engine/nav/navigator.h, nav_schema())
//   origin:  {latitude_deg, longitude_deg, height_m}   the geodetic origin of G (default: the GNSS stream's
//            metadata, else the first fix)
//   aiding:  the module list (aiding/aiding_set.h). Absent: one `gnss` instance per GNSS input and one `baro`
//            instance per pressure input, with their defaults.
//   zupt:    ZuptParams (engine/zupt/zero_velocity.h), used with NavRunOptions::zupt.
//   scenario: read by `kinetrack evaluate nav` (how to simulate the input: docs/navigation.md), ignored here.
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "engine/math/frames.h"
#include "engine/nav/navigator.h"

namespace kt::nav {

struct Window {
  double start_s = 0.0;
  double duration_s = 0.0;
  bool contains(double t) const { return t >= start_s && t < start_s + duration_s; }
};

// A synthetic GNSS glitch for evaluation: every fix valid in the window is moved by offset_N_m north.
struct Glitch {
  Window window;
  double offset_m = 10.0;
};

struct NavRunOptions {
  std::string imu_csv;
  std::string recording;
  std::string imu_stream;  // with `recording`; empty = its only IMU stream
  std::string gnss_csv;
  std::string baro_csv;
  std::string config_path;
  std::string output;  // nav.csv; empty = none
  math::GlobalFrame frame = math::GlobalFrame::kNwu;
  std::vector<Window> outages;  // GNSS dropped inside
  std::vector<Glitch> glitches;
  std::string truth;         // truth .ktr
  std::string truth_stream;  // default sensor_<site>
  double motion_speed_mps = 1.0;  // truth speed that marks the start of motion (evaluation)
  bool zupt = false;              // foot-mounted: zero-velocity updates from engine/zupt's detector (`zupt:` section)
  std::function<void(const std::string&)> log;  // progress / warnings, may be empty
};

struct OutageReport {
  Window window;
  double err_start_h = 0.0, err_end_h = 0.0, err_end_v = 0.0;  // m, vs truth (nan without truth)
  double drift_h = 0.0;        // m, horizontal error growth over the outage (vs truth)
  double gnss_innovation_h = 0.0;  // m, horizontal distance of the first fix after it to the estimate (nan if none)
};

struct GlitchReport {
  Glitch glitch;
  std::uint64_t fixes = 0, accepted = 0;  // glitched fixes fed / accepted by the position channel
  double max_err_h = 0.0;      // m, largest horizontal error vs truth from the glitch to 2 s after it
  double err_before_h = 0.0;   // m, horizontal error just before the glitch
};

// The stance phases (runs of consecutive ZUPT decisions) and the strides between them, scored on the truth of the
// IMU point (p_G, v_G, q_GS, ideal w_S). A stride ends at the first phase end at least kMinStrideM (true, horizontal)
// from the previous stride's end (steps in place, shuffles and the calibration have no direction; a stance detected
// as several phases belongs to one stride); u_k is the unit horizontal direction of its true displacement. Per stance
// phase j of stride k (summed over the stride's phases):
//   D_j           = p_true(end_j) - p_true(start_j)                 the IMU point's own displacement during stance:
//                                                                    what a ZUPT at the IMU point asserts is zero
//   roll model    v_roll = (w_G x h e_z)_h,  w_G = R_GS w_S         a foot rolling (heel strike, heel-to-toe, toe-off)
//                                                                    about a contact point h below the IMU moves the
//                                                                    IMU horizontally by h x (pitch rate), whatever
//                                                                    the contact's fore-aft position
//   h_fit         = sum(v_h . v1) / sum(|v1|^2), v1 = (w_G x e_z)_h over every stance sample: the effective height
//   R_j           = integral of v_roll(h_fit) over phase j          the roll-over part of D_j
//   L_j           = D_j - R_j                                       the rest: the contact point's own slide (skate)
// and per stride the navigator's error E_k = dp_est - dp_true (horizontal), split into along-track E_k . u_k and
// cross-track E_k . (e_z x u_k). Sums are over the counted strides; percentages are of their summed length.
struct StrideAnalysis {
  static constexpr double kMinStrideM = 0.3;
  std::size_t phases = 0, strides = 0;
  double stride_length_m = 0.0;      // summed |dp_true| of the counted strides
  double stance_duration_mean_s = 0.0;
  double stance_disp_mean_m = 0.0, stance_disp_p95_m = 0.0, stance_disp_max_m = 0.0;  // |D_j|
  double stance_along_sum_m = 0.0;   // sum of D_j . u_k: the truth's forward motion during stance
  double stance_cross_sum_m = 0.0;   // sum of D_j . (e_z x u_k)
  // The roll-over decomposition (NaN without the truth's w_S):
  double roll_height_m = std::numeric_limits<double>::quiet_NaN();      // h_fit (m)
  double roll_explained = std::numeric_limits<double>::quiet_NaN();     // 1 - sum|v_h - v_roll|^2 / sum|v_h|^2
  double roll_along_sum_m = std::numeric_limits<double>::quiet_NaN();   // sum of R_j . u_k
  double slide_along_sum_m = std::numeric_limits<double>::quiet_NaN();  // sum of L_j . u_k
  // sum of (v_true(end of the stance before the swing) . u_k) (swing duration): the swing displacement a ZUPT INS
  // cannot see when the foot leaves its stance still moving (it starts the swing at v = 0)
  double swing_offset_along_sum_m = 0.0;
  double nav_along_sum_m = 0.0;      // sum of E_k . u_k: the navigator's stride-length error (signed, m)
  double nav_along_rms_m = 0.0;      // RMS of E_k . u_k
  double nav_cross_rms_m = 0.0;      // RMS of E_k . (e_z x u_k)
};

// The stride analysis on a truth track of the IMU point (t ascending; p_G, v_G, q_GS, w_S per sample: w_S may be
// empty, then the roll-over fields stay NaN), the ZUPT stance decision times and the navigator's solutions
// (ascending). What `navigate --zupt --truth` logs as "strides:".
StrideAnalysis analyse_strides(const std::vector<Timestamp>& t, const std::vector<Eigen::Vector3d>& p_G,
                               const std::vector<Eigen::Vector3d>& v_G, const std::vector<Eigen::Quaterniond>& q_GS,
                               const std::vector<Eigen::Vector3d>& w_S, const std::vector<Timestamp>& stance,
                               const std::vector<NavSolution>& solutions);

struct NavMetrics {
  bool has_truth = false;
  double t_motion_s = 0.0;             // first truth speed above motion_speed_mps
  double eval_from_s = 0.0;            // RMSE window start (motion + 10 s)
  std::size_t n = 0;
  double rmse_h = 0.0, rmse_v = 0.0, rmse_3d = 0.0;  // m, estimate vs truth (IMU point)
  double gnss_rmse_h = 0.0, gnss_rmse_v = 0.0, gnss_rmse_3d = 0.0;  // m, fixes vs the antenna truth
  double gnss_white_h = 0.0;           // m, fix-to-fix scatter per horizontal axis: std(diff of errors) / sqrt(2)
  double vel_rmse = 0.0;               // m/s
  double distance_m = 0.0;             // m, horizontal distance the truth travelled from the start of motion
  double final_err_h = 0.0;            // m, horizontal error at the last solution inside the truth
  double final_t_s = 0.0;              // s, its time
  double heading_err_at_10s_deg = 0.0;  // deg, |heading error| at t_motion + 10 s
  double heading_rms_after_10s_deg = 0.0, heading_max_after_10s_deg = 0.0;
  std::vector<OutageReport> outages;
  std::vector<GlitchReport> glitches;
  // Foot-mounted (--zupt) only: the truth point's own motion while the navigator asserts zero velocity. A ZUPT
  // navigator can be held only to the stance-to-stance displacement, so a truth that moves during detected stance
  // (mocap foot skate, a path carried under a planted foot) is scored twice: against the truth as it is (above), and
  // against the stance reference p_ref(t) = p_true(t) - S(t), S(t) = sum of v_true dt over the stance decisions up to
  // t (the truth displacement during stance removed).
  bool has_stance_reference = false;
  std::size_t stance_samples = 0;       // ZUPT stance decisions inside the truth
  double stance_speed_mean_mps = 0.0;   // truth |v| (horizontal) over them
  double stance_speed_p95_mps = 0.0;
  double stance_slide_h_m = 0.0;        // m, |S_h| at the end: the net horizontal truth displacement during stance
  double stance_slide_path_m = 0.0;     // m, sum of |v_h| dt over stance: the distance slid
  double distance_ref_m = 0.0;          // m, horizontal distance of p_ref from the start of motion
  double final_err_ref_h = 0.0;         // m, horizontal error against p_ref at final_t_s
  double rmse_ref_h = 0.0;              // m, horizontal RMSE against p_ref over the RMSE window
  // Foot-mounted, per stance phase and per stride (StrideAnalysis below; docs/navigation.md, "Where the stride
  // error comes from").
  std::optional<StrideAnalysis> strides;
};


struct NavRunResult {
  std::size_t rows = 0;
  double first_t_s = 0.0, last_t_s = 0.0;
  NavCounters counters;
  std::vector<std::string> aiding_summary;
  std::vector<aiding::InstanceReport> aiding;
  NavMetrics metrics;
  std::vector<NavSolution> solutions;  // every final solution (for tests and the evaluation)
  Eigen::Vector3d origin_lla_deg = Eigen::Vector3d::Constant(std::nan(""));
};

// Throws config::ConfigError, io::FormatError / io::FileError, aiding::PluginError, std::invalid_argument for bad
// input (each naming the file, line or stream).
NavRunResult run_navigation(const NavRunOptions& options);

// "120.5:10" -> {120.5, 10}; "a:b:c" with three parts for glitches. std::invalid_argument naming the text.
Window parse_window(const std::string& text);
Glitch parse_glitch(const std::string& text);

}  // namespace kt::nav
