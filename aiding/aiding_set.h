#pragma once
// The aiding framework: a host's set of configured module instances, and everything it does for each of them.
//
// YAML (docs/aiding_plugins.md): a list, each entry one instance,
//   aiding:
//     - type: gnss                 # a registered type, or one the plugin registers
//       plugin: lib/libmine.so     # optional: dlopen this first (relative to the YAML file's folder)
//       name: gnss                 # instance name (default: the type); channels are "<name>.<model>"
//       stream: gnss               # the stream it consumes (default: the name)
//       segment: Head              # mount: segment, landmark, lever arm (m, segment frame B); absent: the
//       landmark: ""               #   module's default from the device metadata, else the host's first segment
//       lever_arm: [0, 0.18, 0]
//       time_offset_s: 0           # t_valid = t_stamp + time_offset_s (a device clock offset)
//       latency_s: 0.05            # arrival = t_valid + latency_s; absent: the device metadata's, else 0
//       gate_probability: 0.999    # chi^2 gate of every channel of the instance; 0 = no gate
//       enabled: true
//       phases: [motion, hold]     # only inside these phases (recording phase events); absent: always
//       disabled_phases: [npose]   # never inside these
//       ...                        # the module's own keys (its schema)
// Errors are config::ConfigError with file:line:column and the key ("nav.yaml:7:5: aiding[1].sigma_h: unknown key;
// did you mean 'sigma_h_m'?").
//
// Time: the host asks validity() and arrival() of each raw sample; it applies the sample at its validity time
// (engine/nav rewinds and replays when it arrives late) and calls process().
#include <yaml-cpp/yaml.h>

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "aiding/aiding_csv.h"
#include "aiding/geodetic.h"
#include "aiding/module.h"
#include "aiding/registry.h"
#include "io/recording.h"

namespace kt::aiding {

// A labelled time window of the session (a recording's phase).
struct PhaseWindow {
  std::string label;
  Timestamp start;
  Timestamp end = Timestamp::invalid();  // invalid: open to the end
  bool contains(Timestamp t) const { return t >= start && (!end.is_valid() || t < end); }
};

// The framework's keys of one entry.
struct InstanceConfig {
  std::string type;
  std::string plugin;  // resolved path, or ""
  std::string name;
  std::string stream;
  bool has_mount = false;  // any of segment / landmark / lever_arm given
  MountSpec mount;
  double time_offset_s = 0.0;
  std::optional<double> latency_s;  // absent: the module's default (device metadata)
  double gate_probability = 0.999;
  bool enabled = true;
  std::vector<std::string> phases;
  std::vector<std::string> disabled_phases;
  // Where the entry was written (for errors found later, at bind or mount time).
  std::string file;
  int line = 0;
  int column = 0;
  std::string prefix;  // "aiding[2]"
};

// Reads the framework keys of an entry and returns the module's remaining keys as a map node (their marks kept, so
// the module's schema errors name the right line). Loads `plugin` into `registry`. ConfigError on bad input.
InstanceConfig parse_instance(const YAML::Node& entry, const std::string& file, const std::string& prefix,
                              Registry& registry, YAML::Node& module_node);

// Per-instance statistics for the report.
struct InstanceReport {
  std::string name;
  std::string type;
  std::uint64_t samples = 0;           // handed to the instance
  std::uint64_t disabled = 0;          // dropped by enabled / phases
  std::uint64_t too_late = 0;          // arrived after the host's replay window (counted by the host)
  std::vector<eskf::ChannelStats> channels;
  std::vector<Counter> counters;
  double latency_s = 0.0;
  double time_offset_s = 0.0;
};

class AidingSet {
 public:
  explicit AidingSet(Registry& registry);
  ~AidingSet();
  AidingSet(const AidingSet&) = delete;
  AidingSet& operator=(const AidingSet&) = delete;

  // Parses a YAML list of entries (the `aiding:` node). ConfigError on bad input.
  void load(const YAML::Node& list, const std::string& file, const std::string& prefix = "aiding");
  // Adds one instance built in code (tests): `module_node` holds the module's own keys (may be null).
  int add(InstanceConfig config, const YAML::Node& module_node = YAML::Node());
  // Adds an instance with an already configured module.
  int add(InstanceConfig config, std::unique_ptr<Module> module);

  int size() const { return static_cast<int>(instances_.size()); }
  const InstanceConfig& config(int i) const;
  Module& module(int i);
  const Module& module(int i) const;
  // The instance consuming `stream`, or -1.
  int find_stream(const std::string& stream) const;

  // Binds instance i to its stream description (module checks channels; ConfigError at the entry's line).
  void bind(int i, const StreamDescription& stream);
  bool bound(int i) const;
  // Resolves mounts and lets each bound module add its blocks and channels. Unbound instances are an error
  // (ConfigError naming the entry: "no stream 'gnss' in the input").
  void setup(Host& host);
  bool is_setup() const { return host_ != nullptr; }

  void set_phases(std::vector<PhaseWindow> phases) { phases_ = std::move(phases); }
  LocalFrame& frame() { return frame_; }
  GeodeticFrame& geodetic() { return frame_; }

  // Time of validity and arrival of a raw sample of instance i (time stamp on the session clock).
  Timestamp validity(int i, Timestamp t_stamp) const;
  Timestamp arrival(int i, Timestamp t_valid) const;
  Duration latency(int i) const;
  Duration max_latency() const;
  // The instance takes samples at t (enabled, phases).
  bool active(int i, Timestamp t) const;

  // Process noise of every module's own blocks over dt.
  void propagate(double dt_s, eskf::State& state, eskf::Transition& F);
  // One sample of instance i, at its validity time (the host's time is sample.t). Counts a disabled sample.
  void process(int i, const Sample& sample, bool replaying);
  void count_too_late(int i);

  // Memory of every module plus the framework's counts (host checkpoints).
  struct Memory {
    std::vector<std::vector<double>> modules;
    std::vector<std::uint64_t> samples, disabled;
  };
  void save(Memory& m) const;
  void restore(const Memory& m);

  std::vector<InstanceReport> report() const;
  // Lines "gnss (gnss): 600 samples; gnss.position 590 accepted, 8 gated, mean NIS 2.9; jumps_detected 2".
  std::vector<std::string> summary() const;

 private:
  struct Instance;
  class ContextImpl;
  class SetupImpl;
  Registry* registry_;
  std::vector<std::unique_ptr<Instance>> instances_;
  std::vector<PhaseWindow> phases_;
  GeodeticFrame frame_;
  Host* host_ = nullptr;
};

// The description a module binds to, from a native recording's stream header (name, type, site, channels, device).
StreamDescription describe_stream(const io::StreamInfo& s);

// How the members' sample flags enter the merged rows (merge_streams):
//   kNone            the rows carry 0 (a member's row-wide flag has no place in a row of other members);
//   kPerChannelNlos  the UWB per-reader NLOS bits (aiding/uwb.h, "Device flags"): member channel c' that its own
//                    flags mark NLOS (its bit 8 + c', or bit 0 when it sets no per-reader bit) sets bit 8 + c of
//                    the row, c its merged column. A flagged column c >= kUwbReaderFlagCount (24) has no bit: it is
//                    counted in the merged device JSON `nlos_flags_unmerged` (absent when 0). Bit 0 stays clear
//                    (it would flag every reader of the row).
enum class MergeFlags { kNone, kPerChannelNlos };

// Merges per-device streams sampled on one schedule (UWB: one per reader; markers: one per marker) into one stream
// with a row per distinct time stamp, NaN where a stream has no sample at that time. `channel_names` gives, per
// input stream, the names of its channels in the merged stream; `info` the merged stream's name, type, site and
// device (its channel names and units are replaced); `flags` how the members' flags are carried (above).
AidingStream merge_streams(const std::vector<const AidingStream*>& in,
                           const std::vector<std::vector<std::string>>& channel_names, StreamDescription info,
                           MergeFlags flags = MergeFlags::kNone);

// UWB per-reader streams (the simulator's and a recorder's `uwb_<tag>_<reader>`: type uwb_range or uwb_tdoa, one
// channel, device JSON `tag`, `reader`, `reader_p_G`): true for such a stream (a non-empty device `reader`).
bool is_uwb_reader_stream(const StreamDescription& d);
// The merged stream a per-reader stream feeds: "uwb_<tag>".
std::string uwb_merged_stream_name(const StreamDescription& d);
// Every tag's per-reader streams among `streams` (grouped by device `tag` and type, in input order) merged into one
// stream "uwb_<tag>" (aiding/uwb.h): a channel per reader, `range_<reader>` or `tdoa_<reader>`, the device JSON
// `readers: [{name, p_G}]` plus the first stream's model, mode, tag, tag_segment, tag_r_B, reference_reader and
// reference_p_G, the site its tag_segment, each reader's NLOS flag as the row's bit 8 + i
// (MergeFlags::kPerChannelNlos). Streams that are not per-reader UWB streams are ignored.
std::vector<AidingStream> merge_uwb_reader_streams(const std::vector<AidingStream>& streams);

}  // namespace kt::aiding
