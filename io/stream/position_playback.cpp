#include "io/stream/position_playback.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <stdexcept>
#include <thread>

#include "devices/transport/emulation.h"
#include "engine/math/frames.h"
#include "io/recording.h"

namespace kt::io::position_input {

namespace {

math::GlobalFrame to_math(Frame f) {
  return f == Frame::kEnu ? math::GlobalFrame::kEnu : f == Frame::kNed ? math::GlobalFrame::kNed : math::GlobalFrame::kNwu;
}

}  // namespace

std::vector<PositionTrack> read_position_tracks(const std::string& path, const std::vector<std::string>& streams,
                                                bool markers) {
  RecordingReader reader(path);
  std::vector<PositionTrack> out;
  std::map<std::uint16_t, std::size_t> by_stream;
  std::string available;
  for (const StreamInfo& s : reader.header().streams)
    if (s.type == "position" || s.type == "marker") available += (available.empty() ? "" : ", ") + s.name;
  auto add = [&](const StreamInfo& s) {
    PositionTrack t;
    t.stream = s.name;
    t.type = s.type;
    t.rate_hz = s.rate_hz;
    if (s.device.is_object() && s.device.contains("latency_s") && s.device["latency_s"].is_number())
      t.latency_s = s.device["latency_s"].get<double>();
    if (s.type == "marker") t.sigma_h_m = t.sigma_v_m = 0.0005;
    t.target_id = static_cast<std::uint16_t>(out.size());
    by_stream[s.id.value] = out.size();
    out.push_back(std::move(t));
  };
  if (streams.empty()) {
    for (const StreamInfo& s : reader.header().streams)
      if (s.type == "position" || (markers && s.type == "marker")) add(s);
  } else {
    for (const std::string& n : streams) {
      const StreamInfo* s = reader.header().find_stream(n);
      if (s == nullptr || (s->type != "position" && s->type != "marker"))
        throw std::invalid_argument(path + ": no position or marker stream named '" + n +
                                    "' (streams: " + (available.empty() ? "none" : available) + ")");
      add(*s);
    }
  }
  if (out.empty())
    throw std::invalid_argument(path + ": no position streams" + (markers ? " or marker streams" : "") +
                                (available.empty() ? "" : " to play (position/marker streams: " + available +
                                                              (markers ? ")" : "; add --markers for markers)")));
  while (const Chunk* c = reader.next_chunk()) {
    if (c->type != ChunkType::kSamples) continue;
    const auto it = by_stream.find(c->samples.stream().value);
    if (it == by_stream.end() || c->samples.channels() < 3) continue;
    PositionTrack& t = out[it->second];
    for (std::size_t i = 0; i < c->samples.size(); ++i) {
      t.t.push_back(c->samples.time(i));
      t.p_G.emplace_back(c->samples.value(i, 0), c->samples.value(i, 1), c->samples.value(i, 2));
    }
  }
  return out;
}

PositionFix make_fix(const PositionTrack& track, std::size_t i, std::uint32_t sequence,
                     const PositionPlaybackOptions& o) {
  PositionFix f;
  f.frame = o.frame;
  f.source_id = o.source_id;
  f.sequence = sequence;
  f.target_id = track.target_id;
  f.t_valid_ns = track.t[i].ns;
  f.t_send_ns = (track.t[i] + duration_from_seconds(track.latency_s)).ns;
  const double sh = o.sigma_h_m > 0.0 ? o.sigma_h_m : track.sigma_h_m;
  const double sv = o.sigma_v_m > 0.0 ? o.sigma_v_m : track.sigma_v_m;
  const Eigen::Matrix3d cov_G = Eigen::Vector3d(sh * sh, sh * sh, sv * sv).asDiagonal();
  const Eigen::Matrix3d R_XG = math::rotation_from_nwu(to_math(o.frame)).toRotationMatrix();
  const bool valid = track.p_G[i].allFinite();
  f.flags = valid ? flags::kValid : 0;
  f.p = valid ? math::vector_from_nwu(track.p_G[i], to_math(o.frame)) : Eigen::Vector3d::Zero();
  f.cov = R_XG * cov_G * R_XG.transpose();
  f.quality = valid ? 100 : 0;
  return f;
}

PositionPlaybackStats play_positions(const std::vector<PositionTrack>& tracks, stream::DatagramSender& sender,
                                     const PositionPlaybackOptions& o, const std::atomic<bool>* stop) {
  if (!(o.corrupt >= 0.0 && o.corrupt <= 1.0)) throw std::invalid_argument("position playback: corrupt must be in [0, 1]");
  if (!(o.rate_scale >= 0.0) || !std::isfinite(o.rate_scale))
    throw std::invalid_argument("position playback: rate scale must be >= 0 (0 = as fast as possible)");
  struct Event {
    Timestamp t_send;
    std::size_t track, index;
  };
  std::vector<Event> events;
  for (std::size_t k = 0; k < tracks.size(); ++k)
    for (std::size_t i = 0; i < tracks[k].t.size(); ++i)
      events.push_back({tracks[k].t[i] + duration_from_seconds(tracks[k].latency_s), k, i});
  std::stable_sort(events.begin(), events.end(), [](const Event& a, const Event& b) { return a.t_send < b.t_send; });
  PositionPlaybackStats st;
  if (events.empty()) return st;
  transport::ByteCorruptor corruptor(o.corrupt, o.seed);
  const transport::PlaybackPacer pacer(o.rate_scale, events.front().t_send);
  std::uint32_t sequence = o.first_sequence;
  for (const Event& e : events) {
    if (!pacer.wait_until(e.t_send, stop)) break;
    st.max_lag_s = std::max(st.max_lag_s, pacer.lag_s(e.t_send));
    const PositionFix fix = make_fix(tracks[e.track], e.index, sequence++, o);
    auto bytes = encode(fix);
    const std::size_t changed = corruptor.apply(bytes);
    sender.send(bytes);
    ++st.datagrams;
    if (!(fix.flags & flags::kValid)) ++st.invalid;
    if (changed > 0) ++st.corrupted;
    st.corrupted_bytes += changed;
    st.bytes += bytes.size();
    // As fast as possible, a burst must not overrun the receiver's socket buffer (Linux: 212 KB by default, each
    // datagram charged about 1 KB of it): UDP would drop the rest silently. A 1 ms pause per 16 datagrams keeps a
    // loopback receiver ahead (16 000 fixes per second at most).
    if (o.rate_scale <= 0.0 && st.datagrams % 16 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return st;
}

}  // namespace kt::io::position_input
