#pragma once
// Offline processing of a whole recording by the full-body engine: `kinetrack process`.
//
//   recording (.ktr: native, simulated or imported) -> the model scaled to the subject (header body)
//   -> calibration on the recording's N-pose or T-pose phase (engine/body/calibration.h)
//   -> frames at the suit's rate from the calibration window's end: each sensor's sample nearest to the frame time
//      (within half a period), a missing one is a dropout (the filter propagates that sensor blind and flags it)
//   -> per frame: the fusion filter (body_filter.h), the segment outputs (body_outputs.h), the contact detector
//      (contact_detector.h), whose contacts the filter applies at its next correction
//   -> the six quantities of every segment, the centre of mass, the contacts, the joint angles.
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "engine/ahrs/ahrs_params.h"
#include "engine/body/body_filter.h"
#include "engine/body/calibration.h"
#include "engine/body/contact_detector.h"
#include "io/body_kinematics.h"
#include "models/joint_angles.h"

namespace kt::body {

struct ProcessOptions {
  std::string model_path;  // "": the recording's model (suit.model), scaled to its body
  BodyFilterParams filter;
  CalibrationParams calibration;
  ahrs::AhrsParams ahrs;
  ContactDetectorConfig contacts;
  double rate_hz = 0.0;  // frame rate; 0: the highest nominal rate of the imu streams
  // deg, magnetic declination (east of true north positive). 0: G's X axis is magnetic north (CONVENTIONS.md);
  // the local declination: X is true north (the initial state and the magnetic reference turn by -declination).
  double declination_deg = 0.0;
};

struct SensorReport {
  std::string name, site;
  std::uint64_t samples = 0;         // frames with a sample
  std::uint64_t dropped = 0;         // frames without one (after the calibration window)
  std::uint64_t mag_disturbed = 0;   // frames with the field judged disturbed
  std::vector<std::pair<double, double>> disturbed_periods;  // s, [start, end) of disturbed stretches >= 0.5 s
};

struct ProcessResult {
  // The model the recording was processed with (scaled to its subject); joint_angles' names point into it.
  std::shared_ptr<const model::SkeletonModel> model;
  io::BodyKinematics body;                       // segments, CoM, contacts (the results file)
  std::vector<std::vector<model::JointAngles>> joint_angles;  // per frame, model joint order
  CalibrationResult calibration;
  BodyFilterCounters counters;
  ContactSummary contacts;
  std::vector<std::string> contact_sites;        // ContactDetector::sites() names
  std::vector<SensorReport> sensors;
  std::vector<std::string> warnings;
  double frame_rate_hz = 0.0;
  double wall_s = 0.0;
};

using ProcessProgress = std::function<void(double done_s, double total_s)>;

// Errors: io::FileError / io::FormatError for the file, CalibrationError when the recording has no usable pose,
// std::invalid_argument for inconsistent options.
ProcessResult process_recording(const std::string& path, const ProcessOptions& options,
                                const ProcessProgress& progress = {});

}  // namespace kt::body
