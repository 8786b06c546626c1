// LPM / RF local positioning (docs/aiding_synthesis.md, "LPM"): position fixes of tags on the body,
//   p_meas_G = p_tag_G + (n_x, n_y, n_z),  n_x, n_y ~ N(0, sigma_h^2), n_z ~ N(0, sigma_v^2),
// at rate_hz per tag; with time_multiplexed, tag j's epochs are offset by j / (rate_hz * tags), as the tags of one
// radio channel take turns. A fix is lost with dropout_probability.
#include <fmt/format.h>

#include "sim/aiding/aiding_common.h"

namespace kt::sim::aiding {
namespace {
enum LpmStream : std::uint64_t { kNoise = 0, kDropout = 1 };
}  // namespace

std::vector<SimSeries> generate_lpm(const KinematicSource& source, const AidingConfig& config,
                                    const AidingScene& /*scene*/, std::uint64_t seed) {
  const LpmConfig& c = config.lpm;
  const model::SkeletonModel& model = source.model();
  std::vector<ResolvedMount> tags;
  if (c.tags.empty()) {
    tags.push_back(resolve_mount(model, config, "lpm.tags[0]", {"tag", "Head", "HeadTop", Eigen::Vector3d(0, 0.02, 0)}));
  } else {
    for (std::size_t j = 0; j < c.tags.size(); ++j) {
      tags.push_back(resolve_mount(model, config, fmt::format("lpm.tags[{}]", j), c.tags[j]));
    }
  }
  std::vector<SimSeries> out;
  std::vector<SegmentState> states;
  for (std::size_t j = 0; j < tags.size(); ++j) {
    const double offset = c.time_multiplexed ? static_cast<double>(j) / (c.rate_hz * static_cast<double>(tags.size())) : 0.0;
    const std::vector<double> t = detail::epochs(c.rate_hz, source.t_end_s(), offset, "lpm");
    NoiseStream noise = detail::stream(seed, AidingModule::kLpm, j, kNoise);
    NoiseStream dropout = detail::stream(seed, AidingModule::kLpm, j, kDropout);
    SimSeries s;
    const std::string name = "lpm_" + tags[j].name;
    s.info = detail::stream_info(name, "position", model.segment(tags[j].segment).name, c.rate_hz,
                                 {"p_G_x", "p_G_y", "p_G_z"}, {"m", "m", "m"});
    s.info.device = {{"model", "simulated LPM / RF local positioning"},
                     {"tag", tags[j].name},
                     {"tag_segment", model.segment(tags[j].segment).name},
                     {"tag_r_B", detail::to_json(tags[j].r_B)},
                     {"latency_s", c.latency_s},
                     {"time", "t is the time of validity; arrival = t + latency_s"},
                     {"epoch_offset_s", offset}};
    s.truth_info = detail::stream_info(name + "_truth", "position_truth", s.info.site, c.rate_hz,
                                       {"p_G_x", "p_G_y", "p_G_z", "v_G_x", "v_G_y", "v_G_z"},
                                       {"m", "m", "m", "m/s", "m/s", "m/s"});
    s.truth_info.device = s.info.device;
    for (const double tk : t) {
      source.evaluate(tk, states);
      const PointState p = point_state(states[tags[j].segment.slot()], tags[j].r_B);
      const Eigen::Vector3d n(c.sigma_h_m * noise.normal(), c.sigma_h_m * noise.normal(), c.sigma_v_m * noise.normal());
      const bool lost = dropout.uniform() < c.dropout_probability;
      const Timestamp ts = Timestamp::from_seconds(tk);
      s.truth_t.push_back(ts);
      detail::push(s.truth_values, p.p_G);
      detail::push(s.truth_values, p.v_G);
      s.truth_flags.push_back(lost ? kFlagOutage : 0u);
      if (lost) continue;
      s.t.push_back(ts);
      detail::push(s.values, p.p_G + n);
      s.flags.push_back(0);
    }
    out.push_back(std::move(s));
  }
  return out;
}

}  // namespace kt::sim::aiding
