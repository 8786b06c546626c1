// GNSS fixes of an antenna on the body (docs/aiding_synthesis.md, "GNSS").
//   p_meas_NEU = p_ant_NEU + w + e + j,  w ~ N(0, diag(sigma_h, sigma_h, sigma_v)^2) white,
//   e_{k+1} = phi e_k + sigma_m sqrt(1 - phi^2) u_k, phi = exp(-dt / tau), e_0 ~ N(0, sigma_m^2) (stationary),
//   j = the offset of an active multipath jump (drawn once per jump), 0 otherwise;
//   v_meas_NEU = v_ant_NEU + N(0, velocity_sigma^2). LLA from LocalCartesian (ENU) around the scene origin.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "sim/aiding/aiding_common.h"

namespace kt::sim::aiding {
namespace {

enum GnssStream : std::uint64_t { kWhite = 0, kMarkov = 1, kOutage = 2, kMultipath = 3, kVelocity = 4 };

bool inside(const std::vector<std::pair<double, double>>& windows, double t, std::size_t* which = nullptr) {
  for (std::size_t i = 0; i < windows.size(); ++i) {
    if (t >= windows[i].first && t < windows[i].second) {
      if (which != nullptr) *which = i;
      return true;
    }
  }
  return false;
}

}  // namespace

SimSeries generate_gnss(const KinematicSource& source, const AidingConfig& config, const AidingScene& scene,
                        std::uint64_t seed) {
  const GnssConfig& c = config.gnss;
  const model::SkeletonModel& model = source.model();
  const ResolvedMount mount = resolve_mount(model, config, "gnss", {"gnss", c.segment, c.landmark, c.lever_arm_B});
  const std::vector<double> t = detail::epochs(c.rate_hz, source.t_end_s(), 0.0, "gnss");

  NoiseStream white = detail::stream(seed, AidingModule::kGnss, 0, kWhite);
  NoiseStream markov = detail::stream(seed, AidingModule::kGnss, 0, kMarkov);
  NoiseStream outage_rng = detail::stream(seed, AidingModule::kGnss, 0, kOutage);
  NoiseStream multipath_rng = detail::stream(seed, AidingModule::kGnss, 0, kMultipath);
  NoiseStream velocity_rng = detail::stream(seed, AidingModule::kGnss, 0, kVelocity);

  std::vector<std::pair<double, double>> outages;
  for (const OutageWindow& w : c.outages) outages.emplace_back(w.start_s, w.end_s);
  for (const auto& w : detail::random_windows(outage_rng, c.outage_rate_per_min, c.outage_mean_duration_s,
                                              source.t_end_s())) {
    outages.push_back(w);
  }
  const auto jumps = detail::random_windows(multipath_rng, c.multipath_rate_per_min, c.multipath_mean_duration_s,
                                            source.t_end_s());
  std::vector<Eigen::Vector3d> jump_NEU;
  for (std::size_t i = 0; i < jumps.size(); ++i) {
    const double n = multipath_rng.normal(), e = multipath_rng.normal(), u = multipath_rng.normal();
    jump_NEU.emplace_back(c.multipath_sigma_h_m * n, c.multipath_sigma_h_m * e, c.multipath_sigma_v_m * u);
  }

  SimSeries s;
  std::vector<std::string> names = {"latitude", "longitude", "height", "std_n", "std_e", "std_u"};
  std::vector<std::string> units = {"rad", "rad", "m", "m", "m", "m"};
  if (c.velocity) {
    names.insert(names.end(), {"vn", "ve", "vu"});
    units.insert(units.end(), {"m/s", "m/s", "m/s"});
  }
  s.info = detail::stream_info("gnss", "gnss", model.segment(mount.segment).name, c.rate_hz, names, units);
  s.info.device = {{"model", "simulated GNSS receiver"},
                   {"latency_s", c.latency_s},
                   {"time", "t is the time of validity; arrival = t + latency_s"},
                   {"antenna_segment", model.segment(mount.segment).name},
                   {"antenna_r_B", detail::to_json(mount.r_B)},
                   {"origin", detail::to_json(scene.origin)},
                   {"velocity_axes", "north, east, up"}};
  s.truth_info = detail::stream_info("gnss_truth", "gnss_truth", s.info.site, c.rate_hz,
                                     {"latitude", "longitude", "height", "p_G_x", "p_G_y", "p_G_z", "v_G_x", "v_G_y",
                                      "v_G_z"},
                                     {"rad", "rad", "m", "m", "m", "m", "m/s", "m/s", "m/s"});
  s.truth_info.device = s.info.device;

  const Eigen::Vector3d sigma_white(c.sigma_h_m, c.sigma_h_m, c.sigma_v_m);
  const Eigen::Vector3d sigma_markov(c.markov_sigma_h_m, c.markov_sigma_h_m, c.markov_sigma_v_m);
  const Eigen::Vector3d std_total =
      c.reported_std_scale * (sigma_white.cwiseProduct(sigma_white) + sigma_markov.cwiseProduct(sigma_markov)).cwiseSqrt();
  const Eigen::Vector3d sigma_jump(c.multipath_sigma_h_m, c.multipath_sigma_h_m, c.multipath_sigma_v_m);
  const auto neu_to_G = [](const Eigen::Vector3d& neu) { return Eigen::Vector3d(neu.x(), -neu.y(), neu.z()); };

  Eigen::Vector3d e_NEU(sigma_markov.x() * markov.normal(), sigma_markov.y() * markov.normal(),
                        sigma_markov.z() * markov.normal());
  std::vector<SegmentState> states;
  for (std::size_t k = 0; k < t.size(); ++k) {
    if (k > 0) {
      const double phi = std::exp(-(t[k] - t[k - 1]) / c.markov_tau_s);
      const double q = std::sqrt(std::max(0.0, 1.0 - phi * phi));
      for (int i = 0; i < 3; ++i) e_NEU[i] = phi * e_NEU[i] + sigma_markov[i] * q * markov.normal();
    }
    const Eigen::Vector3d w_NEU(sigma_white.x() * white.normal(), sigma_white.y() * white.normal(),
                                sigma_white.z() * white.normal());
    const Eigen::Vector3d dv_NEU(c.velocity_sigma_mps * velocity_rng.normal(),
                                 c.velocity_sigma_mps * velocity_rng.normal(),
                                 c.velocity_sigma_mps * velocity_rng.normal());
    source.evaluate(t[k], states);
    const PointState p = point_state(states[mount.segment.slot()], mount.r_B);
    const Timestamp ts = Timestamp::from_seconds(t[k]);

    std::uint32_t flags = 0;
    std::size_t jump = 0;
    Eigen::Vector3d j_NEU = Eigen::Vector3d::Zero();
    if (inside(jumps, t[k], &jump)) {
      flags |= kFlagMultipath;
      j_NEU = jump_NEU[jump];
    }
    const bool lost = inside(outages, t[k]);

    s.truth_t.push_back(ts);
    detail::push(s.truth_values, lla_from_G(scene.origin, p.p_G));
    detail::push(s.truth_values, p.p_G);
    detail::push(s.truth_values, p.v_G);
    s.truth_flags.push_back(flags | (lost ? kFlagOutage : 0u));
    if (lost) continue;

    const Eigen::Vector3d p_meas_G = p.p_G + neu_to_G(w_NEU + e_NEU + j_NEU);
    Eigen::Vector3d std_rep = std_total;
    if (c.multipath_reported && (flags & kFlagMultipath)) {
      std_rep = (std_total.cwiseProduct(std_total) + sigma_jump.cwiseProduct(sigma_jump)).cwiseSqrt();
    }
    s.t.push_back(ts);
    detail::push(s.values, lla_from_G(scene.origin, p_meas_G));
    detail::push(s.values, std_rep);
    if (c.velocity) {
      detail::push(s.values, Eigen::Vector3d(p.v_G.x(), -p.v_G.y(), p.v_G.z()) + dv_NEU);
    }
    s.flags.push_back(flags);
  }
  return s;
}

}  // namespace kt::sim::aiding
