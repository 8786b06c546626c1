#pragma once
// The position-system emulator behind `kinetrack emulate position` (docs/network_streaming.md, "Position input"):
// plays the position streams of a native recording (.ktr) as KTPI v1 datagrams (position_input.h) over UDP, as a
// local positioning system, optical tracker or UWB solver would feed the engine.
//
// Streams played: type "position" (sim/aiding LPM: lpm_<tag>, channels p_G_x/y/z m, device JSON latency_s) and, with
// markers, type "marker" (marker_<landmark>, channels p_G_x/y/z). One source ID for the whole system, target ID =
// the stream's index among those played (printed), one sequence number per source (+1 per datagram). Times on the
// sender clock = the recording's session clock: t_valid = the sample time, t_send = t_valid + latency_s (the
// stream's device JSON, 0 when absent); each datagram is sent at t_send / rate_scale. The covariance is diagonal
// (sigma_h^2, sigma_h^2, sigma_v^2 in NWU, rotated into the chosen frame): sigma from the options, else the
// simulation defaults of the stream type (LPM 0.10 / 0.20 m, markers 0.5 mm; docs/aiding_synthesis.md).
// Samples with a non-finite position are sent as fixes without the valid flag (the system has no fix now).
#include <Eigen/Core>

#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

#include "engine/time/timestamp.h"
#include "io/stream/network.h"
#include "io/stream/position_input.h"

namespace kt::io::position_input {

struct PositionTrack {
  std::string stream;
  std::string type;           // "position" or "marker"
  double rate_hz = 0.0;
  double latency_s = 0.0;     // t_send - t_valid
  double sigma_h_m = 0.10;    // 1-sigma, north and west
  double sigma_v_m = 0.20;    // 1-sigma, up
  std::uint16_t target_id = 0;
  std::vector<Timestamp> t;            // time of validity, session clock
  std::vector<Eigen::Vector3d> p_G;    // m, NWU
};

// `streams` empty: every "position" stream, and every "marker" stream too with `markers`. A named stream that is
// neither is std::invalid_argument listing the ones present; io::FileError / RecordingFormatError for a bad file.
std::vector<PositionTrack> read_position_tracks(const std::string& path, const std::vector<std::string>& streams = {},
                                                bool markers = false);

struct PositionPlaybackOptions {
  double rate_scale = 1.0;     // 1 = real time, 0 = as fast as possible (a 1 ms pause per 16 datagrams: a receiver
                               // socket buffer is not overrun)
  double corrupt = 0.0;        // probability per byte (transport::ByteCorruptor semantics, applied after the CRC)
  std::uint64_t seed = 1;
  std::uint32_t source_id = 1;
  std::uint32_t first_sequence = 0;
  Frame frame = Frame::kNwu;   // frame of the datagrams' position and covariance
  double sigma_h_m = 0.0;      // > 0: overrides every track's
  double sigma_v_m = 0.0;
};

struct PositionPlaybackStats {
  std::uint64_t datagrams = 0;   // sent (sequence numbers used)
  std::uint64_t invalid = 0;     // of which without a fix (non-finite sample)
  std::uint64_t corrupted = 0;   // datagrams with at least one corrupted byte
  std::uint64_t corrupted_bytes = 0;
  std::uint64_t bytes = 0;
  double max_lag_s = 0.0;        // worst delay behind the schedule
};

// The datagram of one sample (before corruption).
PositionFix make_fix(const PositionTrack& track, std::size_t index, std::uint32_t sequence,
                     const PositionPlaybackOptions& options);

// Sends every sample of every track in time-of-sending order; returns early when *stop becomes true.
// NetworkError from the sender.
PositionPlaybackStats play_positions(const std::vector<PositionTrack>& tracks, stream::DatagramSender& sender,
                                     const PositionPlaybackOptions& options, const std::atomic<bool>* stop = nullptr);

}  // namespace kt::io::position_input
