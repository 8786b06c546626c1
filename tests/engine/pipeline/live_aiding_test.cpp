// The live pipeline with every driver of the tree, end to end: the virtual suit's aiding series played by the
// existing emulators (GNSS NMEA / UBX on ptys, a DWM1001 UWB tag on a pty, KTPI position datagrams over loopback UDP,
// Xsens MTi IMUs and pressure insoles on a socketpair CAN bus) -> the drivers -> the live pipeline (aiding pushed to
// the BodyTracker at its time of validity) -> the live recording and results, compared with
// `kinetrack process REC --aiding <actor>_aiding.yaml` of that live recording.
//
// Tolerance 0 (bit-identical) wherever no frame reached its deadline: the recording holds exactly the samples the
// live fusion used (the drivers' quantised values, the session-clock stamps), offline frames them with the same
// rule, pushes each aiding sample before the same frame (arrival = validity + latency <= t_k, in the same order),
// anchors on the same fixes and runs the same code. The tests assert that no frame hit its deadline and no aiding
// sample came late, which is what makes 0 the right tolerance; a failure of either would be a real-time fault of
// the run (a loaded machine), reported by the status, not a numeric difference.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <thread>

#include "engine/body/body_processor.h"
#include "engine/pipeline/aiding_emulation.h"
#include "engine/pipeline/live_emulation.h"
#include "engine/pipeline/live_pipeline.h"
#include "io/body_kinematics.h"
#include "io/recording.h"
#include "sim/simulation.h"
#include "tests/testing/temp_dir_test.h"

namespace kt::pipeline {
namespace {

namespace fs = std::filesystem;
const std::string kWalk = std::string(KINETRACK_SOURCE_DIR) + "/data/mocap/cmu_02_01_walk.bvh";

// The aiding the virtual suit synthesises for these tests (docs/aiding_synthesis.md): GNSS 10 Hz on the helmet
// (50 ms latency, no outage so that the anchor has its fixes), one UWB tag on the back with 4 readers at 20 Hz,
// an LPM tag on the helmet at 25 Hz (30 ms latency), both insoles at 100 Hz.
constexpr const char* kSimAiding = R"(description: "live aiding test"
gnss: {rate_hz: 10, landmark: HeadTop, lever_arm: [0, 0.03, 0], latency_s: 0.05, velocity: true}
uwb:
  mode: range
  rate_hz: 20
  readers:
    - {name: R1, position: [6, 6, 2.5]}
    - {name: R2, position: [6, -6, 2.5]}
    - {name: R3, position: [-6, 6, 2.5]}
    - {name: R4, position: [-6, -6, 2.5]}
  tags:
    - {name: back, landmark: T8, lever_arm: [-0.02, 0, 0]}
  dropout_probability: 0
lpm:
  rate_hz: 25
  tags:
    - {name: helmet, landmark: HeadTop, lever_arm: [0, 0.02, 0]}
  latency_s: 0.03
  dropout_probability: 0
insoles: {rate_hz: 100}
)";

class LiveAidingTest : public test::TempDirTest {
 protected:
  static void SetUpTestSuite() {
    dir_s() = fs::temp_directory_path() / ("kt_live_aiding_" + std::to_string(::getpid()));
    fs::create_directories(dir_s());
    std::ofstream(dir_s() / "aiding.yaml") << kSimAiding;
    sim::SimulationSpec spec;
    spec.motion_path = kWalk;
    spec.suit = "full_body_mtx";  // 17 IMUs at 120 Hz, 8.3 s, N-pose 0..3 s
    spec.aiding = (dir_s() / "aiding.yaml").string();
    spec.seed = 5;
    spec.created = "2026-01-01T00:00:00Z";
    spec.sensor_truth = false;
    sim::simulate(spec, (dir_s() / "sim.ktr").string(), (dir_s() / "sim_truth.ktr").string());
  }
  static void TearDownTestSuite() { fs::remove_all(dir_s()); }
  static fs::path& dir_s() {
    static fs::path d;
    return d;
  }
  static std::string sim() { return (dir_s() / "sim.ktr").string(); }

  LiveConfig config(double rate_hz, std::vector<ActorConfig> actors) {
    LiveConfig c;
    c.file = path("live.yaml");
    c.rate_hz = rate_hz;
    c.declination_deg = 3.0;
    c.calibration.duration_s = 3.0;
    c.recording.dir = path("live");
    c.status.mode = "off";
    c.actors = std::move(actors);
    return c;
  }

  struct Outcome {
    LiveStatus status;
    std::vector<std::string> warnings;
  };

  // Runs the session until the emulators are done (or `seconds` passed), stops, and compares the live results with
  // process --aiding of the live recording (tolerance 0, see the file comment).
  // end_frames: how many frames the two may differ by at the end (0, or 1 for a session stopped mid-stream: see
  // the UWB test).
  Outcome run_and_compare(LiveConfig cfg, LiveEmulation* xbus, AidingEmulation& aid, double seconds,
                          bool can = false, int end_frames = 0) {
    LiveOptions lo;
    lo.created = "2026-01-01T00:00:00Z";
    if (can) lo.can_open = [&aid](const std::string&, const devices::can::CanOptions& o) { return aid.take_can_endpoint(o); };
    LivePipeline live(cfg, lo);
    if (xbus) xbus->start();
    live.start();
    aid.start();
    const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (std::chrono::steady_clock::now() < until) {
      const bool done = (xbus == nullptr || xbus->wait(std::chrono::milliseconds(0))) && aid.wait(std::chrono::milliseconds(0));
      if (done) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(300));  // the readers drain the ptys and sockets
    live.stop();
    if (xbus) xbus->stop();
    aid.stop();
    EXPECT_TRUE(aid.errors().empty()) << aid.errors().front();
    Outcome out{live.status(), live.warnings()};
    if (std::getenv("KT_LIVE_AIDING_VERBOSE"))  // the aiding reports and calibration of the session
      for (const std::string& w : out.warnings) std::fprintf(stderr, "%s\n", w.c_str());
    const ActorStatus& a = out.status.actors.at(0);
    EXPECT_EQ(a.phase, ActorPhase::kStopped) << a.error;
    EXPECT_EQ(a.deadline_frames, 0u);
    std::uint64_t received = 0;
    for (const SensorStatus& s : a.sensors) {
      received += s.received;
      EXPECT_EQ(s.queue_overflow, 0u) << s.name;
      EXPECT_EQ(s.late_dropouts, 0u) << s.name;
    }
    for (const DeviceStatus& d : a.devices) {
      received += d.received;
      EXPECT_GT(d.received, 0u) << d.name;
      EXPECT_EQ(d.late, 0u) << d.name;
      EXPECT_EQ(d.queue_overflow, 0u) << d.name;
      EXPECT_EQ(d.deadline_frames, 0u) << d.name;
    }
    EXPECT_EQ(out.status.recorded, received);
    EXPECT_EQ(out.status.writer_overflow, 0u);

    if (const char* keep = std::getenv("KT_LIVE_AIDING_KEEP"))  // keep the live recording for inspection
      fs::copy_file(live.recording_path(0), keep, fs::copy_options::overwrite_existing);
    body::ProcessOptions po;
    po.declination_deg = 3.0;
    po.aiding = live.aiding_path(0);
    const body::ProcessResult offline = body::process_recording(live.recording_path(0), po);
    const io::BodyKinematics online = io::read_body_kinematics(live.results_path(0));
    EXPECT_GT(online.sample_count(), 200);
    EXPECT_LE(std::abs(online.sample_count() - offline.body.sample_count()), end_frames)
        << online.sample_count() << " live frames, " << offline.body.sample_count() << " offline";
    const int frames = std::min(online.sample_count(), offline.body.sample_count());
    double dq = 0.0, dp = 0.0;
    for (int k = 0; k < frames; ++k) {
      EXPECT_EQ(online.t[static_cast<std::size_t>(k)], offline.body.t[static_cast<std::size_t>(k)]) << k;
      for (int s = 0; s < online.segment_count(); ++s) {
        const std::size_t i = online.index(k, s);
        dq = std::max(dq, online.q_GB[i].angularDistance(offline.body.q_GB[i]));
        dp = std::max(dp, (online.p_G[i] - offline.body.p_G[i]).norm());
      }
    }
    EXPECT_EQ(dq, 0.0);
    EXPECT_EQ(dp, 0.0);
    const std::size_t nc = online.contact_names.size() * static_cast<std::size_t>(frames);
    EXPECT_TRUE(std::equal(online.contacts.begin(), online.contacts.begin() + static_cast<std::ptrdiff_t>(nc),
                           offline.body.contacts.begin()));
    // The offline aiding report matches the live one (same samples, same verdicts).
    std::vector<std::string> offline_lines;
    for (const std::string& w : offline.warnings)
      if (w.rfind("aiding: ", 0) == 0) offline_lines.push_back(w.substr(8));
    std::vector<std::string> live_lines;
    const std::string prefix = cfg.actors[0].name + ": aiding: ";
    for (const std::string& w : out.warnings)
      if (w.rfind(prefix, 0) == 0) live_lines.push_back(w.substr(prefix.size()));
    if (online.sample_count() == offline.body.sample_count()) {
      EXPECT_EQ(live_lines, offline_lines);
    } else {
      // A session stopped mid-stream (end_frames): live's extra last frame applied the aiding samples of its window
      // too (a UWB epoch: "80 samples" live, "79" offline, seen in a loaded full-suite run on 2026-12-13), so the
      // counts may differ by that frame; the same instances must report, in the same order.
      EXPECT_EQ(live_lines.size(), offline_lines.size());
      const auto instance = [](const std::string& line) { return line.substr(0, line.find(':')); };
      for (std::size_t i = 0; i < std::min(live_lines.size(), offline_lines.size()); ++i) {
        EXPECT_EQ(instance(live_lines[i]), instance(offline_lines[i]));
      }
    }
    return out;
  }

  static std::uint64_t accepted(const ActorStatus& a, const std::string& instance) {
    for (const AidingStatus& s : a.aiding)
      if (s.name == instance) return s.accepted;
    ADD_FAILURE() << "no aiding instance " << instance;
    return 0;
  }
};


// GNSS as NMEA 0183 (GGA/RMC/GST/VTG) with Xbus IMUs, all as fast as the links take them (the sample times run
// ahead of the session clock, so frames wait for their data, never for a deadline). NMEA has no vertical velocity:
// the gnss module then uses no velocity (vu is NaN), only positions.
TEST_F(LiveAidingTest, GnssNmeaLiveEqualsProcessAidingOfTheLiveRecording) {
  EmulationOptions eo;
  eo.bus = true;
  eo.rate_scale = 0.0;
  LiveEmulation xbus(sim(), eo);
  AidingEmulation aid(sim(), 0.0);
  std::vector<ActorConfig> actors = xbus.actors();
  actors[0].devices.push_back(aid.add_gnss("nmea"));
  actors[0].aiding = YAML::Load(R"([
    {type: gnss, name: gnss, stream: gnss, segment: Head, landmark: HeadTop, lever_arm: [0, 0.03, 0], latency_s: 0.05,
     accuracy: receiver, sigma_h_m: 0.3, sigma_v_m: 0.5}])");
  const Outcome o = run_and_compare(config(120.0, actors), &xbus, aid, 30.0);
  const ActorStatus& a = o.status.actors[0];
  EXPECT_EQ(a.devices[0].received, aid.sent());  // every fix the player sent arrived and was decoded
  EXPECT_GT(accepted(a, "gnss"), 40u);            // 10 Hz over the 5.3 s after the pose
}

// The KTPI network position input (an LPM tag on the helmet, 25 Hz, 30 ms latency) over loopback UDP.
TEST_F(LiveAidingTest, KtpiPositionInputLiveEqualsProcessAidingOfTheLiveRecording) {
  EmulationOptions eo;
  eo.bus = true;
  eo.rate_scale = 0.0;
  LiveEmulation xbus(sim(), eo);
  AidingEmulation aid(sim(), 0.0);
  std::vector<ActorConfig> actors = xbus.actors();
  actors[0].devices.push_back(aid.add_position("lpm_helmet"));
  // Gated as by default: the body is anchored on the LPM fixes of the still pose (anchor_body), so the fixes that
  // follow agree with it.
  actors[0].aiding = YAML::Load(R"([
    {type: lpm, name: lpm, stream: lpm_helmet, segment: Head, landmark: HeadTop, latency_s: 0.03}])");
  const Outcome o = run_and_compare(config(120.0, actors), &xbus, aid, 30.0);
  const ActorStatus& a = o.status.actors[0];
  EXPECT_EQ(a.devices[0].received, aid.sent());
  EXPECT_EQ(a.devices[0].rejected, 0u);
  EXPECT_GT(accepted(a, "lpm"), 100u);  // 25 Hz over the 5.3 s after the pose, most accepted
}

TEST_F(LiveAidingTest, GnssUbxLiveEqualsProcessAidingOfTheLiveRecording) {
  EmulationOptions eo;
  eo.bus = true;
  eo.rate_scale = 0.0;
  LiveEmulation xbus(sim(), eo);
  AidingEmulation aid(sim(), 0.0);
  std::vector<ActorConfig> actors = xbus.actors();
  actors[0].devices.push_back(aid.add_gnss("ubx"));
  actors[0].aiding = YAML::Load(R"([
    {type: gnss, name: gnss, stream: gnss, segment: Head, landmark: HeadTop, lever_arm: [0, 0.03, 0], latency_s: 0.05,
     accuracy: receiver, use_velocity: true}])");
  const Outcome o = run_and_compare(config(120.0, actors), &xbus, aid, 30.0);
  const ActorStatus& a = o.status.actors[0];
  EXPECT_EQ(a.devices[0].received, aid.sent());
  EXPECT_GT(accepted(a, "gnss"), 40u);
}

// The DWM1001 tag has no clock (the time is the response's arrival), so this session runs in real time: 4.5 s
// (a 1.5 s pose), stopped mid-stream. max_latency 1 s: frames wait for a late sensor that long before a dropout.
TEST_F(LiveAidingTest, UwbDwm1001InRealTimeLiveEqualsProcessAidingOfTheLiveRecording) {
  EmulationOptions eo;
  eo.bus = true;
  eo.rate_scale = 1.0;
  LiveEmulation xbus(sim(), eo);
  AidingEmulation aid(sim(), 1.0);
  std::vector<ActorConfig> actors = xbus.actors();
  actors[0].devices.push_back(aid.add_uwb("back", 20.0));
  actors[0].aiding = YAML::Load(R"([
    {type: uwb, name: uwb, stream: uwb_back, segment: T8, lever_arm: [-0.02, 0, 0], sigma_m: 0.1}])");
  LiveConfig cfg = config(120.0, actors);
  cfg.calibration.duration_s = 1.5;
  cfg.max_latency_ms = 1000.0;
  // Stopped mid-stream in real time: under load (ctest -j2 on 2 cores) the stop can land inside the last frame's
  // window, and live then has one frame more than offline's framing of the recording (seen in two loaded
  // full-suite runs on 2026-12-13; it passed alone); every frame both have is still compared with tolerance 0.
  const Outcome o = run_and_compare(cfg, &xbus, aid, 4.5, false, 1);
  const ActorStatus& a = o.status.actors[0];
  EXPECT_GT(a.devices[0].received, 40u);  // ~20 Hz for 4.5 s
  EXPECT_GT(accepted(a, "uwb"), 0u);
}

// 17 MTi IMUs and two insoles on one CAN bus (socketpair: no PF_CAN in this kernel), as fast as it takes them; the
// insoles aid the body (zero velocity of the loaded foot).
TEST_F(LiveAidingTest, CanImusAndInsolesLiveEqualsProcessAidingOfTheLiveRecording) {
  AidingEmulation aid(sim(), 0.0);
  const AidingEmulation::CanSetup can = aid.add_can("can0");
  ActorConfig actor;
  {
    EmulationOptions eo;
    LiveEmulation probe(sim(), eo);  // the actor's model and body as the recording has them
    actor = probe.actors()[0];
  }
  actor.sensors = can.sensors;
  actor.devices = can.devices;
  actor.aiding = YAML::Load(R"([
    {type: insoles, name: insole_right, stream: insole_right},
    {type: insoles, name: insole_left, stream: insole_left}])");
  const Outcome o = run_and_compare(config(120.0, {actor}), nullptr, aid, 30.0, true);
  const ActorStatus& a = o.status.actors[0];
  std::uint64_t received = 0;
  for (const SensorStatus& s : a.sensors) {
    EXPECT_EQ(s.counter_dropped, 0u) << s.name;  // no GroupCounter gap
    received += s.received;
  }
  for (const DeviceStatus& d : a.devices) {
    EXPECT_EQ(d.lost, 0u) << d.name;
    received += d.received;
  }
  EXPECT_EQ(received, aid.sent());
  EXPECT_GT(accepted(a, "insole_right") + accepted(a, "insole_left"), 100u);
}

}  // namespace
}  // namespace kt::pipeline
