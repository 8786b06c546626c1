#include "engine/body/body_aiding_host.h"

#include <fmt/format.h>

#include <cmath>

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <array>
#include <map>

#include "aiding/uwb.h"
#include "config/config.h"
#include "engine/body/body_tracker.h"
#include "engine/math/so3.h"
#include "io/recording.h"

namespace kt::body {

using Eigen::Matrix3d;
using Eigen::Quaterniond;
using Eigen::Vector3d;

namespace {

// Segment origins in the reference pose, where every segment frame is aligned, in those common axes (B): the root
// turned to the identity.
std::vector<Vector3d> reference_origins(const model::SkeletonModel& m) {
  model::ReferencePose rp = model::reference_pose(m, 0.0);
  rp.q_parent_child.front() = Quaterniond::Identity();
  model::PoseData pose(m);
  model::forward_kinematics(m, rp.p_G_root, rp.q_parent_child, pose);
  return pose.p_G;
}

// dst += dt * J over the terms of J, merging equal blocks (the same 3-wide block appears once).
void add_scaled(aiding::HostJacobian& dst, const aiding::HostJacobian& J, double scale) {
  for (int i = 0; i < J.size; ++i) {
    const auto& t = J.terms[static_cast<std::size_t>(i)];
    bool merged = false;
    for (int k = 0; k < dst.size; ++k) {
      auto& d = dst.terms[static_cast<std::size_t>(k)];
      if (d.block.err_offset == t.block.err_offset) {
        d.J += scale * t.J;
        merged = true;
        break;
      }
    }
    if (!merged) dst.add(t.block, scale * t.J);
  }
}

}  // namespace

bool resolve_body_mount(const BodyLayout& layout, const aiding::MountSpec& spec, BodyMount& out, std::string& error) {
  const model::SkeletonModel& m = layout.model();
  model::SegmentIndex seg;
  if (spec.segment.empty()) {
    seg = layout.sensor(layout.anchor_sensor()).segment;
    if (!spec.landmark.empty()) {  // a landmark alone names its segment
      const auto lm = m.find_landmark(spec.landmark);
      if (lm) seg = m.landmark(*lm).segment;
    }
  } else {
    const auto s = m.find_segment(spec.segment);
    if (!s) {
      std::vector<std::string> names;
      for (const auto& sg : m.segments()) names.push_back(sg.name);
      error = fmt::format("unknown segment '{}'{}", spec.segment, config::did_you_mean(spec.segment, names));
      return false;
    }
    seg = *s;
  }
  Vector3d u_X = spec.lever_arm_B;
  if (!spec.landmark.empty()) {
    const auto lm = m.find_landmark(spec.landmark);
    if (!lm) {
      std::vector<std::string> names;
      for (const auto& l : m.landmarks()) names.push_back(l.name);
      error = fmt::format("unknown landmark '{}'{}", spec.landmark, config::did_you_mean(spec.landmark, names));
      return false;
    }
    if (m.landmark(*lm).segment != seg) {
      error = fmt::format("landmark '{}' is on segment '{}', not on '{}'", spec.landmark,
                          m.segment(m.landmark(*lm).segment).name, m.segment(seg).name);
      return false;
    }
    u_X += m.landmark(*lm).p_B;
  }
  const SegmentRule& rule = layout.rule(seg);
  int sensor = rule.sensor;
  if (rule.rule == OrientationRule::kInterpolated && rule.alpha > 0.5) sensor = rule.sensor_b;
  if (sensor < 0) {
    error = fmt::format("segment '{}' is carried by no sensor", m.segment(seg).name);
    return false;
  }
  const SensorAlignment& a = layout.sensor(sensor);
  Vector3d u_Y = u_X;
  if (a.segment != seg) {
    const std::vector<Vector3d> origin = reference_origins(m);
    u_Y = origin[seg.slot()] + u_X - origin[a.segment.slot()];
  }
  out.segment = m.segment(seg).name;
  out.segment_index = seg;
  out.sensor = sensor;
  out.l_S = a.q_BS.conjugate() * (u_Y - a.r_B);
  // q_GB(X) = q_GB(Y) for a rigid (or the nearer end of an interpolated) segment: q_GS q_BS(Y)^-1.
  out.q_BS = a.q_BS;
  return true;
}

aiding::PointState body_point(const eskf::State& state, const SensorBlocks& b, const BodyMount& mount,
                              const Vector3d& w_meas_S, const Vector3d& a_G, double back_s) {
  const Quaterniond q = state.quat(b.q);
  const Matrix3d R = q.toRotationMatrix();
  const Vector3d& l = mount.l_S;
  const Vector3d w = w_meas_S - Vector3d(state.vec(b.bg));
  const Vector3d wl = w.cross(l);
  aiding::PointState ps;
  ps.q_GB = (q * mount.q_BS.conjugate()).normalized();
  ps.J_theta.add(aiding::as_block3(b.q), mount.q_BS.toRotationMatrix());
  const Vector3d p = Vector3d(state.vec(b.p)) + R * l;
  const Vector3d v = Vector3d(state.vec(b.v)) + R * wl;
  ps.J_v.add(aiding::as_block3(b.q), Matrix3d(-R * math::skew(wl)));
  ps.J_v.add(b.v, Matrix3d::Identity());
  ps.J_v.add(b.bg, Matrix3d(R * math::skew(l)));
  ps.J_p.add(aiding::as_block3(b.q), Matrix3d(-R * math::skew(l)));
  ps.J_p.add(b.p, Matrix3d::Identity());
  ps.p_G = p - back_s * v;
  ps.v_G = v - back_s * a_G;
  if (back_s != 0.0) add_scaled(ps.J_p, ps.J_v, -back_s);
  return ps;
}

aiding::PointState body_point(const eskf::State& state, const SensorBlocks& b, const CommonBlocks* common,
                              const BodyMount& mount, const Vector3d& w_meas_S, const Vector3d& a_G, double back_s) {
  return body_point(state, b, common, nullptr, mount, w_meas_S, a_G, back_s);
}

namespace {

// Candidate Jacobian terms in order of importance; the HostJacobian takes them while it has room (merging equal
// blocks), so the terms of second order are the ones left out when aiding::HostJacobian::kMaxTerms is reached.
struct TermList {
  std::array<aiding::HostJacobian::Term, 8> t{};
  int n = 0;
  void add(aiding::Block3 block, const Matrix3d& J) {
    for (int k = 0; k < n; ++k) {
      if (t[static_cast<std::size_t>(k)].block.err_offset == block.err_offset) {
        t[static_cast<std::size_t>(k)].J += J;
        return;
      }
    }
    if (n < static_cast<int>(t.size())) t[static_cast<std::size_t>(n++)] = {block, J};
  }
  aiding::HostJacobian take() const {
    aiding::HostJacobian J;
    for (int k = 0; k < n && J.size < aiding::HostJacobian::kMaxTerms; ++k)
      J.add(t[static_cast<std::size_t>(k)].block, t[static_cast<std::size_t>(k)].J);
    return J;
  }
};

}  // namespace

aiding::PointState body_point(const eskf::State& state, const SensorBlocks& b, const CommonBlocks* common,
                              const CommonHeading* heading, const BodyMount& mount, const Vector3d& w_meas_S,
                              const Vector3d& a_G, double back_s) {
  if (common == nullptr && heading == nullptr) return body_point(state, b, mount, w_meas_S, a_G, back_s);
  // The sensor's part at the state's time (exact), then read back to tau, turned by the common heading's nominal
  // about the pivot, moved by the common translation's nominal.
  const aiding::PointState s0 = body_point(state, b, mount, w_meas_S, a_G, 0.0);
  Matrix3d Rh = Matrix3d::Identity();
  Vector3d c = Vector3d::Zero();
  if (heading != nullptr) {
    Rh = math::exp_mat(Vector3d(state.vec(heading->theta)));
    c = heading->pivot_G;
  }
  const Vector3d p0 = s0.p_G - back_s * s0.v_G;  // the sensor part at tau
  aiding::PointState ps;
  ps.p_G = c + Rh * (p0 - c);
  ps.v_G = Rh * (s0.v_G - back_s * a_G);
  ps.q_GB = (Quaterniond(Rh) * s0.q_GB).normalized();
  TermList Jp, Jv;
  // Order of importance: the sensor's q and p (v), the common translation, the common heading, then the read-back's
  // v term and the b_g terms (second order: back_s < one frame; |l_S| x a bias error, millimetres per second).
  const auto sensor_terms = [&](TermList& L, const aiding::HostJacobian& J, bool include_bg) {
    for (int i = 0; i < J.size; ++i) {
      const auto& t = J.terms[static_cast<std::size_t>(i)];
      if (!include_bg && t.block.err_offset == b.bg.err_offset) continue;
      L.add(t.block, Rh * t.J);
    }
  };
  sensor_terms(Jp, s0.J_p, false);
  sensor_terms(Jv, s0.J_v, false);
  if (common != nullptr) {
    const Vector3d cp = state.vec(common->p), cv = state.vec(common->v);
    ps.p_G += cp - back_s * cv;
    ps.v_G += cv;
    Jp.add(common->p, Matrix3d::Identity());
    Jv.add(common->v, Matrix3d::Identity());
  }
  if (heading != nullptr) {  // a small turn dtheta about c: dp = dtheta x (p - c), dv = dtheta x v, q on the left
    Jp.add(heading->theta, Matrix3d(-math::skew(Vector3d(Rh * (p0 - c)))));
    Jv.add(heading->theta, Matrix3d(-math::skew(Vector3d(Rh * s0.v_G))));
  }
  if (back_s != 0.0) {  // p(tau) = p - back_s v: the v and q terms of J_v (q merges into the q term)
    for (int i = 0; i < s0.J_v.size; ++i) {
      const auto& t = s0.J_v.terms[static_cast<std::size_t>(i)];
      if (t.block.err_offset != b.bg.err_offset) Jp.add(t.block, -back_s * Rh * t.J);
    }
    for (int i = 0; i < s0.J_v.size; ++i) {
      const auto& t = s0.J_v.terms[static_cast<std::size_t>(i)];
      if (t.block.err_offset == b.bg.err_offset) Jp.add(t.block, -back_s * Rh * t.J);
    }
  }
  for (int i = 0; i < s0.J_v.size; ++i) {
    const auto& t = s0.J_v.terms[static_cast<std::size_t>(i)];
    if (t.block.err_offset == b.bg.err_offset) Jv.add(t.block, Rh * t.J);
  }
  ps.J_p = Jp.take();
  ps.J_v = Jv.take();
  ps.J_theta = s0.J_theta;
  if (heading != nullptr) ps.J_theta.add(heading->theta, Matrix3d(ps.q_GB.toRotationMatrix().transpose()));
  return ps;
}

BodyAidingHost::BodyAidingHost(BodyFilter& filter, bool heading_known)
    : filter_(&filter), heading_known_(heading_known) {}

aiding::MountHandle BodyAidingHost::resolve_mount(const aiding::MountSpec& mount, std::string& error) {
  BodyMount m;
  if (!resolve_body_mount(filter_->layout(), mount, m, error)) return {};
  mounts_.push_back(m);
  return aiding::MountHandle{static_cast<int>(mounts_.size()) - 1};
}

aiding::PointState BodyAidingHost::point(aiding::MountHandle mount) const {
  const BodyMount& m = mounts_.at(static_cast<std::size_t>(mount.index));
  const SensorEstimate& e = filter_->sensor(m.sensor);
  const SensorBlocks& b = filter_->blocks(m.sensor);
  // The raw rate of the sensor's last sample (the estimate holds it bias-corrected); a dropout: at rest.
  const Vector3d w_meas = e.valid ? Vector3d(e.w_S + e.gyr_bias) : Vector3d(filter_->filter().state().vec(b.bg));
  const auto& common = filter_->common_blocks();
  const auto& heading = filter_->common_heading();
  return body_point(filter_->filter().state(), b, common ? &*common : nullptr, heading ? &*heading : nullptr, m,
                    w_meas, e.a_G, back_s_);
}

Vector3d BodyAidingHost::gravity_G() const { return {0.0, 0.0, -filter_->params().gravity_mps2}; }

bool BodyAidingHost::gyro_bias(aiding::MountHandle mount, aiding::Block3& block, Vector3d& value) const {
  const BodyMount& m = mounts_.at(static_cast<std::size_t>(mount.index));
  const SensorBlocks& b = filter_->blocks(m.sensor);
  block = b.bg;
  value = filter_->filter().state().vec(b.bg);
  return true;
}

void BodyAidingHost::report_contact(aiding::MountHandle mount, const aiding::ContactReport& report) {
  if (mount.index < 0 || static_cast<std::size_t>(mount.index) >= mounts_.size()) return;
  const model::SegmentIndex seg = mounts_[static_cast<std::size_t>(mount.index)].segment_index;
  if (!seg.valid() || !report.t.is_valid()) return;
  ++contact_reports_;
  auto it = std::find_if(evidence_.begin(), evidence_.end(), [&](const ContactEvidence& e) { return e.segment == seg; });
  if (it == evidence_.end()) {
    evidence_.push_back(ContactEvidence{});
    it = evidence_.end() - 1;
    it->segment = seg;
  } else if (report.t < it->t) {
    ++contact_out_of_order_;
    return;
  }
  it->t = report.t;
  it->state = report.in_stance  ? ForceState::kStance
              : report.unloaded ? ForceState::kSwing
                                : ForceState::kUndecided;
  it->force_N = report.force_N;
  it->cop_B = report.cop_B;
}

void BodyAidingHost::rotate_heading(double dpsi, double sigma, const Vector3d& pivot_G) {
  filter_->refresh();  // folds the common translation's offset into the sensors
  eskf::State& s = filter_->mutable_filter().state();
  Eigen::MatrixXd& P = s.covariance();
  const Matrix3d Rz = Eigen::AngleAxisd(dpsi, Vector3d::UnitZ()).toRotationMatrix();
  // Rows then columns of a 3-wide block by M: P <- T P T^T with T = I except M on that block.
  const auto transform = [&P](int at, const Matrix3d& M) {
    P.middleRows<3>(at) = (M * P.middleRows<3>(at)).eval();
    P.middleCols<3>(at) = (P.middleCols<3>(at) * M.transpose()).eval();
  };
  for (int i = 0; i < filter_->sensor_count(); ++i) {
    const SensorBlocks& b = filter_->blocks(i);
    s.set_quat(b.q, Quaterniond(Rz) * s.quat(b.q));
    s.vec(b.p) = pivot_G + Rz * (Vector3d(s.vec(b.p)) - pivot_G);
    s.vec(b.v) = Rz * Vector3d(s.vec(b.v));
    transform(b.p.err_offset, Rz);
    transform(b.v.err_offset, Rz);
    const Vector3d u = s.quat(b.q).conjugate() * Vector3d::UnitZ();
    transform(b.q.err_offset, Matrix3d(Matrix3d::Identity() - u * u.transpose()));
    P.block<3, 3>(b.q.err_offset, b.q.err_offset) += sigma * sigma * u * u.transpose();
  }
  if (const auto& c = filter_->common_blocks()) {
    transform(c->p.err_offset, Rz);
    transform(c->v.err_offset, Rz);
  }
  if (const auto& h = filter_->common_heading()) {  // the whole body's yaw: the module's sigma (x, y stay at zero)
    Matrix3d var = Matrix3d::Zero();
    var(2, 2) = sigma * sigma;
    s.reset_block_covariance(h->theta, var);
  }
  P = (0.5 * (P + P.transpose())).eval();
  filter_->refresh();
  heading_known_ = true;
  ++heading_inits_;
}

void BodyAidingHost::translate(const Vector3d& d_G) {
  filter_->refresh();
  eskf::State& s = filter_->mutable_filter().state();
  for (int i = 0; i < filter_->sensor_count(); ++i) {
    const SensorBlocks& b = filter_->blocks(i);
    s.vec(b.p) = Vector3d(s.vec(b.p)) + d_G;
  }
  filter_->shift_pivot(d_G);
  filter_->refresh();
}

void load_aiding_file(const std::string& path, aiding::AidingSet& aiding) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::BadFile&) {
    throw config::ConfigError(path, 0, 0, "", "cannot read the file");
  } catch (const YAML::Exception& e) {
    throw config::ConfigError(path, e.mark.line + 1, e.mark.column + 1, "", e.msg);
  }
  if (!root.IsMap()) throw config::ConfigError(path, 1, 1, "", "expected a map with an 'aiding' list");
  bool found = false;
  for (const auto& kv : root) {
    const std::string key = kv.first.Scalar();
    if (key == "aiding") {
      aiding.load(kv.second, path, "aiding");
      found = true;
    } else if (key != "description") {
      throw config::ConfigError(path, kv.first.Mark().line + 1, kv.first.Mark().column + 1, key,
                                "unknown section" + config::did_you_mean(key, {"aiding", "description"}) +
                                    " (sections: aiding, description)");
    }
  }
  if (!found) throw config::ConfigError(path, 1, 1, "aiding", "missing: the list of aiding instances");
}

RecordingAidingFeed::RecordingAidingFeed(const std::string& recording_path, aiding::AidingSet& aiding)
    : aiding_(&aiding) {
  io::RecordingReader r(recording_path);
  const io::RecordingHeader& h = r.header();
  std::map<std::uint16_t, std::vector<int>> by_stream;  // stream id -> indices into streams_
  // UWB per-reader streams that feed a merged stream an instance consumes: stream id -> index into `readers`.
  std::map<std::uint16_t, std::size_t> reader_ids;
  std::vector<aiding::AidingStream> readers;
  std::vector<int> merged_instances;  // instances bound to a merged stream (after reading)
  for (int i = 0; i < aiding.size(); ++i) {
    const std::string& name = aiding.config(i).stream;
    const io::StreamInfo* s = h.find_stream(name);
    if (s == nullptr) {
      bool any = false;
      for (const io::StreamInfo& si : h.streams) {
        const aiding::StreamDescription d = aiding::describe_stream(si);
        if (!aiding::is_uwb_reader_stream(d) || aiding::uwb_merged_stream_name(d) != name) continue;
        any = true;
        if (reader_ids.count(si.id.value) != 0) continue;
        reader_ids[si.id.value] = readers.size();
        aiding::AidingStream as;
        as.info = d;
        readers.push_back(std::move(as));
      }
      if (any) merged_instances.push_back(i);
      continue;  // without any: AidingSet::setup names the unbound instance
    }
    const aiding::StreamDescription d = aiding::describe_stream(*s);
    aiding.bind(i, d);
    Stream st;
    st.instance = i;
    st.channels = s->channel_names.size();
    st.description = d;
    by_stream[s->id.value].push_back(static_cast<int>(streams_.size()));
    streams_.push_back(std::move(st));
  }
  std::vector<aiding::PhaseWindow> phases;
  while (const io::Chunk* c = r.next_chunk()) {
    if (c->type == io::ChunkType::kEvent) {
      const io::RecordingEvent& e = c->event;
      if (e.kind == io::EventKind::kPhaseStart) {
        phases.push_back(aiding::PhaseWindow{e.label, e.t, Timestamp::invalid()});
      } else if (e.kind == io::EventKind::kPhaseEnd) {
        for (auto it = phases.rbegin(); it != phases.rend(); ++it) {
          if (it->label == e.label && !it->end.is_valid()) {
            it->end = e.t;
            break;
          }
        }
      }
      continue;
    }
    if (c->type != io::ChunkType::kSamples) continue;
    const io::SamplesView& sv = c->samples;
    if (const auto rd = reader_ids.find(sv.stream().value); rd != reader_ids.end()) {
      aiding::AidingStream& as = readers[rd->second];
      const std::size_t n = as.info.channel_names.size();
      for (std::size_t i = 0; i < sv.size(); ++i) {
        as.t.push_back(sv.time(i));
        for (std::size_t k = 0; k < n; ++k) as.values.push_back(k < sv.channels() ? sv.value(i, k) : NAN);
        as.flags.push_back(sv.flags(i));
      }
    }
    const auto it = by_stream.find(sv.stream().value);
    if (it == by_stream.end()) continue;
    for (int si : it->second) {
      Stream& st = streams_[static_cast<std::size_t>(si)];
      for (std::size_t i = 0; i < sv.size(); ++i) {
        st.t.push_back(sv.time(i));
        for (std::size_t k = 0; k < st.channels; ++k) st.values.push_back(k < sv.channels() ? sv.value(i, k) : NAN);
        st.flags.push_back(sv.flags(i));
      }
    }
  }
  if (!merged_instances.empty()) {
    std::vector<aiding::AidingStream> merged = aiding::merge_uwb_reader_streams(readers);
    for (const int i : merged_instances) {
      for (const aiding::AidingStream& m : merged) {
        if (m.info.name != aiding.config(i).stream) continue;
        aiding.bind(i, m.info);
        Stream st;
        st.instance = i;
        st.channels = m.channels();
        st.description = m.info;
        st.t = m.t;
        st.values = m.values;
        st.flags = m.flags;
        streams_.push_back(std::move(st));
        break;
      }
    }
  }
  aiding.set_phases(std::move(phases));
  for (std::size_t s = 0; s < streams_.size(); ++s) {
    const Stream& st = streams_[s];
    for (std::size_t k = 0; k < st.t.size(); ++k) {
      events_.push_back(Event{aiding.arrival(st.instance, aiding.validity(st.instance, st.t[k])),
                              static_cast<int>(s), k});
    }
  }
  std::stable_sort(events_.begin(), events_.end(), [](const Event& a, const Event& b) { return a.arrival < b.arrival; });
}

std::size_t RecordingAidingFeed::sample_count() const { return events_.size(); }

void RecordingAidingFeed::push_until(Timestamp t, BodyTracker& tracker) {
  while (next_ < events_.size() && events_[next_].arrival <= t) {
    const Event& e = events_[next_++];
    const Stream& st = streams_[static_cast<std::size_t>(e.stream)];
    const aiding::Sample smp{st.t[e.k], std::span<const double>(st.values.data() + e.k * st.channels, st.channels),
                             st.flags[e.k]};
    tracker.push_aiding(st.instance, smp);
  }
}

AnchorResult RecordingAidingFeed::anchor(BodyTracker& tracker, Timestamp t0) {
  std::vector<AnchorStream> in;
  for (const Stream& st : streams_) {
    AnchorStream a;
    a.instance = st.instance;
    a.description = &st.description;
    a.samples.reserve(st.t.size());
    for (std::size_t k = 0; k < st.t.size(); ++k)
      a.samples.push_back(aiding::Sample{
          st.t[k], std::span<const double>(st.values.data() + k * st.channels, st.channels), st.flags[k]});
    in.push_back(std::move(a));
  }
  const AnchorResult r = anchor_body(tracker, *aiding_, in, t0);
  if (r.anchored() || !r.notes.empty()) tracker.add_warning(r.text());
  return r;
}

namespace {

constexpr double kDegPerRad = 180.0 / 3.14159265358979323846;

int channel_of(const aiding::StreamDescription& d, const char* name) {
  for (std::size_t c = 0; c < d.channel_names.size(); ++c)
    if (d.channel_names[c] == name) return static_cast<int>(c);
  return -1;
}

// The samples of one stream used by the anchor: those valid in [t0 - window, t0], else the first valid after t0
// that `usable` accepts.
template <typename Usable>
std::vector<const aiding::Sample*> still_samples(const aiding::AidingSet& aiding, const AnchorStream& s, Timestamp t0,
                                                 const AnchorOptions& o, Usable usable, bool& after) {
  std::vector<const aiding::Sample*> in_window;
  const aiding::Sample* first_after = nullptr;
  Timestamp first_tv = Timestamp::invalid();
  for (const aiding::Sample& x : s.samples) {
    if (!x.t.is_valid() || !usable(x)) continue;
    const Timestamp tv = aiding.validity(s.instance, x.t);
    if (tv <= t0 && tv >= t0 - duration_from_seconds(o.window_s)) {
      in_window.push_back(&x);
    } else if (tv > t0 && tv <= t0 + duration_from_seconds(o.after_s) && (first_after == nullptr || tv < first_tv)) {
      first_after = &x;
      first_tv = tv;
    }
  }
  after = in_window.empty() && first_after != nullptr;
  if (after) in_window.push_back(first_after);
  return in_window;
}

bool finite_at(const aiding::Sample& x, std::initializer_list<int> channels) {
  for (const int c : channels)
    if (c < 0 || static_cast<std::size_t>(c) >= x.values.size() || !std::isfinite(x.values[static_cast<std::size_t>(c)]))
      return false;
  return true;
}

// UWB: the multilateration of the readers' mean values with the residual check (see the header). false and `why`
// when no fit passes.
bool uwb_anchor_fix(const aiding::UwbModule& uwb, const aiding::StreamDescription& /*d*/,
                    const std::vector<const aiding::Sample*>& samples, const AnchorOptions& o, Vector3d& fix,
                    AnchorResult& r, std::string& why) {
  const aiding::UwbParams& p = uwb.params();
  const std::vector<aiding::UwbReader>& readers = uwb.bound_readers();
  const bool tdoa = uwb.tdoa();
  // TDoA: the reference reader the module bound (the same lookup as the filter's updates).
  const Vector3d ref = tdoa ? Vector3d(uwb.reference_p_G()) : Vector3d::Zero();
  if (tdoa && !ref.allFinite()) {
    why = "no position of the TDoA reference reader";
    return false;
  }
  std::vector<Vector3d> rp;
  std::vector<double> z;
  std::vector<std::string> names;
  for (std::size_t c = 0; c < readers.size(); ++c) {
    double sum = 0.0;
    int n = 0;
    for (const aiding::Sample* x : samples) {
      if (c >= x->values.size()) continue;
      const double v = x->values[c];
      if (!std::isfinite(v) || (!tdoa && (v <= 0.0 || v > p.max_range_m)) || (tdoa && std::abs(v) > p.max_range_m))
        continue;
      sum += v;
      ++n;
    }
    if (n == 0) continue;
    rp.push_back(readers[c].p_G);
    z.push_back(sum / n);
    names.push_back(readers[c].name);
  }
  const std::size_t need = static_cast<std::size_t>(std::max(3, p.min_readers));
  if (rp.size() < need) {
    why = fmt::format("{} readers with ranges in the still window, {} needed (min_readers)", rp.size(), need);
    return false;
  }
  const double limit = o.uwb_residual_sigmas * p.sigma_m;
  std::vector<std::string> dropped;
  while (true) {
    Vector3d centre = Vector3d::Zero();
    for (const Vector3d& x : rp) centre += x;
    centre /= static_cast<double>(rp.size());
    centre.z() -= p.init_below_readers_m;
    Eigen::Matrix3d cov;
    if (!aiding::uwb_multilaterate(rp, z, p.sigma_m, centre, fix, cov, tdoa ? &ref : nullptr)) {
      why = fmt::format("the multilateration of {} readers did not converge (geometry)", rp.size());
      return false;
    }
    std::size_t worst = 0;
    double worst_abs = -1.0, ss = 0.0;
    for (std::size_t i = 0; i < rp.size(); ++i) {
      const double h = (rp[i] - fix).norm() - (tdoa ? (ref - fix).norm() : 0.0);
      const double res = z[i] - h;
      ss += res * res;
      if (std::abs(res) > worst_abs) {
        worst_abs = std::abs(res);
        worst = i;
      }
    }
    r.residual_rms_m = std::sqrt(ss / static_cast<double>(rp.size()));
    r.sigma_h_m = std::sqrt(std::max(0.5 * (cov(0, 0) + cov(1, 1)), 0.0));
    if (worst_abs <= limit) break;
    if (rp.size() <= need) {
      why = fmt::format("the residual of reader {} is {:.2f} m (limit {:.2f} m = {} x sigma_m) with {} readers left{}",
                        names[worst], worst_abs, limit, o.uwb_residual_sigmas, rp.size(),
                        dropped.empty() ? "" : " (dropped " + config::join_names(dropped) + ")");
      return false;
    }
    dropped.push_back(names[worst]);
    rp.erase(rp.begin() + static_cast<std::ptrdiff_t>(worst));
    z.erase(z.begin() + static_cast<std::ptrdiff_t>(worst));
    names.erase(names.begin() + static_cast<std::ptrdiff_t>(worst));
  }
  r.readers = static_cast<int>(rp.size());
  r.readers_dropped = static_cast<int>(dropped.size());
  if (!dropped.empty()) r.notes.push_back(fmt::format("readers dropped by the residual check: {}", config::join_names(dropped)));
  return true;
}

}  // namespace

std::string AnchorResult::text() const {
  std::string out;
  if (!anchored()) {
    out = "aiding anchor: none (the body stays at the calibration pose about G's origin)";
  } else {
    const char* kind = source == AnchorSource::kGnss ? "GNSS fixes"
                       : source == AnchorSource::kLocalPosition ? "local position fixes"
                                                                : "UWB multilateration";
    out = fmt::format("aiding anchor: {} of '{}' ({} {}{}", kind, name, samples,
                      source == AnchorSource::kUwb ? "epochs" : "fixes",
                      after_t0 ? ", the first after the still window" : " in the still window");
    if (source == AnchorSource::kUwb)
      out += fmt::format(", {} readers, residual RMS {:.3f} m, sigma_h {:.3f} m", readers, residual_rms_m, sigma_h_m);
    out += fmt::format("): moved the body by ({:.3f}, {:.3f}, {:.3f}) m", shift_G.x(), shift_G.y(), shift_G.z());
  }
  for (const std::string& n : notes) out += "; " + n;
  return out;
}

AnchorResult anchor_body(BodyTracker& tracker, aiding::AidingSet& aiding, std::span<const AnchorStream> streams,
                         Timestamp t0, const AnchorOptions& options) {
  AnchorResult r;
  BodyAidingHost* host = tracker.aiding_host();
  if (host == nullptr) {
    r.notes.push_back("no aiding host");
    return r;
  }
  // Instance order within a kind, whatever order the caller collected the streams in (live and offline alike).
  std::vector<const AnchorStream*> order;
  for (const AnchorStream& st : streams) order.push_back(&st);
  std::stable_sort(order.begin(), order.end(),
                   [](const AnchorStream* x, const AnchorStream* y) { return x->instance < y->instance; });
  for (const AnchorSource kind : {AnchorSource::kGnss, AnchorSource::kLocalPosition, AnchorSource::kUwb}) {
    for (const AnchorStream* stp : order) {
      const AnchorStream& st = *stp;
      if (st.description == nullptr || st.instance < 0 || st.instance >= aiding.size()) continue;
      const aiding::StreamDescription& d = *st.description;
      const std::string& name = aiding.config(st.instance).name;
      Vector3d fix_G;
      bool after = false;
      int used = 0;
      AnchorResult cand;
      if (kind != AnchorSource::kUwb) {
        const bool gnss = kind == AnchorSource::kGnss;
        const std::array<int, 3> ch = gnss ? std::array<int, 3>{channel_of(d, "latitude"), channel_of(d, "longitude"),
                                                               channel_of(d, "height")}
                                           : std::array<int, 3>{channel_of(d, "p_G_x"), channel_of(d, "p_G_y"),
                                                               channel_of(d, "p_G_z")};
        if (ch[0] < 0 || ch[1] < 0 || ch[2] < 0) continue;
        const auto xs = still_samples(aiding, st, t0, options,
                                      [&](const aiding::Sample& x) { return finite_at(x, {ch[0], ch[1], ch[2]}); },
                                      after);
        if (xs.empty()) {
          r.notes.push_back(fmt::format("'{}': no {} fix near the start", name, gnss ? "GNSS" : "position"));
          continue;
        }
        Vector3d sum = Vector3d::Zero();
        for (const aiding::Sample* x : xs)
          for (int a = 0; a < 3; ++a) sum[a] += x->values[static_cast<std::size_t>(ch[static_cast<std::size_t>(a)])];
        fix_G = sum / static_cast<double>(xs.size());  // GNSS: (lat rad, lon rad, h m); local: G
        if (gnss) {
          const Vector3d lla_deg(fix_G.x() * kDegPerRad, fix_G.y() * kDegPerRad, fix_G.z());
          aiding::LocalFrame& frame = aiding.frame();
          if (!frame.has_origin()) frame.set_origin(lla_deg.x(), lla_deg.y(), lla_deg.z());
          fix_G = frame.to_G(lla_deg);
        }
        used = static_cast<int>(xs.size());
      } else {
        const auto* uwb = dynamic_cast<const aiding::UwbModule*>(&aiding.module(st.instance));
        if (uwb == nullptr || uwb->bound_readers().empty()) continue;
        const std::size_t n_readers = uwb->bound_readers().size();
        const int need = std::max(3, uwb->params().min_readers);
        // In the window every epoch counts (the per-reader means); after it, the first epoch with enough ranges.
        const auto finite_count = [&](const aiding::Sample& v) {
          int n = 0;
          for (std::size_t c = 0; c < n_readers && c < v.values.size(); ++c) n += std::isfinite(v.values[c]) ? 1 : 0;
          return n;
        };
        std::vector<const aiding::Sample*> xs = still_samples(
            aiding, st, t0, options, [&](const aiding::Sample& v) { return finite_count(v) > 0; }, after);
        if (after) {
          xs = still_samples(aiding, st, t0, options,
                             [&](const aiding::Sample& v) { return finite_count(v) >= need; }, after);
          if (!after) xs.clear();  // (cannot happen: the window was empty)
        }
        if (xs.empty()) {
          r.notes.push_back(fmt::format("'{}': no UWB epoch near the start", name));
          continue;
        }
        std::string why;
        if (!uwb_anchor_fix(*uwb, d, xs, options, fix_G, cand, why)) {
          r.notes.push_back(fmt::format("'{}': no UWB anchor: {}", name, why));
          continue;
        }
        used = static_cast<int>(xs.size());
      }
      // The instance's mount as the framework resolves it: the YAML's, else the module's default.
      const aiding::MountSpec spec = aiding.config(st.instance).has_mount ? aiding.config(st.instance).mount
                                                                          : aiding.module(st.instance).default_mount(d);
      BodyMount m;
      std::string error;
      if (!resolve_body_mount(tracker.filter().layout(), spec, m, error)) {
        r.notes.push_back(fmt::format("'{}': {}", name, error));
        continue;
      }
      const BodyFilter& f = tracker.filter();
      const SensorEstimate& e = f.sensor(m.sensor);
      const aiding::PointState ps = body_point(f.filter().state(), f.blocks(m.sensor),
                                               f.common_blocks() ? &*f.common_blocks() : nullptr,
                                               f.common_heading() ? &*f.common_heading() : nullptr, m,
                                               Vector3d(e.w_S + e.gyr_bias), e.a_G, 0.0);
      cand.notes.insert(cand.notes.begin(), r.notes.begin(), r.notes.end());
      r = std::move(cand);
      r.source = kind;
      r.instance = st.instance;
      r.name = name;
      r.fix_G = fix_G;
      r.shift_G = fix_G - ps.p_G;
      r.samples = used;
      r.after_t0 = after;
      host->translate(r.shift_G);
      return r;
    }
  }
  return r;
}

}  // namespace kt::body
