#include "sim/simulation.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <chrono>
#include <filesystem>
#include <memory>
#include <span>

#include "config/config.h"
#include "io/body_kinematics.h"
#include "io/recording.h"
#include "sim/aiding/aiding_synthesis.h"
#include "sim/aiding/contact_truth.h"
#include "sim/motion_truth.h"
#include "sim/scene.h"
#include "sim/skeleton_mapping.h"
#include "sim/suit/imu_synthesis.h"
#include "sim/suit/suit.h"

namespace kt::sim {

namespace {

using Eigen::Vector3d;
namespace fs = std::filesystem;

bool is_name(const std::string& s) {
  return s.find('/') == std::string::npos && !s.ends_with(".yaml") && !s.ends_with(".yml");
}

std::string mapping_file(const std::string& name_or_path) {
  if (!is_name(name_or_path)) return name_or_path;
  const std::string file = default_mapping_path(name_or_path);
  if (fs::exists(file)) return file;
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(fs::path(file).parent_path(), ec)) {
    if (e.path().extension() == ".yaml") names.push_back(e.path().stem().string());
  }
  std::sort(names.begin(), names.end());
  const std::string near = config::closest_match(name_or_path, names);
  throw config::ConfigError(name_or_path, 0, 0, "",
                            fmt::format("no such skeleton mapping{} (mappings: {}; or give a file path)",
                                        near.empty() ? "" : fmt::format(" (did you mean '{}'?)", near),
                                        fmt::join(names, ", ")));
}

// The session over the ground its feet stand on (SessionTruth::evaluate_ground: the world for a replace_horizontal
// path, the carried ground for a skier or skater), as a KinematicSource: contact truth and insoles are defined on it,
// so a foot that slides over the ground (faster than twice the contact speed threshold) loads no insole.
class LocalView : public KinematicSource {
 public:
  explicit LocalView(const SessionTruth& s) : s_(s) {}
  const model::SkeletonModel& model() const override { return s_.model(); }
  double t_end_s() const override { return s_.t_end_s(); }
  void evaluate(double t_s, std::vector<SegmentState>& out) const override { s_.evaluate_ground(t_s, out); }

 private:
  const SessionTruth& s_;
};

// A time-ordered cursor over the measured and the truth part of one aiding series.
struct AidingCursor {
  const aiding::SimSeries* series = nullptr;
  io::StreamId measured, truth;
  std::size_t next = 0, next_truth = 0;
};

std::vector<std::string> sensor_truth_channels() {
  std::vector<std::string> names = {"q_GS_w", "q_GS_x", "q_GS_y", "q_GS_z"};
  for (const char* v : {"p_G", "v_G", "w_S", "f_S", "m_S", "b_w_S", "b_f_S", "b_m_S", "B_G"}) {
    for (const char* axis : {"_x", "_y", "_z"}) names.push_back(std::string(v) + axis);
  }
  return names;
}

std::vector<std::string> sensor_truth_units() {
  std::vector<std::string> units(4, "1");
  for (const char* u : {"m", "m/s", "rad/s", "m/s^2", "uT", "rad/s", "m/s^2", "uT", "uT"}) {
    for (int k = 0; k < 3; ++k) units.emplace_back(u);
  }
  return units;
}

void put(double*& at, const Vector3d& v) {
  at[0] = v.x();
  at[1] = v.y();
  at[2] = v.z();
  at += 3;
}

nlohmann::json session_json(const SessionOptions& o) {
  return {{"calibration_pose", o.calibration_pose}, {"calibration_s", o.calibration_s},
          {"transition_s", o.transition_s},         {"ramp_s", o.ramp_s},
          {"until", o.until},                       {"repeat", o.repeat},
          {"duration_s", o.duration_s}};
}
// The junction keys only matter when clips are chained; a single clip's header stays as it was.
nlohmann::json session_json_full(const SessionOptions& o) {
  nlohmann::json j = session_json(o);
  if (o.repeat > 1 || o.duration_s > 0.0) {
    j["junction"] = o.junction;
    j["junction_window_s"] = o.junction_window_s;
  }
  // The hand touch and a declared body only when used, so that every other header stays as it was.
  if (o.hand_touch_s > 0.0) j["hand_touch_s"] = o.hand_touch_s;
  if (o.declared_height_m > 0.0) j["declared_height_m"] = o.declared_height_m;
  if (o.declared_arm_span_m > 0.0) j["declared_arm_span_m"] = o.declared_arm_span_m;
  j["foot_lock"] = o.foot_lock;  // on by default since 2026-12-14; a header without the key predates it (off)
  if (o.foot_lock) j["foot_lock_legs"] = o.foot_lock_legs;  // since 2026-12-15; without the key: off (older)
  return j;
}

}  // namespace

SimulationSummary simulate(const SimulationSpec& spec, const std::string& recording_path,
                           const std::string& truth_path, const SimulationProgress& progress) {
  const auto wall_start = std::chrono::steady_clock::now();
  if (recording_path.empty() || truth_path.empty()) {
    throw std::invalid_argument("simulate: both the recording and the truth file must be named");
  }
  if (fs::weakly_canonical(recording_path) == fs::weakly_canonical(truth_path)) {
    throw std::invalid_argument(fmt::format("simulate: the recording and the truth file are the same file ({})",
                                            recording_path));
  }
  if (spec.truth_rate_hz < 0.0 || !std::isfinite(spec.truth_rate_hz)) {
    throw std::invalid_argument(fmt::format("simulate: truth rate {} Hz must be positive (0: the suit's rate)",
                                            spec.truth_rate_hz));
  }

  // ---- the truth: clip, scene, session ----
  const SkeletonMapping mapping = load_skeleton_mapping(mapping_file(spec.mapping));
  MotionTruthOptions mo;
  mo.body.mass = spec.mass_kg;
  mo.body.sex = spec.sex;
  const MotionTruth clip = MotionTruth::from_file(spec.motion_path, mapping, mo);
  const model::SkeletonModel& model = clip.model();
  // Chained clips take the first clip's subject (one body through the whole session).
  std::vector<std::unique_ptr<MotionTruth>> more;
  for (const std::string& path : spec.more_motions) {
    MotionTruthOptions same = mo;
    same.body = model.body();
    same.estimate_height = false;
    same.estimate_arm_span = false;
    more.push_back(std::make_unique<MotionTruth>(MotionTruth::from_file(path, mapping, same)));
  }
  std::vector<const MotionTruth*> clips = {&clip};
  for (const auto& m : more) clips.push_back(m.get());
  const Scene scene = spec.scene.empty() ? default_scene(spec.seed) : load_scene(spec.scene, spec.seed);
  SessionOptions session_options = spec.session;
  if (scene.session.IsMap()) load_session_options(scene.session, scene.source_file, session_options);
  const SessionTruth session(std::span<const MotionTruth* const>(clips), session_options, scene.path);
  const LocalView ground(session);

  // ---- the devices ----
  const SuitConfig suit_config = load_suit_file(spec.suit, model);
  const Suit suit = resolve_suit(suit_config, model, spec.seed);
  SynthesisOptions synthesis_options;
  synthesis_options.gravity_mps2 = scene.gravity_mps2;
  ImuSynthesizer synth(suit, model, scene.magnetic, spec.seed, synthesis_options);
  const double truth_rate = spec.truth_rate_hz > 0.0 ? spec.truth_rate_hz : suit.rate_hz;

  auto lap = [last = wall_start]() mutable {
    const auto now = std::chrono::steady_clock::now();
    const double s = std::chrono::duration<double>(now - last).count();
    last = now;
    return s;
  };
  const double load_s = lap();
  aiding::AidingConfig aiding_config;
  if (!spec.aiding.empty()) aiding_config = aiding::load_aiding_preset(spec.aiding);
  const aiding::AidingScene aiding_scene = scene.aiding_scene();
  std::vector<aiding::SimSeries> aiding_series;
  const auto append = [&](std::vector<aiding::SimSeries> series) {
    for (aiding::SimSeries& s : series) aiding_series.push_back(std::move(s));
  };
  if (aiding_config.gnss.enabled) {
    aiding_series.push_back(aiding::generate_gnss(session, aiding_config, aiding_scene, spec.seed));
  }
  if (aiding_config.uwb.enabled) append(aiding::generate_uwb(session, aiding_config, aiding_scene, spec.seed));
  if (aiding_config.lpm.enabled) append(aiding::generate_lpm(session, aiding_config, aiding_scene, spec.seed));
  if (aiding_config.baro.enabled) {
    aiding_series.push_back(aiding::generate_baro(session, aiding_config, aiding_scene, spec.seed));
  }
  if (aiding_config.insoles.enabled) {
    append(aiding::generate_insoles(ground, aiding_config, aiding_scene, spec.seed));
  }
  if (aiding_config.markers.enabled) {
    append(aiding::generate_markers(session, aiding_config, aiding_scene, spec.seed));
  }
  const aiding::ContactTruth contact_truth(model, aiding_config.contact);
  const double aiding_s = lap();

  // ---- the files ----
  nlohmann::json simulation = {
      {"motion", fs::path(spec.motion_path).filename().string()},
      {"more_motions", spec.more_motions},
      {"mapping", spec.mapping},
      {"suit", spec.suit},
      {"aiding", spec.aiding},
      {"scene", spec.scene},
      {"seed", spec.seed},
      {"session", session_json_full(session_options)},
      {"gravity_mps2", scene.gravity_mps2},
      {"origin",
       {{"name", scene.origin.name},
        {"latitude_deg", scene.origin.latitude_deg},
        {"longitude_deg", scene.origin.longitude_deg},
        {"height_m", scene.origin.height_m}}},
      {"earth_field",
       {{"inclination_deg", scene.magnetic.earth().inclination_deg},
        {"declination_deg", scene.magnetic.earth().declination_deg},
        {"magnitude_uT", scene.magnetic.earth().magnitude_uT}}},
  };
  io::RecordingHeader rh;
  rh.kind = io::RecordingKind::kRecording;
  rh.creator = spec.creator;
  rh.created = spec.created;
  rh.session_epoch = spec.created;
  rh.suit = suit_to_json(suit, false);
  rh.suit["model"] = model.name();
  // The body the operator declares (session.declared_height_m / declared_arm_span_m), else the truth's.
  model::BodyDimensions declared = model.body();
  if (session_options.declared_height_m > 0.0) declared.height = session_options.declared_height_m;
  if (session_options.declared_arm_span_m > 0.0) declared.arm_span = session_options.declared_arm_span_m;
  if (const std::string problem = declared.validate(); !problem.empty()) {
    throw std::invalid_argument("simulate: the declared body: " + problem);
  }
  rh.body = io::body_dimensions_to_json(declared);
  rh.extra = {{"simulation", simulation}};
  io::RecordingHeader th;
  th.kind = io::RecordingKind::kTruth;
  th.creator = spec.creator;
  th.created = spec.created;
  th.session_epoch = spec.created;
  th.suit = suit_to_json(suit, true);
  io::describe_body_kinematics(th, model.name(), model.body());
  th.extra["simulation"] = simulation;

  // No fsync: a simulation is a deterministic function of its inputs, so a power cut costs a rerun, not data; the
  // kernel still holds every completed write when the process ends (docs/recording_format.md, section 4).
  io::WriterOptions wo;
  wo.sync = io::SyncPolicy::kNone;
  io::RecordingWriter rec(recording_path, rh, wo);
  io::RecordingWriter truth(truth_path, th, wo);

  const int n_sensors = synth.sensor_count();
  std::vector<io::StreamId> imu_streams, sensor_truth_streams;
  for (const SuitSensor& s : suit.sensors) {
    io::StreamInfo info;
    info.name = "imu_" + s.name;
    info.type = "imu";
    info.site = s.name;
    info.rate_hz = suit.rate_hz;
    info.channels = 9;
    info.channel_units = {"rad/s", "rad/s", "rad/s", "m/s^2", "m/s^2", "m/s^2", "uT", "uT", "uT"};
    info.device = {{"simulated", true}, {"error_preset", s.error_preset},
                   {"serial", fmt::format("SIM{:05}", s.site.slot())}};
    imu_streams.push_back(rec.add_stream(info));
    if (spec.sensor_truth) {
      io::StreamInfo t;
      t.name = "sensor_" + s.name;
      t.type = kSensorTruthType;
      t.site = s.name;
      t.rate_hz = suit.rate_hz;
      t.channels = 31;
      t.channel_names = sensor_truth_channels();
      t.channel_units = sensor_truth_units();
      sensor_truth_streams.push_back(truth.add_stream(t));
    }
  }
  std::vector<std::string> segment_names;
  for (const model::Segment& s : model.segments()) segment_names.push_back(s.name);
  io::BodyKinematicsWriter::Options bo;
  bo.centre_of_mass = true;
  bo.contact_names = contact_truth.landmark_names();
  bo.rate_hz = truth_rate;
  io::BodyKinematicsWriter body_writer(truth, segment_names, bo);
  std::vector<AidingCursor> cursors;
  for (const aiding::SimSeries& s : aiding_series) {
    AidingCursor c;
    c.series = &s;
    c.measured = rec.add_stream(s.info);
    c.truth = truth.add_stream(s.truth_info);
    cursors.push_back(c);
  }

  // ---- the loop, in time order ----
  const double t_end = session.t_end_s();
  const Timestamp end = Timestamp::from_seconds(t_end);
  std::vector<SegmentState> states, local, tick_states;
  std::vector<SensorSample> samples;
  std::vector<io::SegmentKinematics> kin(segment_names.size());
  std::vector<aiding::LandmarkContact> contacts;
  std::vector<std::uint8_t> in_contact(contact_truth.landmarks().size());
  std::array<double, 31> row{};
  SimulationSummary summary;
  std::vector<std::uint64_t> imu_written(static_cast<std::size_t>(n_sensors), 0),
      imu_lost(static_cast<std::size_t>(n_sensors), 0);

  // Phase events in time order.
  std::vector<io::RecordingEvent> events;
  for (const SessionPhase& p : session.phases()) {
    events.push_back({Timestamp::from_seconds(p.t_start_s), io::EventKind::kPhaseStart, p.label, {}});
    events.push_back({Timestamp::from_seconds(p.t_end_s), io::EventKind::kPhaseEnd, p.label, {}});
  }
  std::stable_sort(events.begin(), events.end(), [](const auto& a, const auto& b) { return a.t < b.t; });
  std::size_t next_event = 0;

  const double total_mass = model.total_mass();
  const auto write_truth_tick = [&](Timestamp t, const std::vector<SegmentState>& st) {
    Vector3d cp = Vector3d::Zero(), cv = Vector3d::Zero(), ca = Vector3d::Zero();
    for (std::size_t i = 0; i < st.size(); ++i) {
      const SegmentState& s = st[i];
      io::SegmentKinematics& k = kin[i];
      k.q_GB = s.q_GB;
      k.p_G = s.p_G;
      k.v_G = s.v_G;
      k.a_G = s.a_G;
      k.w_G = s.w_G;
      k.dw_G = s.q_GB * s.dw_B;
      const PointState com = point_state(s, model.segments()[i].com_B);
      const double m = model.segment_mass(model::SegmentIndex(static_cast<int>(i)));
      cp += m * com.p_G;
      cv += m * com.v_G;
      ca += m * com.a_G;
    }
    body_writer.write(t, kin);
    body_writer.write_com(t, {cp / total_mass, cv / total_mass, ca / total_mass});
    session.evaluate_ground(t.seconds(), local);
    contact_truth.evaluate(local, contacts);
    for (std::size_t l = 0; l < contacts.size(); ++l) in_contact[l] = contacts[l].in_contact ? 1 : 0;
    body_writer.write_contacts(t, in_contact);
    ++summary.truth_samples;
  };
  const auto write_aiding_until = [&](Timestamp t) {
    for (AidingCursor& c : cursors) {
      const aiding::SimSeries& s = *c.series;
      for (; c.next < s.size() && s.t[c.next] <= t; ++c.next) {
        rec.write(c.measured, s.t[c.next],
                  std::span<const double>(s.values.data() + c.next * s.info.channels, s.info.channels),
                  s.flags[c.next]);
      }
      for (; c.next_truth < s.truth_size() && s.truth_t[c.next_truth] <= t; ++c.next_truth) {
        truth.write(c.truth, s.truth_t[c.next_truth],
                    std::span<const double>(s.truth_values.data() + c.next_truth * s.truth_info.channels,
                                            s.truth_info.channels),
                    s.truth_flags[c.next_truth]);
      }
    }
  };
  const auto write_events_until = [&](Timestamp t) {
    for (; next_event < events.size() && events[next_event].t <= t; ++next_event) {
      rec.mark_event(events[next_event]);
      truth.mark_event(events[next_event]);
    }
  };

  std::int64_t truth_tick = 0;
  const auto truth_time = [&](std::int64_t j) { return Timestamp::from_seconds(static_cast<double>(j) / truth_rate); };
  const auto report_every = std::max<std::int64_t>(1, static_cast<std::int64_t>(suit.rate_hz));  // once a second
  for (std::int64_t k = 0;; ++k) {
    const Timestamp t = synth.tick_time(k);
    if (t > end) break;
    write_events_until(t);
    // Truth ticks before this IMU tick at their own times; one at this very time reuses its states.
    for (Timestamp tj = truth_time(truth_tick); tj < t; tj = truth_time(++truth_tick)) {
      session.evaluate(tj.seconds(), tick_states);
      write_truth_tick(tj, tick_states);
    }
    write_aiding_until(t);
    session.evaluate(t.seconds(), states);
    if (truth_time(truth_tick) == t) {
      write_truth_tick(t, states);
      ++truth_tick;
    }
    synth.synthesize(t, states, samples);
    for (int i = 0; i < n_sensors; ++i) {
      const SensorSample& s = samples[static_cast<std::size_t>(i)];
      if (s.mag_disturbed) ++summary.imu_disturbed;
      const std::uint32_t saturated = s.flags & (kGyrSaturated | kAccSaturated | kMagSaturated);
      if (saturated != 0) ++summary.imu_saturated;
      if (s.dropped) {
        ++imu_lost[static_cast<std::size_t>(i)];
      } else {
        rec.write(imu_streams[static_cast<std::size_t>(i)], s.measured);
        ++imu_written[static_cast<std::size_t>(i)];
      }
      if (spec.sensor_truth) {
        row[0] = s.q_GS.w();
        row[1] = s.q_GS.x();
        row[2] = s.q_GS.y();
        row[3] = s.q_GS.z();
        double* at = row.data() + 4;
        for (const Vector3d* v : {&s.p_G, &s.v_G, &s.w_S, &s.f_S, &s.m_S, &s.b_w_S, &s.b_f_S, &s.b_m_S, &s.B_G}) {
          put(at, *v);
        }
        const std::uint32_t flags = (s.dropped ? 1u : 0u) | (s.mag_disturbed ? 2u : 0u) | (saturated ? 4u : 0u);
        truth.write(sensor_truth_streams[static_cast<std::size_t>(i)], s.t_true, row, flags);
      }
    }
    if (progress && k % report_every == 0) progress(t.seconds(), t_end);
  }
  // What lies after the last IMU tick (up to t_end).
  for (Timestamp tj = truth_time(truth_tick); tj <= end; tj = truth_time(++truth_tick)) {
    session.evaluate(tj.seconds(), tick_states);
    write_truth_tick(tj, tick_states);
  }
  write_aiding_until(end);
  write_events_until(end);
  summary.loop_s = lap();
  rec.close();
  truth.close();
  summary.close_s = lap();
  summary.load_s = load_s;
  summary.aiding_s = aiding_s;
  if (progress) progress(t_end, t_end);

  summary.motion = fs::path(spec.motion_path).filename().string();
  summary.duration_s = t_end;
  summary.clip_s = clip.t_end_s();
  summary.sensors = n_sensors;
  summary.rate_hz = suit.rate_hz;
  summary.truth_rate_hz = truth_rate;
  summary.phases = session.phases();
  summary.warnings = clip.warnings();
  for (int i = 0; i < n_sensors; ++i) {
    summary.streams.push_back({"imu_" + suit.sensors[static_cast<std::size_t>(i)].name, "imu",
                               imu_written[static_cast<std::size_t>(i)], imu_lost[static_cast<std::size_t>(i)]});
  }
  for (const aiding::SimSeries& s : aiding_series) {
    summary.streams.push_back(
        {s.info.name, s.info.type, s.size(), s.truth_size() - std::min(s.truth_size(), s.size())});
  }
  if (spec.skate_report) summary.skate = skate_report(session, clip.floor_landmarks(), suit.rate_hz);
  summary.foot_lock = session_options.foot_lock;
  summary.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  summary.realtime_factor = summary.wall_s > 0.0 ? t_end / summary.wall_s : 0.0;
  return summary;
}

}  // namespace kt::sim
