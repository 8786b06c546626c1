#pragma once
// Foot-mounted navigation (`kinetrack navigate --zupt`): the zero-velocity detector of engine/zupt (SHOE, ARED, MV,
// MAG, adaptive; docs/zero_velocity.md) turned into an aiding module of type `zupt`, so that its decisions go
// through the same framework as any sensor: time of validity (a decision lags the newest sample by the detector's
// window, so it arrives late and the navigator applies it at its own time by rewind and replay), gating with counts,
// phases. With it, the heading aids that make the heading observable (docs/zero_velocity.md, "Heading aids").
//
// Stream `zupt` (made by zupt_stream() from the IMU samples): one sample per stance decision, at the decision's
// sample time, channels
//   ratio                 T / threshold (the detector statistic over its threshold)
//   w_x, w_y, w_z         rad/s, the detector window's mean gyro reading
//   stance_s              s, at the LAST decision of a stance phase: the phase's duration (NaN elsewhere)
//   m_x, m_y, m_z         there: the phase's mean field in the frame of that sample (engine/zupt/stance_statistics.h;
//                         the magnetometer's unit; NaN without a magnetometer)
//   m_n                   there: field samples averaged
//   m_norm_std, m_dir_std there: std(|m|) / mean(|m|) (1) and the direction spread (rad) over the phase
//   m_tau_x, _y, _z       there: the bias-correction moment (unit s): the bias-free mean is m + b_g x m_tau
//   f_x, _y, _z           there: the mean specific force over the same window (m/s^2): the stance's vertical
//   f_tau_x, _y, _z       there: its bias-correction moment (m/s^2 s)
//   still                 at the last sample of a still-detector block: 1 still, 0 moving (NaN elsewhere)
//   still_x, _y, _z       rad/s, there: the block's mean gyro reading
//   still_sigma           rad/s, there: the std of that mean (the largest axis' std / sqrt(n))
// A phase summary is final one sample after the phase's last decision: the stream's latency is the detector's plus
// one sample.
//
// Models (each on its own channel of the instance, "zupt.<name>"):
//   velocity   ZUPT (engine/zupt/zupt_measurements.h): r = 0 - v_G(mount), H = J_v (host), R = sigma_v(ratio)^2 I,
//              mounted at the IMU point (the foot sensor's velocity is what is zero in stance). With
//              zupt.pivot_height_m = h > 0, the contact-point ZUPT instead: r = w_G x (h e_z) - v_G(mount),
//              R = sigma_v^2 I + pivot_spread^2 [w_G]x diag(1,1,0) [w_G]x^T, w_G = R_GS (w_mean_S - b_g) with the
//              filter's attitude (nav.q_GS, else the mount's) and gyro bias.
//   rate       ZARU (zupt.zaru, off by default): r = w_mean_S - b_g, H = I on the host's gyro-bias block.
//   still_bias the still detector's block: r = still_mean_S - b_g, H = I on the gyro-bias block,
//              R = (still_rate_sigma^2 + still_sigma^2) I; skipped when |r| > still_max_rate_radps or chi^2 (3 dof)
//              above the still_gate_probability quantile.
//   mag_heading at the end of a stance phase: m_S = m_mean_S + b_g x m_tau_S, up_S = unit(f_mean_S + b_g x f_tau_S)
//              (the stream's gyro carry freed of the filter's bias), m_G = C R_GS m_S with C the smallest rotation
//              taking R_GS up_S onto e_z (levelled by the stance's measured vertical, so that a tilt error of the
//              filter does not become a heading error: it would, by up to tan(dip) times, 2x at 64 deg dip),
//              psi_m = atan2(m_G,y, m_G,x), dip = asin(-m_S . up_S / |m_S|) (estimate-free);
//              r = wrap(psi_ref - psi_m),
//              H = u^T on the q_GS block with u = R_GS^T e_z (a rotation of the sensor by dpsi about G z turns
//              psi_m by dpsi; a heading-only update, so a field error cannot tilt the filter), R = mag_sigma^2.
//              Accepted when the phase lasted mag_min_stance_s, its field was stable (m_dir_std, m_norm_std), its norm
//              and dip agree with the reference, and the innovation passes the chi^2 gate (1 dof).
//              Reference: configured (mag_reference_norm, mag_reference_dip_deg) or learnt as the median of the first
//              mag_learn_stances stance phases that agree with each other (norm within mag_norm_tolerance, dip within
//              mag_dip_tolerance_deg, direction within 3 mag_sigma_deg); psi_ref, the field's horizontal direction
//              in G: with mag_reference_direction "alignment" (default) and a magnetometer alignment
//              (nav.use_magnetometer, ZuptParams::mag_direction_known) -declination, the direction the alignment gave
//              the field (the direction test is then skipped); else the oldest of those agreeing stances.
//   hdr        heuristic drift reduction (zupt.hdr): the heading of the sensor at consecutive stance ends,
//              d = wrap(psi_prev - psi_now); when |d| < hdr_threshold_deg (a straight step) and the stances are at
//              most hdr_max_interval_s apart: r = d, H = u^T, R = hdr_sigma^2 (psi_prev taken as a constant: the
//              heuristic of Borenstein et al. 2009 / Jimenez et al. 2010).
//   hde        heuristic drift elimination (zupt.hde, opt-in): the stride direction beta = atan2(dp_y, dp_x),
//              dp = p(stance end) - p(previous stance end) (|dp| >= hde_min_stride_m); the nearest dominant
//              direction g = hde_grid + k 90 deg; when |wrap(g - beta)| < hde_threshold_deg and the step is straight
//              (as HDR): r = wrap(g - beta), H = u^T, R = hde_sigma^2.
// The heading models need the host's sensor attitude block `nav.q_GS` (engine/nav/navigator.h); on another host
// they are off and counted once (heading_aids_unavailable).
#include <array>
#include <string>

#include "aiding/aiding_csv.h"
#include "aiding/module.h"
#include "engine/zupt/zero_velocity.h"

namespace kt::nav {

class ZuptModule final : public aiding::Module {
 public:
  static constexpr const char* kType = "zupt";
  explicit ZuptModule(zupt::ZuptParams params = {}) : params_(std::move(params)) {}
  std::string type() const override { return kType; }
  void configure(const YAML::Node& node, const std::string& file, const std::string& prefix) override;
  void bind(const aiding::StreamDescription& stream) override;
  void setup(aiding::Setup& s) override;
  void process(const aiding::Sample& sample, aiding::Context& ctx) override;
  std::vector<aiding::Counter> counters() const override;
  bool use_zaru = true;
  void save(std::vector<double>& m) const override;
  void restore(const std::vector<double>& m) override;
  const zupt::ZuptParams& params() const { return params_; }

  // The learnt (or configured) field reference; valid once reference_known().
  bool reference_known() const { return mem_.ref_known != 0.0; }
  double reference_norm() const { return mem_.ref_norm; }
  double reference_dip_rad() const { return mem_.ref_dip; }
  double reference_heading_rad() const { return mem_.ref_psi; }

 private:
  static constexpr int kMaxLearn = 64;
  // Everything that evolves (saved with each checkpoint of the host, restored on a rewind).
  struct Memory {
    std::uint64_t stance = 0, zaru_moving = 0;
    std::uint64_t mag_updates = 0, mag_learning = 0, mag_no_field = 0, mag_short = 0, mag_unstable = 0;
    std::uint64_t mag_norm_rejected = 0, mag_dip_rejected = 0, mag_gated = 0;
    std::uint64_t still_updates = 0, still_moving = 0, still_rate_limited = 0, still_gated = 0;
    std::uint64_t hdr_updates = 0, hdr_turns = 0, hde_updates = 0, hde_off_grid = 0;
    double ref_known = 0.0, ref_norm = 0.0, ref_dip = 0.0, ref_psi = 0.0;
    int learn_n = 0;
    std::array<double, 3 * kMaxLearn> learn{};  // (norm, dip, psi) of the candidates, oldest first
    double has_prev = 0.0, prev_psi = 0.0, prev_t_s = 0.0, prev_px = 0.0, prev_py = 0.0;
  };
  void process_still(const aiding::Sample& sample, aiding::Context& ctx);
  void process_stance_end(const aiding::Sample& sample, aiding::Context& ctx);
  void learn(double norm, double dip, double psi);
  double value(const aiding::Sample& s, int channel) const;

  zupt::ZuptParams params_;
  int ratio_ = -1, w_ = -1, stance_s_ = -1, m_ = -1, m_n_ = -1, m_norm_std_ = -1, m_dir_std_ = -1, m_tau_ = -1;
  int f_ = -1, f_tau_ = -1;
  int still_ = -1, still_w_ = -1, still_sigma_ = -1;
  aiding::Channel ch_, zaru_ch_, still_ch_, mag_ch_, hdr_ch_, hde_ch_;
  eskf::BlockRef<eskf::So3> q_;  // the host's nav.q_GS (invalid: heading aids unavailable)
  bool heading_aids_wanted_ = false;
  Memory mem_;
};

// The stance decisions of `imu` as a stream (see above), and its latency in seconds (the detector's window half
// plus one sample, at the measured rate).
aiding::AidingStream zupt_stream(const std::vector<ImuSample>& imu, const zupt::ZuptParams& params,
                                 double* latency_s, zupt::ZuptSummary* summary);

}  // namespace kt::nav
