#include "engine/body/body_processor.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <numbers>

#include "aiding/registry.h"
#include "engine/body/body_aiding_host.h"
#include "engine/body/body_outputs.h"
#include "engine/body/body_tracker.h"
#include "engine/math/so3.h"
#include "io/recording.h"

namespace kt::body {

using Eigen::Quaterniond;
using Eigen::Vector3d;

namespace {

double stream_rate(const io::ImuStreamSamples& s) {
  if (s.stream.rate_hz > 0.0) return s.stream.rate_hz;
  if (s.samples.size() < 3) return 0.0;
  std::vector<double> dt;
  for (std::size_t k = 1; k < s.samples.size(); ++k) {
    const double d = (s.samples[k].t - s.samples[k - 1].t).count() * 1e-9;
    if (d > 0.0) dt.push_back(d);
  }
  if (dt.empty()) return 0.0;
  std::nth_element(dt.begin(), dt.begin() + static_cast<std::ptrdiff_t>(dt.size() / 2), dt.end());
  return 1.0 / dt[dt.size() / 2];
}

// Stores one frame of segment outputs into a BodyKinematics (CoM too; contacts are the caller's).
void store_outputs(io::BodyKinematics& body, std::int64_t k, const BodyOutputs& outputs) {
  const auto& segs = outputs.segments();
  for (int s = 0; s < body.segment_count(); ++s) {
    const std::size_t at = body.index(static_cast<int>(k), s);
    const io::SegmentKinematics& x = segs[static_cast<std::size_t>(s)];
    body.q_GB[at] = x.q_GB;
    body.p_G[at] = x.p_G;
    body.v_G[at] = x.v_G;
    body.a_G[at] = x.a_G;
    body.w_G[at] = x.w_G;
    body.dw_G[at] = x.dw_G;
  }
  body.com_p_G[static_cast<std::size_t>(k)] = outputs.centre_of_mass().p_G;
  body.com_v_G[static_cast<std::size_t>(k)] = outputs.centre_of_mass().v_G;
  body.com_a_G[static_cast<std::size_t>(k)] = outputs.centre_of_mass().a_G;
}

// The backward pass and the combination (body_processor.h, "Smoothing").
void smooth_backward(const model::SkeletonModel& model, const TrackerStart& start, const TrackerOptions& options,
                     double rate, Timestamp t0, std::int64_t frames, const std::vector<FrameSample>& framed,
                     std::vector<SensorEstimate>& est, const std::vector<Eigen::Vector3f>& var,
                     const BodyTracker& forward, ProcessResult& out, const ProcessProgress& progress, double total_s) {
  const int n = forward.sensor_count();
  const auto at = [n](std::int64_t k, int i) { return static_cast<std::size_t>(k * n + i); };
  TrackerStart bstart = start;
  bstart.v_G.assign(static_cast<std::size_t>(n), Eigen::Vector3d::Zero());
  for (int i = 0; i < n; ++i) {
    const SensorEstimate& e = est[at(frames - 1, i)];
    bstart.q_GS[static_cast<std::size_t>(i)] = e.q_GS;
    bstart.p_G[static_cast<std::size_t>(i)] = e.p_G;
    bstart.v_G[static_cast<std::size_t>(i)] = -e.v_G;  // reversed time: velocities negate
    bstart.gyr_bias_S[static_cast<std::size_t>(i)] = -e.gyr_bias;  // reversed time: the rate and its bias negate
  }
  TrackerOptions bopt = options;

  BodyTracker backward(model, bstart, bopt, rate);
  const double dt = 1.0 / rate;
  std::vector<FrameSample> samples(static_cast<std::size_t>(n));
  constexpr double kGateMinRad = 10.0 * std::numbers::pi / 180.0, kGateMinM = 0.25;
  std::uint64_t rejected = 0, position_rejected = 0;
  const auto w_of = [](double var_f, double var_b) {
    const double s = var_f + var_b;
    return s > 0.0 && std::isfinite(s) ? var_f / s : 0.5;
  };
  for (std::int64_t j = 0; j < frames; ++j) {
    const std::int64_t k = frames - 1 - j;
    for (int i = 0; i < n; ++i) {
      FrameSample f = framed[at(k, i)];
      f.w_S = -f.w_S;  // time reversal
      samples[static_cast<std::size_t>(i)] = f;
    }
    const Timestamp t = t0 + Duration(static_cast<std::int64_t>(std::llround(static_cast<double>(j) * dt * 1e9)));
    backward.step(t, samples);
    for (int i = 0; i < n; ++i) {
      SensorEstimate& f = est[at(k, i)];
      const SensorEstimate& b = backward.filter().sensor(i);
      const Eigen::Vector3d vb = backward.filter().sensor_variances(i);
      const Eigen::Vector3f& vf = var[at(k, i)];
      const double aq = w_of(vf.x(), vb.x()), ap = w_of(vf.y(), vb.y()), av = w_of(vf.z(), vb.z());
      const Eigen::Quaterniond dq = f.q_GS.conjugate() * b.q_GS;
      // Consistency gate: two passes that disagree beyond their stated uncertainty (3 sigma of the difference, and
      // at least kGateMinRad / kGateMinM) are not averaged: one of them has lost track (a backward pass can, where
      // the forward one did not, e.g. landing read as a take-off), and the real-time pass is kept.
      const double dth = math::log_quat(dq).norm(), dp = (b.p_G - f.p_G).norm();
      if (dth > std::max(kGateMinRad, 3.0 * std::sqrt(vf.x() + vb.x()))) {
        ++rejected;
        continue;
      }
      // Positions drift apart between contacts in both passes: a larger disagreement keeps the forward position
      // (and velocity) but still combines the orientation.
      const bool positions_agree = dp <= std::max(kGateMinM, 3.0 * std::sqrt(3.0 * (vf.y() + vb.y())));
      if (!positions_agree) ++position_rejected;
      f.q_GS = (f.q_GS * math::exp_quat(aq * math::log_quat(dq))).normalized();
      if (positions_agree) {
        f.p_G = (1.0 - ap) * f.p_G + ap * b.p_G;
        f.v_G = (1.0 - av) * f.v_G + av * Eigen::Vector3d(-b.v_G);
      }
      f.w_S = (1.0 - aq) * f.w_S + aq * Eigen::Vector3d(-b.w_S);
      f.a_G = (1.0 - aq) * f.a_G + aq * b.a_G;
      f.gyr_bias = (1.0 - aq) * f.gyr_bias + aq * Eigen::Vector3d(-b.gyr_bias);
    }
    if (progress && j % std::max<std::int64_t>(1, static_cast<std::int64_t>(rate)) == 0) {
      progress(total_s * (0.5 + 0.5 * static_cast<double>(j) / static_cast<double>(frames)), total_s);
    }
  }
  if (rejected > 0) {
    out.warnings.push_back(fmt::format("smoothing: {} of {} sensor-frames kept the forward pass (the two passes "
                                       "disagreed beyond their uncertainty)",
                                       rejected, static_cast<std::uint64_t>(frames) * static_cast<std::uint64_t>(n)));
  }
  if (position_rejected > 0) {
    out.warnings.push_back(fmt::format("smoothing: {} sensor-frames kept the forward position (the passes' positions "
                                       "disagreed)", position_rejected));
  }
  // The outputs again, forward in time, from the combined sensors.
  out.forward = out.body;
  BodyOutputs outputs(forward.layout(), dt);
  std::vector<SensorEstimate> frame(static_cast<std::size_t>(n));
  for (std::int64_t k = 0; k < frames; ++k) {
    for (int i = 0; i < n; ++i) frame[static_cast<std::size_t>(i)] = est[at(k, i)];
    outputs.update(frame);
    store_outputs(out.body, k, outputs);
    out.joint_angles[static_cast<std::size_t>(k)] = outputs.joint_angles();
  }
}

}  // namespace

ProcessResult process_recording(const std::string& path, const ProcessOptions& options,
                                const ProcessProgress& progress) {
  const auto wall0 = std::chrono::steady_clock::now();
  const io::RecordingContents rec = io::read_all_imu(path);
  ProcessResult out;
  for (const std::string& w : rec.report.warnings()) out.warnings.push_back(w);
  std::string model_path = options.model_path;
  if (model_path.empty()) {
    std::string name = "human23";
    if (rec.header.suit.is_object() && rec.header.suit.contains("model") && rec.header.suit["model"].is_string()) {
      name = rec.header.suit["model"].get<std::string>();
    }
    model_path = model::default_model_path(name);
  }
  model::SkeletonModel regressed = model_for_recording(rec.header, model_path);
  out.calibration = calibrate_recording(regressed, rec, options.calibration, options.ahrs);
  // Functional calibrations after the pose (forearm axis, hand touch): their accepted alignment corrections apply now;
  // the lengths an accepted hand touch corrected rebuild the model (calibration.hand_touch_lengths: apply), so the
  // links' joint offsets and the sensors' positions use them, or are only reported (report).
  const std::vector<model::DimensionValue> corrected =
      apply_functional_calibrations(regressed, rec, out.calibration, options.calibration, options.ahrs);
  if (!corrected.empty() && options.calibration.hand_touch_lengths == "apply") {
    out.model = std::make_shared<const model::SkeletonModel>(
        apply_measured_dimensions(regressed, corrected, out.calibration, out.warnings));
  } else {
    for (const model::DimensionValue& d : corrected) {
      out.warnings.push_back(fmt::format("calibration: {} corrected to {:.3f} m by {} (reported; the model keeps its "
                                         "regressed value: calibration.hand_touch_lengths is report)",
                                         d.name, d.value, d.measured_by));
    }
    out.model = std::make_shared<const model::SkeletonModel>(std::move(regressed));
  }
  const model::SkeletonModel& model = *out.model;  // outlives the layout, the filter and the joint angles' names
  const CalibrationResult& cal = out.calibration;

  // The calibrated sensors and their streams (make_tracker_start keeps cal.sensors order).
  std::vector<const io::ImuStreamSamples*> streams;
  std::vector<std::span<const ImuSample>> pose_samples;
  std::vector<SensorCalibration> tracked;
  for (const SensorCalibration& sc : cal.sensors) {
    if (!sc.calibrated) {
      out.warnings.push_back(
          fmt::format("{}: not calibrated (no valid data in the pose): left out", sc.alignment.name));
      continue;
    }
    const auto it = std::find_if(rec.imu.begin(), rec.imu.end(),
                                 [&](const io::ImuStreamSamples& s) { return s.stream.name == sc.alignment.name; });
    if (it == rec.imu.end()) continue;
    streams.push_back(&*it);
    pose_samples.emplace_back(it->samples);
    tracked.push_back(sc);
  }
  if (streams.empty()) throw CalibrationError(path + ": no calibrated sensor");
  CalibrationResult cal_tracked = cal;
  cal_tracked.sensors = tracked;
  const int n = static_cast<int>(streams.size());

  double rate = options.rate_hz;
  if (rate <= 0.0) {
    for (const auto* s : streams) rate = std::max(rate, stream_rate(*s));
  }
  if (!(rate > 0.0)) throw std::invalid_argument(path + ": cannot tell the sample rate of the imu streams");
  out.frame_rate_hz = rate;
  const double dt = 1.0 / rate;

  TrackerOptions topt;
  topt.filter = options.filter;
  topt.contacts = options.contacts;
  topt.declination_deg = options.declination_deg;
  const TrackerStart start = make_tracker_start(model, cal_tracked, options.declination_deg, pose_samples);
  aiding::Registry aiding_registry = aiding::Registry::with_builtins();
  aiding::AidingSet aiding_set(aiding_registry);
  std::optional<RecordingAidingFeed> aiding_feed;
  if (!options.aiding.empty()) {
    load_aiding_file(options.aiding, aiding_set);
    aiding_feed.emplace(path, aiding_set);
  }
  BodyTracker tracker(model, start, topt, rate);
  if (aiding_feed) tracker.set_aiding(&aiding_set);
  const BodyLayout& layout = tracker.layout();
  const BodyFilter& filter = tracker.filter();
  const BodyOutputs& outputs = tracker.outputs();
  const ContactDetector& detector = tracker.detector();
  for (const ContactSite& s : detector.sites()) out.contact_sites.push_back(s.name);

  // Frames from the end of the calibration window to the last sample.
  Timestamp t_last = cal.window.end;
  for (const auto* s : streams) {
    if (!s->samples.empty()) t_last = std::max(t_last, s->samples.back().t);
  }
  const Timestamp t0 = cal.window.end;
  if (aiding_feed) aiding_feed->anchor(tracker, t0);
  const auto frames = static_cast<std::int64_t>(std::floor((t_last - t0).count() * 1e-9 * rate + 1e-9)) + 1;
  io::BodyKinematics& body = out.body;
  body.model = model.name();
  body.body = model.body();
  body.rate_hz = rate;
  for (const model::Segment& s : model.segments()) body.segment_names.push_back(s.name);
  const std::vector<int>& contact_sites = tracker.contact_sites();
  for (const int i : contact_sites) body.contact_names.push_back(detector.sites()[static_cast<std::size_t>(i)].name);
  body.resize(static_cast<int>(frames), true);
  body.events = rec.events;
  out.joint_angles.resize(static_cast<std::size_t>(frames));
  out.sensors.resize(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    out.sensors[static_cast<std::size_t>(i)].name = layout.sensor(i).name;
    out.sensors[static_cast<std::size_t>(i)].site = layout.sensor(i).site;
  }
  std::vector<std::size_t> cursor(static_cast<std::size_t>(n), 0);
  std::vector<FrameSample> samples(static_cast<std::size_t>(n));
  std::vector<double> disturbed_since(static_cast<std::size_t>(n), -1.0);
  // Smoothing: the framed samples and the forward estimates with their variances (frame-major, k * n + i).
  std::vector<FrameSample> framed;
  std::vector<SensorEstimate> fwd;
  std::vector<Eigen::Vector3f> fwd_var;
  if (options.smooth) {
    framed.reserve(static_cast<std::size_t>(frames * n));
    fwd.reserve(static_cast<std::size_t>(frames * n));
    fwd_var.reserve(static_cast<std::size_t>(frames * n));
  }
  const std::int64_t half_ns = static_cast<std::int64_t>(0.5e9 * dt);
  const std::int64_t report_every = std::max<std::int64_t>(1, static_cast<std::int64_t>(rate));
  for (std::int64_t k = 0; k < frames; ++k) {
    const Timestamp t = t0 + Duration(static_cast<std::int64_t>(std::llround(static_cast<double>(k) * dt * 1e9)));
    for (int i = 0; i < n; ++i) {
      const std::vector<ImuSample>& xs = streams[static_cast<std::size_t>(i)]->samples;
      std::size_t& c = cursor[static_cast<std::size_t>(i)];
      while (c < xs.size() && xs[c].t.ns < t.ns - half_ns) ++c;
      FrameSample& f = samples[static_cast<std::size_t>(i)];
      f.valid = c < xs.size() && xs[c].t.ns <= t.ns + half_ns;
      SensorReport& r = out.sensors[static_cast<std::size_t>(i)];
      if (f.valid) {
        f.w_S = xs[c].w_S;
        f.f_S = xs[c].f_S;
        f.m_S = xs[c].has_mag ? xs[c].m_S : Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
        ++c;
        ++r.samples;
      } else {
        ++r.dropped;
      }
    }
    if (aiding_feed) aiding_feed->push_until(t, tracker);
    tracker.step(t, samples);
    const ContactFrame& cf = tracker.contacts();
    if (options.smooth) {
      framed.insert(framed.end(), samples.begin(), samples.end());
      for (int i = 0; i < n; ++i) {
        fwd.push_back(filter.sensor(i));
        fwd_var.push_back(filter.sensor_variances(i).cast<float>());
      }
    }
    // Store the frame.
    body.t[static_cast<std::size_t>(k)] = t;
    store_outputs(body, k, outputs);
    for (std::size_t c = 0; c < contact_sites.size(); ++c) {
      body.contacts[static_cast<std::size_t>(k) * contact_sites.size() + c] =
          cf.sites[static_cast<std::size_t>(contact_sites[c])].in_contact ? 1 : 0;
    }
    out.joint_angles[static_cast<std::size_t>(k)] = outputs.joint_angles();
    const double t_s = (t - t0).count() * 1e-9;
    for (int i = 0; i < n; ++i) {
      const bool disturbed = filter.sensor(i).mag_disturbed;
      SensorReport& r = out.sensors[static_cast<std::size_t>(i)];
      double& since = disturbed_since[static_cast<std::size_t>(i)];
      if (disturbed) ++r.mag_disturbed;
      if (disturbed && since < 0.0) since = t_s;
      if ((!disturbed || k + 1 == frames) && since >= 0.0) {
        if (t_s - since >= 0.5) r.disturbed_periods.push_back({since + t0.seconds(), t_s + t0.seconds()});
        since = -1.0;
      }
    }
    if (progress && k % report_every == 0) progress(t_s, (t_last - t0).count() * 1e-9);
  }
  out.counters = filter.counters();
  if (out.counters.non_finite_recoveries > 0) {
    out.warnings.push_back(fmt::format("filter: {} non-finite sensor states detected and restarted from the body{}",
                                       out.counters.non_finite_recoveries,
                                       out.counters.non_finite_resets > 0
                                           ? fmt::format(" ({} with no finite sensor left: the whole body restarted)",
                                                         out.counters.non_finite_resets)
                                           : std::string()));
  }
  if (out.counters.divergence_resets + out.counters.body_speed_resets > 0) {
    out.warnings.push_back(fmt::format(
        "filter: the estimate diverged: {} sensor restarts (faster than {} m/s or farther than {} m from the body) "
        "and {} whole-body velocity resets; positions and orientations near those times are unreliable",
        out.counters.divergence_resets, filter.params().max_sensor_speed_mps, filter.params().max_sensor_spread_m,
        out.counters.body_speed_resets));
  }
  {
    // Re-acquisitions are rare events of a tracked body (a clipped gyro, a bad start): more than one per sensor
    // and minute means the estimate keeps losing the sensors, and the run is not trustworthy.
    const double minutes = std::max(1.0 / 60.0, static_cast<double>(out.counters.frames) * filter.frame_dt() / 60.0);
    const double per_sensor_minute = static_cast<double>(out.counters.tilt_reacquisitions +
                                                         out.counters.heading_reacquisitions) /
                                     (minutes * std::max(1, filter.sensor_count()));
    if (per_sensor_minute > 1.0) {
      out.warnings.push_back(fmt::format(
          "filter: {} inclination and {} heading re-acquisitions ({:.1f} per sensor and minute): the orientation "
          "estimate is repeatedly lost; the results are unreliable",
          out.counters.tilt_reacquisitions, out.counters.heading_reacquisitions, per_sensor_minute));
    }
  }
  if (out.counters.body_velocity_resets > 0) {
    out.warnings.push_back(fmt::format("filter: {} common velocity errors of the body removed at the contacts",
                                       out.counters.body_velocity_resets));
  }
  for (const std::string& l : aiding_set.summary()) out.warnings.push_back("aiding: " + l);
  for (const std::string& w : tracker.warnings()) out.warnings.push_back(w);
  out.contacts = detector.summary();
  {
    const ContactSummary& c = out.contacts;
    const std::int64_t fresh = c.force_stance_frames + c.force_swing_frames + c.force_undecided_frames;
    if (fresh + c.force_stale_frames > 0) {  // an aiding module reported contacts (insoles)
      out.warnings.push_back(fmt::format(
          "contacts: force evidence decided {} stance and {} swing segment-frames ({} undecided, {} stale: the "
          "kinematics decided)",
          c.force_stance_frames, c.force_swing_frames, c.force_undecided_frames, c.force_stale_frames));
    }
  }
  for (const SensorReport& r : out.sensors) {
    if (r.dropped > 0) {
      out.warnings.push_back(fmt::format("{}: {} of {} frames without a sample (dropouts): propagated blind", r.name,
                                         r.dropped, r.dropped + r.samples));
    }
  }
  if (options.smooth && frames > 1) smooth_backward(model, start, topt, rate, t0, frames, framed, fwd, fwd_var, tracker,
                                                    out, progress, (t_last - t0).count() * 1e-9);
  if (progress) progress((t_last - t0).count() * 1e-9, (t_last - t0).count() * 1e-9);
  out.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  return out;
}

}  // namespace kt::body
