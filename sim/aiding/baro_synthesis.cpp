// Barometric pressure at a point on the body (docs/aiding_synthesis.md, "Barometer"):
//   p_true = p0 (1 - L h / T0)^(g M / (R L)),  h = origin.height_m + p_G,z  (ICAO standard atmosphere),
//   p_meas = Q(p_true + b0 + d(t) + n),  b0 ~ N(0, offset_sigma^2) once per run,
//   d(t_k) = drift_rate t_k + r_k,  r_{k+1} = r_k + q sqrt(dt) u_k, r_0 = 0 (random walk),  n ~ N(0, noise^2),
//   Q rounds to a multiple of resolution_pa.
#include <cmath>

#include "sim/aiding/aiding_common.h"

namespace kt::sim::aiding {
namespace {
enum BaroStream : std::uint64_t { kNoise = 0, kOffset = 1, kDrift = 2 };
}  // namespace

SimSeries generate_baro(const KinematicSource& source, const AidingConfig& config, const AidingScene& scene,
                        std::uint64_t seed) {
  const BaroConfig& c = config.baro;
  const model::SkeletonModel& model = source.model();
  const ResolvedMount mount = resolve_mount(model, config, "baro", {"baro", c.segment, c.landmark, c.lever_arm_B});
  const std::vector<double> t = detail::epochs(c.rate_hz, source.t_end_s(), 0.0, "baro");
  const double g = scene.g_G.norm();
  NoiseStream noise = detail::stream(seed, AidingModule::kBaro, 0, kNoise);
  NoiseStream offset_rng = detail::stream(seed, AidingModule::kBaro, 0, kOffset);
  NoiseStream drift = detail::stream(seed, AidingModule::kBaro, 0, kDrift);
  const double offset = c.offset_sigma_pa * offset_rng.normal();

  SimSeries s;
  s.info = detail::stream_info("baro", "pressure", model.segment(mount.segment).name, c.rate_hz, {"pressure"}, {"Pa"});
  s.info.device = {{"model", "simulated barometer"},
                   {"segment", model.segment(mount.segment).name},
                   {"r_B", detail::to_json(mount.r_B)},
                   {"origin", detail::to_json(scene.origin)},
                   {"atmosphere", {{"p0_pa", c.sea_level_pressure_pa}, {"t0_k", c.sea_level_temperature_k},
                                   {"lapse_k_per_m", c.lapse_rate_k_per_m}, {"g_mps2", g}}}};
  s.truth_info = detail::stream_info("baro_truth", "pressure_truth", s.info.site, c.rate_hz,
                                     {"pressure", "height", "error_offset_drift"}, {"Pa", "m", "Pa"});
  s.truth_info.device = s.info.device;
  double walk = 0.0;
  std::vector<SegmentState> states;
  for (std::size_t k = 0; k < t.size(); ++k) {
    if (k > 0) walk += c.drift_random_walk_pa_per_sqrt_s * std::sqrt(t[k] - t[k - 1]) * drift.normal();
    source.evaluate(t[k], states);
    const double h = scene.origin.height_m + point_state(states[mount.segment.slot()], mount.r_B).p_G.z();
    const double p = isa_pressure(h, c.sea_level_pressure_pa, c.sea_level_temperature_k, c.lapse_rate_k_per_m, g);
    const double slow = offset + c.drift_rate_pa_per_s * t[k] + walk;
    double meas = p + slow + c.noise_pa * noise.normal();
    if (c.resolution_pa > 0.0) meas = c.resolution_pa * std::round(meas / c.resolution_pa);
    const Timestamp ts = Timestamp::from_seconds(t[k]);
    s.t.push_back(ts);
    s.values.push_back(meas);
    s.flags.push_back(0);
    s.truth_t.push_back(ts);
    detail::push(s.truth_values, {p, h, slow});
    s.truth_flags.push_back(0);
  }
  return s;
}

}  // namespace kt::sim::aiding
