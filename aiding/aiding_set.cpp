#include "aiding/aiding_set.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>

#include "aiding/uwb.h"
#include "config/config.h"

namespace kt::aiding {

namespace {

// The framework's scalar keys, read by one schema.
struct FrameworkKeys {
  std::string type;
  std::string plugin;
  std::string name;
  std::string stream;
  std::string segment;
  std::string landmark;
  Eigen::Vector3d lever_arm = Eigen::Vector3d::Zero();
  double time_offset_s = 0.0;
  double latency_s = 0.0;
  double gate_probability = 0.999;
  bool enabled = true;
};

const config::Schema<FrameworkKeys>& framework_schema() {
  static const auto s =
      config::Schema<FrameworkKeys>("aiding module instance (framework keys)")
          .add("type", &FrameworkKeys::type, "module type (registered, or registered by `plugin`)")
          .add("plugin", &FrameworkKeys::plugin, "shared library to load first (relative to the YAML file)")
          .add("name", &FrameworkKeys::name, "instance name (default: the type)")
          .add("stream", &FrameworkKeys::stream, "stream consumed (default: the instance name)")
          .add("segment", &FrameworkKeys::segment, "mount segment (default: device metadata / the host's first)")
          .add("landmark", &FrameworkKeys::landmark, "mount landmark of the segment, or empty")
          .add("lever_arm", &FrameworkKeys::lever_arm, "m", "mount lever arm in the segment frame B",
               {-100.0, 100.0})
          .add("time_offset_s", &FrameworkKeys::time_offset_s, "s", "t_valid = t_stamp + time_offset_s",
               {-3600.0, 3600.0})
          .add("latency_s", &FrameworkKeys::latency_s, "s", "arrival = t_valid + latency_s", {0.0, 10.0})
          .add("gate_probability", &FrameworkKeys::gate_probability, "1",
               "chi^2 gate probability of every channel; 0 = no gating", {0.0, 0.999999999})
          .add("enabled", &FrameworkKeys::enabled, "use this instance at all");
  return s;
}

const std::vector<std::string>& scalar_keys() {
  static const std::vector<std::string> k = {"type",    "plugin",        "name",      "stream",
                                             "segment", "landmark",      "lever_arm", "time_offset_s",
                                             "latency_s", "gate_probability", "enabled"};
  return k;
}

[[noreturn]] void fail_at(const YAML::Node& at, const std::string& file, const std::string& key,
                          const std::string& message) {
  const YAML::Mark m = at.Mark();
  if (m.is_null()) throw config::ConfigError(file, 0, 0, key, message);
  throw config::ConfigError(file, m.line + 1, m.column + 1, key, message);
}

std::vector<std::string> read_names(const YAML::Node& v, const std::string& file, const std::string& key) {
  std::vector<std::string> out;
  if (v.IsScalar()) {
    out.push_back(v.Scalar());
    return out;
  }
  if (!v.IsSequence()) fail_at(v, file, key, "expected a list of phase labels, e.g. [motion, hold]");
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!v[i].IsScalar() || v[i].Scalar().empty())
      fail_at(v[i], file, fmt::format("{}[{}]", key, i), "expected a phase label");
    out.push_back(v[i].Scalar());
  }
  return out;
}

}  // namespace

InstanceConfig parse_instance(const YAML::Node& entry, const std::string& file, const std::string& prefix,
                              Registry& registry, YAML::Node& module_node) {
  if (!entry.IsMap()) fail_at(entry, file, prefix, "expected a map (type: ..., and the module's keys)");
  InstanceConfig c;
  c.file = file;
  c.prefix = prefix;
  c.line = entry.Mark().is_null() ? 0 : entry.Mark().line + 1;
  c.column = entry.Mark().is_null() ? 0 : entry.Mark().column + 1;
  YAML::Node framework(YAML::NodeType::Map);
  module_node = YAML::Node(YAML::NodeType::Map);
  bool has_latency = false;
  YAML::Node type_node;
  for (const auto& kv : entry) {
    const YAML::Node& k = kv.first;
    if (!k.IsScalar()) fail_at(k, file, prefix, "a key must be a plain name");
    const std::string& key = k.Scalar();
    if (std::find(scalar_keys().begin(), scalar_keys().end(), key) != scalar_keys().end()) {
      framework.force_insert(k, kv.second);
      if (key == "latency_s") has_latency = true;
      if (key == "segment" || key == "landmark" || key == "lever_arm") c.has_mount = true;
      if (key == "type") type_node = kv.first;
    } else if (key == "phases") {
      c.phases = read_names(kv.second, file, prefix + ".phases");
    } else if (key == "disabled_phases") {
      c.disabled_phases = read_names(kv.second, file, prefix + ".disabled_phases");
    } else {
      module_node.force_insert(k, kv.second);
    }
  }
  FrameworkKeys f;
  framework_schema().load(framework, f, file, prefix);
  if (!f.plugin.empty()) {
    std::filesystem::path p(f.plugin);
    if (p.is_relative() && !file.empty()) {
      const std::filesystem::path beside = std::filesystem::path(file).parent_path() / p;
      if (std::filesystem::exists(beside)) p = beside;
    }
    c.plugin = p.string();
    std::vector<std::string> types;
    try {
      types = registry.load_plugin(c.plugin);
    } catch (const PluginError& e) {
      fail_at(entry["plugin"], file, prefix + ".plugin", e.what());
    }
    if (f.type.empty()) {
      if (types.size() != 1)
        fail_at(entry["plugin"], file, prefix + ".type",
                fmt::format("the plugin registers {} types ({}): name one with `type:`", types.size(),
                            config::join_names(types)));
      f.type = types.front();
    }
  }
  if (f.type.empty()) fail_at(entry, file, prefix + ".type", "missing key `type` (or `plugin`)");
  if (!registry.has(f.type)) {
    fail_at(type_node ? entry["type"] : entry, file, prefix + ".type",
            fmt::format("unknown aiding module type '{}'{} (registered: {}; a third-party type needs `plugin:`)",
                        f.type, config::did_you_mean(f.type, registry.types()), config::join_names(registry.types())));
  }
  c.type = f.type;
  c.name = f.name.empty() ? f.type : f.name;
  c.stream = f.stream.empty() ? c.name : f.stream;
  c.mount = MountSpec{f.segment, f.landmark, f.lever_arm};
  c.time_offset_s = f.time_offset_s;
  if (has_latency) c.latency_s = f.latency_s;
  c.gate_probability = f.gate_probability;
  c.enabled = f.enabled;
  return c;
}

// ---------------------------------------------------------------------------------------------------------------

struct AidingSet::Instance {
  InstanceConfig config;
  std::unique_ptr<Module> module;
  bool bound = false;
  StreamDescription stream;
  MountHandle mount;
  Duration offset{0};
  Duration latency{0};
  std::vector<eskf::ChannelId> channels;
  std::uint64_t samples = 0, disabled = 0, too_late = 0;
};

class AidingSet::SetupImpl final : public Setup {
 public:
  SetupImpl(AidingSet& set, Instance& inst, Host& host) : set_(set), inst_(inst), host_(host) {}
  eskf::State& state() override { return host_.filter().state(); }
  std::string instance_name() const override { return inst_.config.name; }
  Channel add_channel(const std::string& name, int dof) override {
    const eskf::ChannelId id = host_.filter().add_channel(inst_.config.name + "." + name, dof,
                                                          inst_.config.gate_probability);
    inst_.channels.push_back(id);
    return Channel{id};
  }
  Channel add_ungated_channel(const std::string& name, int dof) override {
    const eskf::ChannelId id = host_.filter().add_channel(inst_.config.name + "." + name, dof, 0.0);
    inst_.channels.push_back(id);
    return Channel{id};
  }
  Host& host() override { return host_; }
  LocalFrame& frame() override { return set_.frame_; }
  MountHandle mount() const override { return inst_.mount; }

 private:
  AidingSet& set_;
  Instance& inst_;
  Host& host_;
};

class AidingSet::ContextImpl final : public Context {
 public:
  ContextImpl(AidingSet& set, Instance& inst, Host& host, Timestamp t, bool replaying)
      : set_(set), inst_(inst), host_(host), t_(t), replaying_(replaying) {}
  Host& host() override { return host_; }
  LocalFrame& frame() override { return set_.frame_; }
  MountHandle mount() const override { return inst_.mount; }
  Timestamp time() const override { return t_; }
  bool replaying() const override { return replaying_; }

 private:
  AidingSet& set_;
  Instance& inst_;
  Host& host_;
  Timestamp t_;
  bool replaying_;
};

AidingSet::AidingSet(Registry& registry) : registry_(&registry) {}
AidingSet::~AidingSet() = default;

void AidingSet::load(const YAML::Node& list, const std::string& file, const std::string& prefix) {
  if (!list.IsDefined() || list.IsNull()) return;
  if (!list.IsSequence()) fail_at(list, file, prefix, "expected a list of module entries (- type: gnss ...)");
  for (std::size_t i = 0; i < list.size(); ++i) {
    YAML::Node module_node;
    InstanceConfig c = parse_instance(list[i], file, fmt::format("{}[{}]", prefix, i), *registry_, module_node);
    for (const auto& other : instances_) {
      if (other->config.name == c.name)
        fail_at(list[i], file, c.prefix + ".name",
                fmt::format("instance name '{}' is already used by {} (set `name:`)", c.name, other->config.prefix));
    }
    add(std::move(c), module_node);
  }
}

int AidingSet::add(InstanceConfig config, const YAML::Node& module_node) {
  if (!registry_->has(config.type))
    throw config::ConfigError(config.file, config.line, config.column, config.prefix + ".type",
                              "unknown aiding module type '" + config.type + "'");
  std::unique_ptr<Module> m = registry_->create(config.type);
  const YAML::Node node = module_node.IsDefined() && !module_node.IsNull() ? module_node
                                                                           : YAML::Node(YAML::NodeType::Map);
  m->configure(node, config.file, config.prefix);
  return add(std::move(config), std::move(m));
}

int AidingSet::add(InstanceConfig config, std::unique_ptr<Module> module) {
  if (host_ != nullptr) throw std::logic_error("AidingSet::add after setup()");
  if (config.name.empty()) config.name = config.type;
  if (config.stream.empty()) config.stream = config.name;
  auto inst = std::make_unique<Instance>();
  inst->config = std::move(config);
  inst->module = std::move(module);
  instances_.push_back(std::move(inst));
  return size() - 1;
}

const InstanceConfig& AidingSet::config(int i) const { return instances_.at(static_cast<std::size_t>(i))->config; }
Module& AidingSet::module(int i) { return *instances_.at(static_cast<std::size_t>(i))->module; }
const Module& AidingSet::module(int i) const { return *instances_.at(static_cast<std::size_t>(i))->module; }
bool AidingSet::bound(int i) const { return instances_.at(static_cast<std::size_t>(i))->bound; }

int AidingSet::find_stream(const std::string& stream) const {
  for (std::size_t i = 0; i < instances_.size(); ++i)
    if (instances_[i]->config.stream == stream) return static_cast<int>(i);
  return -1;
}

void AidingSet::bind(int i, const StreamDescription& stream) {
  Instance& inst = *instances_.at(static_cast<std::size_t>(i));
  const InstanceConfig& c = inst.config;
  try {
    inst.module->bind(stream);
  } catch (const config::ConfigError&) {
    throw;
  } catch (const std::exception& e) {
    throw config::ConfigError(c.file, c.line, c.column, c.prefix,
                              fmt::format("{} '{}' cannot use stream '{}': {}", c.type, c.name, stream.name, e.what()));
  }
  inst.stream = stream;
  inst.bound = true;
  inst.offset = duration_from_seconds(c.time_offset_s);
  inst.latency = duration_from_seconds(c.latency_s ? *c.latency_s : inst.module->default_latency_s(stream));
  if (inst.latency < Duration(0)) inst.latency = Duration(0);
  if (!c.has_mount) inst.config.mount = inst.module->default_mount(stream);
}

void AidingSet::setup(Host& host) {
  if (host_ != nullptr) throw std::logic_error("AidingSet::setup called twice");
  for (auto& p : instances_) {
    Instance& inst = *p;
    const InstanceConfig& c = inst.config;
    if (!c.enabled) continue;
    if (!inst.bound) {
      throw config::ConfigError(c.file, c.line, c.column, c.prefix + ".stream",
                                fmt::format("{} '{}': no stream '{}' in the input", c.type, c.name, c.stream));
    }
    std::string error;
    inst.mount = host.resolve_mount(c.mount, error);
    if (!inst.mount.valid()) {
      throw config::ConfigError(c.file, c.line, c.column, c.prefix + ".segment",
                                fmt::format("{} '{}': cannot mount on {}: {}", c.type, c.name, host.host_name(), error));
    }
  }
  host_ = &host;
  for (auto& p : instances_) {
    if (!p->config.enabled) continue;
    SetupImpl s(*this, *p, host);
    p->module->setup(s);
  }
}

Timestamp AidingSet::validity(int i, Timestamp t_stamp) const {
  return t_stamp + instances_.at(static_cast<std::size_t>(i))->offset;
}
Timestamp AidingSet::arrival(int i, Timestamp t_valid) const {
  return t_valid + instances_.at(static_cast<std::size_t>(i))->latency;
}
Duration AidingSet::latency(int i) const { return instances_.at(static_cast<std::size_t>(i))->latency; }
Duration AidingSet::max_latency() const {
  Duration d{0};
  for (const auto& p : instances_) d = std::max(d, p->latency);
  return d;
}

bool AidingSet::active(int i, Timestamp t) const {
  const InstanceConfig& c = instances_.at(static_cast<std::size_t>(i))->config;
  if (!c.enabled) return false;
  for (const PhaseWindow& w : phases_) {
    if (!w.contains(t)) continue;
    if (std::find(c.disabled_phases.begin(), c.disabled_phases.end(), w.label) != c.disabled_phases.end())
      return false;
  }
  if (c.phases.empty()) return true;
  for (const PhaseWindow& w : phases_) {
    if (w.contains(t) && std::find(c.phases.begin(), c.phases.end(), w.label) != c.phases.end()) return true;
  }
  return false;
}

void AidingSet::propagate(double dt_s, eskf::State& state, eskf::Transition& F) {
  for (auto& p : instances_)
    if (p->config.enabled && p->bound) p->module->propagate(dt_s, state, F);
}

void AidingSet::process(int i, const Sample& sample, bool replaying) {
  if (host_ == nullptr) throw std::logic_error("AidingSet::process before setup()");
  Instance& inst = *instances_.at(static_cast<std::size_t>(i));
  if (!active(i, sample.t)) {
    ++inst.disabled;
    return;
  }
  ++inst.samples;
  ContextImpl ctx(*this, inst, *host_, sample.t, replaying);
  inst.module->process(sample, ctx);
}

void AidingSet::count_too_late(int i) { ++instances_.at(static_cast<std::size_t>(i))->too_late; }

void AidingSet::save(Memory& m) const {
  m.modules.resize(instances_.size());
  m.samples.resize(instances_.size());
  m.disabled.resize(instances_.size());
  for (std::size_t i = 0; i < instances_.size(); ++i) {
    instances_[i]->module->save(m.modules[i]);
    m.samples[i] = instances_[i]->samples;
    m.disabled[i] = instances_[i]->disabled;
  }
}

void AidingSet::restore(const Memory& m) {
  for (std::size_t i = 0; i < instances_.size() && i < m.modules.size(); ++i) {
    instances_[i]->module->restore(m.modules[i]);
    instances_[i]->samples = m.samples[i];
    instances_[i]->disabled = m.disabled[i];
  }
}

std::vector<InstanceReport> AidingSet::report() const {
  std::vector<InstanceReport> out;
  for (const auto& p : instances_) {
    InstanceReport r;
    r.name = p->config.name;
    r.type = p->config.type;
    r.samples = p->samples;
    r.disabled = p->disabled;
    r.too_late = p->too_late;
    if (host_ != nullptr)
      for (eskf::ChannelId c : p->channels) r.channels.push_back(host_->filter().stats(c));
    r.counters = p->module->counters();
    r.latency_s = to_seconds(p->latency);
    r.time_offset_s = p->config.time_offset_s;
    out.push_back(std::move(r));
  }
  return out;
}

std::vector<std::string> AidingSet::summary() const {
  std::vector<std::string> lines;
  for (const InstanceReport& r : report()) {
    std::string s = fmt::format("{} ({}): {} samples", r.name, r.type, r.samples);
    if (r.disabled) s += fmt::format(", {} outside its phases", r.disabled);
    if (r.too_late) s += fmt::format(", {} too late", r.too_late);
    for (const eskf::ChannelStats& c : r.channels) {
      s += fmt::format("; {} {} accepted, {} gated", c.name, c.accepted, c.rejected_gate);
      if (c.rejected_nonfinite + c.rejected_numerical)
        s += fmt::format(", {} invalid", c.rejected_nonfinite + c.rejected_numerical);
      if (c.accepted) s += fmt::format(", mean NIS {:.2f} (dof {})", c.mean_nis(), c.dof);
    }
    for (const Counter& k : r.counters) s += fmt::format("; {} {}", k.name, k.value);
    lines.push_back(std::move(s));
  }
  return lines;
}

StreamDescription describe_stream(const io::StreamInfo& s) {
  StreamDescription d;
  d.name = s.name;
  d.type = s.type;
  d.site = s.site;
  d.channel_names = s.channel_names;
  d.channel_units = s.channel_units;
  d.device = s.device;
  return d;
}

AidingStream merge_streams(const std::vector<const AidingStream*>& in,
                           const std::vector<std::vector<std::string>>& channel_names, StreamDescription info,
                           MergeFlags flags) {
  std::map<Timestamp, std::size_t> rows;
  for (const AidingStream* s : in)
    for (Timestamp t : s->t) rows.emplace(t, 0);
  std::size_t k = 0;
  for (auto& [t, row] : rows) row = k++;
  info.channel_names.clear();
  info.channel_units.clear();
  for (std::size_t i = 0; i < in.size(); ++i)
    for (std::size_t c = 0; c < in[i]->channels(); ++c) {
      info.channel_names.push_back(channel_names[i][c]);
      info.channel_units.push_back(c < in[i]->info.channel_units.size() ? in[i]->info.channel_units[c] : "");
    }
  AidingStream out;
  out.info = std::move(info);
  const std::size_t width = out.info.channel_names.size();
  out.t.reserve(rows.size());
  for (const auto& [t, row] : rows) out.t.push_back(t);
  out.values.assign(rows.size() * width, std::nan(""));
  out.flags.assign(rows.size(), 0u);
  std::size_t col = 0;
  std::uint64_t unmerged = 0;
  for (const AidingStream* s : in) {
    const std::size_t n = s->channels();
    for (std::size_t j = 0; j < s->size(); ++j) {
      const std::size_t row = rows.at(s->t[j]);
      for (std::size_t c = 0; c < n; ++c) out.values[row * width + col + c] = s->values[j * n + c];
      if (flags != MergeFlags::kPerChannelNlos || j >= s->flags.size() || s->flags[j] == 0) continue;
      for (std::size_t c = 0; c < n; ++c) {
        if (!uwb_channel_flagged(s->flags[j], static_cast<int>(c))) continue;
        if (col + c < static_cast<std::size_t>(kUwbReaderFlagCount))
          out.flags[row] |= 1u << (kUwbReaderFlagBase + static_cast<int>(col + c));
        else
          ++unmerged;
      }
    }
    col += n;
  }
  if (unmerged > 0) out.info.device["nlos_flags_unmerged"] = unmerged;
  return out;
}

namespace {

std::string device_string(const nlohmann::json& d, const char* key) {
  return d.is_object() && d.contains(key) && d[key].is_string() ? d[key].get<std::string>() : std::string();
}

}  // namespace

bool is_uwb_reader_stream(const StreamDescription& d) {
  return (d.type == "uwb_range" || d.type == "uwb_tdoa") && !device_string(d.device, "reader").empty();
}

std::string uwb_merged_stream_name(const StreamDescription& d) { return "uwb_" + device_string(d.device, "tag"); }

std::vector<AidingStream> merge_uwb_reader_streams(const std::vector<AidingStream>& streams) {
  // Key: tag and type (ordered: the merged streams come out in that order, as nav_run always had them); the members
  // in input order.
  std::map<std::string, std::vector<std::size_t>> tags;
  for (std::size_t k = 0; k < streams.size(); ++k)
    if (is_uwb_reader_stream(streams[k].info))
      tags[device_string(streams[k].info.device, "tag") + "\n" + streams[k].info.type].push_back(k);
  std::vector<AidingStream> out;
  for (const auto& [key, members] : tags) {
    const StreamDescription& first = streams[members.front()].info;
    const bool tdoa = first.type == "uwb_tdoa";
    StreamDescription info;
    info.name = uwb_merged_stream_name(first);
    info.type = first.type;
    info.site = device_string(first.device, "tag_segment");
    info.device = nlohmann::json::object();
    for (const char* k : {"model", "mode", "tag", "tag_segment", "tag_r_B", "reference_reader", "reference_p_G"})
      if (first.device.contains(k)) info.device[k] = first.device[k];
    info.device["readers"] = nlohmann::json::array();
    std::vector<const AidingStream*> in;
    std::vector<std::vector<std::string>> names;
    for (std::size_t k : members) {
      const StreamDescription& d = streams[k].info;
      const std::string reader = device_string(d.device, "reader");
      info.device["readers"].push_back({{"name", reader}, {"p_G", d.device.value("reader_p_G", nlohmann::json())}});
      in.push_back(&streams[k]);
      // One channel per reader stream; a further channel (none is written today) keeps its own name after it.
      std::vector<std::string> n;
      for (std::size_t c = 0; c < streams[k].channels(); ++c)
        n.push_back(std::string(tdoa ? "tdoa_" : "range_") + reader + (c == 0 ? "" : "_" + d.channel_names[c]));
      names.push_back(std::move(n));
    }
    out.push_back(merge_streams(in, names, info, MergeFlags::kPerChannelNlos));
  }
  return out;
}

}  // namespace kt::aiding
