// Pressure insoles (docs/aiding_synthesis.md, "Insoles"): the vertical ground reaction force of the whole body,
//   F = max(0, m (a_com - g_G) . z_up),   a_com = sum_i m_i a_G(com_i) / m   (point_state at each segment's com_B:
//   exact, no differentiation),
// shared between the feet by their smooth contact weights (contact_truth.h), F_f = F w_f / (w_R + w_L), zero for
// both feet when neither has weight (flight). The centre of pressure of a loaded foot is the weighted mean of its
// contact landmarks, cop_G = sum_l w_l p_l / sum_l w_l, reported in the foot segment frame B:
// cop_B = R_GB^T (cop_G - p_G(foot)). Measured: F_f + N(0, force_noise^2), cop_B + N(0, cop_noise^2) per axis; a
// measured force below force_threshold_n is reported as 0 with CoP 0 and kFlagNoContact.
#include <fmt/format.h>

#include <array>

#include "sim/aiding/aiding_common.h"
#include "sim/aiding/contact_truth.h"

namespace kt::sim::aiding {
namespace {
enum InsoleStream : std::uint64_t { kForce = 0, kCop = 1 };
}  // namespace

std::vector<SimSeries> generate_insoles(const KinematicSource& source, const AidingConfig& config,
                                        const AidingScene& scene, std::uint64_t seed) {
  const InsoleConfig& c = config.insoles;
  const model::SkeletonModel& model = source.model();
  const ContactTruth contact(model, config.contact);
  const std::array<std::string, 2> sides = {"right", "left"};
  std::array<FootContact, 2> feet = {
      contact.foot(resolve_segment(model, config, "insoles.right_foot", c.right_foot)),
      contact.foot(resolve_segment(model, config, "insoles.left_foot", c.left_foot))};
  const std::vector<double> t = detail::epochs(c.rate_hz, source.t_end_s(), 0.0, "insoles");
  const double mass = model.total_mass();
  const double g = scene.g_G.norm();
  const Eigen::Vector3d up = g > 0.0 ? Eigen::Vector3d(-scene.g_G / g) : Eigen::Vector3d::UnitZ();

  std::vector<SimSeries> out(2);
  std::vector<std::array<NoiseStream, 2>> rng;
  for (std::size_t f = 0; f < 2; ++f) {
    rng.push_back({detail::stream(seed, AidingModule::kInsoles, f, kForce),
                   detail::stream(seed, AidingModule::kInsoles, f, kCop)});
    SimSeries& s = out[f];
    const std::string foot = model.segment(feet[f].segment).name;
    std::vector<std::string> members;
    for (const std::size_t i : feet[f].members) members.push_back(model.landmark(contact.landmarks()[i]).name);
    s.info = detail::stream_info("insole_" + sides[f], "insole", foot, c.rate_hz, {"force", "cop_x", "cop_y", "cop_z"},
                                 {"N", "m", "m", "m"});
    s.info.device = {{"model", "simulated pressure insole"},
                     {"foot", foot},
                     {"cop_frame", "segment frame B of " + foot + " (origin at the ankle joint centre)"},
                     {"contact_landmarks", members}};
    s.truth_info = detail::stream_info("insole_" + sides[f] + "_truth", "insole_truth", foot, c.rate_hz,
                                       {"force", "cop_x", "cop_y", "cop_z", "weight"}, {"N", "m", "m", "m", "1"});
    s.truth_info.device = s.info.device;
  }

  std::vector<SegmentState> states;
  std::vector<LandmarkContact> contacts;
  const std::vector<model::Segment>& segs = model.segments();
  for (const double tk : t) {
    source.evaluate(tk, states);
    contact.evaluate(states, contacts);
    Eigen::Vector3d a_com = Eigen::Vector3d::Zero();
    double m_sum = 0.0;
    for (std::size_t i = 0; i < segs.size(); ++i) {
      a_com += segs[i].mass_fraction * point_state(states[i], segs[i].com_B).a_G;
      m_sum += segs[i].mass_fraction;
    }
    a_com /= m_sum;
    const double force = std::max(0.0, mass * (a_com - scene.g_G).dot(up));
    for (FootContact& foot : feet) ContactTruth::weigh(foot, contacts);
    const double w_total = feet[0].weight + feet[1].weight;
    const Timestamp ts = Timestamp::from_seconds(tk);
    for (std::size_t f = 0; f < 2; ++f) {
      SimSeries& s = out[f];
      const FootContact& foot = feet[f];
      const double f_true = w_total > 0.0 ? force * foot.weight / w_total : 0.0;
      Eigen::Vector3d cop_B = Eigen::Vector3d::Zero();
      if (foot.weight > 0.0) {
        Eigen::Vector3d cop_G = Eigen::Vector3d::Zero();
        for (const std::size_t i : foot.members) cop_G += contacts[i].weight * contacts[i].p_G;
        cop_G /= foot.weight;
        const SegmentState& fs = states[foot.segment.slot()];
        cop_B = fs.q_GB.conjugate() * (cop_G - fs.p_G);
      }
      // Both streams draw once per epoch, loaded or not.
      const double f_meas = f_true + c.force_noise_n * rng[f][0].normal();
      const Eigen::Vector3d dcop(c.cop_noise_m * rng[f][1].normal(), c.cop_noise_m * rng[f][1].normal(),
                                 c.cop_noise_m * rng[f][1].normal());
      s.truth_t.push_back(ts);
      detail::push(s.truth_values, {f_true, cop_B.x(), cop_B.y(), cop_B.z(), foot.weight});
      s.truth_flags.push_back(f_true > 0.0 ? 0u : kFlagNoContact);
      s.t.push_back(ts);
      if (f_true > 0.0 && f_meas >= c.force_threshold_n) {
        detail::push(s.values, {f_meas, cop_B.x() + dcop.x(), cop_B.y() + dcop.y(), cop_B.z() + dcop.z()});
        s.flags.push_back(0);
      } else {
        detail::push(s.values, {0.0, 0.0, 0.0, 0.0});
        s.flags.push_back(kFlagNoContact);
      }
    }
  }
  return out;
}

}  // namespace kt::sim::aiding
