// UWB ranging between readers (anchors) and tags on the body (docs/aiding_synthesis.md, "UWB").
//   range_i = |p_R_i - p_tag| + n_i + b_i,  n_i ~ N(0, sigma^2),
//   b_i ~ Exp(nlos_bias_mean) with probability p_i, else 0;  p_i = nlos_probability_occluded when the body blocks
//   the line of sight (half-space test: (p_R_i - p_tag) . n_out_G < 0, n_out the tag's outward normal: its lever arm
//   in B with the long-axis (Y) component removed), else nlos_probability.
//   tdoa_i = (|p_R_i - p_tag| + b_i) - (|p_R_ref - p_tag| + b_ref) + n_i   (i != ref).
#include <fmt/format.h>

#include <array>
#include <cmath>

#include "sim/aiding/aiding_common.h"

namespace kt::sim::aiding {
namespace {

enum UwbStream : std::uint64_t { kNoise = 0, kNlos = 1, kBias = 2, kDropout = 3 };

struct Link {  // one (tag, reader) pair at one epoch
  double range = 0.0;  // geometric
  double bias = 0.0;
  double noise = 0.0;
  bool dropped = false;
  std::uint32_t flags = 0;
};

}  // namespace

std::vector<UwbReader> uwb_readers(const UwbConfig& u) {
  if (!u.readers.empty()) return u.readers;
  std::vector<UwbReader> out;
  const auto coordinate = [](int i, int n, double extent) {
    return n == 1 ? 0.0 : (static_cast<double>(i) / (n - 1) - 0.5) * extent;
  };
  for (int ix = 0; ix < u.grid_nx; ++ix) {
    for (int iy = 0; iy < u.grid_ny; ++iy) {
      UwbReader r;
      r.name = fmt::format("R{}", static_cast<int>(out.size()) + 1);
      r.p_G = u.area_centre_G + Eigen::Vector3d(coordinate(ix, u.grid_nx, u.area_x_m),
                                                coordinate(iy, u.grid_ny, u.area_y_m), 0.0);
      out.push_back(r);
    }
  }
  return out;
}

std::vector<SimSeries> generate_uwb(const KinematicSource& source, const AidingConfig& config,
                                    const AidingScene& /*scene*/, std::uint64_t seed) {
  const UwbConfig& c = config.uwb;
  const model::SkeletonModel& model = source.model();
  const std::vector<UwbReader> readers = uwb_readers(c);
  const bool tdoa = c.mode == "tdoa";
  std::size_t ref = 0;
  if (!c.reference_reader.empty()) {
    ref = readers.size();
    for (std::size_t i = 0; i < readers.size(); ++i) {
      if (readers[i].name == c.reference_reader) ref = i;
    }
    if (ref == readers.size()) {
      const model::SourceLocation w = config.where("uwb.reference_reader");
      throw config::ConfigError(w.file, w.line, w.column, w.key,
                                fmt::format("no reader '{}'", c.reference_reader));
    }
  }
  if (tdoa && readers.size() < 2) throw std::invalid_argument("uwb: tdoa needs at least 2 readers");

  std::vector<ResolvedMount> tags;
  if (c.tags.empty()) {
    tags.push_back(resolve_mount(model, config, "uwb.tags[0]", {"tag", "T8", "T8", Eigen::Vector3d(-0.02, 0, 0)}));
  } else {
    for (std::size_t j = 0; j < c.tags.size(); ++j) {
      tags.push_back(resolve_mount(model, config, fmt::format("uwb.tags[{}]", j), c.tags[j]));
    }
  }
  const std::vector<double> t = detail::epochs(c.rate_hz, source.t_end_s(), 0.0, "uwb");

  // Per (tag, reader): the output series and the random streams.
  const std::size_t nr = readers.size();
  std::vector<SimSeries> out;
  std::vector<std::array<NoiseStream, 4>> rng;
  for (std::size_t j = 0; j < tags.size(); ++j) {
    for (std::size_t i = 0; i < nr; ++i) {
      const std::uint64_t instance = j * 1024 + i;
      rng.push_back({detail::stream(seed, AidingModule::kUwb, instance, kNoise),
                     detail::stream(seed, AidingModule::kUwb, instance, kNlos),
                     detail::stream(seed, AidingModule::kUwb, instance, kBias),
                     detail::stream(seed, AidingModule::kUwb, instance, kDropout)});
      if (tdoa && i == ref) continue;
      SimSeries s;
      const std::string name = fmt::format("uwb_{}_{}", tags[j].name, readers[i].name);
      const std::string channel = tdoa ? "range_difference" : "range";
      s.info = detail::stream_info(name, tdoa ? "uwb_tdoa" : "uwb_range", readers[i].name, c.rate_hz, {channel}, {"m"});
      s.info.device = {{"model", "simulated UWB (DW1000-like)"},
                       {"mode", c.mode},
                       {"reader", readers[i].name},
                       {"reader_p_G", detail::to_json(readers[i].p_G)},
                       {"tag", tags[j].name},
                       {"tag_segment", model.segment(tags[j].segment).name},
                       {"tag_r_B", detail::to_json(tags[j].r_B)}};
      if (tdoa) {
        s.info.device["reference_reader"] = readers[ref].name;
        s.info.device["reference_p_G"] = detail::to_json(readers[ref].p_G);
      }
      s.truth_info = detail::stream_info(name + "_truth", s.info.type + "_truth", readers[i].name, c.rate_hz,
                                         {channel, "p_tag_G_x", "p_tag_G_y", "p_tag_G_z", "nlos_bias"},
                                         {"m", "m", "m", "m", "m"});
      s.truth_info.device = s.info.device;
      out.push_back(std::move(s));
    }
  }

  std::vector<SegmentState> states;
  std::vector<Link> links(nr);
  for (const double tk : t) {
    source.evaluate(tk, states);
    const Timestamp ts = Timestamp::from_seconds(tk);
    std::size_t series = 0;
    for (std::size_t j = 0; j < tags.size(); ++j) {
      const SegmentState& seg = states[tags[j].segment.slot()];
      const Eigen::Vector3d p_tag = point_state(seg, tags[j].r_B).p_G;
      Eigen::Vector3d n_B = tags[j].r_B;
      n_B.y() = 0.0;
      const bool has_normal = c.body_occlusion && n_B.norm() > 1e-6;
      const Eigen::Vector3d n_G = has_normal ? Eigen::Vector3d(seg.q_GB * n_B.normalized()) : Eigen::Vector3d::Zero();
      for (std::size_t i = 0; i < nr; ++i) {
        auto& r = rng[j * nr + i];
        Link& l = links[i];
        const Eigen::Vector3d d = readers[i].p_G - p_tag;
        l.range = d.norm();
        l.flags = 0;
        const bool occluded = has_normal && d.dot(n_G) < 0.0;
        if (occluded) l.flags |= kFlagOccluded;
        // Every stream draws once per epoch whatever the outcome: realisations do not depend on the geometry.
        const double u_nlos = r[kNlos].uniform();
        const double b = detail::exponential(r[kBias], c.nlos_bias_mean_m);
        l.noise = c.sigma_m * r[kNoise].normal();
        l.dropped = r[kDropout].uniform() < c.dropout_probability;
        const bool nlos = u_nlos < (occluded ? c.nlos_probability_occluded : c.nlos_probability);
        l.bias = nlos ? b : 0.0;
        if (nlos) l.flags |= kFlagNlos;
      }
      for (std::size_t i = 0; i < nr; ++i) {
        if (tdoa && i == ref) continue;
        SimSeries& s = out[series++];
        const Link& l = links[i];
        double truth = l.range, bias = l.bias, meas = l.range + l.bias + l.noise;
        std::uint32_t flags = l.flags;
        bool dropped = l.dropped;
        if (tdoa) {
          const Link& lr = links[ref];
          truth = l.range - lr.range;
          bias = l.bias - lr.bias;
          meas = truth + bias + l.noise;
          flags |= lr.flags;
          dropped = dropped || lr.dropped;
        }
        s.truth_t.push_back(ts);
        detail::push(s.truth_values, {truth, p_tag.x(), p_tag.y(), p_tag.z(), bias});
        s.truth_flags.push_back(flags | (dropped ? kFlagOutage : 0u));
        if (dropped) continue;
        s.t.push_back(ts);
        s.values.push_back(meas);
        s.flags.push_back(flags);
      }
    }
  }
  return out;
}

}  // namespace kt::sim::aiding
