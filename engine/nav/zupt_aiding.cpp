#include "engine/nav/zupt_aiding.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numbers>
#include <optional>
#include <type_traits>

#include "engine/core/chi2.h"
#include "engine/math/so3.h"
#include "engine/zupt/stance_statistics.h"
#include "engine/zupt/zupt_measurements.h"

namespace kt::nav {

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
const double kNaN = std::nan("");

double wrap(double a) { return std::remainder(a, 2.0 * std::numbers::pi); }

// The heading (rotation about G z) of q_GS and the direction of that error in the local (right) error coordinates:
// q = q_hat Exp(dtheta) rotates the sensor about G z by u^T dtheta, u = R_GS^T e_z.
Eigen::Vector3d heading_axis(const Eigen::Quaterniond& q_GS) { return q_GS.conjugate() * Eigen::Vector3d::UnitZ(); }

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace

void ZuptModule::configure(const YAML::Node& node, const std::string& file, const std::string& prefix) {
  params_ = zupt::load_zupt_params(node, file, prefix);
}

void ZuptModule::bind(const aiding::StreamDescription& stream) {
  ratio_ = stream.channel("ratio");
  if (ratio_ < 0) throw std::invalid_argument(fmt::format("stream '{}' has no channel 'ratio'", stream.name));
  w_ = stream.channel("w_x");
  // The heading-aid channels are optional (a stream made by an older zupt_stream has none: the aids are off).
  stance_s_ = stream.channel("stance_s");
  m_ = stream.channel("m_x");
  m_n_ = stream.channel("m_n");
  m_norm_std_ = stream.channel("m_norm_std");
  m_dir_std_ = stream.channel("m_dir_std");
  m_tau_ = stream.channel("m_tau_x");
  f_ = stream.channel("f_x");
  f_tau_ = stream.channel("f_tau_x");
  still_ = stream.channel("still");
  still_w_ = stream.channel("still_x");
  still_sigma_ = stream.channel("still_sigma");
}

void ZuptModule::setup(aiding::Setup& s) {
  ch_ = s.add_channel("velocity", 3);
  aiding::Block3 b;
  Eigen::Vector3d v;
  const bool has_bias = s.host().gyro_bias(s.mount(), b, v);
  if (use_zaru && params_.zaru && w_ >= 0 && has_bias) zaru_ch_ = s.add_channel("rate", 3);
  if (params_.still_bias && still_ >= 0 && still_w_ >= 0 && still_sigma_ >= 0 && has_bias)
    still_ch_ = s.add_ungated_channel("still_bias", 3);
  heading_aids_wanted_ = (params_.mag_heading && m_ >= 0) || params_.hdr || params_.hde;
  const int qi = s.state().find("nav.q_GS");
  if (qi >= 0 && s.state().block(qi).is_so3) {
    const eskf::BlockInfo& info = s.state().block(qi);
    q_ = eskf::BlockRef<eskf::So3>{qi, info.err_offset, info.nom_offset};
  }
  if (!q_.valid() || stance_s_ < 0) return;
  if (params_.mag_heading && m_ >= 0 && m_n_ >= 0 && m_norm_std_ >= 0 && m_dir_std_ >= 0 && m_tau_ >= 0 &&
      f_ >= 0 && f_tau_ >= 0)
    mag_ch_ = s.add_ungated_channel("mag_heading", 1);
  if (params_.hdr) hdr_ch_ = s.add_ungated_channel("hdr", 1);
  if (params_.hde) hde_ch_ = s.add_ungated_channel("hde", 1);
  if (params_.mag_reference_norm > 0.0) {
    mem_.ref_norm = params_.mag_reference_norm;
    mem_.ref_dip = params_.mag_reference_dip_deg * kDeg;
  }
}

std::vector<aiding::Counter> ZuptModule::counters() const {
  std::vector<aiding::Counter> c = {{"stance_samples", mem_.stance}, {"zaru_turning", mem_.zaru_moving}};
  if (still_ch_.id.index >= 0) {
    c.push_back({"still_updates", mem_.still_updates});
    c.push_back({"still_moving", mem_.still_moving});
    c.push_back({"still_rate_limited", mem_.still_rate_limited});
    c.push_back({"still_gated", mem_.still_gated});
  }
  if (mag_ch_.id.index >= 0) {
    c.push_back({"mag_updates", mem_.mag_updates});
    c.push_back({"mag_learning", mem_.mag_learning});
    c.push_back({"mag_no_field", mem_.mag_no_field});
    c.push_back({"mag_short", mem_.mag_short});
    c.push_back({"mag_unstable", mem_.mag_unstable});
    c.push_back({"mag_norm_rejected", mem_.mag_norm_rejected});
    c.push_back({"mag_dip_rejected", mem_.mag_dip_rejected});
    c.push_back({"mag_gated", mem_.mag_gated});
  }
  if (hdr_ch_.id.index >= 0) {
    c.push_back({"hdr_updates", mem_.hdr_updates});
    c.push_back({"hdr_turns", mem_.hdr_turns});
  }
  if (hde_ch_.id.index >= 0) {
    c.push_back({"hde_updates", mem_.hde_updates});
    c.push_back({"hde_off_grid", mem_.hde_off_grid});
  }
  if (heading_aids_wanted_ && (!q_.valid() || stance_s_ < 0)) c.push_back({"heading_aids_unavailable", 1});
  return c;
}

void ZuptModule::save(std::vector<double>& m) const {
  static_assert(std::is_trivially_copyable_v<Memory>);
  m.resize((sizeof(Memory) + sizeof(double) - 1) / sizeof(double));
  std::memcpy(m.data(), &mem_, sizeof(Memory));
}

void ZuptModule::restore(const std::vector<double>& m) {
  if (m.size() * sizeof(double) < sizeof(Memory)) return;
  std::memcpy(static_cast<void*>(&mem_), m.data(), sizeof(Memory));
}

double ZuptModule::value(const aiding::Sample& s, int channel) const {
  if (channel < 0 || static_cast<std::size_t>(channel) >= s.values.size()) return kNaN;
  return s.values[static_cast<std::size_t>(channel)];
}

void ZuptModule::process(const aiding::Sample& sample, aiding::Context& ctx) {
  zupt::ZuptDecision d;
  d.t = sample.t;
  d.status = zupt::DecisionStatus::kDecided;
  d.stance = true;
  d.statistic = value(sample, ratio_);
  d.threshold = 1.0;
  const aiding::PointState pt = ctx.point();
  d.w_mean_S = w_ >= 0 ? Eigen::Vector3d(value(sample, w_), value(sample, w_ + 1), value(sample, w_ + 2))
                       : Eigen::Vector3d::Constant(kNaN);
  std::optional<zupt::ZeroMeasurement> z;
  if (params_.pivot_height_m > 0.0 && d.w_mean_S.allFinite()) {
    // The contact-point ZUPT: the rate in G from the filter's attitude and gyro bias.
    aiding::Block3 bb;
    Eigen::Vector3d bias = Eigen::Vector3d::Zero();
    ctx.host().gyro_bias(ctx.mount(), bb, bias);
    const Eigen::Quaterniond q_GS = q_.valid() ? ctx.filter().state().quat(q_) : pt.q_GB;
    z = zupt::contact_zupt_measurement(d, pt.v_G, q_GS * (d.w_mean_S - bias), params_);
  } else {
    z = zupt::zupt_measurement(d, pt.v_G, params_);
  }
  if (!z) return;
  ++mem_.stance;
  eskf::Measurement<3> m;
  m.residual = z->residual;
  aiding::add_host_jacobian<3>(m, Eigen::Matrix3d::Identity(), pt.J_v);
  m.noise = z->covariance;
  ctx.update(ch_, m);
  aiding::Block3 b;
  Eigen::Vector3d bias;
  if (zaru_ch_.id.index >= 0 && ctx.host().gyro_bias(ctx.mount(), b, bias)) {
    const auto r = zupt::zaru_measurement(d, bias, params_);
    if (r) {
      if (params_.zaru_max_rate_radps > 0.0 && r->residual.norm() > params_.zaru_max_rate_radps) {
        ++mem_.zaru_moving;  // the foot turns while still in position: not bias
      } else {
        eskf::Measurement<3> mz;
        mz.residual = r->residual;
        mz.add_jacobian(b, Eigen::Matrix3d::Identity());
        mz.noise = r->covariance;
        ctx.update(zaru_ch_, mz);
      }
    }
  }
  if (still_ch_.id.index >= 0 && std::isfinite(value(sample, still_))) process_still(sample, ctx);
  if (q_.valid() && std::isfinite(value(sample, stance_s_))) process_stance_end(sample, ctx);
}

void ZuptModule::process_still(const aiding::Sample& sample, aiding::Context& ctx) {
  if (value(sample, still_) < 0.5) {
    ++mem_.still_moving;
    return;
  }
  aiding::Block3 b;
  Eigen::Vector3d bias;
  if (!ctx.host().gyro_bias(ctx.mount(), b, bias)) return;
  const Eigen::Vector3d w(value(sample, still_w_), value(sample, still_w_ + 1), value(sample, still_w_ + 2));
  const double sigma_mean = value(sample, still_sigma_);
  if (!w.allFinite() || !std::isfinite(sigma_mean)) return;
  eskf::Measurement<3> m;
  m.residual = w - bias;
  if (params_.still_max_rate_radps > 0.0 && m.residual.norm() > params_.still_max_rate_radps) {
    ++mem_.still_rate_limited;  // turning on the spot, slowly: not bias
    return;
  }
  m.add_jacobian(b, Eigen::Matrix3d::Identity());
  const double s2 = params_.still_rate_sigma_radps * params_.still_rate_sigma_radps + sigma_mean * sigma_mean;
  m.noise = s2 * Eigen::Matrix3d::Identity();
  if (params_.still_gate_probability > 0.0 &&
      !(ctx.mahalanobis2(m) <= eskf::chi2_quantile(3, params_.still_gate_probability))) {
    ++mem_.still_gated;
    return;
  }
  if (ctx.update(still_ch_, m, false).accepted()) ++mem_.still_updates;
}

void ZuptModule::learn(double norm, double dip, double psi) {
  // Append the candidate (dropping the oldest when full), then test the last K for agreement.
  const int K = std::clamp(params_.mag_learn_stances, 1, kMaxLearn);
  if (mem_.learn_n == K) {
    std::memmove(mem_.learn.data(), mem_.learn.data() + 3, sizeof(double) * 3 * static_cast<std::size_t>(K - 1));
    --mem_.learn_n;
  }
  double* e = mem_.learn.data() + 3 * mem_.learn_n;
  e[0] = norm;
  e[1] = dip;
  e[2] = psi;
  ++mem_.learn_n;
  if (mem_.learn_n < K) return;
  std::vector<double> n, dp, ps;
  const double psi0 = mem_.learn[2];
  for (int i = 0; i < K; ++i) {
    n.push_back(mem_.learn[3 * i]);
    dp.push_back(mem_.learn[3 * i + 1]);
    ps.push_back(psi0 + wrap(mem_.learn[3 * i + 2] - psi0));
  }
  const bool configured = params_.mag_reference_norm > 0.0;
  const double rn = configured ? mem_.ref_norm : median(n);
  const double rd = configured ? mem_.ref_dip : median(dp);
  // The direction: the magnetometer alignment's when known (ZuptParams::mag_reference_direction), else that of the
  // oldest candidate (the heading has drifted least since the alignment there), whose agreement with the others is
  // tested below.
  const bool known = params_.mag_direction_known && params_.mag_reference_direction == "alignment";
  const double rp = known ? params_.mag_direction_rad : ps.front();
  for (int i = 0; i < K; ++i) {
    if (std::abs(n[i] / rn - 1.0) > params_.mag_norm_tolerance) return;
    if (std::abs(dp[i] - rd) > params_.mag_dip_tolerance_deg * kDeg) return;
    if (!known && std::abs(wrap(ps[i] - rp)) > 3.0 * params_.mag_sigma_deg * kDeg) return;
  }
  mem_.ref_known = 1.0;
  mem_.ref_norm = rn;
  mem_.ref_dip = rd;
  mem_.ref_psi = wrap(rp);
}

void ZuptModule::process_stance_end(const aiding::Sample& sample, aiding::Context& ctx) {
  const double stance_s = value(sample, stance_s_);
  const double t_s = sample.t.seconds();
  eskf::Filter& f = ctx.filter();
  // (1) The magnetometer heading of the stance.
  if (mag_ch_.id.index >= 0) {
    Eigen::Vector3d m_S(value(sample, m_), value(sample, m_ + 1), value(sample, m_ + 2));
    Eigen::Vector3d f_S(value(sample, f_), value(sample, f_ + 1), value(sample, f_ + 2));
    // The stream carried the field and the specific force with the raw gyro; remove the filter's bias to first order
    // (engine/zupt/stance_statistics.h): m(b) = m + b x m_tau, f(b) = f + b x f_tau.
    const Eigen::Vector3d m_tau(value(sample, m_tau_), value(sample, m_tau_ + 1), value(sample, m_tau_ + 2));
    const Eigen::Vector3d f_tau(value(sample, f_tau_), value(sample, f_tau_ + 1), value(sample, f_tau_ + 2));
    aiding::Block3 bb;
    Eigen::Vector3d bias = Eigen::Vector3d::Zero();
    if (ctx.host().gyro_bias(ctx.mount(), bb, bias) && m_tau.allFinite() && f_tau.allFinite()) {
      m_S += bias.cross(m_tau);
      f_S += bias.cross(f_tau);
    }
    if (!m_S.allFinite() || !f_S.allFinite() || !(value(sample, m_n_) >= 2.0) || m_S.norm() <= 0.0 ||
        f_S.norm() <= 0.0) {
      ++mem_.mag_no_field;
    } else if (stance_s < params_.mag_min_stance_s) {
      ++mem_.mag_short;
    } else if (!(value(sample, m_dir_std_) <= params_.mag_stability_deg * kDeg) ||
               !(value(sample, m_norm_std_) <= params_.mag_norm_stability)) {
      ++mem_.mag_unstable;  // the field changed during a still stance: a moving disturbance (or a moving foot)
    } else {
      // Tilt compensation with the stance's own vertical (the accelerometer: up_S = f / |f|), not the filter's tilt,
      // so that a tilt error of the filter cannot turn into a heading error (a tilt error d about a horizontal axis
      // moves the field's horizontal direction by up to d tan(dip), 2 d at 64 deg dip): the filter's attitude
      // carries the field into G, then the smallest rotation that takes the measured up onto e_z levels it.
      const Eigen::Quaterniond q_GS = f.state().quat(q_);
      const Eigen::Vector3d up_S = f_S.normalized();
      const Eigen::Quaterniond level = math::from_two_vectors(q_GS * up_S, Eigen::Vector3d::UnitZ());
      const Eigen::Vector3d m_G = level * (q_GS * m_S);
      const double norm = m_S.norm();
      const double dip = std::asin(std::clamp(-m_S.dot(up_S) / norm, -1.0, 1.0));  // estimate-free
      const double psi_m = std::atan2(m_G.y(), m_G.x());
      const bool configured = params_.mag_reference_norm > 0.0;
      const bool have_ref = configured || mem_.ref_known != 0.0;
      const bool norm_ok = !have_ref || std::abs(norm / mem_.ref_norm - 1.0) <= params_.mag_norm_tolerance;
      const bool dip_ok = !have_ref || std::abs(dip - mem_.ref_dip) <= params_.mag_dip_tolerance_deg * kDeg;
      if (!norm_ok) {
        ++mem_.mag_norm_rejected;
      } else if (!dip_ok) {
        ++mem_.mag_dip_rejected;
      } else if (mem_.ref_known == 0.0) {
        ++mem_.mag_learning;
        learn(norm, dip, psi_m);
      } else {
        eskf::Measurement<1> mm;
        mm.residual(0) = wrap(mem_.ref_psi - psi_m);
        mm.add_jacobian(aiding::as_block3(q_), Eigen::RowVector3d(heading_axis(q_GS).transpose()));
        const double s = params_.mag_sigma_deg * kDeg;
        mm.noise(0, 0) = s * s;
        if (params_.mag_gate_probability > 0.0 &&
            !(ctx.mahalanobis2(mm) <= eskf::chi2_quantile(1, params_.mag_gate_probability))) {
          ++mem_.mag_gated;
        } else if (ctx.update(mag_ch_, mm, false).accepted()) {
          ++mem_.mag_updates;
        }
      }
    }
  }
  // (3), (4) The step heuristics, against the previous stance end.
  const Eigen::Quaterniond q_now = f.state().quat(q_);
  const double psi_now = math::split_heading_inclination(q_now).heading;
  const Eigen::Vector2d p_now = ctx.point().p_G.head<2>();
  const bool consecutive = mem_.has_prev != 0.0 && t_s - mem_.prev_t_s <= params_.hdr_max_interval_s;
  const double dpsi = wrap(mem_.prev_psi - psi_now);
  const bool straight = consecutive && std::abs(dpsi) < params_.hdr_threshold_deg * kDeg;
  const auto heading_update = [&](aiding::Channel ch, double residual, double sigma) {
    const Eigen::Quaterniond q = f.state().quat(q_);
    eskf::Measurement<1> mh;
    mh.residual(0) = residual;
    mh.add_jacobian(aiding::as_block3(q_), Eigen::RowVector3d(heading_axis(q).transpose()));
    mh.noise(0, 0) = sigma * sigma;
    return ctx.update(ch, mh, false).accepted();
  };
  if (hdr_ch_.id.index >= 0 && consecutive) {
    if (!straight)
      ++mem_.hdr_turns;
    else if (heading_update(hdr_ch_, dpsi, params_.hdr_sigma_deg * kDeg))
      ++mem_.hdr_updates;
  }
  if (hde_ch_.id.index >= 0 && straight) {
    const Eigen::Vector2d dp = p_now - Eigen::Vector2d(mem_.prev_px, mem_.prev_py);
    if (dp.norm() >= params_.hde_min_stride_m) {
      const double beta = std::atan2(dp.y(), dp.x());
      const double quarter = 0.5 * std::numbers::pi, grid = params_.hde_grid_deg * kDeg;
      const double g = grid + quarter * std::round((beta - grid) / quarter);
      const double r = wrap(g - beta);
      if (std::abs(r) >= params_.hde_threshold_deg * kDeg)
        ++mem_.hde_off_grid;
      else if (heading_update(hde_ch_, r, params_.hde_sigma_deg * kDeg))
        ++mem_.hde_updates;
    }
  }
  mem_.has_prev = 1.0;
  mem_.prev_psi = math::split_heading_inclination(f.state().quat(q_)).heading;
  mem_.prev_t_s = t_s;
  const Eigen::Vector2d p_after = ctx.point().p_G.head<2>();
  mem_.prev_px = p_after.x();
  mem_.prev_py = p_after.y();
}

aiding::AidingStream zupt_stream(const std::vector<ImuSample>& imu, const zupt::ZuptParams& params,
                                 double* latency_s, zupt::ZuptSummary* summary) {
  zupt::ZeroVelocityDetector det(params);
  std::vector<zupt::ZuptDecision> decisions;
  decisions.reserve(imu.size());
  int latency = 0;
  for (const ImuSample& x : imu) {
    for (const zupt::ZuptDecision& d : det.push(x)) decisions.push_back(d);
    latency = std::max(latency, det.latency_samples());
  }
  const double rate = det.summary().rate_hz;
  for (const zupt::ZuptDecision& d : det.finish()) decisions.push_back(d);
  if (latency_s) *latency_s = rate > 0.0 ? (latency + 1) / rate : 0.0;
  if (summary) *summary = det.summary();

  aiding::AidingStream s;
  s.info.name = "zupt";
  s.info.type = "zupt";
  s.info.channel_names = {"ratio",      "w_x",       "w_y",     "w_z",     "stance_s", "m_x",     "m_y",
                          "m_z",        "m_n",       "m_norm_std", "m_dir_std", "m_tau_x", "m_tau_y", "m_tau_z",
                          "f_x",        "f_y",       "f_z",     "f_tau_x", "f_tau_y", "f_tau_z",
                          "still",      "still_x",   "still_y", "still_z", "still_sigma"};
  s.info.channel_units = {"1",      "rad/s",   "rad/s",   "rad/s",   "s",       "mag",     "mag",
                          "mag",    "1",       "1",       "rad",     "mag s",   "mag s",   "mag s",
                          "m/s^2",  "m/s^2",   "m/s^2",   "m/s^2 s", "m/s^2 s", "m/s^2 s",
                          "1",      "rad/s",   "rad/s",   "rad/s",   "rad/s"};
  const std::size_t width = s.info.channel_names.size();
  const auto col = [&](const char* name) { return static_cast<std::size_t>(s.info.channel(name)); };
  std::vector<std::int64_t> row_of(decisions.size(), -1);  // push index -> row
  for (const zupt::ZuptDecision& d : decisions) {
    if (d.status != zupt::DecisionStatus::kDecided || !d.stance) continue;
    if (!s.t.empty() && d.t <= s.t.back()) continue;
    if (d.index >= 0 && static_cast<std::size_t>(d.index) < row_of.size())
      row_of[static_cast<std::size_t>(d.index)] = static_cast<std::int64_t>(s.t.size());
    s.t.push_back(d.t);
    s.values.push_back(d.ratio());
    for (int i = 0; i < 3; ++i) s.values.push_back(d.w_mean_S[i]);
    s.values.insert(s.values.end(), width - 4, kNaN);
  }
  // The per-phase and per-block statistics, on the rows of their last decision. The decisions are in push order,
  // one per sample (the detector's contract), so decision i belongs to imu[i].
  if (decisions.size() != imu.size()) return s;
  const zupt::StanceAnalysis a = zupt::analyse_stances(imu, decisions, params);
  const auto row = [&](std::int64_t index) -> double* {
    if (index < 0 || static_cast<std::size_t>(index) >= row_of.size() || row_of[static_cast<std::size_t>(index)] < 0)
      return nullptr;
    return s.values.data() + static_cast<std::size_t>(row_of[static_cast<std::size_t>(index)]) * width;
  };
  for (const zupt::StanceSummary& p : a.phases) {
    double* r = row(p.last_index);
    if (r == nullptr) continue;
    r[col("stance_s")] = p.duration_s();
    for (std::size_t i = 0; i < 3; ++i) {
      r[col("m_x") + i] = p.m_mean_S[static_cast<int>(i)];
      r[col("m_tau_x") + i] = p.m_tau_S[static_cast<int>(i)];
      r[col("f_x") + i] = p.f_mean_S[static_cast<int>(i)];
      r[col("f_tau_x") + i] = p.f_tau_S[static_cast<int>(i)];
    }
    r[col("m_n")] = p.mag_samples;
    r[col("m_norm_std")] = p.m_norm_rel_std;
    r[col("m_dir_std")] = p.m_dir_spread_rad;
  }
  for (const zupt::StillBlock& b : a.blocks) {
    double* r = row(b.last_index);
    if (r == nullptr) continue;
    r[col("still")] = b.still ? 1.0 : 0.0;
    for (std::size_t i = 0; i < 3; ++i) r[col("still_x") + i] = b.w_mean_S[static_cast<int>(i)];
    r[col("still_sigma")] = b.w_mean_sigma();
  }
  return s;
}

}  // namespace kt::nav
