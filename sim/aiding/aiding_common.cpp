#include "sim/aiding/aiding_common.h"

#include <GeographicLib/LocalCartesian.hpp>
#include <fmt/format.h>

#include <cmath>
#include <numbers>
#include <stdexcept>

#include "engine/math/frames.h"

namespace kt::sim::aiding {

std::uint64_t aiding_seed(std::uint64_t seed, AidingModule module, std::uint64_t instance, std::uint64_t stream) {
  // The module and the stream go through stream_seed's stream slot with an offset of 1000, so that no aiding stream
  // can coincide with an IMU stream of the same (seed, index).
  const std::uint64_t m = stream_seed(seed, static_cast<std::uint64_t>(module),
                                      static_cast<ErrorStream>(1000u + static_cast<std::uint32_t>(module)));
  return stream_seed(m, instance, static_cast<ErrorStream>(1000u + static_cast<std::uint32_t>(stream)));
}

double isa_pressure(double h_m, double p0_pa, double t0_k, double lapse_k_per_m, double g_mps2) {
  constexpr double kM = 0.0289644;  // kg/mol, molar mass of dry air
  constexpr double kR = 8.3144598;  // J/(mol K), universal gas constant
  return p0_pa * std::pow(1.0 - lapse_k_per_m * h_m / t0_k, g_mps2 * kM / (kR * lapse_k_per_m));
}

double isa_height(double p_pa, double p0_pa, double t0_k, double lapse_k_per_m, double g_mps2) {
  constexpr double kM = 0.0289644;
  constexpr double kR = 8.3144598;
  return t0_k / lapse_k_per_m * (1.0 - std::pow(p_pa / p0_pa, kR * lapse_k_per_m / (g_mps2 * kM)));
}

Eigen::Vector3d lla_from_G(const GeodeticOrigin& origin, const Eigen::Vector3d& p_G) {
  const GeographicLib::LocalCartesian lc(origin.latitude_deg, origin.longitude_deg, origin.height_m);
  const Eigen::Vector3d p_enu = math::vector_from_nwu(p_G, math::GlobalFrame::kEnu);
  double lat = 0.0, lon = 0.0, h = 0.0;
  lc.Reverse(p_enu.x(), p_enu.y(), p_enu.z(), lat, lon, h);
  constexpr double kDeg = std::numbers::pi / 180.0;
  return {lat * kDeg, lon * kDeg, h};
}

Eigen::Vector3d G_from_lla(const GeodeticOrigin& origin, const Eigen::Vector3d& lla) {
  const GeographicLib::LocalCartesian lc(origin.latitude_deg, origin.longitude_deg, origin.height_m);
  constexpr double kRad = 180.0 / std::numbers::pi;
  double e = 0.0, n = 0.0, u = 0.0;
  lc.Forward(lla.x() * kRad, lla.y() * kRad, lla.z(), e, n, u);
  return math::vector_to_nwu(Eigen::Vector3d(e, n, u), math::GlobalFrame::kEnu);
}

std::vector<SimSeries> generate_aiding(const KinematicSource& source, const AidingConfig& config,
                                       const AidingScene& scene, std::uint64_t seed) {
  std::vector<SimSeries> out;
  const auto append = [&](std::vector<SimSeries>&& v) {
    for (SimSeries& s : v) out.push_back(std::move(s));
  };
  if (config.gnss.enabled) out.push_back(generate_gnss(source, config, scene, seed));
  if (config.uwb.enabled) append(generate_uwb(source, config, scene, seed));
  if (config.lpm.enabled) append(generate_lpm(source, config, scene, seed));
  if (config.baro.enabled) out.push_back(generate_baro(source, config, scene, seed));
  if (config.insoles.enabled) append(generate_insoles(source, config, scene, seed));
  if (config.markers.enabled) append(generate_markers(source, config, scene, seed));
  return out;
}

namespace detail {

std::vector<double> epochs(double rate_hz, double t_end_s, double offset_s, const std::string& what) {
  if (!(rate_hz > 0.0) || !std::isfinite(rate_hz)) {
    throw std::invalid_argument(fmt::format("{}: rate {} Hz is not positive", what, rate_hz));
  }
  std::vector<double> t;
  for (long k = 0;; ++k) {
    const double tk = offset_s + static_cast<double>(k) / rate_hz;
    if (tk > t_end_s + 1e-12) break;
    t.push_back(std::min(tk, t_end_s));
  }
  if (t.empty()) {
    throw std::invalid_argument(fmt::format("{}: the source ({} s) is shorter than one epoch", what, t_end_s));
  }
  return t;
}

NoiseStream stream(std::uint64_t seed, AidingModule module, std::uint64_t instance, std::uint64_t s) {
  return NoiseStream(aiding_seed(seed, module, instance, s));
}

double exponential(NoiseStream& rng, double mean) { return -mean * std::log(rng.uniform_open0()); }

std::vector<std::pair<double, double>> random_windows(NoiseStream& rng, double rate_per_min, double mean_duration_s,
                                                      double t_end_s) {
  std::vector<std::pair<double, double>> w;
  if (!(rate_per_min > 0.0)) return w;
  const double mean_gap = 60.0 / rate_per_min;
  double t = exponential(rng, mean_gap);
  while (t < t_end_s) {
    const double d = exponential(rng, mean_duration_s);
    w.emplace_back(t, t + d);
    t += d + exponential(rng, mean_gap);
  }
  return w;
}

io::StreamInfo stream_info(std::string name, std::string type, std::string site, double rate_hz,
                           std::vector<std::string> channel_names, std::vector<std::string> channel_units) {
  io::StreamInfo s;
  s.name = std::move(name);
  s.type = std::move(type);
  s.site = std::move(site);
  s.rate_hz = rate_hz;
  s.channels = channel_names.size();
  s.channel_names = std::move(channel_names);
  s.channel_units = std::move(channel_units);
  return s;
}

void push(std::vector<double>& values, std::initializer_list<double> v) { values.insert(values.end(), v); }
void push(std::vector<double>& values, const Eigen::Vector3d& v) { values.insert(values.end(), {v.x(), v.y(), v.z()}); }

nlohmann::json to_json(const Eigen::Vector3d& v) { return nlohmann::json::array({v.x(), v.y(), v.z()}); }
nlohmann::json to_json(const GeodeticOrigin& o) {
  return {{"name", o.name}, {"latitude_deg", o.latitude_deg}, {"longitude_deg", o.longitude_deg},
          {"height_m", o.height_m}};
}

}  // namespace detail
}  // namespace kt::sim::aiding
