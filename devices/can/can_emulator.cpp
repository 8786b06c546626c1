#include "devices/can/can_emulator.h"

#include <linux/can/error.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <stdexcept>
#include <thread>

#include "devices/transport/emulation.h"
#include "io/recording.h"

namespace kt::devices::can {

namespace {
constexpr std::uint32_t kInsoleRightBase = 0x300;
constexpr std::uint32_t kInsoleLeftBase = 0x310;
constexpr std::uint32_t kImuBaseStep = 0x100;
constexpr std::uint32_t kFlagNoContact = 1u << 4;  // sim/aiding/sim_series.h: the foot carries no load
}  // namespace

std::size_t can_wire_bytes(const CanFrame& f) {
  // Classic frame: SOF 1 + identifier 11 (+ SRR, IDE, 18 for 29-bit) + RTR 1 + IDE/r0 2 + DLC 4 + data 8 len +
  // CRC 15 + CRC delimiter 1 + ACK 2 + EOF 7 = 44 + 8 len bits (64 + 8 len extended), before bit stuffing.
  const std::size_t bits = (f.extended ? 64u : 44u) + 8u * f.len;
  return (bits + 7) / 8;
}

CanRecording load_can_recording(const std::string& path, const std::vector<std::string>& imu_streams, bool insoles) {
  CanRecording out;
  io::RecordingContents contents = io::read_all_imu(path);
  std::string available;
  for (const io::ImuStreamSamples& s : contents.imu) available += (available.empty() ? "" : ", ") + s.stream.name;
  std::vector<io::ImuStreamSamples*> chosen;
  if (imu_streams.empty()) {
    for (io::ImuStreamSamples& s : contents.imu) chosen.push_back(&s);
  } else {
    for (const std::string& n : imu_streams) {
      auto it = std::find_if(contents.imu.begin(), contents.imu.end(),
                             [&](const io::ImuStreamSamples& s) { return s.stream.name == n; });
      if (it == contents.imu.end())
        throw std::invalid_argument(path + ": no imu stream named '" + n + "' (imu streams: " +
                                    (available.empty() ? "none" : available) + ")");
      chosen.push_back(&*it);
    }
  }
  const bool many = chosen.size() > 1;
  for (std::size_t i = 0; i < chosen.size(); ++i) {
    CanImuDevice d;
    d.stream = chosen[i]->stream.name;
    d.rate_hz = chosen[i]->stream.rate_hz;
    d.config.base_id = many ? static_cast<std::uint32_t>(i) * kImuBaseStep : 0;
    d.config.extended = many;
    d.samples = std::move(chosen[i]->samples);
    double sum = 0.0;
    std::size_t n = 0;
    for (const ImuSample& s : d.samples)
      if (s.has_mag && s.m_S.allFinite()) sum += s.m_S.norm(), ++n;
    d.mag_scale = n > 0 && sum > 0.0 ? static_cast<double>(n) / sum : 1.0;
    out.imus.push_back(std::move(d));
  }

  if (insoles) {
    io::RecordingReader reader(path);
    std::map<std::uint16_t, std::size_t> by_stream;  // stream id -> index in out.insoles
    for (const io::StreamInfo& s : reader.header().streams) {
      if (s.type != "insole") continue;
      CanInsoleDevice d;
      d.stream = s.name;
      d.rate_hz = s.rate_hz;
      const std::string foot = s.device.is_object() && s.device.contains("foot") && s.device["foot"].is_string()
                                   ? s.device["foot"].get<std::string>()
                                   : s.site;
      d.left = foot.find("Left") != std::string::npos || s.name.find("left") != std::string::npos;
      d.config.base_id = d.left ? kInsoleLeftBase : kInsoleRightBase;
      by_stream[s.id.value] = out.insoles.size();
      out.insoles.push_back(std::move(d));
    }
    while (const io::Chunk* c = reader.next_chunk()) {
      if (c->type != io::ChunkType::kSamples) continue;
      const auto it = by_stream.find(c->samples.stream().value);
      if (it == by_stream.end() || c->samples.channels() < 4) continue;
      CanInsoleDevice& d = out.insoles[it->second];
      for (std::size_t i = 0; i < c->samples.size(); ++i) {
        InsoleSample s;
        s.t = c->samples.time(i);
        s.counter = static_cast<std::uint16_t>(d.samples.size());
        s.left = d.left;
        s.force_n = c->samples.value(i, 0);
        s.cop_x_m = c->samples.value(i, 1);
        s.cop_z_m = c->samples.value(i, 3);
        s.contact = std::isfinite(s.force_n) && s.force_n > 0.0 && !(c->samples.flags(i) & kFlagNoContact);
        d.samples.push_back(std::move(s));
      }
    }
    std::erase_if(out.insoles, [](const CanInsoleDevice& d) { return d.samples.empty(); });
  }
  if (out.imus.empty() && out.insoles.empty())
    throw std::invalid_argument(path + ": no imu or insole streams to play");

  Timestamp t0 = Timestamp::from_ns(std::numeric_limits<std::int64_t>::max());
  Timestamp t1 = Timestamp::from_ns(std::numeric_limits<std::int64_t>::min());
  for (const CanImuDevice& d : out.imus)
    if (!d.samples.empty()) t0 = std::min(t0, d.samples.front().t), t1 = std::max(t1, d.samples.back().t);
  for (const CanInsoleDevice& d : out.insoles)
    t0 = std::min(t0, d.samples.front().t), t1 = std::max(t1, d.samples.back().t);
  for (CanImuDevice& d : out.imus) d.config.time_offset = t0;
  for (CanInsoleDevice& d : out.insoles) d.config.time_offset = t0;
  out.duration_s = t1 >= t0 ? to_seconds(t1 - t0) : 0.0;
  return out;
}

CanEmulator::CanEmulator(CanRecording recording, CanTransport& transport, CanEmulatorOptions options)
    : recording_(std::move(recording)), transport_(transport), options_(options) {
  if (!(options_.corrupt >= 0.0 && options_.corrupt <= 1.0))
    throw std::invalid_argument("can emulator: corrupt must be in [0, 1]");
  if (!(options_.rate_scale >= 0.0) || !std::isfinite(options_.rate_scale))
    throw std::invalid_argument("can emulator: rate scale must be >= 0 (0 = as fast as possible)");
}

void CanEmulator::run(const std::atomic<bool>* stop) {
  // Every sample of every device as an event, in time order (ties: IMUs first, then insoles, in device order).
  struct Event {
    Timestamp t;
    int kind;  // 0 imu, 1 insole
    std::size_t device, index;
  };
  std::vector<Event> events;
  for (std::size_t d = 0; d < recording_.imus.size(); ++d)
    for (std::size_t i = 0; i < recording_.imus[d].samples.size(); ++i)
      events.push_back({recording_.imus[d].samples[i].t, 0, d, i});
  for (std::size_t d = 0; d < recording_.insoles.size(); ++d)
    for (std::size_t i = 0; i < recording_.insoles[d].samples.size(); ++i)
      events.push_back({recording_.insoles[d].samples[i].t, 1, d, i});
  std::stable_sort(events.begin(), events.end(), [](const Event& a, const Event& b) { return a.t < b.t; });
  if (events.empty()) return;

  transport::ByteCorruptor corruptor(options_.corrupt, options_.seed);
  const transport::PlaybackPacer pacer(options_.rate_scale, events.front().t);
  // Paced, a frame the transport refuses (its transmit queue is full) is lost, as on a real bus whose controller
  // cannot keep up; as fast as possible (rate_scale 0), the player waits for room instead: nothing is lost then.
  const auto send = [&](const CanFrame& f) {
    if (transport_.send(f)) return true;
    if (options_.rate_scale > 0.0) return false;
    while (!(stop != nullptr && stop->load())) {
      std::this_thread::sleep_for(std::chrono::microseconds(200));
      if (transport_.send(f)) return true;
    }
    return false;
  };
  MtiCanEncodeStats enc;
  std::vector<CanFrame> frames;
  for (const Event& e : events) {
    if (!pacer.wait_until(e.t, stop)) break;
    if (e.kind == 0) {
      const CanImuDevice& d = recording_.imus[e.device];
      MtiCanSample s;
      s.imu = d.samples[e.index];
      s.has_rate = s.has_acc = true;
      if (s.imu.has_mag) s.imu.m_S = s.imu.m_S * d.mag_scale;
      if (options_.group_counter) s.group_counter = static_cast<std::uint16_t>(e.index);
      frames = encode_mti_sample(s, d.config, &enc);
      ++stats_.imu_samples;
    } else {
      const CanInsoleDevice& d = recording_.insoles[e.device];
      frames = encode_insole_sample(d.samples[e.index], d.config, &stats_.saturated);
      ++stats_.insole_samples;
    }
    for (const CanFrame& f : frames) {
      const double q = 1.0 - std::pow(1.0 - options_.corrupt, static_cast<double>(can_wire_bytes(f)));
      if (options_.corrupt > 0.0 && corruptor.hit(q)) {
        ++stats_.frames_lost;
        if (options_.error_frames) {
          CanFrame err;
          err.error = true;
          err.id = CAN_ERR_PROT;
          err.len = 8;
          err.data[3] = CAN_ERR_PROT_LOC_CRC_SEQ;
          if (send(err)) ++stats_.error_frames;
          else ++stats_.send_failures;
        }
        continue;
      }
      if (send(f)) ++stats_.frames;
      else ++stats_.send_failures;
    }
  }
  stats_.saturated += enc.saturated;
}

}  // namespace kt::devices::can
