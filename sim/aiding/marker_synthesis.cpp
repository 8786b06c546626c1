// Optical markers on landmarks (docs/aiding_synthesis.md, "Markers"): p_meas_G = p_landmark_G + N(0, noise^2 I).
// Occlusion: a two-state Markov chain per marker and frame, dt = 1 / rate_hz,
//   P(occluded -> visible) = b = min(1, dt / occlusion_mean_duration_s)   (mean gap = dt / b frames ... = the mean),
//   P(visible -> occluded) = a = b f / (1 - f),  f = occlusion_fraction   (stationary occluded fraction a/(a+b) = f),
// started in its stationary distribution. Occluded frames are omitted from the measured series (a C3D has gaps) and
// kept in the truth with kFlagOccluded.
#include <fmt/format.h>

#include <algorithm>

#include "sim/aiding/aiding_common.h"

namespace kt::sim::aiding {
namespace {
enum MarkerStream : std::uint64_t { kNoise = 0, kOcclusion = 1 };
}  // namespace

std::vector<SimSeries> generate_markers(const KinematicSource& source, const AidingConfig& config,
                                        const AidingScene& /*scene*/, std::uint64_t seed) {
  const MarkerConfig& c = config.markers;
  const model::SkeletonModel& model = source.model();
  const bool defaults = c.landmarks.empty();
  const std::vector<std::string> names = defaults ? default_marker_landmarks(model) : c.landmarks;
  std::vector<model::LandmarkIndex> landmarks;
  for (std::size_t i = 0; i < names.size(); ++i) {
    landmarks.push_back(resolve_landmark(model, config, fmt::format("markers.landmarks[{}]", i), names[i]));
  }
  const std::vector<double> t = detail::epochs(c.rate_hz, source.t_end_s(), 0.0, "markers");
  const double dt = 1.0 / c.rate_hz;
  const double b = std::min(1.0, dt / c.occlusion_mean_duration_s);
  const double a = std::min(1.0, b * c.occlusion_fraction / (1.0 - c.occlusion_fraction));

  std::vector<SimSeries> out(landmarks.size());
  std::vector<NoiseStream> noise, occlusion;
  std::vector<bool> occluded(landmarks.size());
  for (std::size_t m = 0; m < landmarks.size(); ++m) {
    // Instance: the landmark's model index, so that adding a marker leaves the others unchanged.
    const std::uint64_t instance = static_cast<std::uint64_t>(landmarks[m].value);
    noise.push_back(detail::stream(seed, AidingModule::kMarkers, instance, kNoise));
    occlusion.push_back(detail::stream(seed, AidingModule::kMarkers, instance, kOcclusion));
    occluded[m] = occlusion[m].uniform() < c.occlusion_fraction;
    const model::Landmark& l = model.landmark(landmarks[m]);
    SimSeries& s = out[m];
    s.info = detail::stream_info("marker_" + l.name, "marker", l.name, c.rate_hz, {"p_G_x", "p_G_y", "p_G_z"},
                                 {"m", "m", "m"});
    s.info.device = {{"model", "simulated optical marker"},
                     {"landmark", l.name},
                     {"segment", model.segment(l.segment).name},
                     {"p_B", detail::to_json(l.p_B)}};
    s.truth_info = detail::stream_info("marker_" + l.name + "_truth", "marker_truth", l.name, c.rate_hz,
                                       {"p_G_x", "p_G_y", "p_G_z"}, {"m", "m", "m"});
    s.truth_info.device = s.info.device;
  }
  std::vector<SegmentState> states;
  for (std::size_t k = 0; k < t.size(); ++k) {
    source.evaluate(t[k], states);
    const Timestamp ts = Timestamp::from_seconds(t[k]);
    for (std::size_t m = 0; m < landmarks.size(); ++m) {
      if (k > 0) {
        const double u = occlusion[m].uniform();
        occluded[m] = occluded[m] ? !(u < b) : (u < a);
      }
      const model::Landmark& l = model.landmark(landmarks[m]);
      const Eigen::Vector3d p = point_state(states[l.segment.slot()], l.p_B).p_G;
      const Eigen::Vector3d n(c.noise_m * noise[m].normal(), c.noise_m * noise[m].normal(), c.noise_m * noise[m].normal());
      SimSeries& s = out[m];
      s.truth_t.push_back(ts);
      detail::push(s.truth_values, p);
      s.truth_flags.push_back(occluded[m] ? kFlagOccluded : 0u);
      if (occluded[m]) continue;
      s.t.push_back(ts);
      detail::push(s.values, p + n);
      s.flags.push_back(0);
    }
  }
  return out;
}

}  // namespace kt::sim::aiding
