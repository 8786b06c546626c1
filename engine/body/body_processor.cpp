#include "engine/body/body_processor.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <numbers>

#include "engine/body/body_outputs.h"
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
  out.model = std::make_shared<const model::SkeletonModel>(model_for_recording(rec.header, model_path));
  const model::SkeletonModel& model = *out.model;  // outlives the layout, the filter and the joint angles' names
  out.calibration = calibrate_recording(model, rec, options.calibration, options.ahrs);
  const CalibrationResult& cal = out.calibration;

  // The calibrated sensors and their streams.
  std::vector<SensorAlignment> alignments;
  std::vector<const io::ImuStreamSamples*> streams;
  std::vector<const SensorCalibration*> sensor_cal;
  for (const SensorCalibration& sc : cal.sensors) {
    if (!sc.calibrated) {
      out.warnings.push_back(
          fmt::format("{}: not calibrated (no valid data in the pose): left out", sc.alignment.name));
      continue;
    }
    const auto it = std::find_if(rec.imu.begin(), rec.imu.end(),
                                 [&](const io::ImuStreamSamples& s) { return s.stream.name == sc.alignment.name; });
    if (it == rec.imu.end()) continue;
    alignments.push_back(sc.alignment);
    streams.push_back(&*it);
    sensor_cal.push_back(&sc);
  }
  if (alignments.empty()) throw CalibrationError(path + ": no calibrated sensor");
  const BodyLayout layout(model, alignments);
  const int n = layout.sensor_count();

  double rate = options.rate_hz;
  if (rate <= 0.0) {
    for (const auto* s : streams) rate = std::max(rate, stream_rate(*s));
  }
  if (!(rate > 0.0)) throw std::invalid_argument(path + ": cannot tell the sample rate of the imu streams");
  out.frame_rate_hz = rate;
  const double dt = 1.0 / rate;

  // The initial state: the calibration pose at its end, at rest, the floor at z = 0 below the root. The
  // calibration's G has X at magnetic north; a declination D turns it to true north: v_true = Rz(-D) v_magnetic.
  const double declination = options.declination_deg * std::numbers::pi / 180.0;
  const Quaterniond to_true(Eigen::AngleAxisd(-declination, Vector3d::UnitZ()));
  const double heading = cal.heading - declination;
  std::vector<Quaterniond> q0(static_cast<std::size_t>(n));
  std::vector<Vector3d> p0(static_cast<std::size_t>(n)), b0(static_cast<std::size_t>(n));
  {
    const std::vector<Quaterniond> q_GB = pose_orientations(model, cal.window.pose, heading);
    std::vector<Quaterniond> q_pc(q_GB.size());
    for (std::size_t k = 0; k < q_GB.size(); ++k) {
      const model::SegmentIndex parent = model.segments()[k].parent;
      q_pc[k] = parent.valid() ? q_GB[parent.slot()].conjugate() * q_GB[k] : q_GB[k];
    }
    const model::ReferencePose rp = model::reference_pose(model, heading);
    model::PoseData pose(model);
    model::forward_kinematics(model, rp.p_G_root, q_pc, pose);
    for (int i = 0; i < n; ++i) {
      const SensorAlignment& a = layout.sensor(i);
      q0[static_cast<std::size_t>(i)] = (to_true * sensor_cal[static_cast<std::size_t>(i)]->q_GS_pose).normalized();
      p0[static_cast<std::size_t>(i)] = pose.p_G[a.segment.slot()] + pose.q_GB[a.segment.slot()] * a.r_B;
      b0[static_cast<std::size_t>(i)] = sensor_cal[static_cast<std::size_t>(i)]->gyr_bias_S;
    }
  }
  // The magnetic reference: the mean field direction in G over the still window (9D only).
  std::optional<MagReference> mag;
  if (cal.magnetometer) {
    Vector3d sum = Vector3d::Zero();
    std::vector<double> norms;
    for (int i = 0; i < n; ++i) {
      Vector3d m = Vector3d::Zero();
      int count = 0;
      for (const ImuSample& s : streams[static_cast<std::size_t>(i)]->samples) {
        if (s.t < cal.window.start || s.t > cal.window.end || !s.has_mag || !s.m_S.allFinite()) continue;
        m += s.m_S;
        ++count;
      }
      if (count == 0) continue;
      m /= count;
      sum += (q0[static_cast<std::size_t>(i)] * m).normalized();
      norms.push_back(m.norm());
    }
    if (!norms.empty()) {
      std::nth_element(norms.begin(), norms.begin() + static_cast<std::ptrdiff_t>(norms.size() / 2), norms.end());
      mag = MagReference{sum.normalized(), norms[norms.size() / 2]};
    }
  }

  BodyFilterParams fp = options.filter;
  if (!cal.magnetometer) fp.use_magnetometer = false;
  BodyFilter filter(layout, fp, rate);
  filter.initialise(q0, p0, mag, b0);
  BodyOutputs outputs(layout, dt);
  ContactDetector detector(model, options.contacts);
  for (const ContactSite& s : detector.sites()) out.contact_sites.push_back(s.name);

  // Frames from the end of the calibration window to the last sample.
  Timestamp t_last = cal.window.end;
  for (const auto* s : streams) {
    if (!s->samples.empty()) t_last = std::max(t_last, s->samples.back().t);
  }
  const Timestamp t0 = cal.window.end;
  const auto frames = static_cast<std::int64_t>(std::floor((t_last - t0).count() * 1e-9 * rate + 1e-9)) + 1;
  io::BodyKinematics& body = out.body;
  body.model = model.name();
  body.body = model.body();
  body.rate_hz = rate;
  for (const model::Segment& s : model.segments()) body.segment_names.push_back(s.name);
  std::vector<int> contact_sites;  // detector sites that take part
  for (std::size_t i = 0; i < detector.sites().size(); ++i) {
    if (detector.sites()[i].takes_part) {
      contact_sites.push_back(static_cast<int>(i));
      body.contact_names.push_back(detector.sites()[i].name);
    }
  }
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
  std::vector<ContactConstraint> constraints;
  std::vector<double> disturbed_since(static_cast<std::size_t>(n), -1.0);
  const std::int64_t half_ns = static_cast<std::int64_t>(0.5e9 * dt);
  const std::int64_t report_every = std::max<std::int64_t>(1, static_cast<std::int64_t>(rate));
  bool warned_fixed = false;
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
    filter.step(samples, constraints);
    outputs.update(filter.sensors());
    const ContactFrame& cf = detector.update(t, outputs.segments());
    constraints.clear();
    for (std::size_t s = 0; s < cf.sites.size(); ++s) {
      const SiteContact& sc = cf.sites[s];
      if (!sc.in_contact) continue;
      const ContactSite& site = detector.sites()[s];
      if (!site.landmark.valid()) {
        if (!warned_fixed) {
          out.warnings.push_back(fmt::format("contact site {} is a segment origin: the filter pins landmarks only",
                                             site.name));
          warned_fixed = true;
        }
        continue;
      }
      constraints.push_back({site.landmark, true, sc.p_contact_G});
    }
    // Store the frame.
    body.t[static_cast<std::size_t>(k)] = t;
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
  out.contacts = detector.summary();
  for (const SensorReport& r : out.sensors) {
    if (r.dropped > 0) {
      out.warnings.push_back(fmt::format("{}: {} of {} frames without a sample (dropouts): propagated blind", r.name,
                                         r.dropped, r.dropped + r.samples));
    }
  }
  if (progress) progress((t_last - t0).count() * 1e-9, (t_last - t0).count() * 1e-9);
  out.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  return out;
}

}  // namespace kt::body
