#include "aiding/insoles.h"

#include <fmt/format.h>

#include <cmath>

namespace kt::aiding {

const config::Schema<InsoleParams>& insole_schema() {
  static const auto s =
      config::Schema<InsoleParams>("pressure-insole aiding module")
          .add("body_mass_kg", &InsoleParams::body_mass_kg, "kg", "normalises the force", {1.0, 500.0})
          .add("gravity_mps2", &InsoleParams::gravity_mps2, "m/s^2", "normalises the force", {9.7, 9.9})
          .add("stance_on", &InsoleParams::stance_on, "1", "normalised force that starts a stance", {0.0, 5.0})
          .add("stance_off", &InsoleParams::stance_off, "1", "normalised force that ends it", {0.0, 5.0})
          .add("min_stance_s", &InsoleParams::min_stance_s, "s", "shortest stance", {0.0, 10.0})
          .add("zupt_sigma_mps", &InsoleParams::zupt_sigma_mps, "m/s", "zero-velocity sigma per axis", {1e-5, 10.0})
          .add("zero_velocity", &InsoleParams::zero_velocity, "apply the zero-velocity update in stance")
          .add("zero_velocity_point", &InsoleParams::zero_velocity_point,
               "where the foot is at rest in stance: cop (measured centre of pressure) or mount", {"cop", "mount"})
          .add("contact_evidence", &InsoleParams::contact_evidence,
               "report stance and swing to the host's contact detector");
  return s;
}

eskf::Measurement<3> insole_zero_velocity_measurement(const PointState& point, double sigma_mps) {
  eskf::Measurement<3> m;
  m.residual = -point.v_G;
  add_host_jacobian<3>(m, Mat3::Identity(), point.J_v);
  m.noise = Mat3::Identity() * sigma_mps * sigma_mps;
  return m;
}

namespace {
constexpr double kAxisStep = 0.1;  // m, h: the spacing of the interpolation points

// Adds c * J to a list of merged terms (one per host block).
void accumulate(std::vector<HostJacobian::Term>& terms, const HostJacobian& J, double c) {
  for (int i = 0; i < J.size; ++i) {
    const HostJacobian::Term& t = J.terms[static_cast<std::size_t>(i)];
    bool merged = false;
    for (HostJacobian::Term& x : terms)
      if (x.block.err_offset == t.block.err_offset) {
        x.J += c * t.J;
        merged = true;
        break;
      }
    if (!merged) terms.push_back(HostJacobian::Term{t.block, Mat3(c * t.J)});
  }
}
}  // namespace

eskf::Measurement<3> insole_zero_velocity_at(const PointState& origin, const std::array<PointState, 3>& axes,
                                             double step_m, const Vec3& c_B, double sigma_mps) {
  eskf::Measurement<3> m;
  const Vec3 c = c_B / step_m;
  Vec3 v = origin.v_G;
  std::vector<HostJacobian::Term> terms;
  accumulate(terms, origin.J_v, 1.0 - c.sum());
  for (int k = 0; k < 3; ++k) {
    v += c[k] * (axes[static_cast<std::size_t>(k)].v_G - origin.v_G);
    accumulate(terms, axes[static_cast<std::size_t>(k)].J_v, c[k]);
  }
  m.residual = -v;
  for (const HostJacobian::Term& t : terms) m.add_jacobian(t.block, t.J);
  m.noise = Mat3::Identity() * sigma_mps * sigma_mps;
  return m;
}

bool StanceDetector::update(double t, double force, const InsoleParams& p) {
  if (!std::isfinite(force) || force < 0.0) return stance_;
  const double fn = force / (p.body_mass_kg * p.gravity_mps2);
  if (!stance_ && fn >= p.stance_on) {
    stance_ = true;
    start_ = t;
  } else if (stance_ && fn < p.stance_off && t - start_ >= p.min_stance_s) {
    stance_ = false;
    phases_.emplace_back(start_, t);
  }
  return stance_;
}

void InsoleModule::configure(const YAML::Node& node, const std::string& file, const std::string& prefix) {
  insole_schema().load(node, params_, file, prefix);
  if (params_.stance_off >= params_.stance_on)
    throw config::ConfigError(file, node.Mark().line + 1, node.Mark().column + 1, prefix + ".stance_off",
                              "must be below stance_on (hysteresis)");
}

void InsoleModule::bind(const StreamDescription& stream) {
  force_ = stream.channel("force");
  if (force_ < 0)
    throw std::invalid_argument(fmt::format("stream '{}' has no force channel (channels: {})", stream.name,
                                            config::join_names(stream.channel_names)));
  const std::size_t c = static_cast<std::size_t>(force_);
  if (c < stream.channel_units.size() && !stream.channel_units[c].empty() && stream.channel_units[c] != "N")
    throw std::invalid_argument(fmt::format("stream '{}': force unit '{}' is not N", stream.name,
                                            stream.channel_units[c]));
  const char* cops[3] = {"cop_x", "cop_y", "cop_z"};
  for (int i = 0; i < 3; ++i) cop_[i] = stream.channel(cops[i]);
  foot_ = default_mount(stream).segment;
}

MountSpec InsoleModule::default_mount(const StreamDescription& stream) const {
  MountSpec m;
  m.segment = stream.site;
  if (stream.device.is_object() && stream.device.contains("foot") && stream.device["foot"].is_string())
    m.segment = stream.device["foot"].get<std::string>();
  return m;
}

void InsoleModule::setup(Setup& s) {
  if (params_.zero_velocity) ch_ = s.add_channel("zero_velocity", 3);
  cop_ok_ = false;
  if (!params_.zero_velocity || params_.zero_velocity_point != "cop" || cop_[0] < 0 || cop_[1] < 0 || cop_[2] < 0)
    return;
  // The foot origin and three points h along its axes, carried by the host like any mount.
  std::string error;
  MountSpec spec;
  spec.segment = foot_;
  origin_ = s.host().resolve_mount(spec, error);
  bool ok = origin_.valid();
  for (int k = 0; k < 3 && ok; ++k) {
    spec.lever_arm_B = Vec3::Unit(k) * kAxisStep;
    axes_[k] = s.host().resolve_mount(spec, error);
    ok = axes_[k].valid();
  }
  cop_ok_ = ok;  // else every update uses the instance's mount (cop_fallbacks)
}

void InsoleModule::process(const Sample& sample, Context& ctx) {
  const double f = sample.values[static_cast<std::size_t>(force_)];
  if (!std::isfinite(f) || f < 0.0) {
    ++non_finite_;
    return;
  }
  ++samples_;
  const bool stance = det_.update(sample.t.seconds(), f, params_);
  Vec3 c_B(std::nan(""), 0.0, 0.0);
  if (cop_[0] >= 0 && cop_[1] >= 0 && cop_[2] >= 0)
    for (int k = 0; k < 3; ++k) c_B[k] = sample.values[static_cast<std::size_t>(cop_[k])];
  // A loaded foot's CoP lies on the sole, within a foot length of the ankle; anything else is not a CoP.
  const bool cop_plausible = c_B.allFinite() && c_B.norm() < 0.5;
  if (params_.contact_evidence) {
    ContactReport r;
    r.t = sample.t;
    r.in_stance = stance;
    r.unloaded = !stance && f / (params_.body_mass_kg * params_.gravity_mps2) < params_.stance_off;
    r.force_N = f;
    if (stance && cop_plausible) r.cop_B = c_B;
    ctx.host().report_contact(ctx.mount(), r);
    ++contact_reports_;
  }
  if (!stance) return;
  ++stance_samples_;
  if (!params_.zero_velocity) return;
  ++zupts_;
  if (params_.zero_velocity_point == "cop") {
    if (cop_ok_ && cop_plausible) {
      Host& h = ctx.host();
      const std::array<PointState, 3> axes = {h.point(axes_[0]), h.point(axes_[1]), h.point(axes_[2])};
      ctx.update(ch_, insole_zero_velocity_at(h.point(origin_), axes, kAxisStep, c_B, params_.zupt_sigma_mps));
      ++cop_zupts_;
      return;
    }
    ++cop_fallbacks_;
  }
  ctx.update(ch_, insole_zero_velocity_measurement(ctx.point(), params_.zupt_sigma_mps));
}

std::vector<Counter> InsoleModule::counters() const {
  return {{"samples", samples_},
          {"non_finite", non_finite_},
          {"stance_samples", stance_samples_},
          {"stance_phases", det_.phases().size()},
          {"zero_velocity_updates", zupts_},
          {"cop_updates", cop_zupts_},
          {"cop_fallbacks", cop_fallbacks_},
          {"contact_reports", contact_reports_}};
}

void InsoleModule::save(std::vector<double>& m) const {
  m.assign({det_.in_stance() ? 1.0 : 0.0, det_.stance_start_s(), static_cast<double>(samples_),
            static_cast<double>(non_finite_), static_cast<double>(stance_samples_), static_cast<double>(zupts_),
            static_cast<double>(det_.phases().size()), static_cast<double>(cop_zupts_),
            static_cast<double>(cop_fallbacks_), static_cast<double>(contact_reports_)});
}

void InsoleModule::restore(const std::vector<double>& m) {
  if (m.size() != 10) return;
  det_.set(m[0] != 0.0, m[1]);
  samples_ = static_cast<std::uint64_t>(m[2]);
  non_finite_ = static_cast<std::uint64_t>(m[3]);
  stance_samples_ = static_cast<std::uint64_t>(m[4]);
  zupts_ = static_cast<std::uint64_t>(m[5]);
  cop_zupts_ = static_cast<std::uint64_t>(m[7]);
  cop_fallbacks_ = static_cast<std::uint64_t>(m[8]);
  contact_reports_ = static_cast<std::uint64_t>(m[9]);
  const std::size_t phases = static_cast<std::size_t>(m[6]);
  if (det_.phases().size() > phases) det_.phases().resize(phases);  // phases closed after the checkpoint: replayed
}

}  // namespace kt::aiding
