#include "aiding/uwb.h"

#include <fmt/format.h>

#include <Eigen/Cholesky>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <limits>
#include <numbers>

namespace kt::aiding {

namespace {
constexpr double kDegToRad = 0.017453292519943295;
constexpr double kRereferenceMargin = 0.05;  // a reader replaces the stream's reference when this much likelier LOS
constexpr double kMaxExcessShare = 0.95;     // Var[B|z] is clamped below this share of S (see uwb.h, "NLOS")

// log Phi(x), the standard normal CDF, accurate far into the lower tail.
double log_normal_cdf(double x) {
  if (x > -30.0) return std::log(0.5 * std::erfc(-x / std::sqrt(2.0)));
  // Mills ratio: Phi(x) ~ phi(x) / |x| (1 - 1/x^2) for x -> -inf.
  return -0.5 * x * x - std::log(-x) - 0.5 * std::log(2.0 * std::numbers::pi) + std::log1p(-1.0 / (x * x));
}

std::string unit_of(const StreamDescription& s, int c) {
  return static_cast<std::size_t>(c) < s.channel_units.size() ? s.channel_units[static_cast<std::size_t>(c)] : "";
}

bool json_vec3(const nlohmann::json& j, Vec3& out) {
  if (!j.is_array() || j.size() != 3) return false;
  for (std::size_t i = 0; i < 3; ++i) {
    if (!j[i].is_number()) return false;
    out[static_cast<int>(i)] = j[i].get<double>();
  }
  return out.allFinite();
}
}  // namespace

const config::Schema<UwbParams>& uwb_schema() {
  static const auto s =
      config::Schema<UwbParams>("UWB aiding module (readers: a list of {name, position}, m in G)")
          .add("sigma_m", &UwbParams::sigma_m, "m", "range (or range difference) noise", {1e-4, 100.0})
          .add("nlos_model", &UwbParams::nlos_model,
               "mixture (per-reader LOS/NLOS posterior, exponential excess) or weighting (Huber / square)",
               {"mixture", "weighting"})
          .add("nlos_prior", &UwbParams::nlos_prior, "1", "prior NLOS probability of a reader in line of sight",
               {1e-6, 0.999})
          .add("nlos_prior_shadowed", &UwbParams::nlos_prior_shadowed, "1",
               "prior NLOS probability of a reader behind the body or flagged by the window test", {1e-6, 0.999})
          .add("nlos_bias_mean_m", &UwbParams::nlos_bias_mean_m, "m", "mean of the exponential NLOS excess range",
               {1e-3, 100.0})
          .add("nlos_correlation_s", &UwbParams::nlos_correlation_s, "s",
               "correlation time of a reader's LOS/NLOS state (0: independent epochs)", {0.0, 3600.0})
          .add("nlos_adapt_s", &UwbParams::nlos_adapt_s, "s",
               "memory of the online estimates of the priors and the mean excess (0: fixed)", {0.0, 3600.0})
          .add("nlos_window_s", &UwbParams::nlos_window_s, "s", "window of the per-reader innovation test",
               {0.0, 60.0})
          .add("nlos_window_z", &UwbParams::nlos_window_z, "1", "threshold of the window test on mean(e) sqrt(n)",
               {0.1, 100.0})
          .add("nlos_threshold", &UwbParams::nlos_threshold, "1",
               "weighting: normalised innovation above which a longer range is down-weighted", {0.1, 100.0})
          .add("los_threshold", &UwbParams::los_threshold, "1",
               "normalised innovation above which a shorter range is down-weighted", {0.1, 100.0})
          .add("nlos_weighting", &UwbParams::nlos_weighting, "weight of a longer range: huber c/e or square (c/e)^2",
               {"huber", "square"})
          .add("nlos_flag", &UwbParams::nlos_flag, "what to do with a range the device flags NLOS",
               {"ignore", "inflate", "reject"})
          .add("nlos_sigma_m", &UwbParams::nlos_sigma_m, "m", "sigma of a flagged range (nlos_flag: inflate)",
               {1e-4, 100.0})
          .add("range_bias", &UwbParams::range_bias, "estimate a common range bias state")
          .add("bias_sigma_m", &UwbParams::bias_sigma_m, "m", "initial bias sigma", {0.0, 100.0})
          .add("bias_random_walk", &UwbParams::bias_random_walk, "m/sqrt(s)", "bias random walk", {0.0, 10.0})
          .add("min_readers", &UwbParams::min_readers, "1", "ranges needed for the initial trilateration", {3, 1000})
          .add("init_below_readers_m", &UwbParams::init_below_readers_m, "m",
               "trilateration start below the readers' mean height", {-100.0, 100.0})
          .add("init_sigma_scale", &UwbParams::init_sigma_scale, "1", "multiplies the trilateration sigma",
               {1.0, 1000.0})
          .add("max_range_m", &UwbParams::max_range_m, "m", "longest plausible range", {0.1, 1e5})
          .add("heading_static_speed_mps", &UwbParams::heading_static_speed_mps, "m/s",
               "below: ranges applied while the heading is unknown", {0.0, 100.0})
          .add("heading_init_speed_mps", &UwbParams::heading_init_speed_mps, "m/s",
               "chord speed at which the heading is initialised", {0.1, 100.0})
          .add("heading_window_s", &UwbParams::heading_window_s, "s", "chord window", {0.05, 60.0})
          .add("heading_min_chord_m", &UwbParams::heading_min_chord_m, "m", "shortest chord", {0.01, 1000.0})
          .add("heading_sigma_add_deg", &UwbParams::heading_sigma_add_deg, "deg", "added to the chord sigma",
               {0.0, 180.0})
          .add("body_shadow", &UwbParams::body_shadow, "predict the readers behind the body (shadow_action)")
          .add("shadow_margin_deg", &UwbParams::shadow_margin_deg, "deg",
               "readers within this of the tag's tangent plane count as shadowed", {-90.0, 90.0})
          .add("shadow_action", &UwbParams::shadow_action,
               "a shadowed range: prior (nlos_prior_shadowed), reject, or inflate to nlos_sigma_m",
               {"prior", "reject", "inflate"})
          .add("tag_height_m", &UwbParams::tag_height_m, "m", "prior of the tag's height (G z)", {-1e4, 1e4})
          .add("tag_height_sigma_m", &UwbParams::tag_height_sigma_m, "m",
               "its prior sigma; 0 = no constant-height state", {0.0, 100.0})
          .add("tag_height_bounce_m", &UwbParams::tag_height_bounce_m, "m", "the tag's height excursion (1 sigma)",
               {1e-4, 10.0})
          .add("tag_height_random_walk", &UwbParams::tag_height_random_walk, "m/sqrt(s)",
               "random walk of the height state", {0.0, 10.0})
          .add("lever_arm_estimate", &UwbParams::lever_arm_estimate, "estimate a correction of the tag lever arm")
          .add("lever_arm_sigma_m", &UwbParams::lever_arm_sigma_m, "m", "its initial sigma per axis", {1e-6, 1.0})
          .add("lever_arm_random_walk", &UwbParams::lever_arm_random_walk, "m/sqrt(s)", "its random walk",
               {0.0, 1.0});
  return s;
}

std::vector<UwbReader> parse_uwb_readers(const YAML::Node& node, const std::string& file, const std::string& prefix) {
  std::vector<UwbReader> out;
  if (!node || !node.IsMap() || !node["readers"]) return out;
  const YAML::Node list = node["readers"];
  const auto err = [&](const YAML::Node& at, const std::string& key, const std::string& msg) {
    return config::ConfigError(file, at.Mark().line + 1, at.Mark().column + 1, key, msg);
  };
  if (!list.IsSequence()) throw err(list, prefix + ".readers", "expected a list of {name, position}");
  for (std::size_t i = 0; i < list.size(); ++i) {
    const YAML::Node item = list[i];
    const std::string key = fmt::format("{}.readers[{}]", prefix, i);
    if (!item.IsMap()) throw err(item, key, "expected {name, position: [x, y, z]}");
    for (const auto& kv : item) {
      const std::string k = kv.first.Scalar();
      if (k != "name" && k != "position")
        throw err(kv.first, key + "." + k,
                  fmt::format("unknown key{} (keys: name, position)", config::did_you_mean(k, {"name", "position"})));
    }
    if (!item["name"] || !item["name"].IsScalar() || item["name"].Scalar().empty())
      throw err(item, key + ".name", "missing key");
    if (!item["position"]) throw err(item, key + ".position", "missing key");
    const YAML::Node pos = item["position"];
    UwbReader r;
    r.name = item["name"].Scalar();
    if (!pos.IsSequence() || pos.size() != 3) throw err(pos, key + ".position", "expected [x, y, z] (m, G)");
    for (std::size_t k = 0; k < 3; ++k) {
      try {
        r.p_G[static_cast<int>(k)] = pos[k].as<double>();
      } catch (const YAML::Exception&) {
        throw err(pos[k], key + ".position", fmt::format("'{}' is not a number", pos[k].Scalar()));
      }
    }
    if (!r.p_G.allFinite()) throw err(pos, key + ".position", "not finite");
    for (const UwbReader& o : out)
      if (o.name == r.name) throw err(item, key + ".name", fmt::format("reader '{}' listed twice", r.name));
    out.push_back(r);
  }
  return out;
}

Vec3 uwb_tag_position(const PointState& point, const UwbLeverArm& lever) {
  return lever.valid() ? Vec3(point.p_G + point.q_GB * lever.dl_B) : point.p_G;
}

namespace {
// d h / d p_tag = g (1 x 3): the Jacobian blocks of the tag point, through the host and the lever-arm state.
void add_tag_jacobian(eskf::Measurement<1>& m, const Eigen::RowVector3d& g, const PointState& point,
                      const UwbLeverArm& lever) {
  add_host_jacobian<1>(m, g, point.J_p);
  if (!lever.valid()) return;
  const Mat3 R = point.q_GB.toRotationMatrix();
  m.add_jacobian(lever.block, Eigen::RowVector3d(g * R));
  // R_GB Exp(dtheta) dl = R_GB dl - R_GB [dl]x dtheta.
  Mat3 dl_x;
  dl_x << 0.0, -lever.dl_B.z(), lever.dl_B.y(), lever.dl_B.z(), 0.0, -lever.dl_B.x(), -lever.dl_B.y(), lever.dl_B.x(),
      0.0;
  add_host_jacobian<1>(m, Eigen::RowVector3d(-g * R * dl_x), point.J_theta);
}
}  // namespace

eskf::Measurement<1> uwb_range_measurement(const PointState& point, const Vec3& p_reader_G, double range_m,
                                           eskf::BlockRef<eskf::Scalar> bias, double bias_value, double sigma_m,
                                           const UwbLeverArm& lever) {
  eskf::Measurement<1> m;
  const Vec3 d = p_reader_G - uwb_tag_position(point, lever);
  const double n = d.norm();
  const Vec3 u = n > 1e-9 ? Vec3(d / n) : Vec3::Zero();
  const bool with_bias = bias.valid();
  m.residual(0) = range_m - (n + (with_bias ? bias_value : 0.0));
  add_tag_jacobian(m, Eigen::RowVector3d(-u.transpose()), point, lever);
  if (with_bias) m.add_jacobian(bias, Eigen::Matrix<double, 1, 1>(1.0));
  m.noise(0, 0) = sigma_m * sigma_m;
  return m;
}

eskf::Measurement<1> uwb_tdoa_measurement(const PointState& point, const Vec3& p_reader_G, const Vec3& p_ref_G,
                                          double range_difference_m, double sigma_m, const UwbLeverArm& lever) {
  eskf::Measurement<1> m;
  const Vec3 p = uwb_tag_position(point, lever);
  const Vec3 d = p_reader_G - p, d0 = p_ref_G - p;
  const double n = d.norm(), n0 = d0.norm();
  const Vec3 u = n > 1e-9 ? Vec3(d / n) : Vec3::Zero();
  const Vec3 u0 = n0 > 1e-9 ? Vec3(d0 / n0) : Vec3::Zero();
  m.residual(0) = range_difference_m - (n - n0);
  add_tag_jacobian(m, Eigen::RowVector3d(-(u - u0).transpose()), point, lever);
  m.noise(0, 0) = sigma_m * sigma_m;
  return m;
}

bool uwb_shadowed(const Vec3& p_tag_G, const Eigen::Quaterniond& q_GB, const Vec3& normal_B, const Vec3& p_reader_G,
                  double margin_rad) {
  const double nn = normal_B.norm();
  const Vec3 d = p_reader_G - p_tag_G;
  const double dn = d.norm();
  if (nn < 1e-9 || dn < 1e-9) return false;
  const Vec3 n_G = q_GB * Vec3(normal_B / nn);
  return (d / dn).dot(n_G) < std::sin(margin_rad);
}

UwbNlosPosterior uwb_nlos_posterior(double r, double S, double prior, double mu) {
  UwbNlosPosterior out;
  if (!(S > 0.0) || !std::isfinite(r) || !(mu > 0.0)) return out;
  const double p = std::clamp(prior, 1e-9, 1.0 - 1e-9);
  const double s = std::sqrt(S);
  const double m = r - S / mu;  // the mean of B | z, NLOS, before truncation to B >= 0
  const double log_los = -0.5 * r * r / S - std::log(s) - 0.5 * std::log(2.0 * std::numbers::pi);
  const double log_nlos = -std::log(mu) + S / (2.0 * mu * mu) - r / mu + log_normal_cdf(m / s);
  const double log_odds = std::log(p / (1.0 - p)) + log_nlos - log_los;
  out.p_nlos = log_odds > 0.0 ? 1.0 / (1.0 + std::exp(-log_odds)) : std::exp(log_odds) / (1.0 + std::exp(log_odds));
  // Truncated normal N(m, S) on B >= 0: alpha = -m / s, lambda = phi(alpha) / (1 - Phi(alpha)).
  const double alpha = -m / s;
  const double lambda =
      std::exp(-0.5 * alpha * alpha - 0.5 * std::log(2.0 * std::numbers::pi) - log_normal_cdf(-alpha));
  const double eb = std::max(m + s * lambda, 0.0);
  const double vb = std::max(S * (1.0 + alpha * lambda - lambda * lambda), 0.0);
  out.nlos_excess = eb;
  out.excess_mean = out.p_nlos * eb;
  out.excess_var = out.p_nlos * vb + out.p_nlos * (1.0 - out.p_nlos) * eb * eb;
  return out;
}

bool uwb_nlos_equivalent(double r, double S, double R, const UwbNlosPosterior& post, double& r_out, double& R_out) {
  if (!(S > 0.0) || !std::isfinite(r)) return false;
  const double V = std::min(post.excess_var, kMaxExcessShare * S);
  const double HPHt = std::max(S - R, 0.0);
  R_out = std::max(S * S / (S - V) - HPHt, R);
  r_out = (r - post.excess_mean) * S / (S - V);
  return std::isfinite(R_out) && std::isfinite(r_out);
}

bool uwb_multilaterate(const std::vector<Vec3>& readers, const std::vector<double>& values, double sigma_m,
                       const Vec3& start, Vec3& p_out, Mat3& cov_out, const Vec3* ref) {
  const std::size_t n = readers.size();
  if (n < 3 || values.size() != n) return false;
  Vec3 p = start;
  Mat3 JtJ = Mat3::Zero();
  for (int it = 0; it < 20; ++it) {
    JtJ.setZero();
    Vec3 Jtr = Vec3::Zero();
    for (std::size_t i = 0; i < n; ++i) {
      const Vec3 d = readers[i] - p;
      const double dn = d.norm();
      if (dn < 1e-9) return false;
      Eigen::RowVector3d J = -(d / dn).transpose();
      double h = dn;
      if (ref != nullptr) {
        const Vec3 d0 = *ref - p;
        const double d0n = d0.norm();
        if (d0n < 1e-9) return false;
        J += (d0 / d0n).transpose();
        h -= d0n;
      }
      const double r = values[i] - h;
      JtJ += J.transpose() * J;
      Jtr += J.transpose() * r;
    }
    const Eigen::LDLT<Mat3> ldlt(JtJ);
    if (ldlt.info() != Eigen::Success || JtJ.determinant() < 1e-9) return false;
    const Vec3 step = ldlt.solve(Jtr);
    if (!step.allFinite()) return false;
    // Limit a step to 5 m: far from the solution the linearisation is poor.
    p += step.norm() > 5.0 ? Vec3(step * (5.0 / step.norm())) : step;
    if (step.norm() < 1e-6) {
      p_out = p;
      cov_out = JtJ.inverse() * sigma_m * sigma_m;
      return cov_out.allFinite();
    }
  }
  return false;
}

void UwbModule::configure(const YAML::Node& node, const std::string& file, const std::string& prefix) {
  file_ = file;
  prefix_ = prefix;
  YAML::Node own = node;
  if (own && own.IsMap() && own["readers"]) {
    params_.readers = parse_uwb_readers(own, file, prefix);
    own.remove("readers");
  }
  if (own && own.IsMap() && own["shadow_normal_B"]) {
    const YAML::Node n = own["shadow_normal_B"];
    const auto err = [&](const std::string& msg) {
      return config::ConfigError(file, n.Mark().line + 1, n.Mark().column + 1, prefix + ".shadow_normal_B", msg);
    };
    if (!n.IsSequence() || n.size() != 3) throw err("expected [x, y, z] (the tag's outward normal, segment frame B)");
    for (std::size_t k = 0; k < 3; ++k) {
      try {
        params_.shadow_normal_B[static_cast<int>(k)] = n[k].as<double>();
      } catch (const YAML::Exception&) {
        throw err(fmt::format("'{}' is not a number", n[k].Scalar()));
      }
    }
    if (!params_.shadow_normal_B.allFinite() || params_.shadow_normal_B.norm() < 1e-9)
      throw err("must be a finite, non-zero vector");
    params_.has_shadow_normal = true;
    own.remove("shadow_normal_B");
  }
  uwb_schema().load(own, params_, file, prefix);
}

void UwbModule::bind(const StreamDescription& stream) {
  if (stream.type != "uwb_range" && stream.type != "uwb_tdoa")
    throw std::invalid_argument(fmt::format("stream '{}' is of type '{}', not uwb_range or uwb_tdoa", stream.name,
                                            stream.type));
  tdoa_ = stream.type == "uwb_tdoa";
  // The device's reader list.
  std::vector<UwbReader> device;
  const nlohmann::json& d = stream.device;
  if (d.is_object()) {
    if (d.contains("readers") && d["readers"].is_array())
      for (const auto& r : d["readers"]) {
        UwbReader u;
        if (!r.is_object() || !r.contains("name") || !r["name"].is_string() || !r.contains("p_G") ||
            !json_vec3(r["p_G"], u.p_G))
          throw std::invalid_argument(fmt::format("stream '{}': a device reader is not {{name, p_G: [x, y, z]}}",
                                                  stream.name));
        u.name = r["name"].get<std::string>();
        device.push_back(u);
      }
    if (d.contains("reader") && d["reader"].is_string()) {
      UwbReader u;
      u.name = d["reader"].get<std::string>();
      if (d.contains("reader_p_G") && json_vec3(d["reader_p_G"], u.p_G)) device.push_back(u);
    }
  }
  const auto find = [&](const std::string& name, Vec3& p) {
    for (const UwbReader& r : params_.readers)
      if (r.name == name) return p = r.p_G, true;
    for (const UwbReader& r : device)
      if (r.name == name) return p = r.p_G, true;
    return false;
  };
  const std::string prefix = tdoa_ ? "tdoa_" : "range_";
  const std::string single = tdoa_ ? "range_difference" : "range";
  readers_.clear();
  for (std::size_t c = 0; c < stream.channel_names.size(); ++c) {
    const std::string& ch = stream.channel_names[c];
    std::string reader;
    if (ch == single) {
      reader = d.is_object() && d.contains("reader") && d["reader"].is_string() ? d["reader"].get<std::string>()
                                                                                 : std::string();
      if (reader.empty())
        throw std::invalid_argument(fmt::format("stream '{}': channel '{}' but no device `reader` names its reader",
                                                stream.name, ch));
    } else if (ch.rfind(prefix, 0) == 0) {
      reader = ch.substr(prefix.size());
    } else {
      throw std::invalid_argument(fmt::format("stream '{}': channel '{}' is not {}<reader> or {}", stream.name, ch,
                                              prefix, single));
    }
    const std::string u = unit_of(stream, static_cast<int>(c));
    if (!u.empty() && u != "m")
      throw std::invalid_argument(fmt::format("stream '{}': channel '{}' unit '{}' is not m", stream.name, ch, u));
    UwbReader r;
    r.name = reader;
    if (!find(reader, r.p_G)) {
      std::vector<std::string> known;
      for (const UwbReader& x : params_.readers) known.push_back(x.name);
      for (const UwbReader& x : device) known.push_back(x.name);
      throw std::invalid_argument(fmt::format("stream '{}': no position for reader '{}'{} (give it in {}.readers)",
                                              stream.name, reader, config::did_you_mean(reader, known), prefix_));
    }
    readers_.push_back(r);
  }
  if (readers_.empty()) throw std::invalid_argument(fmt::format("stream '{}' has no UWB channel", stream.name));
  // The tag's outward normal: configured, else radial from the segment's long axis to the device's tag point.
  normal_B_ = Vec3::Zero();
  if (params_.has_shadow_normal) {
    normal_B_ = params_.shadow_normal_B.normalized();
  } else if (d.is_object() && d.contains("tag_r_B")) {
    Vec3 r;
    if (json_vec3(d["tag_r_B"], r)) {
      r.y() = 0.0;
      if (r.norm() > 1e-6) normal_B_ = r.normalized();
    }
  }
  if (tdoa_) {
    std::string ref = d.is_object() && d.contains("reference_reader") && d["reference_reader"].is_string()
                          ? d["reference_reader"].get<std::string>()
                          : std::string();
    bool ok = !ref.empty() && find(ref, ref_p_G_);
    if (!ok && d.is_object() && d.contains("reference_p_G")) ok = json_vec3(d["reference_p_G"], ref_p_G_);
    if (!ok)
      throw std::invalid_argument(fmt::format("stream '{}': TDoA without a reference reader position "
                                              "(device reference_reader / reference_p_G, or {}.readers)",
                                              stream.name, prefix_));
    ref_name_ = ref.empty() ? std::string("ref") : ref;
  }
  rs_.assign(readers_.size() + (tdoa_ ? 1 : 0), ReaderState{});
}

MountSpec UwbModule::default_mount(const StreamDescription& stream) const {
  MountSpec m;
  m.segment = "";
  const auto& d = stream.device;
  if (d.is_object() && d.contains("tag_segment") && d["tag_segment"].is_string())
    m.segment = d["tag_segment"].get<std::string>();
  if (d.is_object() && d.contains("tag_r_B")) {
    Vec3 r;
    if (json_vec3(d["tag_r_B"], r)) m.lever_arm_B = r;
  }
  return m;
}

void UwbModule::setup(Setup& s) {
  range_ch_ = s.add_channel(tdoa_ ? "tdoa" : "range", 1);
  init_ch_ = s.add_ungated_channel("init", 3);
  if (params_.tag_height_sigma_m > 0.0) {
    height_ch_ = s.add_channel("height", 1);
    height_ = s.state().add_scalar(s.instance_name() + ".tag_height", params_.tag_height_m,
                                   params_.tag_height_sigma_m);
  }
  if (params_.range_bias && !tdoa_) bias_ = s.state().add_scalar(s.instance_name() + ".bias", 0.0, params_.bias_sigma_m);
  if (params_.lever_arm_estimate)
    lever_ = s.state().add_vector<3>(s.instance_name() + ".lever_B", Vec3::Zero(), params_.lever_arm_sigma_m);
}

void UwbModule::propagate(double dt_s, eskf::State& state, eskf::Transition& F) {
  (void)state;
  if (bias_.valid()) F.add_noise(bias_, params_.bias_random_walk * params_.bias_random_walk * dt_s);
  if (height_.valid()) F.add_noise(height_, params_.tag_height_random_walk * params_.tag_height_random_walk * dt_s);
  if (lever_.valid() && params_.lever_arm_random_walk > 0.0)
    F.add_noise(lever_, params_.lever_arm_random_walk * params_.lever_arm_random_walk * dt_s);
}

namespace {
constexpr double kAdaptPseudoCount = 20.0;  // ranges' worth of evidence the configured priors and mean count for
}  // namespace

double UwbModule::adapted_prior(int cls) const {
  const double p0 = cls == 0 ? params_.nlos_prior : params_.nlos_prior_shadowed;
  if (params_.nlos_adapt_s <= 0.0) return p0;
  const std::size_t i = static_cast<std::size_t>(cls);
  const double p = (kAdaptPseudoCount * p0 + adapt_.sum_p[i]) / (kAdaptPseudoCount + adapt_.count[i]);
  // A reader in line of sight is NLOS a minority of the time: the clamp keeps a diverged state (every range "too
  // long") from teaching the model that everything is NLOS.
  return cls == 0 ? std::clamp(p, 1e-3, std::max(0.3, p0)) : std::clamp(p, 0.05, 0.95);
}

double UwbModule::adapted_excess_mean() const {
  const double mu0 = params_.nlos_bias_mean_m;
  if (params_.nlos_adapt_s <= 0.0) return mu0;
  const double mu = (kAdaptPseudoCount * mu0 + adapt_.sum_excess) / (kAdaptPseudoCount + adapt_.sum_p_all);
  return std::clamp(mu, 0.25 * mu0, 4.0 * mu0);
}

void UwbModule::adapt(int cls, double t_s, const UwbNlosPosterior& post) {
  if (params_.nlos_adapt_s <= 0.0) return;
  if (t_s > adapt_.t_s) {
    const double a = std::exp(-(t_s - adapt_.t_s) / params_.nlos_adapt_s);
    for (std::size_t i = 0; i < 2; ++i) {
      adapt_.sum_p[i] *= a;
      adapt_.count[i] *= a;
    }
    adapt_.sum_excess *= a;
    adapt_.sum_p_all *= a;
    adapt_.t_s = t_s;
  }
  const std::size_t i = static_cast<std::size_t>(cls);
  adapt_.sum_p[i] += post.p_nlos;
  adapt_.count[i] += 1.0;
  adapt_.sum_excess += post.p_nlos * post.nlos_excess;
  adapt_.sum_p_all += post.p_nlos;
}

bool UwbModule::window_mean(std::size_t k, double t_s, double& mean, int& n) const {
  const ReaderState& r = rs_[k];
  double sum = 0.0;
  n = 0;
  for (int i = 0; i < r.size; ++i) {
    const int at = (r.head - 1 - i + kWindow) % kWindow;
    if (r.t_s[static_cast<std::size_t>(at)] < t_s - params_.nlos_window_s) break;
    sum += r.e[static_cast<std::size_t>(at)];
    ++n;
  }
  mean = n > 0 ? sum / n : 0.0;
  return params_.nlos_window_s > 0.0 && n >= 5;
}

double UwbModule::nlos_prior(std::size_t k, double t_s, bool shadowed, bool window) const {
  const ReaderState& r = rs_[k];
  double g = adapted_prior(shadowed || window ? 1 : 0);
  // Memory: the last posterior relaxes towards the prior of the geometry with the correlation time.
  if (r.p_nlos >= 0.0 && params_.nlos_correlation_s > 0.0) {
    const double a = std::exp(-std::max(t_s - r.t_last_s, 0.0) / params_.nlos_correlation_s);
    g += (r.p_nlos - g) * a;
  }
  return std::clamp(g, 1e-6, 1.0 - 1e-6);
}

void UwbModule::window_test(const std::vector<std::size_t>& readers, double t_s, std::size_t absolute) {
  // Each reader's mean normalised innovation over the window, relative to the median of the epoch's readers: a
  // state error common to all (the vertical under a flat grid) is not NLOS, so at most half the readers are
  // flagged. The reader `absolute` (tdoa: the stream's reference, whose innovations are already relative to the
  // others) is tested on its own mean.
  std::vector<char>& out = win_;
  std::vector<double>& mean = win_mean_;
  std::vector<double>& means = win_means_;
  std::vector<int>& n = win_n_;
  std::vector<char>& ok = win_ok_;
  out.assign(readers.size(), 0);
  mean.assign(readers.size(), 0.0);
  means.clear();
  n.assign(readers.size(), 0);
  ok.assign(readers.size(), 0);
  for (std::size_t i = 0; i < readers.size(); ++i) {
    ok[i] = window_mean(readers[i], t_s, mean[i], n[i]);
    if (ok[i] && readers[i] != absolute) means.push_back(mean[i]);
  }
  double median = 0.0;
  if (means.size() >= 3) {
    std::nth_element(means.begin(), means.begin() + static_cast<long>(means.size() / 2), means.end());
    median = means[means.size() / 2];
  }
  for (std::size_t i = 0; i < readers.size(); ++i) {
    if (!ok[i]) continue;
    const double rel = readers[i] == absolute ? mean[i] : (means.size() >= 3 ? mean[i] - median : 0.0);
    out[i] = rel * std::sqrt(static_cast<double>(n[i])) > params_.nlos_window_z;
  }
}

void UwbModule::record_innovation(std::size_t k, double t_s, double e) {
  ReaderState& r = rs_[k];
  if (!std::isfinite(e)) return;
  // Out-of-order times (a replay restores the state first, so this is a defect of the input): restart the window.
  if (r.size > 0 && t_s < r.t_s[static_cast<std::size_t>((r.head - 1 + kWindow) % kWindow)]) r.size = 0;
  r.t_s[static_cast<std::size_t>(r.head)] = t_s;
  r.e[static_cast<std::size_t>(r.head)] = e;
  r.head = (r.head + 1) % kWindow;
  r.size = std::min(r.size + 1, kWindow);
}

namespace {
// The innovation variance S = H P H^T + R of a scalar measurement: chi^2 of a unit residual is 1 / S.
double innovation_variance(Context& ctx, eskf::Measurement<1> m) {
  m.residual(0) = 1.0;
  const double d2 = ctx.mahalanobis2(m);
  return d2 > 0.0 && std::isfinite(d2) ? 1.0 / d2 : std::numeric_limits<double>::quiet_NaN();
}
}  // namespace

void UwbModule::process(const Sample& sample, Context& ctx) {
  ++mem_.epochs;
  // The valid values of this epoch.
  std::vector<int>& valid = valid_;
  valid.clear();
  for (std::size_t c = 0; c < readers_.size() && c < sample.values.size(); ++c) {
    const double z = sample.values[c];
    if (!std::isfinite(z)) continue;  // no range from this reader at this epoch (a merged stream's gap)
    if ((!tdoa_ && (z <= 0.0 || z > params_.max_range_m)) || (tdoa_ && std::abs(z) > params_.max_range_m)) {
      ++mem_.invalid;
      continue;
    }
    valid.push_back(static_cast<int>(c));
  }
  if (valid.empty()) return;
  // Device NLOS flags: per reader (bit 8 + i) when the device sets any, else bit 0 for the whole epoch.
  const auto flagged = [&](int c) { return uwb_channel_flagged(sample.flags, c); };
  std::uint32_t flag_mask = 0;  // bit c: reader c flagged (c < 32)
  {
    std::size_t kept = 0;  // compacted in place, order kept
    for (const int c : valid) {
      if (flagged(c)) {
        ++mem_.flagged_nlos;
        if (c < 32) flag_mask |= 1u << c;
        if (params_.nlos_flag == "reject") {
          ++mem_.flagged_skipped;
          continue;
        }
      }
      valid[kept++] = c;
    }
    valid.resize(kept);
  }
  if (valid.empty()) return;
  const double sigma = params_.sigma_m;
  eskf::State& st = ctx.filter().state();
  const auto lever = [&] { return lever_state(st); };

  if (!mem_.initialised) {
    if (static_cast<int>(valid.size()) < params_.min_readers) {
      ++mem_.init_waiting;
      return;
    }
    std::vector<Vec3>& rp = rp_;
    std::vector<double>& z = z_;
    rp.clear();
    z.clear();
    Vec3 centre = Vec3::Zero();
    for (int c : valid) {
      rp.push_back(readers_[static_cast<std::size_t>(c)].p_G);
      z.push_back(sample.values[static_cast<std::size_t>(c)]);
      centre += rp.back();
    }
    centre /= static_cast<double>(rp.size());
    centre.z() -= params_.init_below_readers_m;
    Vec3 p;
    Mat3 cov;
    if (!uwb_multilaterate(rp, z, params_.sigma_m, centre, p, cov, tdoa_ ? &ref_p_G_ : nullptr)) {
      ++mem_.init_waiting;
      return;
    }
    const PointState pt = ctx.point();
    eskf::Measurement<3> m;
    m.residual = p - uwb_tag_position(pt, lever());
    add_host_jacobian<3>(m, Mat3::Identity(), pt.J_p);
    if (lever_.valid()) m.add_jacobian(lever_, Mat3(pt.q_GB.toRotationMatrix()));
    // Planar readers: the vertical can be weak; the scale keeps the fix honest.
    m.noise = cov * (params_.init_sigma_scale * params_.init_sigma_scale) + Mat3::Identity() * 1e-4;
    ctx.update(init_ch_, m, false);
    ++mem_.init_fixes;
    mem_.initialised = true;
    // The ranges of this epoch went into the fix: do not use them twice.
    return;
  }

  Host& host = ctx.host();
  if (!host.heading_known()) {
    std::vector<Vec3>& rp = rp_;
    std::vector<double>& z = z_;
    rp.clear();
    z.clear();
    for (int c : valid) {
      rp.push_back(readers_[static_cast<std::size_t>(c)].p_G);
      z.push_back(sample.values[static_cast<std::size_t>(c)]);
    }
    const PointState pt = ctx.point();
    const Vec3 p_tag = uwb_tag_position(pt, lever());
    Vec3 p;
    Mat3 cov;
    if (static_cast<int>(valid.size()) < params_.min_readers ||
        !uwb_multilaterate(rp, z, sigma, p_tag, p, cov, tdoa_ ? &ref_p_G_ : nullptr)) {
      ++mem_.waiting_heading;
      return;
    }
    ChordHeadingParams hp;
    hp.static_speed_mps = params_.heading_static_speed_mps;
    hp.init_speed_mps = params_.heading_init_speed_mps;
    hp.window_s = params_.heading_window_s;
    hp.min_chord_m = params_.heading_min_chord_m;
    hp.sigma_add_rad = params_.heading_sigma_add_deg * kDegToRad;
    double dpsi = 0.0, s_psi = 0.0;
    const double s_h = std::sqrt(std::max(0.5 * (cov(0, 0) + cov(1, 1)), 0.0));
    const ChordHeading::Action a = mem_.heading.step(sample.t.seconds(), p, p_tag, s_h, hp, dpsi, s_psi);
    if (a == ChordHeading::Action::kHold) {
      ++mem_.waiting_heading;
      return;
    }
    if (a == ChordHeading::Action::kInitialised) {
      host.rotate_heading(dpsi, s_psi, p_tag);
      ++mem_.heading_inits;
    }
  }

  // The constant-height pseudo-measurement first: a height error shifts every range alike and would look like NLOS
  // to the readers' posteriors.
  if (height_.valid()) {
    const PointState pt = ctx.point();
    eskf::Measurement<1> m;
    m.residual(0) = st.scalar(height_) - uwb_tag_position(pt, lever()).z();
    add_tag_jacobian(m, Eigen::RowVector3d(0.0, 0.0, 1.0), pt, lever());
    m.add_jacobian(height_, Eigen::Matrix<double, 1, 1>(-1.0));
    m.noise(0, 0) = params_.tag_height_bounce_m * params_.tag_height_bounce_m;
    ctx.update(height_ch_, m);
  }
  if (tdoa_) process_tdoa(sample, valid, flag_mask, ctx);
  else process_ranges(sample, valid, flag_mask, ctx);
  if (!host.heading_known()) mem_.heading.applied(uwb_tag_position(ctx.point(), lever()));
}

UwbLeverArm UwbModule::lever_state(const eskf::State& st) const {
  UwbLeverArm l;
  if (lever_.valid()) {
    l.block = lever_;
    l.dl_B = st.vec(lever_);
  }
  return l;
}

UwbNlosPosterior UwbModule::mixture_posterior(std::size_t k, double r, double S, double prior, bool shadowed_class,
                                              double t_s) {
  const UwbNlosPosterior post = uwb_nlos_posterior(r, S, prior, adapted_excess_mean());
  adapt(shadowed_class ? 1 : 0, t_s, post);
  ReaderState& rst = rs_[k];
  rst.p_nlos = post.p_nlos;
  rst.t_last_s = t_s;
  if (post.p_nlos > 0.5) {
    ++mem_.nlos_detected;
    ++rst.nlos;
  }
  return post;
}

double UwbModule::weighting_extra_variance(double r, double S) {
  // Asymmetric Huber (or square) weighting on the normalised innovation: R' = R + S (1/w - 1).
  const double e = r / std::sqrt(S);
  const double c_th = r > 0.0 ? params_.nlos_threshold : params_.los_threshold;
  if (!(std::abs(e) > c_th)) return 0.0;
  const double w = r > 0.0 && params_.nlos_weighting == "square" ? (c_th / e) * (c_th / e) : c_th / std::abs(e);
  if (r > 0.0) ++mem_.nlos_downweighted;
  else ++mem_.los_downweighted;
  return S * (1.0 / w - 1.0);
}

void UwbModule::process_ranges(const Sample& sample, const std::vector<int>& valid, std::uint32_t flags,
                               Context& ctx) {
  eskf::State& st = ctx.filter().state();
  const double t_s = sample.t.seconds();
  const bool mixture = params_.nlos_model == "mixture";
  // Body shadow: only with a known heading (before it the segment's yaw, hence its normal, is arbitrary).
  const bool shadow = params_.body_shadow && ctx.host().heading_known() && normal_B_.norm() > 0.0;
  const double margin = params_.shadow_margin_deg * kDegToRad;
  using Item = RangeItem;
  std::vector<Item>& items = range_items_;
  items.clear();
  {
    const PointState pt = ctx.point();
    const Vec3 p_tag = uwb_tag_position(pt, lever_state(st));
    for (int c : valid) {
      const UwbReader& r = readers_[static_cast<std::size_t>(c)];
      double s = c < 32 && (flags & (1u << c)) != 0 && params_.nlos_flag == "inflate"
                     ? std::max(params_.sigma_m, params_.nlos_sigma_m)
                     : params_.sigma_m;
      bool shadowed = false;
      if (shadow && uwb_shadowed(p_tag, pt.q_GB, normal_B_, r.p_G, margin)) {
        ++mem_.shadowed;
        if (params_.shadow_action == "reject") continue;
        if (params_.shadow_action == "inflate") s = std::max(s, params_.nlos_sigma_m);
        shadowed = params_.shadow_action == "prior";
      }
      Item it{c, 0.0, s, shadowed, false};
      items.push_back(it);
    }
    std::vector<std::size_t>& ks = ks_;
    ks.clear();
    for (const Item& it : items) ks.push_back(static_cast<std::size_t>(it.c));
    window_test(ks, t_s, rs_.size());
    for (std::size_t i = 0; i < items.size(); ++i) {
      Item& it = items[i];
      it.window = win_[i] != 0;
      it.prior = nlos_prior(ks[i], t_s, it.shadowed, it.window);
      if (it.window) {
        ++mem_.window_nlos;
        ++rs_[ks[i]].window_nlos;
      }
    }
  }
  // The likely line-of-sight readers first: they pin the state the doubtful ones are judged against.
  // A stable insertion sort by prior (std::stable_sort's buffer would allocate each epoch; the order is the same).
  for (std::size_t i = 1; i < items.size(); ++i) {
    const Item x = items[i];
    std::size_t j = i;
    for (; j > 0 && x.prior < items[j - 1].prior; --j) items[j] = items[j - 1];
    items[j] = x;
  }
  for (const Item& it : items) {
    const UwbReader& r = readers_[static_cast<std::size_t>(it.c)];
    const double z = sample.values[static_cast<std::size_t>(it.c)];
    const PointState pt = ctx.point();
    const UwbLeverArm lever = lever_state(st);
    ++mem_.ranges;
    eskf::Measurement<1> m = uwb_range_measurement(pt, r.p_G, z, bias_, bias_.valid() ? st.scalar(bias_) : 0.0,
                                                   it.sigma, lever);
    const double R = it.sigma * it.sigma;
    const double S = innovation_variance(ctx, m);
    const double res = m.residual(0);
    if (!std::isfinite(S)) {
      ctx.update(range_ch_, m);  // the core counts it (non-finite)
      continue;
    }
    record_innovation(static_cast<std::size_t>(it.c), t_s, res / std::sqrt(S));
    if (mixture) {
      const UwbNlosPosterior post = mixture_posterior(static_cast<std::size_t>(it.c), res, S, it.prior,
                                                      it.shadowed || it.window, t_s);
      double r2 = res, R2 = R;
      if (uwb_nlos_equivalent(res, S, R, post, r2, R2)) {
        m.residual(0) = r2;
        m.noise(0, 0) = R2;
      }
      if (R2 > 4.0 * R) ++mem_.nlos_downweighted;  // its weight fell below a quarter
      // A range shorter than the mixture's prediction: a plain outlier (Huber).
      const double S2 = S - R + m.noise(0, 0);
      const double e2 = m.residual(0) / std::sqrt(S2);
      if (e2 < -params_.los_threshold) {
        m.noise(0, 0) += S2 * (-e2 / params_.los_threshold - 1.0);
        ++mem_.los_downweighted;
      }
    } else {
      m.noise(0, 0) += weighting_extra_variance(res, S);
    }
    ctx.update(range_ch_, m);
  }
}

void UwbModule::process_tdoa(const Sample& sample, const std::vector<int>& valid, std::uint32_t flags,
                             Context& ctx) {
  eskf::State& st = ctx.filter().state();
  const auto lever = [&] { return lever_state(st); };
  const double t_s = sample.t.seconds();
  const bool mixture = params_.nlos_model == "mixture";
  const bool shadow = params_.body_shadow && ctx.host().heading_known() && normal_B_.norm() > 0.0;
  const double margin = params_.shadow_margin_deg * kDegToRad;
  const std::size_t kRef = readers_.size();  // the stream's reference in rs_
  // The epoch's readers: the valid channels and the stream's reference (rho_ref = 0).
  using Item = TdoaItem;
  std::vector<Item>& items = tdoa_items_;
  items.clear();
  {
    const PointState pt = ctx.point();
    const Vec3 p_tag = uwb_tag_position(pt, lever());
    const auto shadowed = [&](const Vec3& p) { return shadow && uwb_shadowed(p_tag, pt.q_GB, normal_B_, p, margin); };
    if (shadowed(ref_p_G_)) {
      ++mem_.reference_shadowed;
      if (params_.shadow_action == "reject") return;  // every difference carries the reference's bias
    }
    const double s2 = params_.sigma_m * params_.sigma_m;
    Item ref{kRef, ref_p_G_, 0.0, 0.5 * s2, 0.0, shadowed(ref_p_G_) && params_.shadow_action == "prior",
             false};
    items.push_back(ref);
    for (int c : valid) {
      const UwbReader& r = readers_[static_cast<std::size_t>(c)];
      double s = c < 32 && (flags & (1u << c)) != 0 && params_.nlos_flag == "inflate"
                     ? std::max(params_.sigma_m, params_.nlos_sigma_m)
                     : params_.sigma_m;
      const bool sh = shadowed(r.p_G);
      if (sh) {
        ++mem_.shadowed;
        if (params_.shadow_action == "reject") continue;
        if (params_.shadow_action == "inflate") s = std::max(s, params_.nlos_sigma_m);
      }
      Item it{static_cast<std::size_t>(c), r.p_G, sample.values[static_cast<std::size_t>(c)],
              0.5 * s * s, 0.0, sh && params_.shadow_action == "prior", false};
      items.push_back(it);
    }
  }
  {
    std::vector<std::size_t>& ks = ks_;
    ks.clear();
    for (const Item& it : items) ks.push_back(it.k);
    window_test(ks, t_s, kRef);
    for (std::size_t i = 0; i < items.size(); ++i) {
      Item& it = items[i];
      it.window = win_[i] != 0;
      it.prior = nlos_prior(it.k, t_s, it.shadowed, it.window);
      if (it.window) {
        ++mem_.window_nlos;
        ++rs_[it.k].window_nlos;
      }
    }
  }
  if (items.size() < 2) return;
  // The epoch's reference: the likeliest line-of-sight reader, the stream's unless another is clearly better.
  std::size_t j = 0;
  for (std::size_t i = 1; i < items.size(); ++i)
    if (items[i].prior < items[j].prior) j = i;
  if (items[0].prior <= items[j].prior + kRereferenceMargin) j = 0;
  if (j != 0) ++mem_.rereferenced;
  const Item ref = items[j];
  std::vector<Item>& diff = diff_;
  diff.clear();
  for (std::size_t i = 0; i < items.size(); ++i)
    if (i != j) diff.push_back(items[i]);
  const int n = static_cast<int>(diff.size());
  // Residual and tag Jacobian of D_i = rho_i - rho_j at the current state.
  const auto eval = [&](const Item& it, double& r, Eigen::RowVector3d& g, eskf::Measurement<1>* m) {
    const PointState pt = ctx.point();
    const UwbLeverArm l = lever();
    const Vec3 p = uwb_tag_position(pt, l);
    const Vec3 d = it.p_G - p, d0 = ref.p_G - p;
    const double dn = d.norm(), d0n = d0.norm();
    const Vec3 u = dn > 1e-9 ? Vec3(d / dn) : Vec3::Zero();
    const Vec3 u0 = d0n > 1e-9 ? Vec3(d0 / d0n) : Vec3::Zero();
    r = (it.rho - ref.rho) - (dn - d0n);
    g = -(u - u0).transpose();
    if (m != nullptr) *m = uwb_tdoa_measurement(pt, it.p_G, ref.p_G, it.rho - ref.rho, 1.0, l);
  };
  // Per difference: the mixture (or weighting) on its marginal innovation; the reader's own variance grows by what
  // its scalar posterior adds, its residual loses E[B|z].
  Eigen::VectorXd& q = q_;
  Eigen::VectorXd& beta = beta_;
  q.resize(n);
  beta.setZero(n);
  std::vector<double>& e_all = e_all_;
  e_all.clear();
  for (int i = 0; i < n; ++i) {
    Item& it = diff[static_cast<std::size_t>(i)];
    double r = 0.0;
    Eigen::RowVector3d g;
    eskf::Measurement<1> m;
    eval(it, r, g, &m);
    const double R = it.q + ref.q;
    m.noise(0, 0) = std::max(R, 1e-12);
    const double S = innovation_variance(ctx, m);
    q(i) = it.q;
    ++mem_.ranges;
    if (!std::isfinite(S)) continue;
    record_innovation(it.k, t_s, r / std::sqrt(S));
    e_all.push_back(r / std::sqrt(S));
    if (mixture) {
      const UwbNlosPosterior post = mixture_posterior(it.k, r, S, it.prior, it.shadowed || it.window, t_s);
      double r2 = r, R2 = R;
      if (uwb_nlos_equivalent(r, S, R, post, r2, R2)) {
        q(i) = R2 - ref.q;
        beta(i) = post.excess_mean;
      }
      if (R2 > 4.0 * R) ++mem_.nlos_downweighted;
    } else {
      q(i) += weighting_extra_variance(r, S);
    }
  }
  // The stream's reference as the epoch's reference: its own excess enters every difference with a minus sign, so
  // minus the median of their innovations is its innovation (for its window test).
  if (j == 0 && e_all.size() >= 3) {
    std::nth_element(e_all.begin(), e_all.begin() + static_cast<long>(e_all.size() / 2), e_all.end());
    record_innovation(kRef, t_s, -e_all[e_all.size() / 2]);
  }
  // C = diag(q) + q_j 1 1^T = L L^T; apply L^-1 (r - beta) row by row, each at the current state.
  // (Scratch members, the same operations: the results are those of fresh matrices, bit for bit.)
  Eigen::MatrixXd& C = C_;
  C = q.asDiagonal();
  C.array() += ref.q;
  C.diagonal().array() += 1e-12;
  Eigen::LLT<Eigen::MatrixXd>& llt = llt_;
  llt.compute(C);
  if (llt.info() != Eigen::Success) return;
  Eigen::VectorXd& rv = rv_;
  Eigen::MatrixXd& G = G_;
  rv.resize(n);
  G.resize(n, 3);
  for (int k = 0; k < n; ++k) {
    for (int i = 0; i < n; ++i) {
      double r = 0.0;
      Eigen::RowVector3d g;
      eval(diff[static_cast<std::size_t>(i)], r, g, nullptr);
      rv(i) = r - beta(i);
      G.row(i) = g;
    }
    y_ = llt.matrixL().solve(rv);
    Gw_ = llt.matrixL().solve(G);
    eskf::Measurement<1> m;
    m.residual(0) = y_(k);
    add_tag_jacobian(m, Eigen::RowVector3d(Gw_.row(k)), ctx.point(), lever());
    m.noise(0, 0) = 1.0;
    ctx.update(range_ch_, m);
  }
}

std::vector<Counter> UwbModule::counters() const {
  std::vector<Counter> out = {{"epochs", mem_.epochs},
                              {"ranges", mem_.ranges},
                              {"invalid", mem_.invalid},
                              {"nlos_downweighted", mem_.nlos_downweighted},
                              {"short_downweighted", mem_.los_downweighted},
                              {"nlos_detected", mem_.nlos_detected},
                              {"window_nlos", mem_.window_nlos},
                              {"flagged_nlos", mem_.flagged_nlos},
                              {"flagged_skipped", mem_.flagged_skipped},
                              {"init_waiting", mem_.init_waiting},
                              {"init_fixes", mem_.init_fixes},
                              {"heading_inits", mem_.heading_inits},
                              {"waiting_for_heading", mem_.waiting_heading},
                              {"shadowed", mem_.shadowed},
                              {"reference_shadowed", mem_.reference_shadowed},
                              {"rereferenced", mem_.rereferenced}};
  for (std::size_t k = 0; k < rs_.size(); ++k) {
    const std::string& name = k < readers_.size() ? readers_[k].name : ref_name_;
    out.push_back({"nlos_" + name, rs_[k].nlos});
    out.push_back({"window_nlos_" + name, rs_[k].window_nlos});
  }
  return out;
}

void UwbModule::save(std::vector<double>& m) const {
  m.clear();
  m.push_back(mem_.initialised ? 1.0 : 0.0);
  for (std::uint64_t c : {mem_.epochs, mem_.ranges, mem_.invalid, mem_.nlos_downweighted, mem_.los_downweighted,
                          mem_.flagged_nlos, mem_.flagged_skipped, mem_.init_waiting, mem_.init_fixes,
                          mem_.heading_inits, mem_.waiting_heading, mem_.shadowed, mem_.reference_shadowed})
    m.push_back(static_cast<double>(c));
  for (std::uint64_t c : {mem_.nlos_detected, mem_.window_nlos, mem_.rereferenced}) m.push_back(static_cast<double>(c));
  for (double x : {adapt_.t_s, adapt_.sum_p[0], adapt_.sum_p[1], adapt_.count[0], adapt_.count[1], adapt_.sum_excess,
                   adapt_.sum_p_all})
    m.push_back(x);
  m.push_back(static_cast<double>(rs_.size()));
  for (const ReaderState& r : rs_) {
    for (double x : {r.p_nlos, r.t_last_s, static_cast<double>(r.head), static_cast<double>(r.size),
                     static_cast<double>(r.nlos), static_cast<double>(r.window_nlos)})
      m.push_back(x);
    m.insert(m.end(), r.t_s.begin(), r.t_s.end());
    m.insert(m.end(), r.e.begin(), r.e.end());
  }
  mem_.heading.save(m);  // last: ChordHeading::restore reads to the end
}

void UwbModule::restore(const std::vector<double>& m) {
  if (m.size() < 14) return;
  std::size_t k = 0;
  mem_.initialised = m[k++] != 0.0;
  for (std::uint64_t* c : {&mem_.epochs, &mem_.ranges, &mem_.invalid, &mem_.nlos_downweighted, &mem_.los_downweighted,
                           &mem_.flagged_nlos, &mem_.flagged_skipped, &mem_.init_waiting, &mem_.init_fixes,
                           &mem_.heading_inits, &mem_.waiting_heading, &mem_.shadowed, &mem_.reference_shadowed})
    *c = static_cast<std::uint64_t>(m[k++]);
  if (k + 11 > m.size()) return;
  for (std::uint64_t* c : {&mem_.nlos_detected, &mem_.window_nlos, &mem_.rereferenced})
    *c = static_cast<std::uint64_t>(m[k++]);
  for (double* x : {&adapt_.t_s, &adapt_.sum_p[0], &adapt_.sum_p[1], &adapt_.count[0], &adapt_.count[1],
                    &adapt_.sum_excess, &adapt_.sum_p_all})
    *x = m[k++];
  const std::size_t n = static_cast<std::size_t>(m[k++]);
  constexpr std::size_t kPer = 6 + 2 * static_cast<std::size_t>(kWindow);
  if (n != rs_.size() || k + n * kPer > m.size()) return;
  for (ReaderState& r : rs_) {
    r.p_nlos = m[k++];
    r.t_last_s = m[k++];
    r.head = std::clamp(static_cast<int>(m[k++]), 0, kWindow - 1);
    r.size = std::clamp(static_cast<int>(m[k++]), 0, kWindow);
    r.nlos = static_cast<std::uint64_t>(m[k++]);
    r.window_nlos = static_cast<std::uint64_t>(m[k++]);
    for (double& x : r.t_s) x = m[k++];
    for (double& x : r.e) x = m[k++];
  }
  mem_.heading.restore(m, k);
}

}  // namespace kt::aiding
