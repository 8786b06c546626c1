#pragma once
// Emulated aiding devices and CAN sensors for a live session (tests, docs/live.md "Emulated session"): the aiding
// series of a simulated recording (`kinetrack simulate --aiding ...`, docs/aiding_synthesis.md) played by the
// existing emulators over the real byte protocols, each with the live.yaml device entry that reaches it.
//
//   gnss      the gnss stream as NMEA 0183 (GGA, RMC, GST, VTG) or UBX NAV-PVT on a pty (devices/gnss/gnss_playback.h),
//             paced by arrival time (t + latency_s) / rate_scale.
//   uwb       a DWM1001 tag on a pty (devices/uwb/dwm1001_emulator.h, the emulator of `kinetrack emulate uwb`): it
//             answers every dwm_loc_get with the ranges of the newest epoch due, in real time from the first request
//             (the tag has no clock, arrival is the time), the last location again when none is new (as a module
//             does; the live side drops such repeats); anchors 0x1000 + the reader's index, at reader_p_G.
//   position  a position stream (lpm_<tag>) as KTPI v1 datagrams to a UDP port (io/stream/position_playback.h, the
//             player of `kinetrack emulate position`): sender clock = the recording's, t_send = t + latency_s,
//             covariance diag(sigma_h^2, sigma_h^2, sigma_v^2).
//   can       every imu stream as an Xsens MTi on CAN and the insole streams as insoles on CAN, merged in time order on
//             one socketpair CAN "bus" (devices/can/can_emulator.h, the emulator of `kinetrack emulate can`, with its
//             identifiers and magnetometer scaling; SocketCAN is not in this kernel); the live side gets the other
//             end through LiveOptions::can_open.
// Each player runs on its own thread from start(); wait() until all have played, stop() ends them.
#include <atomic>
#include <chrono>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "devices/can/can_transport.h"
#include "engine/pipeline/live_config.h"

namespace kt::pipeline {

class AidingEmulation {
 public:
  // `recording`: the simulated .ktr with the aiding streams. rate_scale: 1 = real time, 0 = as fast as possible
  // (uwb always plays in real time).
  AidingEmulation(std::string recording, double rate_scale);
  ~AidingEmulation();  // stop()
  AidingEmulation(const AidingEmulation&) = delete;
  AidingEmulation& operator=(const AidingEmulation&) = delete;

  // Adds a player; returns the live.yaml device that reaches it. std::invalid_argument naming the recording when
  // the stream is absent.
  DeviceConfig add_gnss(const std::string& protocol, const std::string& stream = "gnss");
  DeviceConfig add_uwb(const std::string& tag, double poll_rate_hz, std::size_t max_anchors = 4);
  DeviceConfig add_position(const std::string& stream, double sigma_h_m = 0.1, double sigma_v_m = 0.2);
  // The CAN bus: every imu stream as a `transport: can` sensor on interface `interface`, plus the insoles (devices).
  struct CanSetup {
    std::vector<SensorConfig> sensors;
    std::vector<DeviceConfig> devices;
  };
  CanSetup add_can(const std::string& interface, bool insoles = true);
  // The live side of the CAN bus, opened with the pipeline's options (once, for LiveOptions::can_open; null after).
  std::unique_ptr<devices::can::CanTransport> take_can_endpoint(const devices::can::CanOptions& options);

  void start();
  bool wait(std::chrono::milliseconds timeout);
  void stop();
  std::vector<std::string> errors() const;
  // What the players sent: fixes, DWM responses with ranges, datagrams, CAN IMU samples, insole samples.
  std::uint64_t sent() const { return sent_.load(); }

 private:
  struct Player;
  std::string recording_;
  double rate_scale_;
  std::vector<std::unique_ptr<Player>> players_;
  Player* can_player_ = nullptr;
  std::atomic<bool> stop_{false};
  std::atomic<std::uint64_t> sent_{0};
};

}  // namespace kt::pipeline
