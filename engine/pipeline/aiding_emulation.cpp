#include "engine/pipeline/aiding_emulation.h"

#include <fmt/format.h>

#include <functional>
#include <map>
#include <mutex>

#include "devices/can/can_emulator.h"
#include "devices/gnss/gnss_playback.h"
#include "devices/transport/pty.h"
#include "devices/transport/socket_stream.h"
#include "devices/uwb/dwm1001_emulator.h"
#include "devices/uwb/dwm1001_playback.h"
#include "io/recording.h"
#include "io/stream/network.h"
#include "io/stream/position_playback.h"

namespace kt::pipeline {

struct AidingEmulation::Player {
  std::function<void(const std::atomic<bool>&)> run;
  std::thread thread;
  std::atomic<bool> done{false};
  mutable std::mutex mutex;
  std::string error;
  std::unique_ptr<transport::PtyPair> pty;             // gnss, uwb
  std::unique_ptr<io::stream::DatagramSender> sender;  // position
  std::unique_ptr<devices::can::CanTransport> can;
};

AidingEmulation::AidingEmulation(std::string recording, double rate_scale)
    : recording_(std::move(recording)), rate_scale_(rate_scale) {}

AidingEmulation::~AidingEmulation() { stop(); }

DeviceConfig AidingEmulation::add_gnss(const std::string& protocol, const std::string& stream) {
  auto p = std::make_unique<Player>();
  p->pty = std::make_unique<transport::PtyPair>();
  auto rec = std::make_shared<devices::gnss::RecordedGnss>(devices::gnss::read_recorded_gnss(recording_, stream));
  devices::gnss::PlaybackOptions o;
  o.protocol = *devices::gnss::parse_gnss_protocol(protocol);
  o.rate_scale = rate_scale_;
  transport::ByteStream* port = &p->pty->master();
  p->run = [this, rec, o, port](const std::atomic<bool>& stop) {
    const devices::gnss::PlaybackReport r = devices::gnss::play_gnss(*rec, *port, o, &stop);
    sent_.fetch_add(r.epochs);
  };
  DeviceConfig d;
  d.name = "gnss_" + protocol;
  d.type = "gnss";
  d.protocol = protocol;
  d.transport = "pty";
  d.path = p->pty->slave_path();
  d.stream = stream;
  {
    io::RecordingReader r(recording_);
    const io::StreamInfo& s = *r.header().find_stream(stream);  // read_recorded_gnss checked it
    d.site = s.site;
    d.rate_hz = s.rate_hz;
  }
  d.latency_s = rec->latency_s;
  players_.push_back(std::move(p));
  return d;
}

DeviceConfig AidingEmulation::add_uwb(const std::string& tag, double poll_rate_hz, std::size_t max_anchors) {
  auto p = std::make_unique<Player>();
  p->pty = std::make_unique<transport::PtyPair>();
  std::vector<devices::uwb::DwmEpoch> epochs = devices::uwb::read_dwm_epochs(recording_, tag, max_anchors);
  if (epochs.empty()) throw std::invalid_argument(recording_ + ": no uwb epochs of tag " + tag);
  DeviceConfig d;
  d.name = "uwb_" + tag;
  d.type = "uwb";
  d.protocol = "dwm1001";
  d.transport = "pty";
  d.path = p->pty->slave_path();
  d.tag = tag;
  d.rate_hz = poll_rate_hz;
  // The anchors as the responses name them (read_dwm_epochs: id 0x1000 + the reader's index, position reader_p_G):
  // every anchor that ranges at least once, in id order.
  std::map<std::uint64_t, UwbAnchorConfig> anchors;
  for (const devices::uwb::DwmEpoch& e : epochs)
    for (std::size_t i = 0; i < e.loc.ranges.size(); ++i) {
      const devices::uwb::DwmRange& r = e.loc.ranges[i];
      if (anchors.count(r.id) > 0) continue;
      UwbAnchorConfig a;
      a.id = static_cast<int>(r.id);
      a.name = i < e.readers.size() ? e.readers[i] : fmt::format("0x{:04X}", r.id);
      if (r.has_position) a.position = r.p;
      anchors.emplace(r.id, a);
    }
  for (const auto& [id, a] : anchors) d.anchors.push_back(a);
  {
    io::RecordingReader r(recording_);
    for (const io::StreamInfo& s : r.header().streams)
      if (s.type == "uwb_range" && s.device.value("tag", std::string()) == tag && s.device.contains("tag_segment")) {
        d.site = s.device["tag_segment"].get<std::string>();
        break;
      }
  }
  // The module side: the DWM1001 emulator answers every dwm_loc_get with the newest epoch due, in real time from the
  // first request (the tag has no clock: the arrival is the time).
  devices::uwb::Dwm1001EmulatorOptions eo;
  eo.rate_scale = 1.0;
  auto emulator = std::make_shared<devices::uwb::Dwm1001Emulator>(std::move(epochs), eo);
  transport::ByteStream* port = &p->pty->master();
  p->run = [this, emulator, port](const std::atomic<bool>& stop) {
    emulator->run(*port, &stop);
    sent_.fetch_add(emulator->stats().epochs_served);
  };
  players_.push_back(std::move(p));
  return d;
}

DeviceConfig AidingEmulation::add_position(const std::string& stream, double sigma_h_m, double sigma_v_m) {
  auto p = std::make_unique<Player>();
  auto tracks = std::make_shared<std::vector<io::position_input::PositionTrack>>(
      io::position_input::read_position_tracks(recording_, {stream}));
  const io::position_input::PositionTrack& track = tracks->front();
  DeviceConfig d;
  d.name = "position_" + stream;
  d.type = "position";
  d.protocol = "ktpi";
  d.transport = "udp";
  // The receiver's port: bind a probe socket to find a free one, then release it for the live side.
  std::uint16_t port = 0;
  {
    transport::UdpOptions probe;
    probe.local = {"127.0.0.1", 0};
    auto sock = transport::open_udp(probe);
    port = transport::udp_local_port(*sock);
    d.bind = fmt::format("127.0.0.1:{}", port);
  }
  d.stream = stream;
  {
    io::RecordingReader r(recording_);
    d.site = r.header().find_stream(stream)->site;
  }
  d.rate_hz = track.rate_hz;
  d.latency_s = track.latency_s;
  p->sender = io::stream::make_sender("127.0.0.1", port, false);
  io::position_input::PositionPlaybackOptions po;
  po.rate_scale = rate_scale_;
  po.sigma_h_m = sigma_h_m;
  po.sigma_v_m = sigma_v_m;
  io::stream::DatagramSender* sender = p->sender.get();
  p->run = [this, tracks, sender, po](const std::atomic<bool>& stop) {
    const io::position_input::PositionPlaybackStats st = io::position_input::play_positions(*tracks, *sender, po, &stop);
    sent_.fetch_add(st.datagrams);
  };
  players_.push_back(std::move(p));
  return d;
}

AidingEmulation::CanSetup AidingEmulation::add_can(const std::string& interface, bool insoles) {
  auto p = std::make_unique<Player>();
  can_player_ = p.get();  // its end of the bus is made with the live end, in take_can_endpoint()
  // Every imu stream as an MTi and the insoles, merged in time order on one bus: the CAN emulator of `kinetrack
  // emulate can`, with its identifiers (devices/can/can_emulator.h).
  auto rec = std::make_shared<devices::can::CanRecording>(devices::can::load_can_recording(recording_, {}, insoles));
  CanSetup setup;
  io::RecordingReader reader(recording_);
  const auto site_of = [&](const std::string& stream) {
    const io::StreamInfo* s = reader.header().find_stream(stream);
    return s != nullptr && !s->site.empty() ? s->site : stream;
  };
  for (const devices::can::CanImuDevice& dev : rec->imus) {
    SensorConfig c;
    c.name = dev.stream;
    c.site = site_of(dev.stream);
    c.transport = "can";
    c.interface = interface;
    c.base_id = static_cast<int>(dev.config.base_id);
    c.extended = dev.config.extended;
    setup.sensors.push_back(c);
  }
  for (const devices::can::CanInsoleDevice& dev : rec->insoles) {
    DeviceConfig d;
    d.name = dev.stream;
    d.type = "insole";
    d.protocol = "kinetrack_can";
    d.transport = "can";
    d.interface = interface;
    d.foot = dev.left ? "left" : "right";
    d.base_id = static_cast<int>(dev.config.base_id);
    d.extended = dev.config.extended;
    d.stream = dev.stream;
    d.site = site_of(dev.stream);
    d.rate_hz = dev.rate_hz;
    setup.devices.push_back(d);
  }
  Player* player = p.get();
  const double rate_scale = rate_scale_;
  p->run = [this, player, rec, rate_scale](const std::atomic<bool>& stop) {
    devices::can::CanTransport* can = player->can.get();
    if (can == nullptr) throw std::logic_error("emulation: the CAN bus has no live end (take_can_endpoint)");
    devices::can::CanEmulatorOptions eo;
    eo.rate_scale = rate_scale;
    devices::can::CanEmulator emulator(*rec, *can, eo);
    emulator.run(&stop);
    sent_.fetch_add(emulator.stats().imu_samples + emulator.stats().insole_samples);
  };
  players_.push_back(std::move(p));
  return setup;
}

std::unique_ptr<devices::can::CanTransport> AidingEmulation::take_can_endpoint(const devices::can::CanOptions& options) {
  if (can_player_ == nullptr || can_player_->can) return nullptr;  // no bus, or taken already
  auto [emu_end, live_end] = devices::can::SocketPairCanTransport::create({}, options);
  can_player_->can = std::move(emu_end);
  return std::move(live_end);
}

void AidingEmulation::start() {
  for (auto& pp : players_) {
    Player* p = pp.get();
    p->thread = std::thread([this, p] {
      try {
        p->run(stop_);
      } catch (const std::exception& e) {
        std::lock_guard lock(p->mutex);
        p->error = e.what();
      }
      p->done.store(true);
    });
  }
}

bool AidingEmulation::wait(std::chrono::milliseconds timeout) {
  const auto until = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    bool all = true;
    for (const auto& p : players_) all = all && (!p->thread.joinable() || p->done.load());
    if (all) return true;
    if (std::chrono::steady_clock::now() >= until) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

void AidingEmulation::stop() {
  stop_.store(true);
  for (auto& p : players_) {
    if (p->thread.joinable()) p->thread.join();
  }
}

std::vector<std::string> AidingEmulation::errors() const {
  std::vector<std::string> out;
  for (const auto& p : players_) {
    std::lock_guard lock(p->mutex);
    if (!p->error.empty()) out.push_back(p->error);
  }
  return out;
}

}  // namespace kt::pipeline
