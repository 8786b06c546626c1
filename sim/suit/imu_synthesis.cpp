#include "sim/suit/imu_synthesis.h"

#include <fmt/format.h>

#include <cmath>
#include <limits>
#include <stdexcept>

namespace kt::sim {

ImuSynthesizer::ImuSynthesizer(const Suit& suit, const model::SkeletonModel& model,
                               const MagneticEnvironment& environment, std::uint64_t seed,
                               const SynthesisOptions& options)
    : suit_(suit), environment_(environment), options_(options), rate_hz_(suit.rate_hz),
      segment_count_(model.segment_count()) {
  if (suit.model_name != model.name()) {
    throw std::invalid_argument(
        fmt::format("ImuSynthesizer: the suit is for model '{}', got '{}'", suit.model_name, model.name()));
  }
  if (!(options.gravity_mps2 > 0.0) || !std::isfinite(options.gravity_mps2)) {
    throw std::invalid_argument(fmt::format("ImuSynthesizer: gravity must be positive, got {}", options.gravity_mps2));
  }
  if (!(rate_hz_ >= kSuitRateMinHz && rate_hz_ <= kSuitRateMaxHz)) {
    throw std::invalid_argument(fmt::format("ImuSynthesizer: rate_hz {} outside [1, 2000]", rate_hz_));
  }
  if (rate_hz_ == std::floor(rate_hz_)) rate_int_ = static_cast<std::int64_t>(rate_hz_);
  g_G_ = Eigen::Vector3d(0.0, 0.0, -options.gravity_mps2);
  sensors_.reserve(suit.sensors.size());
  errors_.reserve(suit.sensors.size());
  for (const SuitSensor& s : suit.sensors) {
    if (!s.site.valid() || s.site.value >= model.sensor_site_count() || !s.segment.valid() ||
        s.segment.value >= model.segment_count() || model.segment(s.segment).name != s.segment_name) {
      throw std::invalid_argument(
          fmt::format("ImuSynthesizer: sensor '{}' does not belong to model '{}'", s.name, model.name()));
    }
    sensors_.push_back(Mount{s.segment.slot(), s.r_B, s.q_BS.normalized(), s.magnet_S_uT});
    errors_.emplace_back(s.errors, seed, static_cast<std::uint64_t>(s.site.value), rate_hz_);
  }
}

Timestamp ImuSynthesizer::tick_time(std::int64_t k) const {
  if (rate_int_ > 0 && std::llabs(k) < std::numeric_limits<std::int64_t>::max() / 2'000'000'000) {
    // Round half away from zero of k 1e9 / rate, in integers.
    const std::int64_t num = k * 1'000'000'000;
    const std::int64_t q = num / rate_int_;
    const std::int64_t r = num % rate_int_;
    const std::int64_t adj = (2 * std::llabs(r) >= rate_int_) ? (num >= 0 ? 1 : -1) : 0;
    return Timestamp::from_ns(q + adj);
  }
  return Timestamp::from_ns(
      static_cast<std::int64_t>(std::llround(static_cast<long double>(k) * 1e9L / static_cast<long double>(rate_hz_))));
}

void ImuSynthesizer::synthesize(Timestamp t_true, const std::vector<SegmentState>& states,
                                std::vector<SensorSample>& out) {
  if (static_cast<int>(states.size()) != segment_count_) {
    throw std::invalid_argument(fmt::format("ImuSynthesizer::synthesize: {} segment states for a model with {}",
                                            states.size(), segment_count_));
  }
  if (out.size() != sensors_.size()) out.resize(sensors_.size());
  for (std::size_t i = 0; i < sensors_.size(); ++i) {
    const Mount& m = sensors_[i];
    const SegmentState& b = states[m.segment];
    ImuErrorModel& em = errors_[i];
    SensorSample& o = out[i];
    const SoftTissueSample tissue = em.soft_tissue(t_true);

    const Eigen::Matrix3d R_GB = b.q_GB.toRotationMatrix();
    const Eigen::Vector3d r = m.r_B + tissue.p_delta_B;
    const Eigen::Vector3d wxr = b.w_B.cross(r);
    o.p_G = b.p_G + R_GB * r;
    o.v_G = b.v_G + R_GB * (wxr + tissue.v_delta_B);
    o.a_G = b.a_G + R_GB * (b.dw_B.cross(r) + b.w_B.cross(wxr) + 2.0 * b.w_B.cross(tissue.v_delta_B) +
                            tissue.a_delta_B);
    const Eigen::Quaterniond q_BS = m.q_BS * tissue.q_delta;
    o.q_GS = (b.q_GB * q_BS).normalized();
    const Eigen::Matrix3d R_SG = o.q_GS.toRotationMatrix().transpose();
    o.w_S = tissue.q_delta.conjugate() * (m.q_BS.conjugate() * b.w_B) + tissue.w_delta_S;
    o.f_S = R_SG * (o.a_G - g_G_);
    o.B_G = environment_.field_G(o.p_G);
    o.mag_disturbed = environment_.disturbed(o.B_G);
    o.m_S = R_SG * o.B_G + m.magnet_S;
    o.t_true = t_true;

    const ImuErrorModel::Output y = em.apply(t_true, o.w_S, o.f_S, o.m_S);
    o.measured.t = y.t_reported;
    o.measured.w_S = y.w_S;
    o.measured.f_S = y.f_S;
    o.measured.has_mag = options_.has_mag;
    o.measured.m_S = options_.has_mag ? y.m_S : Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
    o.dropped = y.dropped;
    o.flags = y.flags;
    o.b_w_S = y.b_w_S;
    o.b_f_S = y.b_f_S;
    o.b_m_S = y.b_m_S;
  }
}

}  // namespace kt::sim
