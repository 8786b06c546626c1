#include "sim/aiding/aiding_config.h"

#include <fmt/format.h>

#include <algorithm>
#include <filesystem>
#include <functional>
#include <limits>
#include <sstream>
#include <system_error>

namespace kt::sim::aiding {
namespace {

using config::ConfigError;
using config::Range;

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr Range kNonNegative{0.0, kInf};
constexpr Range kProbability{0.0, 1.0};

std::string dotted(const std::string& prefix, const std::string& key) {
  return prefix.empty() ? key : prefix + "." + key;
}

// The top-level keys a schema accepts: its dump, read back (dump() promises that it loads back unchanged).
template <class T>
std::vector<std::string> schema_keys(const config::Schema<T>& schema) {
  std::ostringstream os;
  schema.dump(T{}, os);
  std::vector<std::string> keys;
  for (const auto& kv : YAML::Load(os.str())) keys.push_back(kv.first.Scalar());
  return keys;
}

const config::Schema<MountConfig>& mount_schema() {
  static const auto s = config::Schema<MountConfig>("device mount")
                            .add("name", &MountConfig::name, "device or tag name (names its streams)")
                            .add("segment", &MountConfig::segment, "model segment (when no landmark)")
                            .add("landmark", &MountConfig::landmark, "model landmark; \"\" = the segment origin")
                            .add("lever_arm", &MountConfig::lever_arm_B, "m", "offset in the segment frame B");
  return s;
}

const config::Schema<OutageWindow>& outage_schema() {
  static const auto s = config::Schema<OutageWindow>("GNSS outage window")
                            .add("start_s", &OutageWindow::start_s, "s", "start (session time)")
                            .add("end_s", &OutageWindow::end_s, "s", "end (session time), > start_s");
  return s;
}

const config::Schema<UwbReader>& reader_schema() {
  static const auto s = config::Schema<UwbReader>("UWB reader")
                            .add("name", &UwbReader::name, "reader name (the stream's site)")
                            .add("position", &UwbReader::p_G, "m", "antenna position in G (NWU)");
  return s;
}

// The YAML reader of one aiding file.
class AidingReader {
 public:
  AidingReader(std::string file, AidingConfig& out) : file_(std::move(file)), out_(out) { out_.file = file_; }

  void read(const YAML::Node& root, const std::string& prefix) {
    const std::vector<std::string> sections = {"description", "gnss", "uwb", "lpm", "baro", "insoles", "markers",
                                               "contact"};
    if (!root.IsMap()) model::throw_config_error(model::source_location(file_, root, prefix), "expected a map of sections (gnss, uwb, ...)");
    for (const auto& kv : root) {
      const std::string name = kv.first.Scalar();
      if (std::find(sections.begin(), sections.end(), name) == sections.end()) {
        model::throw_config_error(model::source_location(file_, kv.first, dotted(prefix, name)),
             "unknown section" + config::did_you_mean(name, sections) + " (known sections: " + config::join_names(sections) + ")");
      }
      if (kv.second.IsNull()) model::throw_config_error(model::source_location(file_, kv.first, dotted(prefix, name)), "no value given");
    }
    if (const YAML::Node d = root["description"]) {
      if (!d.IsScalar()) model::throw_config_error(model::source_location(file_, d, dotted(prefix, "description")), "expected a text");
      out_.description = d.Scalar();
    }
    section(root, prefix, "gnss", gnss_schema(), out_.gnss, &out_.gnss.enabled, {"outages"},
            [&](const std::string& key, const YAML::Node& v, const std::string& full) {
              if (key == "outages") out_.gnss.outages = outages(v, full);
            });
    if (root["gnss"]) {
      record(root["gnss"], "segment", dotted(prefix, "gnss"));
      record(root["gnss"], "landmark", dotted(prefix, "gnss"));
    }
    section(root, prefix, "uwb", uwb_schema(), out_.uwb, &out_.uwb.enabled, {"readers", "tags"},
            [&](const std::string& key, const YAML::Node& v, const std::string& full) {
              if (key == "readers") out_.uwb.readers = readers(v, full);
              if (key == "tags") out_.uwb.tags = mounts(v, full);
            });
    if (root["uwb"] && root["uwb"]["reference_reader"]) {
      record(root["uwb"], "reference_reader", dotted(prefix, "uwb"));
    }
    section(root, prefix, "lpm", lpm_schema(), out_.lpm, &out_.lpm.enabled, {"tags"},
            [&](const std::string&, const YAML::Node& v, const std::string& full) { out_.lpm.tags = mounts(v, full); });
    section(root, prefix, "baro", baro_schema(), out_.baro, &out_.baro.enabled, {}, nullptr);
    if (root["baro"]) {
      record(root["baro"], "segment", dotted(prefix, "baro"));
      record(root["baro"], "landmark", dotted(prefix, "baro"));
    }
    section(root, prefix, "insoles", insole_schema(), out_.insoles, &out_.insoles.enabled, {}, nullptr);
    if (root["insoles"]) {
      record(root["insoles"], "right_foot", dotted(prefix, "insoles"));
      record(root["insoles"], "left_foot", dotted(prefix, "insoles"));
    }
    section(root, prefix, "markers", marker_schema(), out_.markers, &out_.markers.enabled, {"landmarks"},
            [&](const std::string&, const YAML::Node& v, const std::string& full) {
              out_.markers.landmarks = names(v, full);
            });
    section(root, prefix, "contact", contact_schema(), out_.contact, nullptr, {}, nullptr);
    if (std::string problem = validate(out_); !problem.empty()) {
      // A cross-field rule: name the section's line.
      const std::string key = problem.substr(0, problem.find(':'));
      const std::string sect = key.substr(0, key.find_first_of(".["));
      const YAML::Node at = root[sect];
      throw ConfigError(file_, model::source_location(file_, at, "").line, model::source_location(file_, at, "").column, dotted(prefix, key),
                        problem.substr(problem.find(':') + 2));
    }
  }

 private:
  using ListHandler = std::function<void(const std::string&, const YAML::Node&, const std::string&)>;

  // Reads section `name`: the hand-parsed list keys go to `lists`, the others to the schema; an unknown key is an
  // error with did-you-mean over both. A present section is enabled unless it says otherwise.
  template <class T>
  void section(const YAML::Node& root, const std::string& prefix, const std::string& name,
               const config::Schema<T>& schema, T& out, bool* enabled, const std::vector<std::string>& list_keys,
               const ListHandler& lists) {
    const YAML::Node node = root[name];
    if (!node) return;
    const std::string full = dotted(prefix, name);
    if (!node.IsMap()) model::throw_config_error(model::source_location(file_, node, full), "expected a section (a map of key: value)");
    if (enabled != nullptr) *enabled = true;
    std::vector<std::string> known = schema_keys(schema);
    known.insert(known.end(), list_keys.begin(), list_keys.end());
    YAML::Node scalars(YAML::NodeType::Map);
    for (const auto& kv : node) {
      const std::string key = kv.first.Scalar();
      if (std::find(list_keys.begin(), list_keys.end(), key) != list_keys.end()) {
        if (kv.second.IsNull()) model::throw_config_error(model::source_location(file_, kv.first, dotted(full, key)), "no value given");
        lists(key, kv.second, dotted(full, key));
        continue;
      }
      if (std::find(known.begin(), known.end(), key) == known.end()) {
        model::throw_config_error(model::source_location(file_, kv.first, dotted(full, key)),
             "unknown key" + config::did_you_mean(key, known) + fmt::format(" (known keys in '{}': {})", full, config::join_names(known)));
      }
      scalars[kv.first] = kv.second;  // the key node itself: its mark stays for the schema's errors
    }
    schema.load(scalars, out, file_, full);
  }

  void record(const YAML::Node& sect, const std::string& key, const std::string& prefix) {
    if (const YAML::Node v = sect[key]) out_.locations.emplace_back(dotted(prefix, key), model::source_location(file_, v, dotted(prefix, key)));
  }

  void require_sequence(const YAML::Node& v, const std::string& key) const {
    if (!v.IsSequence()) model::throw_config_error(model::source_location(file_, v, key), "expected a list [ ... ]");
  }

  std::vector<OutageWindow> outages(const YAML::Node& v, const std::string& key) const {
    require_sequence(v, key);
    std::vector<OutageWindow> out;
    for (std::size_t i = 0; i < v.size(); ++i) {
      const std::string k = fmt::format("{}[{}]", key, i);
      OutageWindow w;
      if (v[i].IsSequence()) {  // [start_s, end_s]
        if (v[i].size() != 2) model::throw_config_error(model::source_location(file_, v[i], k), "expected [start_s, end_s] or {start_s, end_s}");
        YAML::Node m(YAML::NodeType::Map);
        m["start_s"] = v[i][0];
        m["end_s"] = v[i][1];
        outage_schema().load(m, w, file_, k);
      } else if (v[i].IsMap()) {
        outage_schema().load(v[i], w, file_, k);
      } else {
        model::throw_config_error(model::source_location(file_, v[i], k), "expected [start_s, end_s] or {start_s, end_s}");
      }
      if (!(w.end_s > w.start_s)) {
        model::throw_config_error(model::source_location(file_, v[i], k), fmt::format("end_s {} must be after start_s {}", w.end_s, w.start_s));
      }
      out.push_back(w);
    }
    return out;
  }

  std::vector<UwbReader> readers(const YAML::Node& v, const std::string& key) const {
    require_sequence(v, key);
    std::vector<UwbReader> out;
    for (std::size_t i = 0; i < v.size(); ++i) {
      const std::string k = fmt::format("{}[{}]", key, i);
      if (!v[i].IsMap()) model::throw_config_error(model::source_location(file_, v[i], k), "expected {name: ..., position: [x, y, z]}");
      if (!v[i]["position"]) model::throw_config_error(model::source_location(file_, v[i], k + ".position"), "missing key (required)");
      UwbReader r;
      r.name = fmt::format("R{}", i + 1);
      reader_schema().load(v[i], r, file_, k);
      for (const UwbReader& other : out) {
        if (other.name == r.name) model::throw_config_error(model::source_location(file_, v[i], k + ".name"), fmt::format("duplicate reader name '{}'", r.name));
      }
      out.push_back(r);
    }
    if (out.empty()) model::throw_config_error(model::source_location(file_, v, key), "an empty reader list (remove it for the default grid)");
    return out;
  }

  std::vector<MountConfig> mounts(const YAML::Node& v, const std::string& key) {
    require_sequence(v, key);
    std::vector<MountConfig> out;
    for (std::size_t i = 0; i < v.size(); ++i) {
      const std::string k = fmt::format("{}[{}]", key, i);
      if (!v[i].IsMap()) model::throw_config_error(model::source_location(file_, v[i], k), "expected {name, segment or landmark, lever_arm_B}");
      MountConfig m;
      m.name = fmt::format("tag{}", i + 1);
      mount_schema().load(v[i], m, file_, k);
      for (const MountConfig& other : out) {
        if (other.name == m.name) model::throw_config_error(model::source_location(file_, v[i], k + ".name"), fmt::format("duplicate tag name '{}'", m.name));
      }
      record(v[i], "segment", k);
      record(v[i], "landmark", k);
      out.push_back(m);
    }
    if (out.empty()) model::throw_config_error(model::source_location(file_, v, key), "an empty tag list (remove it for the default tag)");
    return out;
  }

  std::vector<std::string> names(const YAML::Node& v, const std::string& key) {
    require_sequence(v, key);
    std::vector<std::string> out;
    for (std::size_t i = 0; i < v.size(); ++i) {
      const std::string k = fmt::format("{}[{}]", key, i);
      if (!v[i].IsScalar()) model::throw_config_error(model::source_location(file_, v[i], k), "expected a landmark name");
      if (std::find(out.begin(), out.end(), v[i].Scalar()) != out.end()) {
        model::throw_config_error(model::source_location(file_, v[i], k), fmt::format("duplicate landmark '{}'", v[i].Scalar()));
      }
      out.push_back(v[i].Scalar());
      out_.locations.emplace_back(k, model::source_location(file_, v[i], k));
    }
    return out;
  }

  std::string file_;
  AidingConfig& out_;
};

std::string check(const std::string& problem, const std::string& section) {
  return problem.empty() ? "" : section + "." + problem;
}

}  // namespace

// ---- schemas --------------------------------------------------------------------------------------------------------

const config::Schema<GnssConfig>& gnss_schema() {
  using C = GnssConfig;
  static const auto s =
      config::Schema<C>("GNSS receiver")
          .add("enabled", &C::enabled, "simulate this sensor (default true when the section is present)")
          .add("rate_hz", &C::rate_hz, "Hz", "fix rate", {0.1, 100.0})
          .add("segment", &C::segment, "antenna segment (when no landmark)")
          .add("landmark", &C::landmark, "antenna landmark; \"\" = the segment origin")
          .add("lever_arm", &C::lever_arm_B, "m", "antenna offset from the landmark/segment origin, frame B")
          .add("sigma_h_m", &C::sigma_h_m, "m", "white position noise per horizontal axis", kNonNegative)
          .add("sigma_v_m", &C::sigma_v_m, "m", "white position noise up", kNonNegative)
          .add("markov_sigma_h_m", &C::markov_sigma_h_m, "m", "Gauss-Markov error std per horizontal axis",
               kNonNegative)
          .add("markov_sigma_v_m", &C::markov_sigma_v_m, "m", "Gauss-Markov error std up", kNonNegative)
          .add("markov_tau_s", &C::markov_tau_s, "s", "Gauss-Markov correlation time", {1e-3, 1e9})
          .add("reported_std_scale", &C::reported_std_scale, "1", "reported std / configured total std",
               {1e-3, 1e3})
          .add("velocity", &C::velocity, "add the Doppler velocity channels vn, ve, vu")
          .add("velocity_sigma_mps", &C::velocity_sigma_mps, "m/s", "velocity white noise per axis", kNonNegative)
          .add("latency_s", &C::latency_s, "s", "arrival minus time of validity", {0.0, 10.0})
          .add("outage_rate_per_min", &C::outage_rate_per_min, "1/min", "random outages per minute; 0 = none",
               {0.0, 600.0})
          .add("outage_mean_duration_s", &C::outage_mean_duration_s, "s", "mean random outage duration",
               {1e-3, 1e6})
          .add("multipath_rate_per_min", &C::multipath_rate_per_min, "1/min", "multipath jumps per minute",
               {0.0, 600.0})
          .add("multipath_mean_duration_s", &C::multipath_mean_duration_s, "s", "mean multipath duration",
               {1e-3, 1e6})
          .add("multipath_sigma_h_m", &C::multipath_sigma_h_m, "m", "jump offset std per horizontal axis",
               kNonNegative)
          .add("multipath_sigma_v_m", &C::multipath_sigma_v_m, "m", "jump offset std up", kNonNegative)
          .add("multipath_reported", &C::multipath_reported, "the reported std includes the jump's sigma");
  return s;
}

const config::Schema<UwbConfig>& uwb_schema() {
  using C = UwbConfig;
  static const auto s =
      config::Schema<C>("UWB positioning")
          .add("enabled", &C::enabled, "simulate this sensor (default true when the section is present)")
          .add("mode", &C::mode, "range: two-way ranges; tdoa: differences to the reference reader",
               {"range", "tdoa"})
          .add("rate_hz", &C::rate_hz, "Hz", "epochs per tag", {0.1, 1000.0})
          .add("grid_nx", &C::grid_nx, "readers", "default grid: readers along north", {1, 100})
          .add("grid_ny", &C::grid_ny, "readers", "default grid: readers along west", {1, 100})
          .add("area_x_m", &C::area_x_m, "m", "default grid: extent along north", kNonNegative)
          .add("area_y_m", &C::area_y_m, "m", "default grid: extent along west", kNonNegative)
          .add("area_centre", &C::area_centre_G, "m", "default grid: centre (z = reader height)")
          .add("reference_reader", &C::reference_reader, "tdoa: reference reader name; \"\" = the first")
          .add("sigma_m", &C::sigma_m, "m", "white noise per range (per difference in tdoa)", kNonNegative)
          .add("nlos_probability", &C::nlos_probability, "1", "NLOS probability, line of sight free", kProbability)
          .add("nlos_probability_occluded", &C::nlos_probability_occluded, "1",
               "NLOS probability when the body blocks the line of sight", kProbability)
          .add("nlos_bias_mean_m", &C::nlos_bias_mean_m, "m", "mean of the exponential NLOS bias", {1e-6, 1e3})
          .add("body_occlusion", &C::body_occlusion, "apply the half-space body-occlusion test")
          .add("dropout_probability", &C::dropout_probability, "1", "probability that a range is lost",
               kProbability);
  return s;
}

const config::Schema<LpmConfig>& lpm_schema() {
  using C = LpmConfig;
  static const auto s =
      config::Schema<C>("LPM / RF local positioning")
          .add("enabled", &C::enabled, "simulate this sensor (default true when the section is present)")
          .add("rate_hz", &C::rate_hz, "Hz", "fixes per tag", {0.1, 1000.0})
          .add("sigma_h_m", &C::sigma_h_m, "m", "white noise per horizontal axis", kNonNegative)
          .add("sigma_v_m", &C::sigma_v_m, "m", "white noise up", kNonNegative)
          .add("latency_s", &C::latency_s, "s", "arrival minus time of validity", {0.0, 10.0})
          .add("dropout_probability", &C::dropout_probability, "1", "probability that a fix is lost", kProbability)
          .add("time_multiplexed", &C::time_multiplexed, "offset tag j's epochs by j / (rate_hz * tags)");
  return s;
}

const config::Schema<BaroConfig>& baro_schema() {
  using C = BaroConfig;
  static const auto s =
      config::Schema<C>("barometer")
          .add("enabled", &C::enabled, "simulate this sensor (default true when the section is present)")
          .add("rate_hz", &C::rate_hz, "Hz", "sample rate", {0.1, 1000.0})
          .add("segment", &C::segment, "sensor segment (when no landmark)")
          .add("landmark", &C::landmark, "sensor landmark; \"\" = the segment origin")
          .add("lever_arm", &C::lever_arm_B, "m", "offset from the landmark/segment origin, frame B")
          .add("sea_level_pressure_pa", &C::sea_level_pressure_pa, "Pa", "ISA p0 (QNH)", {1e3, 2e5})
          .add("sea_level_temperature_k", &C::sea_level_temperature_k, "K", "ISA T0", {150.0, 350.0})
          .add("lapse_rate_k_per_m", &C::lapse_rate_k_per_m, "K/m", "ISA temperature lapse rate L", {1e-6, 0.02})
          .add("noise_pa", &C::noise_pa, "Pa", "white noise per sample", kNonNegative)
          .add("offset_sigma_pa", &C::offset_sigma_pa, "Pa", "std of the constant offset per run", kNonNegative)
          .add("drift_random_walk_pa_per_sqrt_s", &C::drift_random_walk_pa_per_sqrt_s, "Pa/sqrt(s)",
               "random-walk drift", kNonNegative)
          .add("drift_rate_pa_per_s", &C::drift_rate_pa_per_s, "Pa/s", "deterministic weather trend")
          .add("resolution_pa", &C::resolution_pa, "Pa", "quantisation step; 0 = off", kNonNegative);
  return s;
}

const config::Schema<InsoleConfig>& insole_schema() {
  using C = InsoleConfig;
  static const auto s =
      config::Schema<C>("pressure insoles")
          .add("enabled", &C::enabled, "simulate this sensor (default true when the section is present)")
          .add("rate_hz", &C::rate_hz, "Hz", "sample rate", {0.1, 10000.0})
          .add("right_foot", &C::right_foot, "segment of the right insole")
          .add("left_foot", &C::left_foot, "segment of the left insole")
          .add("force_noise_n", &C::force_noise_n, "N", "white noise of the loaded force", kNonNegative)
          .add("cop_noise_m", &C::cop_noise_m, "m", "white noise per CoP axis", kNonNegative)
          .add("force_threshold_n", &C::force_threshold_n, "N", "below: reported as 0 (unloaded)", kNonNegative);
  return s;
}

const config::Schema<MarkerConfig>& marker_schema() {
  using C = MarkerConfig;
  static const auto s =
      config::Schema<C>("optical markers")
          .add("enabled", &C::enabled, "simulate this sensor (default true when the section is present)")
          .add("rate_hz", &C::rate_hz, "Hz", "camera frame rate", {0.1, 10000.0})
          .add("noise_m", &C::noise_m, "m", "white noise per axis", kNonNegative)
          .add("occlusion_fraction", &C::occlusion_fraction, "1", "long-run occluded fraction per marker",
               {0.0, 0.99})
          .add("occlusion_mean_duration_s", &C::occlusion_mean_duration_s, "s", "mean gap duration", {1e-4, 1e4});
  return s;
}

const config::Schema<ContactParams>& contact_schema() {
  using C = ContactParams;
  static const auto s =
      config::Schema<C>("contact truth")
          .add("floor_z_m", &C::floor_z_m, "m", "floor plane height in G")
          .add("height_threshold_m", &C::height_threshold_m, "m", "contact: height above the floor below this",
               {1e-6, 1.0})
          .add("speed_threshold_mps", &C::speed_threshold_mps, "m/s", "contact: speed below this", {1e-6, 100.0})
          .add("raised_ground", &C::raised_ground,
               "off the floor, the lowest candidate is the ground (contact there: also not in free fall); false: "
               "the floor plane only");
  return s;
}

// ---- loading --------------------------------------------------------------------------------------------------------

model::SourceLocation AidingConfig::where(const std::string& key) const {
  for (const auto& [k, loc] : locations) {
    if (k == key) return loc;
  }
  return {file, 0, 0, key};
}

AidingConfig load_aiding_config(const YAML::Node& node, const std::string& file, const std::string& prefix) {
  AidingConfig c;
  AidingReader(file, c).read(node, prefix);
  return c;
}

AidingConfig load_aiding_file(const std::string& path) { return load_aiding_config(config::load_file(path), path); }

std::string aiding_preset_dir() { return std::string(KINETRACK_SOURCE_DIR) + "/sim/aiding/presets"; }

std::vector<std::string> aiding_preset_names() {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(aiding_preset_dir(), ec)) {
    if (e.path().extension() == ".yaml") names.push_back(e.path().stem().string());
  }
  std::sort(names.begin(), names.end());
  return names;
}

AidingConfig load_aiding_preset(const std::string& name_or_path) {
  const bool is_path = name_or_path.find('/') != std::string::npos || name_or_path.ends_with(".yaml");
  if (is_path) return load_aiding_file(name_or_path);
  const std::string path = aiding_preset_dir() + "/" + name_or_path + ".yaml";
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    const std::vector<std::string> names = aiding_preset_names();
    throw ConfigError(name_or_path, 0, 0, "",
                      fmt::format("no aiding preset '{}' in {}{} (available: {})", name_or_path, aiding_preset_dir(),
                                  config::did_you_mean(name_or_path, names), config::join_names(names)));
  }
  return load_aiding_file(path);
}

std::string validate(const AidingConfig& c) {
  if (auto p = check(gnss_schema().validate(c.gnss), "gnss"); !p.empty()) return p;
  for (std::size_t i = 0; i < c.gnss.outages.size(); ++i) {
    if (!(c.gnss.outages[i].end_s > c.gnss.outages[i].start_s)) {
      return fmt::format("gnss.outages[{}]: end_s must be after start_s", i);
    }
  }
  if (auto p = check(uwb_schema().validate(c.uwb), "uwb"); !p.empty()) return p;
  if (auto p = check(lpm_schema().validate(c.lpm), "lpm"); !p.empty()) return p;
  if (auto p = check(baro_schema().validate(c.baro), "baro"); !p.empty()) return p;
  if (auto p = check(insole_schema().validate(c.insoles), "insoles"); !p.empty()) return p;
  if (auto p = check(marker_schema().validate(c.markers), "markers"); !p.empty()) return p;
  if (auto p = check(contact_schema().validate(c.contact), "contact"); !p.empty()) return p;
  if (c.uwb.mode == "tdoa" && c.uwb.readers.size() == 1) return "uwb.readers: tdoa needs at least 2 readers";
  if (c.uwb.mode == "tdoa" && c.uwb.readers.empty() && c.uwb.grid_nx * c.uwb.grid_ny < 2) {
    return "uwb.grid_nx: tdoa needs at least 2 readers";
  }
  if (!c.uwb.reference_reader.empty() && !c.uwb.readers.empty()) {
    const bool found = std::any_of(c.uwb.readers.begin(), c.uwb.readers.end(),
                                   [&](const UwbReader& r) { return r.name == c.uwb.reference_reader; });
    if (!found) return fmt::format("uwb.reference_reader: no reader '{}'", c.uwb.reference_reader);
  }
  return "";
}

// ---- names ------------------------------------------------------------------------------------------------------------

model::SegmentIndex resolve_segment(const model::SkeletonModel& model, const AidingConfig& config,
                                    const std::string& key, const std::string& name) {
  if (const auto s = model.find_segment(name)) return *s;
  std::vector<std::string> names;
  for (const model::Segment& s : model.segments()) names.push_back(s.name);
  model::throw_config_error(config.where(key), fmt::format("unknown segment '{}' in model '{}'{}", name, model.name(),
                                      config::did_you_mean(name, names)));
}

model::LandmarkIndex resolve_landmark(const model::SkeletonModel& model, const AidingConfig& config,
                                      const std::string& key, const std::string& name) {
  if (const auto l = model.find_landmark(name)) return *l;
  std::vector<std::string> names;
  for (const model::Landmark& l : model.landmarks()) names.push_back(l.name);
  model::throw_config_error(config.where(key), fmt::format("unknown landmark '{}' in model '{}'{}", name, model.name(),
                                      config::did_you_mean(name, names)));
}

ResolvedMount resolve_mount(const model::SkeletonModel& model, const AidingConfig& config, const std::string& key,
                            const MountConfig& mount) {
  ResolvedMount r;
  r.name = mount.name;
  if (!mount.landmark.empty()) {
    const model::Landmark& l = model.landmark(resolve_landmark(model, config, key + ".landmark", mount.landmark));
    r.segment = l.segment;
    r.r_B = l.p_B + mount.lever_arm_B;
  } else {
    r.segment = resolve_segment(model, config, key + ".segment", mount.segment);
    r.r_B = mount.lever_arm_B;
  }
  return r;
}

std::vector<std::string> default_marker_landmarks(const model::SkeletonModel& model) {
  static const char* const kLabSet[] = {
      "RightASIS", "LeftASIS", "RightPSIS", "LeftPSIS", "RightLateralFemoralEpicondyle",
      "LeftLateralFemoralEpicondyle", "RightLateralMalleolus", "LeftLateralMalleolus", "RightHeel", "LeftHeel",
      "RightToeTip", "LeftToeTip", "C7", "RightAcromion", "LeftAcromion", "RightLateralHumeralEpicondyle",
      "LeftLateralHumeralEpicondyle", "RightRadialStyloid", "LeftRadialStyloid", "HeadTop"};
  std::vector<std::string> out;
  for (const char* n : kLabSet) {
    if (model.find_landmark(n)) out.emplace_back(n);
  }
  return out;
}

}  // namespace kt::sim::aiding
