#pragma once
// The aiding plugin API (docs/aiding_plugins.md): what an aiding module is, what a host offers it, and the C entry
// point of a module built as a shared library.
//
// An aiding module (GNSS, barometer, a third party's sensor) is
//   - a configuration schema (config::Schema over its own parameter struct), read from the module's YAML entry
//     after the framework has taken the keys common to every module (aiding/aiding_set.h);
//   - one or more measurement models: free functions that build an eskf::Measurement<M> (residual r = z - h(x),
//     Jacobian blocks on the host's error blocks through PointState and on the module's own blocks, noise R);
//   - optional state blocks of its own (biases, offsets, clock terms) added to the host's eskf::State, with their
//     random-walk process noise per prediction interval;
//   - its own statistics: the framework's per-channel counts (accepted, gated, non-finite, NIS), plus counters the
//     module keeps itself (jumps detected, fixes skipped), reported by counters().
//
// The host is the estimator a module runs in: the rigid-body navigator (engine/nav) or the full-body filter
// (engine/body). A module never knows which one: it asks the host for the state of a *mount point*, a point fixed on
// a segment (the segment origin or a landmark, plus a lever arm in the segment frame B). PointState carries the
// point's position, velocity and the segment's orientation in G (NWU) with their Jacobians on the host's error
// blocks (each a 3-wide block, an SO(3) right error or an R^3 error), so a position fix is
//     r = z - p_G,   H = J_p (host blocks),   R = diag(sigma^2)
// whatever the host's state layout.
//
// What the framework does for every module (aiding/aiding_set.h): the lever arm (mount resolution), the time offset
// (t_valid = t_stamp + time_offset_s) and the latency (arrival = t_valid + latency_s; the host applies a delayed
// measurement at t_valid by rewind and replay, engine/nav/navigator.h), outlier gating (one eskf channel per
// measurement model, chi^2 gate at the module's gate_probability, with counts), and enabling or disabling per phase
// (the recording's phase events).
//
// Everything here is header-only and inline (no vtable or typeinfo lives in a Kinetrack library), so that a module
// compiled as a shared library needs only these headers plus the static kinetrack_core and kinetrack_config
// libraries (eskf::State, eskf::Filter and config::Schema): see examples/aiding_plugin/.
#include <yaml-cpp/yaml.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <span>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "engine/core/eskf.h"
#include "engine/core/state.h"
#include "engine/time/timestamp.h"

namespace kt::aiding {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

// Bumped whenever a type of this header changes layout or a virtual function changes; a plugin built against
// another version is refused at load time (see kinetrack_aiding_register below).
//   1: the first API;
//   2: Host::report_contact and ContactReport (a module's contact evidence for the host's contact detector).
inline constexpr int kApiVersion = 2;

// ---------------------------------------------------------------------------------------------------------------
// What a host exposes
// ---------------------------------------------------------------------------------------------------------------

// Any 3-wide error block of the host (an SO(3) block or an R^3 block): eskf::Measurement only needs its offset.
using Block3 = eskf::BlockRef<eskf::Rn<3>>;
inline Block3 as_block3(eskf::BlockRef<eskf::So3> b) { return Block3{b.index, b.err_offset, b.nom_offset}; }

// d(quantity)/d(dx_host) as a short list of 3 x 3 blocks on 3-wide host blocks.
struct HostJacobian {
  static constexpr int kMaxTerms = 6;
  struct Term {
    Block3 block;
    Mat3 J = Mat3::Zero();
  };
  std::array<Term, kMaxTerms> terms{};
  int size = 0;

  void add(Block3 block, const Mat3& J) {
    if (size >= kMaxTerms) throw std::length_error("aiding::HostJacobian: more than kMaxTerms blocks");
    terms[static_cast<std::size_t>(size++)] = Term{block, J};
  }
};

// A point fixed on a host segment: the landmark's position (when `landmark` is set) or the segment origin, plus
// lever_arm_B (m, in the segment frame B).
struct MountSpec {
  std::string segment;                       // a segment name of the host ("" = the host's first/only segment)
  std::string landmark;                      // a landmark of that segment, or ""
  Vec3 lever_arm_B = Vec3::Zero();           // m, segment frame B
};

struct MountHandle {
  int index = -1;
  bool valid() const { return index >= 0; }
};

// The state of a mount point at the host's current time.
struct PointState {
  Vec3 p_G = Vec3::Zero();                         // m, position of the point in G
  Vec3 v_G = Vec3::Zero();                         // m/s, its velocity in G (includes w x lever arm)
  Eigen::Quaterniond q_GB = Eigen::Quaterniond::Identity();  // orientation of the segment
  HostJacobian J_p;                                // d p_G / d dx_host
  HostJacobian J_v;                                // d v_G / d dx_host
  HostJacobian J_theta;                            // d dtheta_GB / d dx_host (right error of q_GB)
};

// Adds A * J (A: M x 3, J: the host Jacobian of a 3-vector) to the measurement's Jacobian blocks.
template <int M>
void add_host_jacobian(eskf::Measurement<M>& m, const Eigen::Matrix<double, M, 3>& A, const HostJacobian& J) {
  for (int i = 0; i < J.size; ++i) {
    const HostJacobian::Term& t = J.terms[static_cast<std::size_t>(i)];
    m.add_jacobian(t.block, Eigen::Matrix<double, M, 3>(A * t.J));
  }
}

// A module's evidence about the ground contact of the mount's segment (a pressure insole, a force plate, a foot
// switch), at the sample's time of validity. Three cases, in this order:
//   in_stance                 the segment is loaded (stance): it touches the ground, at cop_B where that is finite;
//   !in_stance && unloaded    the load is below the module's release threshold (swing): it touches nothing;
//   otherwise                 undecided (a load between the thresholds): the host decides as without the report.
// Which of the host's contact sites that means is the host's business (the full-body engine: the contact candidates
// of the segment and its distal segments, docs/contact_detection.md). A host without a contact detector ignores
// reports. A report is evidence for a short while only: the host holds each for its own time-out, so a dropout or a
// stream that stopped falls back to the host's own detection.
struct ContactReport {
  Timestamp t;                // time of validity, session clock
  bool in_stance = false;     // the module's stance decision
  bool unloaded = false;      // the load is below the release threshold: the segment touches nothing
  double force_N = std::numeric_limits<double>::quiet_NaN();  // N, the vertical load (NaN: not measured)
  Vec3 cop_B = Vec3::Constant(std::numeric_limits<double>::quiet_NaN());  // m, centre of pressure, segment frame B
};

// The local geodetic frame every module shares: G (NWU) tangent at an origin, through GeographicLib's
// LocalCartesian (ENU) rotated to NWU (aiding/geodetic.h implements it). The origin is configured, taken from the
// recording, or set by the first GNSS fix.
class LocalFrame {
 public:
  virtual ~LocalFrame() = default;
  virtual bool has_origin() const = 0;
  // Latitude, longitude (deg, WGS-84) and ellipsoidal height (m).
  virtual void set_origin(double lat_deg, double lon_deg, double h_m) = 0;
  virtual Eigen::Vector3d origin_lla_deg() const = 0;
  // (lat deg, lon deg, h m) -> p_G (m), and back. Requires has_origin().
  virtual Vec3 to_G(const Eigen::Vector3d& lla_deg) const = 0;
  virtual Eigen::Vector3d to_lla_deg(const Vec3& p_G) const = 0;
};

// The estimator a module runs in (engine/nav: one rigid segment; engine/body: the body's segments).
class Host {
 public:
  virtual ~Host() = default;
  virtual std::string host_name() const = 0;
  // Resolves a mount once, at setup. An invalid handle with `error` set ("unknown segment 'Haed'; did you mean
  // 'Head'?") when the host has no such segment or landmark.
  virtual MountHandle resolve_mount(const MountSpec& mount, std::string& error) = 0;
  // The mount point at the host's current time (the time of validity while a measurement is applied).
  virtual PointState point(MountHandle mount) const = 0;
  virtual Vec3 gravity_G() const = 0;  // m/s^2
  // The filter whose state the host's and the modules' blocks live in.
  virtual eskf::Filter& filter() = 0;
  virtual const eskf::Filter& filter() const = 0;
  // Whether the host's heading (rotation about G z) is known yet (a magnetometer, or a previous initialisation).
  virtual bool heading_known() const = 0;
  // Rotates the host's whole state about the vertical through `pivot_G` by dpsi (rad, positive = counter-clockwise
  // seen from above, i.e. from north towards west), sets the heading's standard deviation to sigma_rad (its
  // correlations dropped) and marks the heading known. Used by a module that observes the direction of travel.
  virtual void rotate_heading(double dpsi_rad, double sigma_rad, const Vec3& pivot_G) = 0;
  // The gyro-bias block (rad/s, sensor frame) of the IMU that carries the mount's segment, and its value: for a
  // module that observes the rate directly (a zero-angular-rate update in stance). false when the host has none.
  virtual bool gyro_bias(MountHandle mount, Block3& block, Vec3& value) const {
    (void)mount;
    (void)block;
    (void)value;
    return false;
  }
  // A module's contact evidence for the segment of `mount` (see ContactReport), at report.t, the sample's time of
  // validity. The default (a host without a contact detector, the rigid-body navigator) ignores it.
  virtual void report_contact(MountHandle mount, const ContactReport& report) {
    (void)mount;
    (void)report;
  }
};

// ---------------------------------------------------------------------------------------------------------------
// What a module sees
// ---------------------------------------------------------------------------------------------------------------

// The stream a module instance consumes (a .ktr stream, or a CSV file turned into one).
struct StreamDescription {
  std::string name;                        // "gnss", "baro", "speed"
  std::string type;                        // "gnss", "pressure", ...
  std::string site;                        // where the device sits (a segment name), may be empty
  std::vector<std::string> channel_names;  // one per value
  std::vector<std::string> channel_units;
  nlohmann::json device = nlohmann::json::object();  // device metadata (latency_s, antenna, origin, ...)

  // Index of a channel by name, or -1.
  int channel(const std::string& n) const {
    for (std::size_t i = 0; i < channel_names.size(); ++i)
      if (channel_names[i] == n) return static_cast<int>(i);
    return -1;
  }
};

// One sample of the stream, at its time of validity (the framework has applied the time offset).
struct Sample {
  Timestamp t;                     // time of validity, session clock
  std::span<const double> values;  // one per channel
  std::uint32_t flags = 0;
};

// A measurement channel of a module: the framework registers it as "<instance>.<name>" with the instance's gate.
struct Channel {
  eskf::ChannelId id;
};

// Given to Module::setup once the host exists.
class Setup {
 public:
  virtual ~Setup() = default;
  virtual eskf::State& state() = 0;   // add the module's own blocks here (names are prefixed by the caller's care)
  virtual std::string instance_name() const = 0;  // the YAML `name` (default the type)
  // A gated channel of `dof` dimensions, "<instance>.<name>".
  virtual Channel add_channel(const std::string& name, int dof) = 0;
  // The same with the gate switched off (a constraint that must never be refused).
  virtual Channel add_ungated_channel(const std::string& name, int dof) = 0;
  virtual Host& host() = 0;
  virtual LocalFrame& frame() = 0;
  virtual MountHandle mount() const = 0;  // the instance's resolved mount point
};

// Given to Module::process for one sample, at its time of validity.
class Context {
 public:
  virtual ~Context() = default;
  virtual Host& host() = 0;
  virtual LocalFrame& frame() = 0;
  virtual MountHandle mount() const = 0;
  virtual Timestamp time() const = 0;  // the sample's time of validity (== the host's current time)
  virtual bool replaying() const = 0;  // the host re-applies this sample after a rewind (see Module::save)
  PointState point() const { return const_cast<Context*>(this)->host().point(mount()); }
  eskf::Filter& filter() { return host().filter(); }

  // Gate (with the channel's gate), update, count.
  template <int M>
  eskf::UpdateResult update(Channel c, const eskf::Measurement<M>& m, bool gate = true) {
    return filter().update(c.id, m, gate);
  }
  // Chi^2 of a measurement against the current state, without applying it.
  template <int M>
  double mahalanobis2(const eskf::Measurement<M>& m) {
    return filter().mahalanobis2(m);
  }
};

// A module's own counter, for reports ("jumps_detected", 3).
struct Counter {
  std::string name;
  std::uint64_t value = 0;
};

class Module {
 public:
  virtual ~Module() = default;
  // The registered type ("gnss").
  virtual std::string type() const = 0;
  // Reads the module's own keys (the framework's common keys are removed from `node`). Throw config::ConfigError
  // (Schema::load does) naming file:line:key for bad input; `prefix` is the dotted path of the entry
  // ("aiding[0]").
  virtual void configure(const YAML::Node& node, const std::string& file, const std::string& prefix) = 0;
  // The stream this instance consumes: check its type and channels (std::invalid_argument naming the stream and
  // the missing channel). Called before setup().
  virtual void bind(const StreamDescription& stream) = 0;
  // Default mount from the device metadata when the YAML names none (the framework asks before resolving).
  virtual MountSpec default_mount(const StreamDescription& stream) const {
    (void)stream;
    return {};
  }
  // Default latency (s) from the device metadata when the YAML sets none.
  virtual double default_latency_s(const StreamDescription& stream) const {
    if (stream.device.is_object() && stream.device.contains("latency_s") && stream.device["latency_s"].is_number())
      return stream.device["latency_s"].get<double>();
    return 0.0;
  }
  // Adds own blocks and channels.
  virtual void setup(Setup& s) = 0;
  // The own blocks over one prediction interval of dt_s seconds: their nominal propagation (in `state`) and their
  // error transition and process noise (in F; random walks, a drift integrating into an offset).
  virtual void propagate(double dt_s, eskf::State& state, eskf::Transition& F) {
    (void)dt_s;
    (void)state;
    (void)F;
  }
  // One sample at its time of validity: build measurements, ctx.update() them.
  virtual void process(const Sample& sample, Context& ctx) = 0;
  // The module's counters (cumulative).
  virtual std::vector<Counter> counters() const { return {}; }
  // Memory beyond the filter state (detector history, counters): saved with each host checkpoint and restored when
  // the host rewinds to replay a delayed measurement, so a replay leaves the module as if samples had come in
  // order. Modules without such memory keep the defaults.
  virtual void save(std::vector<double>& memory) const { memory.clear(); }
  virtual void restore(const std::vector<double>& memory) { (void)memory; }
};

// ---------------------------------------------------------------------------------------------------------------
// Plugins
// ---------------------------------------------------------------------------------------------------------------

using ModuleFactory = std::function<std::unique_ptr<Module>()>;

// What a plugin's entry point receives: register one or more module types.
class PluginRegistrar {
 public:
  virtual ~PluginRegistrar() = default;
  virtual void register_module(const std::string& type, const std::string& description, ModuleFactory factory) = 0;
};

// A fingerprint of the ABI the plugin was compiled against: the API version and the sizes of the types that cross
// the boundary (a plugin compiled with other Eigen or Kinetrack headers is refused instead of corrupting memory).
struct AbiInfo {
  int api_version = kApiVersion;
  std::uint32_t sizeof_state = sizeof(eskf::State);
  std::uint32_t sizeof_filter = sizeof(eskf::Filter);
  std::uint32_t sizeof_point = sizeof(PointState);
  std::uint32_t sizeof_stream = sizeof(StreamDescription);
  bool operator==(const AbiInfo&) const = default;
};

}  // namespace kt::aiding

// The C entry point every plugin defines (use KINETRACK_AIDING_PLUGIN below):
//   int kinetrack_aiding_register(const kt::aiding::AbiInfo* host_abi, kt::aiding::PluginRegistrar* registrar,
//                                 kt::aiding::AbiInfo* plugin_abi);
// It fills *plugin_abi with its own AbiInfo and, only when it equals *host_abi, registers its modules and returns 0;
// otherwise it returns 1 and registers nothing (the host reports both versions).
#define KINETRACK_AIDING_ENTRY "kinetrack_aiding_register"
extern "C" {
using kinetrack_aiding_register_fn = int (*)(const kt::aiding::AbiInfo*, kt::aiding::PluginRegistrar*,
                                             kt::aiding::AbiInfo*);
}

// Defines the entry point: KINETRACK_AIDING_PLUGIN(registrar) { registrar.register_module("speed", "...", ...); }
#define KINETRACK_AIDING_PLUGIN(REGISTRAR)                                                                     \
  static void kinetrack_aiding_register_modules(kt::aiding::PluginRegistrar& REGISTRAR);                     \
  extern "C" __attribute__((visibility("default"))) int kinetrack_aiding_register(                           \
      const kt::aiding::AbiInfo* host_abi, kt::aiding::PluginRegistrar* registrar,                           \
      kt::aiding::AbiInfo* plugin_abi) {                                                                     \
    const kt::aiding::AbiInfo mine;                                                                          \
    if (plugin_abi != nullptr) *plugin_abi = mine;                                                           \
    if (host_abi == nullptr || registrar == nullptr || !(*host_abi == mine)) return 1;                       \
    kinetrack_aiding_register_modules(*registrar);                                                           \
    return 0;                                                                                                \
  }                                                                                                          \
  static void kinetrack_aiding_register_modules(kt::aiding::PluginRegistrar& REGISTRAR)
