#include "sim/suit/suit.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <stdexcept>
#include <system_error>

#include "config/config.h"
#include "engine/math/so3.h"
#include "sim/suit/yaml_read.h"

#ifndef KINETRACK_SOURCE_DIR
#error "KINETRACK_SOURCE_DIR must be defined (sim/suit/CMakeLists.txt)"
#endif

namespace kt::sim {
namespace {

using suit_yaml::check_map;
using suit_yaml::did_you_mean;
using suit_yaml::fail;
using suit_yaml::read_double;
using suit_yaml::read_string;
using suit_yaml::read_vector3;

constexpr double kDeg = std::numbers::pi / 180.0;
// The random streams of the suit live above the IMU error model's (0..15): 1000 draws the mounting of a sensor
// (sensor_index = the site's index in the model).
constexpr auto kMountingStream = static_cast<ErrorStream>(1000);

std::vector<std::string> site_names(const model::SkeletonModel& m) {
  std::vector<std::string> names;
  for (const model::SensorSite& s : m.sensor_sites()) names.push_back(s.name);
  return names;
}

// An error preset by name or path; an unknown name is reported at the YAML node that gave it.
ImuErrorParams preset_at(const std::string& file, const YAML::Node& v, const std::string& key) {
  const std::string name = read_string(file, v, key);
  try {
    return load_imu_error_preset(name);
  } catch (const config::ConfigError& e) {
    if (e.line() == 0 && e.file() == name) {
      fail(file, v, key, e.message() + did_you_mean(name, imu_error_preset_names()));
    }
    throw;  // a problem inside the preset file names that file and line
  }
}

void check_errors(const std::string& file, const YAML::Node& at, const std::string& key, const ImuErrorParams& p) {
  if (std::string problem = validate(p); !problem.empty()) fail(file, at, key, problem);
}

void read_sensors(const std::string& file, const YAML::Node& v, const model::SkeletonModel& model, SuitConfig& c) {
  const std::vector<std::string> sets = model.sensor_set_names();
  if (v.IsScalar()) {
    const std::string name = v.Scalar();
    if (!model.has_sensor_set(name)) {
      std::string hint = did_you_mean(name, sets);
      if (model.find_sensor_site(name)) hint = fmt::format("; a single site is written as a list: [{}]", name);
      fail(file, v, "sensors",
           fmt::format("unknown sensor set '{}' of model {}{} (sets: {}; or give a list of site names)", name,
                       model.name(), hint, config::join_names(sets)));
    }
    c.sensor_set = name;
    c.sites = model.sensor_set(name);
    return;
  }
  if (!v.IsSequence()) fail(file, v, "sensors", "expected a sensor set name or a list of sensor site names");
  if (v.size() == 0) fail(file, v, "sensors", "the list of sensors is empty");
  const std::vector<std::string> names = site_names(model);
  for (std::size_t i = 0; i < v.size(); ++i) {
    const std::string key = fmt::format("sensors[{}]", i);
    const std::string name = read_string(file, v[i], key);
    const auto site = model.find_sensor_site(name);
    if (!site) {
      fail(file, v[i], key,
           fmt::format("unknown sensor site '{}' of model {}{} (sites: {})", name, model.name(),
                       did_you_mean(name, names), config::join_names(names)));
    }
    if (std::find(c.sites.begin(), c.sites.end(), *site) != c.sites.end()) {
      fail(file, v[i], key, fmt::format("sensor site '{}' is listed twice", name));
    }
    c.sites.push_back(*site);
  }
}

void read_override(const std::string& file, const YAML::Node& k, const YAML::Node& v,
                   const model::SkeletonModel& model, SuitConfig& c) {
  const std::string name = read_string(file, k, "mounting.overrides");
  const std::string p = "mounting.overrides." + name;
  const auto site = model.find_sensor_site(name);
  std::vector<std::string> in_suit;
  for (const auto s : c.sites) in_suit.push_back(model.sensor_site(s).name);
  if (!site || std::find(c.sites.begin(), c.sites.end(), *site) == c.sites.end()) {
    const std::string why = site ? "is a site of the model but not one of this suit's sensors" : "is no sensor site";
    fail(file, k, p, fmt::format("'{}' {}{} (this suit: {})", name, why, did_you_mean(name, in_suit), config::join_names(in_suit)));
  }
  if (std::any_of(c.overrides.begin(), c.overrides.end(), [&](const SensorOverride& o) { return o.site == *site; })) {
    fail(file, k, p, "duplicate override");
  }
  check_map(file, v, p, {"offset_B", "misalignment_deg", "error_preset", "errors", "magnet_uT"});
  SensorOverride o;
  o.site = *site;
  if (v["offset_B"].IsDefined()) {
    o.offset_B = read_vector3(file, v["offset_B"], p + ".offset_B", "m");
    if (o.offset_B->norm() > 0.5) fail(file, v["offset_B"], p + ".offset_B", "an offset above 0.5 m is off the body");
  }
  if (v["misalignment_deg"].IsDefined()) {
    const Eigen::Vector3d deg = read_vector3(file, v["misalignment_deg"], p + ".misalignment_deg", "deg");
    if (deg.norm() > 180.0) fail(file, v["misalignment_deg"], p + ".misalignment_deg", "a rotation above 180 deg");
    o.misalignment_S = deg * kDeg;
  }
  if (v["error_preset"].IsDefined() || v["errors"].IsDefined()) {
    ImuErrorParams e = c.errors;
    if (v["error_preset"].IsDefined()) {
      o.error_preset = read_string(file, v["error_preset"], p + ".error_preset");
      e = preset_at(file, v["error_preset"], p + ".error_preset");
    }
    if (v["errors"].IsDefined()) {
      load_imu_error_params(v["errors"], file, e, p + ".errors");
      check_errors(file, v["errors"], p + ".errors", e);
    }
    o.errors = e;
  }
  if (v["magnet_uT"].IsDefined()) o.magnet_S_uT = read_vector3(file, v["magnet_uT"], p + ".magnet_uT", "uT");
  c.overrides.push_back(std::move(o));
}

}  // namespace

const SuitSensor* Suit::find(const std::string& site_name) const {
  for (const SuitSensor& s : sensors) {
    if (s.name == site_name) return &s;
  }
  return nullptr;
}

SuitConfig load_suit(const YAML::Node& node, const std::string& file, const model::SkeletonModel& model) {
  check_map(file, node, "", {"description", "model", "sensors", "rate_hz", "error_preset", "errors", "mounting"});
  SuitConfig c;
  c.source_file = file;
  if (node["description"].IsDefined()) c.description = read_string(file, node["description"], "description");
  c.model_name = model.name();
  if (node["model"].IsDefined()) {
    const std::string name = read_string(file, node["model"], "model");
    if (name != model.name()) {
      fail(file, node["model"], "model",
           fmt::format("the suit is for model '{}' but the model given is '{}' ({})", name, model.name(),
                       model.source_file()));
    }
  }
  if (node["sensors"].IsDefined()) {
    read_sensors(file, node["sensors"], model, c);
  } else {
    c.sensor_set = model.default_sensor_set();
    c.sites = model.sensor_set(c.sensor_set);
  }
  if (c.sites.empty()) fail(file, node, "sensors", "the suit has no sensors");
  if (node["rate_hz"].IsDefined()) {
    c.rate_hz = read_double(file, node["rate_hz"], "rate_hz", "Hz", kSuitRateMinHz, kSuitRateMaxHz);
  }
  if (node["error_preset"].IsDefined()) {
    c.error_preset = read_string(file, node["error_preset"], "error_preset");
    c.errors = preset_at(file, node["error_preset"], "error_preset");
  } else {
    c.errors = load_imu_error_preset(c.error_preset);
  }
  if (node["errors"].IsDefined()) {
    load_imu_error_params(node["errors"], file, c.errors, "errors");
    check_errors(file, node["errors"], "errors", c.errors);
  }
  if (const YAML::Node m = node["mounting"]; m.IsDefined()) {
    check_map(file, m, "mounting", {"offset_sigma_m", "misalignment_sigma_deg", "overrides"});
    if (m["offset_sigma_m"].IsDefined()) {
      c.mounting.offset_sigma_m = read_double(file, m["offset_sigma_m"], "mounting.offset_sigma_m", "m", 0.0, 0.1);
    }
    if (m["misalignment_sigma_deg"].IsDefined()) {
      c.mounting.misalignment_sigma_rad =
          kDeg * read_double(file, m["misalignment_sigma_deg"], "mounting.misalignment_sigma_deg", "deg", 0.0, 45.0);
    }
    if (const YAML::Node o = m["overrides"]; o.IsDefined()) {
      if (!o.IsMap()) fail(file, o, "mounting.overrides", "expected a map of site name: {overrides}");
      check_map(file, o, "mounting.overrides", site_names(model));  // unknown names, duplicates, empty values
      for (const auto& kv : o) read_override(file, kv.first, kv.second, model, c);
    }
  }
  return c;
}

std::string suit_preset_dir() { return std::string(KINETRACK_SOURCE_DIR) + "/sim/suit/presets"; }

std::vector<std::string> suit_preset_names() {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(suit_preset_dir(), ec)) {
    if (entry.is_regular_file(ec) && entry.path().extension() == ".yaml") names.push_back(entry.path().stem().string());
  }
  std::sort(names.begin(), names.end());
  return names;
}

SuitConfig load_suit_file(const std::string& name_or_path, const model::SkeletonModel& model) {
  const bool is_path = name_or_path.find('/') != std::string::npos || name_or_path.ends_with(".yaml");
  std::string path = name_or_path;
  if (!is_path) {
    path = suit_preset_dir() + "/" + name_or_path + ".yaml";
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) {
      const auto names = suit_preset_names();
      throw config::ConfigError(name_or_path, 0, 0, "",
                                fmt::format("no suit preset '{}'{} in {} (available: {})", name_or_path,
                                            did_you_mean(name_or_path, names), suit_preset_dir(), config::join_names(names)));
    }
  }
  return load_suit(config::load_file(path), path, model);
}

Suit resolve_suit(const SuitConfig& c, const model::SkeletonModel& model, std::uint64_t seed) {
  if (c.model_name != model.name()) {
    throw std::invalid_argument(fmt::format("resolve_suit: the suit is for model '{}', got '{}'", c.model_name,
                                            model.name()));
  }
  if (!(c.rate_hz >= kSuitRateMinHz && c.rate_hz <= kSuitRateMaxHz)) {
    throw std::invalid_argument(fmt::format("resolve_suit: rate_hz {} outside [1, 2000]", c.rate_hz));
  }
  if (!(c.mounting.offset_sigma_m >= 0.0) || !(c.mounting.misalignment_sigma_rad >= 0.0)) {
    throw std::invalid_argument("resolve_suit: mounting sigmas must be >= 0");
  }
  Suit s;
  s.source_file = c.source_file;
  s.description = c.description;
  s.model_name = c.model_name;
  s.sensor_set = c.sensor_set;
  s.rate_hz = c.rate_hz;
  s.seed = seed;
  for (const model::SensorSiteIndex site : c.sites) {
    if (!site.valid() || site.value >= model.sensor_site_count()) {
      throw std::invalid_argument(fmt::format("resolve_suit: sensor site index {} not in model {}", site.value,
                                              model.name()));
    }
    const model::SensorSite& ms = model.sensor_site(site);
    SuitSensor x;
    x.name = ms.name;
    x.site = site;
    x.segment = ms.segment;
    x.segment_name = model.segment(ms.segment).name;
    x.p_B_site = ms.p_B;
    x.q_BS_site = ms.q_BS_nominal.normalized();
    // Always the same five draws in the same order: an override or a zero sigma changes no other number.
    NoiseStream draw(stream_seed(seed, static_cast<std::uint64_t>(site.value), kMountingStream));
    const double n1 = draw.normal(), n2 = draw.normal(), n3 = draw.normal(), n4 = draw.normal(),
                 n5 = draw.normal();
    x.offset_B = x.q_BS_site * Eigen::Vector3d(c.mounting.offset_sigma_m * n1, c.mounting.offset_sigma_m * n2, 0.0);
    x.misalignment_S = c.mounting.misalignment_sigma_rad * Eigen::Vector3d(n3, n4, n5);
    x.error_preset = c.error_preset;
    x.errors = c.errors;
    for (const SensorOverride& o : c.overrides) {
      if (o.site != site) continue;
      if (o.offset_B) x.offset_B = *o.offset_B;
      if (o.misalignment_S) x.misalignment_S = *o.misalignment_S;
      if (o.error_preset) x.error_preset = *o.error_preset;
      if (o.errors) x.errors = *o.errors;
      x.magnet_S_uT = o.magnet_S_uT;
    }
    x.r_B = x.p_B_site + x.offset_B;
    x.q_BS = (x.q_BS_site * math::exp_quat(x.misalignment_S)).normalized();
    s.sensors.push_back(std::move(x));
  }
  return s;
}

nlohmann::json suit_to_json(const Suit& suit, bool include_truth) {
  const auto v3 = [](const Eigen::Vector3d& v) { return nlohmann::json::array({v.x(), v.y(), v.z()}); };
  const auto q4 = [](const Eigen::Quaterniond& q) {
    const Eigen::Quaterniond c = math::canonical(q);
    return nlohmann::json::array({c.w(), c.x(), c.y(), c.z()});
  };
  nlohmann::json j;
  j["format"] = "kinetrack.suit";
  j["version"] = 1;
  j["model"] = suit.model_name;
  j["sensor_set"] = suit.sensor_set;
  j["rate_hz"] = suit.rate_hz;
  j["description"] = suit.description;
  if (include_truth) j["seed"] = suit.seed;
  nlohmann::json list = nlohmann::json::array();
  for (const SuitSensor& s : suit.sensors) {
    nlohmann::json e;
    e["name"] = s.name;
    e["site"] = s.name;
    e["segment"] = s.segment_name;
    e["p_B_site"] = v3(s.p_B_site);
    e["q_BS_site"] = q4(s.q_BS_site);
    e["error_preset"] = s.error_preset;
    if (include_truth) {
      e["r_B"] = v3(s.r_B);
      e["q_BS"] = q4(s.q_BS);
      e["offset_B"] = v3(s.offset_B);
      e["misalignment_S_rad"] = v3(s.misalignment_S);
      e["magnet_S_uT"] = v3(s.magnet_S_uT);
    }
    list.push_back(std::move(e));
  }
  j["sensors"] = std::move(list);
  return j;
}

}  // namespace kt::sim
