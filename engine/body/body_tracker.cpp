#include "engine/body/body_tracker.h"

#include <fmt/format.h>

#include <algorithm>
#include <numbers>
#include <stdexcept>

namespace kt::body {

using Eigen::Quaterniond;
using Eigen::Vector3d;

TrackerStart make_tracker_start(const model::SkeletonModel& model, const CalibrationResult& cal,
                                double declination_deg, std::span<const std::span<const ImuSample>> pose_samples) {
  TrackerStart start;
  start.magnetometer = cal.magnetometer;
  std::vector<const SensorCalibration*> used;
  for (const SensorCalibration& sc : cal.sensors) {
    if (!sc.calibrated) continue;
    used.push_back(&sc);
    start.alignments.push_back(sc.alignment);
  }
  if (used.empty()) throw CalibrationError("no calibrated sensor to track");
  const double declination = declination_deg * std::numbers::pi / 180.0;
  const Quaterniond to_true(Eigen::AngleAxisd(-declination, Vector3d::UnitZ()));
  const double heading = cal.heading - declination;
  // The pose's segment orientations as parent-relative rotations, placed by the model's reference pose (the floor at
  // z = 0 below the root).
  const std::vector<Quaterniond> q_GB = pose_orientations(model, cal.window.pose, heading);
  std::vector<Quaterniond> q_pc(q_GB.size());
  for (std::size_t k = 0; k < q_GB.size(); ++k) {
    const model::SegmentIndex parent = model.segments()[k].parent;
    q_pc[k] = parent.valid() ? q_GB[parent.slot()].conjugate() * q_GB[k] : q_GB[k];
  }
  const model::ReferencePose rp = model::reference_pose(model, heading);
  model::PoseData pose(model);
  model::forward_kinematics(model, rp.p_G_root, q_pc, pose);
  for (const SensorCalibration* sc : used) {
    const SensorAlignment& a = sc->alignment;
    start.q_GS.push_back((to_true * sc->q_GS_pose).normalized());
    start.p_G.push_back(pose.p_G[a.segment.slot()] + pose.q_GB[a.segment.slot()] * a.r_B);
    start.gyr_bias_S.push_back(sc->gyr_bias_S);
  }
  // The magnetic reference: the mean field direction in G over the still window, the median magnitude (9D only),
  // over the sensors whose field agreed with the others' at calibration (all of them if none did).
  if (cal.magnetometer && pose_samples.size() == used.size()) {
    Vector3d sum = Vector3d::Zero();
    std::vector<double> norms;
    const bool any_consistent =
        std::any_of(used.begin(), used.end(), [](const SensorCalibration* sc) { return sc->field_consistent; });
    for (std::size_t i = 0; i < used.size(); ++i) {
      if (any_consistent && !used[i]->field_consistent) continue;
      Vector3d m = Vector3d::Zero();
      int count = 0;
      for (const ImuSample& s : pose_samples[i]) {
        if (s.t < cal.window.start || s.t > cal.window.end || !s.has_mag || !s.m_S.allFinite()) continue;
        m += s.m_S;
        ++count;
      }
      if (count == 0) continue;
      m /= count;
      sum += (start.q_GS[i] * m).normalized();
      norms.push_back(m.norm());
    }
    if (!norms.empty() && sum.norm() > 0.0) {
      std::nth_element(norms.begin(), norms.begin() + static_cast<std::ptrdiff_t>(norms.size() / 2), norms.end());
      start.mag = MagReference{sum.normalized(), norms[norms.size() / 2]};
    }
  }
  return start;
}

namespace {

BodyFilterParams filter_params(const TrackerOptions& o, const TrackerStart& s) {
  BodyFilterParams p = o.filter;
  if (!s.magnetometer) p.use_magnetometer = false;
  return p;
}

}  // namespace

BodyTracker::BodyTracker(const model::SkeletonModel& model, const TrackerStart& start, const TrackerOptions& options,
                         double rate_hz)
    : model_(&model),
      layout_(model, start.alignments),
      filter_(layout_, filter_params(options, start), rate_hz),
      outputs_(layout_, 1.0 / rate_hz),
      detector_(model, options.contacts),
      rate_hz_(rate_hz) {
  replay_margin_s_ = options.replay_margin_s;
  const std::size_t n = start.alignments.size();
  if (start.q_GS.size() != n || start.p_G.size() != n) {
    throw std::invalid_argument(fmt::format("BodyTracker: {} sensors, {} orientations, {} positions", n,
                                            start.q_GS.size(), start.p_G.size()));
  }
  filter_.initialise(start.q_GS, start.p_G, start.mag, start.gyr_bias_S, start.v_G);
  for (std::size_t i = 0; i < detector_.sites().size(); ++i) {
    if (detector_.sites()[i].takes_part) contact_sites_.push_back(static_cast<int>(i));
  }
  empty_frame_.sites.resize(detector_.sites().size());
  contact_frame_ = &empty_frame_;
}

void BodyTracker::step(Timestamp t, std::span<const FrameSample> samples) {
  if (aiding_ != nullptr && t_.is_valid() && t <= t_) {
    throw std::invalid_argument(fmt::format("BodyTracker::step: frame time {:.6f} s does not follow {:.6f} s",
                                            t.seconds(), t_.seconds()));
  }
  t_prev_ = t_;
  t_ = t;
  run_frame(t, samples, false);
  if (aiding_ == nullptr) return;
  if (window_.count() > 0) {
    save_checkpoint(samples);
    // Samples older than the oldest checkpoint can no longer be replayed.
    const Timestamp oldest = history_.front().t;
    std::erase_if(log_, [&](const Logged& l) { return l.applied && l.t <= oldest; });
  } else {
    std::erase_if(log_, [](const Logged& l) { return l.applied; });
  }
}

void BodyTracker::run_frame(Timestamp t, std::span<const FrameSample> samples, bool replaying) {
  (void)replaying;  // a sample re-applied in a replay is marked by its own flag
  filter_.step(samples, constraints_);
  if (aiding_ != nullptr) {
    eskf::Filter& f = filter_.mutable_filter();
    if (t_prev_.is_valid()) {  // the modules' own blocks over the frame interval
      F_aiding_.clear();
      aiding_->propagate(to_seconds(t - t_prev_), f.state(), F_aiding_);
      if (!F_aiding_.entries().empty() || !F_aiding_.noise().empty()) f.predict(F_aiding_);
    }
    bool any = false;
    for (Logged& l : log_) {
      if (l.t > t) break;
      if (t_prev_.is_valid() && l.t <= t_prev_) continue;
      host_->set_back_s(to_seconds(t - l.t));
      const aiding::Sample smp{l.t, std::span<const double>(l.values), l.flags};
      // The instance's accepted and gated updates before and after (the re-acquisition after a gated stretch).
      const auto tally = [&](std::uint64_t& accepted, std::uint64_t& gated) {
        accepted = gated = 0;
        for (const eskf::ChannelId c : gated_channels_[static_cast<std::size_t>(l.instance)]) {
          accepted += f.stats(c).accepted;
          gated += f.stats(c).rejected_gate;
        }
      };
      std::uint64_t a0 = 0, g0 = 0, a1 = 0, g1 = 0;
      tally(a0, g0);
      aiding_->process(l.instance, smp, l.applied);
      tally(a1, g1);
      host_->set_back_s(0.0);
      if (filter_.note_absolute_aiding(l.instance, l.t.seconds(), static_cast<int>(a1 - a0),
                                       static_cast<int>(g1 - g0)) &&
          !warned_reacquire_[static_cast<std::size_t>(l.instance)]) {
        warned_reacquire_[static_cast<std::size_t>(l.instance)] = true;
        warnings_.push_back(fmt::format(
            "aiding '{}': every sample gated for {:.1f} s at t = {:.2f} s: the body's common translation and "
            "heading were widened to re-acquire the fixes (counted: aiding_reacquisitions)",
            aiding_->config(l.instance).name, filter_.params().aiding_reacquire_s, l.t.seconds()));
      }
      if (!l.applied) ++aiding_counters_.applied;
      l.applied = true;
      any = true;
    }
    if (any) filter_.refresh();
  }
  outputs_.update(filter_.sensors());
  contact_frame_ = host_ ? &detector_.update(t, outputs_.segments(), host_->contact_evidence())
                         : &detector_.update(t, outputs_.segments());
  constraints_.clear();
  for (std::size_t s = 0; s < contact_frame_->sites.size(); ++s) {
    const SiteContact& sc = contact_frame_->sites[s];
    if (!sc.in_contact) continue;
    const ContactSite& site = detector_.sites()[s];
    if (!site.landmark.valid()) {
      if (!warned_fixed_) {
        warnings_.push_back(
            fmt::format("contact site {} is a segment origin: the filter pins landmarks only", site.name));
        warned_fixed_ = true;
      }
      continue;
    }
    constraints_.push_back({site.landmark, true, sc.p_contact_G, detector_.scenario() == ContactScenario::kSliding});
  }
}

void BodyTracker::set_aiding(aiding::AidingSet* aiding) {
  if (aiding_ != nullptr) throw std::logic_error("BodyTracker::set_aiding: aiding is already set");
  if (t_.is_valid()) throw std::logic_error("BodyTracker::set_aiding: after the first frame");
  if (aiding == nullptr) return;
  eskf::Filter& f = filter_.mutable_filter();
  const int dim0 = f.state().error_dim();
  host_ = std::make_unique<BodyAidingHost>(filter_, filter_.params().use_magnetometer);
  aiding->setup(*host_);
  aiding_ = aiding;
  gated_channels_.assign(static_cast<std::size_t>(aiding->size()), {});
  warned_reacquire_.assign(static_cast<std::size_t>(aiding->size()), false);
  for (int c = 0; c < static_cast<int>(f.channels().size()); ++c) {
    const eskf::ChannelStats& st = f.channels()[static_cast<std::size_t>(c)];
    if (st.gate_probability <= 0.0) continue;
    for (int i = 0; i < aiding->size(); ++i) {
      const std::string prefix = aiding->config(i).name + ".";
      if (st.name.rfind(prefix, 0) == 0) gated_channels_[static_cast<std::size_t>(i)].push_back(eskf::ChannelId{c});
    }
  }
  filter_.set_absolute_aiding(aiding->size() > 0);  // the fixes observe the body's common velocity
  const int dim1 = f.state().error_dim();
  if (f.grouped() && dim1 > dim0) {  // the modules' blocks: one covariance group of their own
    std::vector<eskf::Filter::CovarianceGroup> groups = f.covariance_groups();
    groups.push_back({dim0, dim1 - dim0});
    f.set_covariance_groups(std::move(groups));
  }
  const double frame_s = 1.0 / rate_hz_;
  const Duration latency = aiding->max_latency();
  if (latency.count() > 0) window_ = latency + duration_from_seconds(replay_margin_s_ + frame_s);
}

void BodyTracker::push_aiding(int instance, const aiding::Sample& raw) {
  if (aiding_ == nullptr) throw std::logic_error("BodyTracker::push_aiding without set_aiding");
  if (instance < 0 || instance >= aiding_->size()) {
    throw std::invalid_argument(fmt::format("BodyTracker::push_aiding: no aiding instance {}", instance));
  }
  ++aiding_counters_.samples;
  if (!raw.t.is_valid()) {
    ++aiding_counters_.non_finite_time;
    aiding_->count_too_late(instance);
    return;
  }
  const Timestamp tau = aiding_->validity(instance, raw.t);
  const bool late = t_.is_valid() && tau <= t_;
  if (late && (history_.empty() || tau <= history_.front().t)) {
    ++aiding_counters_.too_late;
    aiding_->count_too_late(instance);
    return;
  }
  Logged l{tau, instance, seq_++, std::vector<double>(raw.values.begin(), raw.values.end()), raw.flags, false};
  const auto at = std::upper_bound(log_.begin(), log_.end(), l, [](const Logged& a, const Logged& b) {
    return a.t != b.t ? a.t < b.t : (a.instance != b.instance ? a.instance < b.instance : a.seq < b.seq);
  });
  log_.insert(at, std::move(l));
  if (late) {
    ++aiding_counters_.delayed;
    rewind_and_replay(tau);
  }
}

void BodyTracker::save_checkpoint(std::span<const FrameSample> samples) {
  const double frames = std::ceil(to_seconds(window_) * rate_hz_) + 1.0;
  const std::size_t keep = static_cast<std::size_t>(std::max(2.0, frames));
  if (history_.size() >= keep) {  // reuse the oldest slot's storage
    Checkpoint c = std::move(history_.front());
    history_.pop_front();
    c.filter = filter_;
    c.outputs = outputs_;
    c.detector = detector_;
    history_.push_back(std::move(c));
  } else {
    history_.push_back(Checkpoint{t_, {}, filter_, outputs_, detector_, true, {}, {}, false, {}});
  }
  Checkpoint& c = history_.back();
  c.t = t_;
  c.samples.assign(samples.begin(), samples.end());
  c.empty_frame = contact_frame_ == &empty_frame_;
  c.constraints = constraints_;
  aiding_->save(c.memory);
  c.heading_known = host_->heading_known();
  c.evidence = host_->contact_evidence();
}

void BodyTracker::restore(const Checkpoint& c) {
  filter_ = c.filter;
  outputs_ = c.outputs;
  detector_ = c.detector;
  contact_frame_ = c.empty_frame ? &empty_frame_ : &detector_.frame();
  constraints_ = c.constraints;
  aiding_->restore(c.memory);
  host_->set_heading_known(c.heading_known);
  host_->set_contact_evidence(c.evidence);
}

void BodyTracker::rewind_and_replay(Timestamp tau) {
  // The last checkpoint before tau (push_aiding made sure one exists).
  std::size_t j = history_.size();
  while (j > 0 && history_[j - 1].t >= tau) --j;
  if (j == 0) return;
  const std::size_t from = j - 1;
  restore(history_[from]);
  t_ = history_[from].t;
  ++aiding_counters_.replays;
  for (std::size_t k = from + 1; k < history_.size(); ++k) {
    Checkpoint& c = history_[k];
    t_prev_ = t_;
    t_ = c.t;
    run_frame(c.t, c.samples, true);
    ++aiding_counters_.replayed_frames;
    c.filter = filter_;
    c.outputs = outputs_;
    c.detector = detector_;
    c.empty_frame = contact_frame_ == &empty_frame_;
    c.constraints = constraints_;
    aiding_->save(c.memory);
    c.heading_known = host_->heading_known();
    c.evidence = host_->contact_evidence();
  }
  t_prev_ = history_.size() >= 2 ? history_[history_.size() - 2].t : t_prev_;
}

}  // namespace kt::body
