#pragma once
// The CAN bus emulator behind `kinetrack emulate can` (docs/gnss_can_devices.md, "CAN emulator"): plays the imu
// streams of a native recording (.ktr) as Xsens MTi CAN devices (mti_can.h layout) and its insole streams
// (sim/aiding "insoles": channels force, cop_x, cop_y, cop_z) as pressure insoles (insole_can.h layout), merged in
// time order on one CanTransport (a SocketCAN interface such as vcan0, or a socketpair in tests).
//
// Identifiers: with one imu stream, the MTi uses its default XCIDs (base 0, 11-bit). With several, device i uses
// base_id = i * 0x100 on 29-bit identifiers (an 11-bit space cannot hold 17 MTis: its XCIDs span 0x001..0x051),
// so every device has its own ids. Insoles keep 11-bit ids: right foot base 0x300, left foot base 0x310 (2 frames
// each: the recording has no per-cell pressures, so N = 0 cells).
//
// Corruption on a CAN bus (`corrupt` = p per byte): a CAN controller checks every frame's CRC-15 and never delivers a
// damaged frame. A frame of n bytes on the wire (11-bit: 6 + len bytes of arbitration, control, data, CRC, ACK and
// EOF fields, about 44 + 8 len bits before stuffing; 29-bit: 8 + len) is hit with probability 1 - (1 - p)^n; a hit
// frame is not delivered, as with one-shot transmission (CAN_CTRLMODE_ONE_SHOT; with automatic retransmission the
// controller would resend it and nothing would be lost). With `error_frames`, receivers get a CAN error frame in its
// place (CAN_ERR_PROT, location CAN_ERR_PROT_LOC_CRC_SEQ), as a controller reports a CRC error.
#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "devices/can/can_transport.h"
#include "devices/can/insole_can.h"
#include "devices/can/mti_can.h"
#include "engine/time/samples.h"

namespace kt::devices::can {

struct CanImuDevice {
  std::string stream;
  double rate_hz = 0.0;
  MtiCanConfig config;
  double mag_scale = 1.0;  // recording magnetometer unit -> MTi a.u. (1 / mean |m_S|)
  std::vector<ImuSample> samples;
};

struct CanInsoleDevice {
  std::string stream;
  double rate_hz = 0.0;
  InsoleCanConfig config;
  bool left = false;
  std::vector<InsoleSample> samples;  // counter = index, contact = force > 0
};

struct CanRecording {
  std::vector<CanImuDevice> imus;
  std::vector<CanInsoleDevice> insoles;
  double duration_s = 0.0;
};

// Loads the imu streams (`imu_streams` empty: all; names that are not imu streams are std::invalid_argument listing
// the ones present) and, with `insoles`, every insole stream, and assigns the identifiers above. Times are taken
// relative to the earliest sample (MtiCanConfig::time_offset / InsoleCanConfig::time_offset = that time), so that
// sample time fine starts near 0. io::FileError / io::RecordingFormatError for an unusable file;
// std::invalid_argument when nothing is left to play.
CanRecording load_can_recording(const std::string& path, const std::vector<std::string>& imu_streams = {},
                                bool insoles = true);

struct CanEmulatorOptions {
  double rate_scale = 1.0;    // 1 = real time, 2 = twice as fast, 0 = as fast as the transport takes frames (the
                              // player then waits while the transmit queue is full; paced, a refused frame is lost)
  double corrupt = 0.0;       // probability per byte on the bus (see above)
  std::uint64_t seed = 1;
  bool error_frames = false;  // send an error frame for each frame lost to corruption
  bool group_counter = true;  // MTi: send XCID_GroupCounter
};

struct CanEmulatorStats {
  std::uint64_t imu_samples = 0;     // MTi output groups played
  std::uint64_t insole_samples = 0;  // insole samples played
  std::uint64_t frames = 0;          // frames delivered to the transport
  std::uint64_t frames_lost = 0;     // frames lost to corruption (not sent)
  std::uint64_t error_frames = 0;    // error frames sent in their place
  std::uint64_t send_failures = 0;   // frames the transport refused (transmit queue full)
  std::uint64_t saturated = 0;       // values clipped to their field's range
};

class CanEmulator {
 public:
  CanEmulator(CanRecording recording, CanTransport& transport, CanEmulatorOptions options = {});
  // Plays everything in time order (paced by rate_scale); returns early when *stop becomes true. CanError /
  // std::invalid_argument from the transport.
  void run(const std::atomic<bool>* stop = nullptr);
  const CanEmulatorStats& stats() const { return stats_; }
  const CanRecording& recording() const { return recording_; }

 private:
  CanRecording recording_;
  CanTransport& transport_;
  CanEmulatorOptions options_;
  CanEmulatorStats stats_;
};

// Bytes a classic CAN frame occupies on the wire, for the corruption model (before bit stuffing).
std::size_t can_wire_bytes(const CanFrame& f);

}  // namespace kt::devices::can
