#pragma once
// `kinetrack simulate`: a whole virtual capture session, from a motion-capture clip to a native recording of every
// device and a truth file of the same format (docs/simulation.md).
//
//   clip (BVH) --mapping--> MotionTruth --SessionOptions, scene path--> SessionTruth (calibration pose, transition,
//   motion, hold) --> IMU synthesis (suit: placements, mounting errors, error model; scene: magnetic field, gravity)
//                 --> aiding synthesis (GNSS, UWB, LPM, barometer, insoles, markers; scene: geodetic origin)
//   recording (kind recording): one imu stream per sensor, one stream per aiding device, phase events, the suit
//     layout (nominal sites only) and the body dimensions (the clip's, or those the session declares:
//     SessionOptions::declared_height_m / declared_arm_span_m): everything a reprocessing run needs, nothing it must
//     not know;
//   truth (kind truth): the six kinematic quantities of every segment (io/body_kinematics.h), the centre of mass,
//     the contact truth, per sensor its true orientation, position, ideal signals, biases and local field, and the
//     truth stream of every aiding device.
// Every sample is written in time order across streams (as a live recorder would), the IMU ticks at exactly
// k / rate_hz, truth ticks at j / truth_rate_hz. The output is a deterministic function of the inputs and the seed
// (with `created` fixed, the files are identical byte for byte).
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "models/anthropometry.h"
#include "sim/session_truth.h"

namespace kt::sim {

struct SimulationSpec {
  std::string motion_path;                // BVH clip
  std::vector<std::string> more_motions;  // further clips played after it, in order (chained: each placed where
                                          // the previous ended; body dimensions from the first)
  std::string mapping = "cmu_to_human23";  // a mapping name (models/mappings) or a YAML path
  std::string suit = "full_body";         // a suit preset name (sim/suit/presets) or a YAML path
  std::string aiding;                     // "": none; an aiding preset name (sim/aiding/presets) or a YAML path
  std::string scene;                      // "": the default scene; a scene preset name (sim/scenes) or a YAML path
  SessionOptions session;
  std::uint64_t seed = 1;
  double truth_rate_hz = 0.0;  // Hz; 0: the suit's rate
  bool sensor_truth = true;    // write the per-sensor truth streams
  // The subject: mass and sex as given; height and arm span are measured from the clip (MotionTruthOptions).
  double mass_kg = 75.0;
  std::string sex;
  std::string creator = "kinetrack";  // the files' `creator`
  std::string created;                // ISO 8601; "": now (set it for byte-identical reruns)
  bool skate_report = true;           // fill SimulationSummary::skate (the truth's foot skate and junctions)
};

struct SimulationStream {
  std::string name;
  std::string type;
  std::uint64_t samples = 0;  // written to the recording
  std::uint64_t lost = 0;     // epochs the device lost (IMU: dropped packets; aiding: outages, occlusions)
};

struct SimulationSummary {
  std::string motion;          // the clip's file name
  double duration_s = 0.0;     // session length
  double clip_s = 0.0;         // the clip's own length
  double wall_s = 0.0;         // the time the simulation took
  double realtime_factor = 0.0;  // duration_s / wall_s
  // Where the wall time went (s): reading the clip and building its curves and the session, the suit and scene,
  // the aiding synthesis, the IMU loop with all writing, closing the files.
  double load_s = 0.0, aiding_s = 0.0, loop_s = 0.0, close_s = 0.0;
  int sensors = 0;
  double rate_hz = 0.0;
  double truth_rate_hz = 0.0;
  std::uint64_t truth_samples = 0;
  std::uint64_t imu_disturbed = 0;  // IMU samples with a magnetically disturbed field
  std::uint64_t imu_saturated = 0;  // IMU samples with a saturated axis
  std::vector<SimulationStream> streams;
  std::vector<SessionPhase> phases;
  std::vector<std::string> warnings;  // the clip's recovered oddities (MotionTruth::warnings)
  SkateReport skate;                  // foot skate in contact and every clip junction (sim/session_truth.h)
  bool foot_lock = false;             // the session's foot_lock (the command line's, or the scene's session:)
};

// Progress: called now and then with the session time done and the total (s).
using SimulationProgress = std::function<void(double done_s, double total_s)>;

// Runs the simulation and writes both files (created or truncated). Errors: kt::config::ConfigError for a bad YAML
// (naming file:line:key), kt::io::FormatError for a bad BVH, std::invalid_argument for inconsistent inputs, and
// kt::io::FileError when a file cannot be written.
SimulationSummary simulate(const SimulationSpec& spec, const std::string& recording_path,
                           const std::string& truth_path, const SimulationProgress& progress = {});

// The stream type of the per-sensor truth (31 channels: q_GS wxyz, p_G, v_G, ideal w_S, f_S, m_S, biases b_w_S,
// b_f_S, b_m_S, local field B_G; flags bit 0 dropped, bit 1 magnetically disturbed, bit 2 saturated).
inline constexpr const char* kSensorTruthType = "sensor_truth";

}  // namespace kt::sim
