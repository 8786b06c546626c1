#pragma once
// The full-body engine frame by frame, after a calibration: what `kinetrack process` runs over a recording and
// what the live pipeline runs on samples as they arrive. One frame is one sample per calibrated sensor (a missing
// one is a dropout); per frame the tracker runs
//   the fusion filter (body_filter.h) with the contacts found at the previous frame
//   -> the segment outputs (body_outputs.h: six quantities of every segment, CoM, joint angles)
//   -> the contact detector (contact_detector.h) on those outputs, whose contacts the filter applies next.
// The initial state is the calibration pose at its end, at rest, the floor at z = 0 below the root; a declination
// D turns the calibration's magnetic north into true north (G's X axis): v_true = Rz(-D) v_magnetic.
//
// Aiding (optional, set_aiding; body_aiding_host.h, docs/aiding_scenarios.md): the modules of an aiding::AidingSet
// (GNSS, barometer, LPM, ...) update the filter through mount points on the body. A sample is applied at its time of
// validity tau (device stamp + time offset): in the frame whose interval (t_k-1, t_k] holds tau, after the filter's
// step, the state read back to tau to first order (p(tau) = p - (t_k - tau) v); the modules' own blocks are
// propagated every frame. A sample that arrives late (latency: pushed after frame t_k with tau <= t_k) is applied by
// rewind and replay: the tracker keeps a checkpoint after every frame of the last replay window (the largest
// latency + replay_margin_s + one frame): the body filter (state, covariance, accumulators), the segment outputs, the
// contact detector and its constraints, the modules' memory, and the frame's samples. A late sample restores the
// last checkpoint before tau and re-runs the frames since, applying every logged sample at its own frame, so that the
// state is the one the in-order sample would have given. A module's contact reports (an insole's stance,
// aiding::Host::report_contact) reach the contact detector of the same frame through the host's contact evidence,
// which the checkpoints carry too. Cost per frame: one copy of the filter (the (12 n + k)^2
// covariance: 330 kB for 17 sensors, ~30 us); per late sample, latency x frame rate re-run frames (GNSS at 10 Hz with
// 50 ms at 60 Hz: 3 frames per fix, +50 % of the tracker's time). Frames already read by the caller (outputs of
// earlier frames) are not revised: each frame's output is the estimate with what had arrived by then.
#include <Eigen/Core>
#include <Eigen/Geometry>

#include <deque>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "aiding/aiding_set.h"
#include "engine/body/body_aiding_host.h"
#include "engine/body/body_filter.h"
#include "engine/body/body_layout.h"
#include "engine/body/body_outputs.h"
#include "engine/body/calibration.h"
#include "engine/body/contact_detector.h"
#include "engine/time/samples.h"
#include "engine/time/timestamp.h"

namespace kt::body {

struct TrackerOptions {
  BodyFilterParams filter;
  ContactDetectorConfig contacts;
  double declination_deg = 0.0;  // deg, east of true north positive (0: G's X is magnetic north)
  double replay_margin_s = 0.05;  // s, added to the aiding's largest latency for the replay window
};

struct TrackerAidingCounters {
  std::uint64_t samples = 0;     // pushed
  std::uint64_t applied = 0;     // handed to their module at their frame (first time)
  std::uint64_t delayed = 0;     // arrived after their frame: applied by rewind and replay
  std::uint64_t replays = 0, replayed_frames = 0;
  std::uint64_t too_late = 0;    // older than the replay window (or before the first frame): dropped, counted
  std::uint64_t non_finite_time = 0;
};

// The tracker's starting point, derived from a calibration (make_tracker_start) or set by hand.
struct TrackerStart {
  std::vector<SensorAlignment> alignments;  // the calibrated sensors, the order of every per-sensor span below
  std::vector<Eigen::Quaterniond> q_GS;     // initial orientations (true north when a declination is given)
  std::vector<Eigen::Vector3d> p_G;         // initial sensor positions, m
  std::vector<Eigen::Vector3d> gyr_bias_S;  // rad/s
  std::vector<Eigen::Vector3d> v_G;         // m/s, initial velocities; empty: at rest
  std::optional<MagReference> mag;          // the field reference (9D), or none
  bool magnetometer = false;                // 9D calibration: heading from the magnetometers
};

// The start from a calibration: the calibrated sensors (in cal.sensors order), their pose orientations turned to
// true north, their positions in the calibration pose (the model's reference pose at cal.heading, the floor at
// z = 0), their gyro biases, and, in 9D, the magnetic reference: the mean field direction in G and the median
// magnitude over `pose_samples` (per calibrated sensor, the samples of the still window; may be empty: no
// reference, the filter takes the first field the sensors agree on). CalibrationError when no sensor is calibrated.
TrackerStart make_tracker_start(const model::SkeletonModel& model, const CalibrationResult& cal,
                                double declination_deg,
                                std::span<const std::span<const ImuSample>> pose_samples = {});

class BodyTracker {
 public:
  // `model` must outlive the tracker. rate_hz: the frame rate. std::invalid_argument for invalid options.
  BodyTracker(const model::SkeletonModel& model, const TrackerStart& start, const TrackerOptions& options,
              double rate_hz);
  BodyTracker(const BodyTracker&) = delete;
  BodyTracker& operator=(const BodyTracker&) = delete;

  // One frame at time t (increasing): samples in TrackerStart::alignments order (valid = false: a dropout).
  // std::invalid_argument for a wrong count.
  void step(Timestamp t, std::span<const FrameSample> samples);

  int sensor_count() const { return layout_.sensor_count(); }
  const BodyLayout& layout() const { return layout_; }
  const BodyFilter& filter() const { return filter_; }
  const BodyOutputs& outputs() const { return outputs_; }
  const ContactDetector& detector() const { return detector_; }
  const ContactFrame& contacts() const { return *contact_frame_; }
  // Detector site indices that take part (the results' contact channels, in this order).
  const std::vector<int>& contact_sites() const { return contact_sites_; }
  double rate_hz() const { return rate_hz_; }
  // Warnings raised while tracking (one each), e.g. a contact site the filter cannot pin.
  const std::vector<std::string>& warnings() const { return warnings_; }
  // Adds a warning of the caller's (the aiding anchor's), reported with the tracker's own.
  void add_warning(std::string warning) { warnings_.push_back(std::move(warning)); }

  // Aiding. Sets `aiding` (its instances bound to their streams) up against this tracker's filter: the modules add
  // their blocks (a covariance group of their own) and channels. Call once, before the first step; `aiding` must
  // outlive the tracker. config::ConfigError from the aiding's setup (an unknown mount segment).
  void set_aiding(aiding::AidingSet* aiding);
  bool has_aiding() const { return aiding_ != nullptr; }
  // A raw sample of instance i (t: the device's time stamp), in arrival order, values copied.
  void push_aiding(int instance, const aiding::Sample& raw);
  BodyAidingHost* aiding_host() { return host_.get(); }
  const TrackerAidingCounters& aiding_counters() const { return aiding_counters_; }
  // The replay window (0 without aiding or without latency).
  Duration replay_window() const { return window_; }
  Timestamp time() const { return t_; }

 private:
  struct Logged {
    Timestamp t;  // validity
    int instance = 0;
    std::uint64_t seq = 0;
    std::vector<double> values;
    std::uint32_t flags = 0;
    bool applied = false;
  };
  struct Checkpoint {
    Timestamp t;                           // the frame's time
    std::vector<FrameSample> samples;      // the frame's samples
    BodyFilter filter;                     // after the frame
    BodyOutputs outputs;
    ContactDetector detector;
    bool empty_frame = true;
    std::vector<ContactConstraint> constraints;
    aiding::AidingSet::Memory memory;
    bool heading_known = false;
    std::vector<ContactEvidence> evidence;  // the host's contact evidence after the frame
  };
  void run_frame(Timestamp t, std::span<const FrameSample> samples, bool replaying);
  void save_checkpoint(std::span<const FrameSample> samples);
  void restore(const Checkpoint& c);
  void rewind_and_replay(Timestamp tau);

  Duration window_{0};
  aiding::AidingSet* aiding_ = nullptr;
  std::unique_ptr<BodyAidingHost> host_;
  eskf::Transition F_aiding_;
  std::deque<Checkpoint> history_;
  std::vector<Logged> log_;  // sorted by (t, instance, seq)
  std::uint64_t seq_ = 0;
  Timestamp t_ = Timestamp::invalid(), t_prev_ = Timestamp::invalid();
  TrackerAidingCounters aiding_counters_;
  double replay_margin_s_ = 0.05;
  // Per aiding instance: its gated channels (BodyFilterParams::aiding_reacquire_s) and whether its re-acquisition
  // was warned about.
  std::vector<std::vector<eskf::ChannelId>> gated_channels_;
  std::vector<bool> warned_reacquire_;

  const model::SkeletonModel* model_;
  BodyLayout layout_;
  BodyFilter filter_;
  BodyOutputs outputs_;
  ContactDetector detector_;
  const ContactFrame* contact_frame_ = nullptr;
  ContactFrame empty_frame_;
  std::vector<int> contact_sites_;
  std::vector<ContactConstraint> constraints_;
  std::vector<std::string> warnings_;
  double rate_hz_;
  bool warned_fixed_ = false;
};

}  // namespace kt::body
