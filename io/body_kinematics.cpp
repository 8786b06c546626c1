#include "io/body_kinematics.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <stdexcept>
#include <utility>

#include "config/config.h"
#include "io/csv.h"

namespace kt::io {

namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

std::vector<std::string> names_of(const std::vector<std::pair<const char*, int>>& groups) {
  std::vector<std::string> n;
  for (const auto& [name, dim] : groups) {
    if (dim == 4) {
      for (const char* c : {"_w", "_x", "_y", "_z"}) n.push_back(std::string(name) + c);
    } else {
      for (const char* c : {"_x", "_y", "_z"}) n.push_back(std::string(name) + c);
    }
  }
  return n;
}

const std::vector<std::string>& segment_channel_names() {
  static const std::vector<std::string> n =
      names_of({{"q_GB", 4}, {"p_G", 3}, {"v_G", 3}, {"a_G", 3}, {"w_G", 3}, {"dw_G", 3}});
  return n;
}
const std::vector<std::string>& segment_channel_units() {
  static const std::vector<std::string> u = {"",    "",    "",    "",      "m",     "m",     "m",
                                             "m/s", "m/s", "m/s", "m/s^2", "m/s^2", "m/s^2", "rad/s",
                                             "rad/s", "rad/s", "rad/s^2", "rad/s^2", "rad/s^2"};
  return u;
}
const std::vector<std::string>& com_channel_names() {
  static const std::vector<std::string> n = names_of({{"p_G", 3}, {"v_G", 3}, {"a_G", 3}});
  return n;
}
const std::vector<std::string>& com_channel_units() {
  static const std::vector<std::string> u = {"m", "m", "m", "m/s", "m/s", "m/s", "m/s^2", "m/s^2", "m/s^2"};
  return u;
}

void put3(std::vector<double>& v, std::size_t at, const Vector3d& x) {
  v[at] = x.x();
  v[at + 1] = x.y();
  v[at + 2] = x.z();
}
Vector3d get3(const double* v) { return {v[0], v[1], v[2]}; }

// One stream's samples as read: times in file order and `channels` values per sample.
struct StreamData {
  std::size_t channels = 0;
  std::vector<Timestamp> t;
  std::vector<double> v;
};

// Sorts a stream's samples by time and drops repeated times (keeping the first); returns how many were dropped.
std::size_t sort_unique(StreamData& s) {
  const std::size_t n = s.t.size();
  bool sorted = true;
  for (std::size_t i = 1; i < n && sorted; ++i) sorted = s.t[i - 1] < s.t[i];
  if (sorted) return 0;
  std::vector<std::size_t> order(n);
  for (std::size_t i = 0; i < n; ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return s.t[a] < s.t[b]; });
  StreamData out;
  out.channels = s.channels;
  for (const std::size_t i : order) {
    if (!out.t.empty() && out.t.back() == s.t[i]) continue;
    out.t.push_back(s.t[i]);
    out.v.insert(out.v.end(), s.v.begin() + static_cast<std::ptrdiff_t>(i * s.channels),
                 s.v.begin() + static_cast<std::ptrdiff_t>((i + 1) * s.channels));
  }
  const std::size_t dropped = n - out.t.size();
  s = std::move(out);
  return dropped;
}

// Index of time t in a sorted stream, or -1.
std::ptrdiff_t find_time(const StreamData& s, Timestamp t) {
  const auto it = std::lower_bound(s.t.begin(), s.t.end(), t);
  return it != s.t.end() && *it == t ? it - s.t.begin() : -1;
}

}  // namespace

// ---------------------------------------------------------------------------------------------------------------
// Body dimensions

nlohmann::json body_dimensions_to_json(const model::BodyDimensions& body) {
  nlohmann::json j = {{"height", body.height},
                      {"arm_span", body.arm_span},
                      {"foot_length", body.foot_length},
                      {"mass", body.mass},
                      {"sex", body.sex}};
  if (!body.landmarks_measured.empty()) {
    nlohmann::json l = nlohmann::json::object();
    for (const auto& [name, value] : body.landmarks_measured) l[name] = value;
    j["landmarks_measured"] = std::move(l);
  }
  return j;
}

model::BodyDimensions body_dimensions_from_json(const nlohmann::json& j, const std::string& where) {
  if (!j.is_object()) throw std::invalid_argument(fmt::format("{}: body: not an object", where));
  static const std::vector<std::string> kKeys = {"height", "arm_span", "foot_length", "mass", "sex",
                                                 "landmarks_measured"};
  for (const auto& [key, value] : j.items()) {
    if (std::find(kKeys.begin(), kKeys.end(), key) != kKeys.end()) continue;
    const std::string near = config::closest_match(key, kKeys);
    throw std::invalid_argument(fmt::format("{}: body.{}: unknown key{}", where, key,
                                            near.empty() ? "" : fmt::format("; did you mean '{}'?", near)));
  }
  model::BodyDimensions b;
  const auto number = [&](const char* key, double& out, bool required) {
    const auto it = j.find(key);
    if (it == j.end()) {
      if (required) throw std::invalid_argument(fmt::format("{}: body.{}: missing required key", where, key));
      return;
    }
    if (!it->is_number()) throw std::invalid_argument(fmt::format("{}: body.{}: not a number", where, key));
    out = it->get<double>();
  };
  number("height", b.height, true);
  number("arm_span", b.arm_span, false);
  number("foot_length", b.foot_length, false);
  number("mass", b.mass, false);
  if (const auto it = j.find("sex"); it != j.end()) {
    if (!it->is_string()) throw std::invalid_argument(fmt::format("{}: body.sex: not a string", where));
    b.sex = it->get<std::string>();
  }
  if (const auto it = j.find("landmarks_measured"); it != j.end()) {
    if (!it->is_object()) throw std::invalid_argument(fmt::format("{}: body.landmarks_measured: not an object", where));
    for (const auto& [name, value] : it->items()) {
      if (!value.is_number())
        throw std::invalid_argument(fmt::format("{}: body.landmarks_measured.{}: not a number", where, name));
      b.landmarks_measured[name] = value.get<double>();
    }
  }
  if (const std::string problem = b.validate(); !problem.empty())
    throw std::invalid_argument(fmt::format("{}: body.{}", where, problem));
  return b;
}

// ---------------------------------------------------------------------------------------------------------------
// BodyKinematics

int BodyKinematics::find_segment(std::string_view name) const {
  for (std::size_t i = 0; i < segment_names.size(); ++i)
    if (segment_names[i] == name) return static_cast<int>(i);
  return -1;
}

void BodyKinematics::resize(int samples, bool with_com) {
  const auto n = static_cast<std::size_t>(samples);
  const std::size_t total = n * segment_names.size();
  t.resize(n);
  for (auto* v : {&p_G, &v_G, &a_G, &w_G, &dw_G}) v->resize(total, Vector3d::Zero());
  q_GB.resize(total, Quaterniond::Identity());
  for (auto* v : {&com_p_G, &com_v_G, &com_a_G}) v->resize(with_com ? n : 0, Vector3d::Zero());
  contacts.resize(n * contact_names.size(), 0);
}

std::string BodyKinematics::check() const {
  const std::size_t total = t.size() * segment_names.size();
  if (segment_names.empty()) return "no segments";
  for (const auto* v : {&p_G, &v_G, &a_G, &w_G, &dw_G})
    if (v->size() != total) return fmt::format("{} vectors for {} samples x {} segments", v->size(), t.size(),
                                               segment_names.size());
  if (q_GB.size() != total) return fmt::format("{} orientations for {} samples x {} segments", q_GB.size(), t.size(),
                                               segment_names.size());
  for (const auto* v : {&com_p_G, &com_v_G, &com_a_G})
    if (!v->empty() && v->size() != t.size()) return fmt::format("{} CoM values for {} samples", v->size(), t.size());
  if (contacts.size() != t.size() * contact_names.size())
    return fmt::format("{} contact values for {} samples x {} contacts", contacts.size(), t.size(),
                       contact_names.size());
  for (std::size_t k = 1; k < t.size(); ++k)
    if (!(t[k - 1] < t[k])) return fmt::format("sample {}: time {} ns not after {} ns", k, t[k].ns, t[k - 1].ns);
  return "";
}

void describe_body_kinematics(RecordingHeader& header, const std::string& model, const model::BodyDimensions& body) {
  header.body = body_dimensions_to_json(body);
  if (!header.suit.is_object()) header.suit = nlohmann::json::object();
  header.suit["model"] = model;
  if (!header.extra.is_object()) header.extra = nlohmann::json::object();
  header.extra["content"] = std::string(kBodyKinematicsContent);
}

// ---------------------------------------------------------------------------------------------------------------
// Writing

BodyKinematicsWriter::BodyKinematicsWriter(RecordingWriter& writer, const std::vector<std::string>& segment_names,
                                           const Options& options)
    : writer_(writer) {
  std::set<std::string> seen;  // checked before any stream is declared: a bad call leaves the writer as it was
  for (const std::string& name : segment_names) {
    if (name.empty()) throw std::invalid_argument("BodyKinematicsWriter: empty segment name");
    if (!seen.insert(name).second)
      throw std::invalid_argument(fmt::format("BodyKinematicsWriter: segment {} named twice", name));
  }
  for (const std::string& name : segment_names) {
    StreamInfo info;
    info.name = options.segment_prefix + name;
    info.type = std::string(kSegmentKinematicsType);
    info.site = name;
    info.rate_hz = options.rate_hz;
    info.channels = kSegmentKinematicsChannels;
    info.channel_names = segment_channel_names();
    info.channel_units = segment_channel_units();
    segment_streams_.push_back(writer_.add_stream(std::move(info)));
  }
  if (options.centre_of_mass) {
    StreamInfo info;
    info.name = "centre_of_mass";
    info.type = std::string(kCentreOfMassType);
    info.rate_hz = options.rate_hz;
    info.channels = kCentreOfMassChannels;
    info.channel_names = com_channel_names();
    info.channel_units = com_channel_units();
    com_stream_ = writer_.add_stream(std::move(info));
  }
  if (!options.contact_names.empty()) {
    StreamInfo info;
    info.name = "contacts";
    info.type = std::string(kContactsType);
    info.rate_hz = options.rate_hz;
    info.channels = options.contact_names.size();
    info.channel_names = options.contact_names;
    info.channel_units = std::vector<std::string>(options.contact_names.size(), "");
    contacts_stream_ = writer_.add_stream(std::move(info));
    contact_count_ = options.contact_names.size();
  }
  values_.resize(std::max({kSegmentKinematicsChannels, kCentreOfMassChannels, contact_count_}));
}

void BodyKinematicsWriter::write(Timestamp t, std::span<const SegmentKinematics> segments) {
  if (segments.size() != segment_streams_.size()) {
    throw std::invalid_argument(fmt::format("BodyKinematicsWriter::write: {} segments, {} declared", segments.size(),
                                            segment_streams_.size()));
  }
  for (std::size_t i = 0; i < segments.size(); ++i) {
    const SegmentKinematics& s = segments[i];
    values_[0] = s.q_GB.w();
    values_[1] = s.q_GB.x();
    values_[2] = s.q_GB.y();
    values_[3] = s.q_GB.z();
    put3(values_, 4, s.p_G);
    put3(values_, 7, s.v_G);
    put3(values_, 10, s.a_G);
    put3(values_, 13, s.w_G);
    put3(values_, 16, s.dw_G);
    writer_.write(segment_streams_[i], t, std::span<const double>(values_.data(), kSegmentKinematicsChannels));
  }
}

void BodyKinematicsWriter::write_com(Timestamp t, const CentreOfMassState& com) {
  if (!com_stream_) throw std::logic_error("BodyKinematicsWriter::write_com: no centre_of_mass stream declared");
  put3(values_, 0, com.p_G);
  put3(values_, 3, com.v_G);
  put3(values_, 6, com.a_G);
  writer_.write(*com_stream_, t, std::span<const double>(values_.data(), kCentreOfMassChannels));
}

void BodyKinematicsWriter::write_contacts(Timestamp t, std::span<const std::uint8_t> in_contact) {
  if (!contacts_stream_) throw std::logic_error("BodyKinematicsWriter::write_contacts: no contacts stream declared");
  if (in_contact.size() != contact_count_) {
    throw std::invalid_argument(fmt::format("BodyKinematicsWriter::write_contacts: {} values, {} contacts declared",
                                            in_contact.size(), contact_count_));
  }
  for (std::size_t i = 0; i < contact_count_; ++i) values_[i] = in_contact[i] != 0 ? 1.0 : 0.0;
  writer_.write(*contacts_stream_, t, std::span<const double>(values_.data(), contact_count_));
}

void BodyKinematicsWriter::write_all(const BodyKinematics& body) {
  if (const std::string problem = body.check(); !problem.empty())
    throw std::invalid_argument("BodyKinematicsWriter::write_all: " + problem);
  std::vector<SegmentKinematics> s(static_cast<std::size_t>(body.segment_count()));
  const bool com = com_stream_ && body.has_com();
  const bool contacts = contacts_stream_ && body.has_contacts() && body.contact_names.size() == contact_count_;
  for (int k = 0; k < body.sample_count(); ++k) {
    for (int i = 0; i < body.segment_count(); ++i) {
      const std::size_t at = body.index(k, i);
      SegmentKinematics& x = s[static_cast<std::size_t>(i)];
      x.q_GB = body.q_GB[at];
      x.p_G = body.p_G[at];
      x.v_G = body.v_G[at];
      x.a_G = body.a_G[at];
      x.w_G = body.w_G[at];
      x.dw_G = body.dw_G[at];
    }
    const Timestamp t = body.t[static_cast<std::size_t>(k)];
    write(t, s);
    const auto ks = static_cast<std::size_t>(k);
    if (com) write_com(t, {body.com_p_G[ks], body.com_v_G[ks], body.com_a_G[ks]});
    if (contacts) write_contacts(t, std::span<const std::uint8_t>(body.contacts.data() + ks * contact_count_,
                                                                  contact_count_));
  }
}

void write_body_kinematics(const std::string& path, const BodyKinematics& body, RecordingKind kind,
                           const std::string& created) {
  RecordingHeader h;
  h.kind = kind;
  h.created = created;
  describe_body_kinematics(h, body.model, body.body);
  RecordingWriter w(path, h);
  BodyKinematicsWriter::Options o;
  o.centre_of_mass = body.has_com();
  o.contact_names = body.has_contacts() ? body.contact_names : std::vector<std::string>{};
  o.rate_hz = body.rate_hz;
  BodyKinematicsWriter bw(w, body.segment_names, o);
  for (const RecordingEvent& e : body.events) w.mark_event(e);
  bw.write_all(body);
  w.close();
}

// ---------------------------------------------------------------------------------------------------------------
// Reading

BodyKinematics read_body_kinematics(const std::string& path, BodyKinematicsReadReport* report) {
  BodyKinematicsReadReport local;
  BodyKinematicsReadReport& rep = report != nullptr ? *report : local;
  rep = {};
  RecordingReader r(path);
  BodyKinematics out;
  std::map<std::uint16_t, StreamData> data;  // by stream id: segment, CoM and contacts streams
  const auto wanted = [](const StreamInfo& s) {
    return s.type == kSegmentKinematicsType || s.type == kCentreOfMassType || s.type == kContactsType;
  };
  while (const Chunk* c = r.next_chunk()) {
    if (c->type == ChunkType::kEvent) {
      out.events.push_back(c->event);
      continue;
    }
    if (c->type != ChunkType::kSamples) continue;
    const StreamInfo* info = r.header().find_stream(c->samples.stream());
    if (info == nullptr || !wanted(*info)) continue;
    StreamData& d = data[info->id.value];
    const SamplesView& s = c->samples;
    d.channels = s.channels();
    for (std::size_t i = 0; i < s.size(); ++i) {
      d.t.push_back(s.time(i));
      for (std::size_t k = 0; k < s.channels(); ++k) d.v.push_back(s.value(i, k));
    }
  }
  const RecordingHeader& h = r.header();
  rep.kind = h.kind;
  for (const std::string& w : r.report().warnings()) rep.warnings.push_back(w);

  // The segment streams, in declaration order.
  std::vector<const StreamInfo*> segs;
  const StreamInfo* com_info = nullptr;
  const StreamInfo* contacts_info = nullptr;
  for (const StreamInfo& s : h.streams) {
    if (s.type == kSegmentKinematicsType) {
      if (s.channels != kSegmentKinematicsChannels) {
        throw FormatError(path, 0, fmt::format("stream {}: type {} has {} channels, expected {}", s.name, s.type,
                                               s.channels, kSegmentKinematicsChannels));
      }
      const std::string name = s.site.empty() ? s.name : s.site;
      if (out.find_segment(name) >= 0)
        throw FormatError(path, 0, fmt::format("stream {}: segment {} has two segment_kinematics streams", s.name, name));
      out.segment_names.push_back(name);
      segs.push_back(&s);
    } else if (s.type == kCentreOfMassType && com_info == nullptr) {
      if (s.channels != kCentreOfMassChannels) {
        throw FormatError(path, 0, fmt::format("stream {}: type {} has {} channels, expected {}", s.name, s.type,
                                               s.channels, kCentreOfMassChannels));
      }
      com_info = &s;
    } else if (s.type == kContactsType && contacts_info == nullptr) {
      contacts_info = &s;
    }
  }
  if (segs.empty()) {
    std::vector<std::string> types;
    for (const StreamInfo& s : h.streams) types.push_back(s.name + " (" + s.type + ")");
    throw FormatError(path, 0,
                      fmt::format("no {} stream: this is not a body-kinematics file (streams: {})",
                                  kSegmentKinematicsType, types.empty() ? "none" : fmt::format("{}", fmt::join(types, ", "))));
  }
  out.rate_hz = segs.front()->rate_hz;
  if (const auto it = h.suit.find("model"); it != h.suit.end() && it->is_string()) {
    out.model = it->get<std::string>();
  } else if (const auto e = h.extra.find("model"); e != h.extra.end() && e->is_string()) {
    out.model = e->get<std::string>();
  }
  if (h.body.is_object() && !h.body.empty()) {
    try {
      out.body = body_dimensions_from_json(h.body, path);
    } catch (const std::invalid_argument& e) {
      throw FormatError(path, 0, fmt::format("header: {}", e.what()));
    }
  } else {
    rep.warnings.push_back(fmt::format("{}: the header has no body dimensions; the defaults are used", path));
  }

  // Align the segments by time: keep the times every segment stream has.
  std::vector<StreamData*> sd;
  for (const StreamInfo* s : segs) {
    StreamData& d = data[s->id.value];
    d.channels = kSegmentKinematicsChannels;
    if (const std::size_t n = sort_unique(d); n > 0) {
      rep.warnings.push_back(fmt::format("{}: stream {}: {} samples out of time order or repeated (kept the first)",
                                         path, s->name, n));
    }
    sd.push_back(&d);
  }
  std::vector<Timestamp> common = sd.front()->t;
  std::set<std::int64_t> all;
  for (const StreamData* d : sd) {
    for (const Timestamp t : d->t) all.insert(t.ns);
    std::vector<Timestamp> next;
    std::set_intersection(common.begin(), common.end(), d->t.begin(), d->t.end(), std::back_inserter(next));
    common = std::move(next);
  }
  rep.samples_dropped = all.size() - common.size();
  if (common.empty()) {
    throw FormatError(path, 0,
                      all.empty() ? std::string("the segment streams hold no samples")
                                  : fmt::format("no sample time is common to all {} segment streams", segs.size()));
  }
  if (rep.samples_dropped > 0) {
    rep.warnings.push_back(fmt::format("{}: {} sample times are missing in some segment streams and were dropped ({} "
                                       "kept)",
                                       path, rep.samples_dropped, common.size()));
  }

  // Optional parts: kept only when they have every kept time.
  StreamData* com = nullptr;
  StreamData* con = nullptr;
  const auto optional_stream = [&](const StreamInfo* info, const char* what) -> StreamData* {
    if (info == nullptr) return nullptr;
    StreamData& d = data[info->id.value];
    d.channels = info->channels;
    sort_unique(d);
    for (const Timestamp t : common) {
      if (find_time(d, t) < 0) {
        rep.warnings.push_back(fmt::format("{}: stream {} has no sample at {} ns: {} left out", path, info->name,
                                           t.ns, what));
        return nullptr;
      }
    }
    return &d;
  };
  com = optional_stream(com_info, "the centre of mass");
  con = optional_stream(contacts_info, "the contacts");
  if (con != nullptr) out.contact_names = contacts_info->channel_names;

  const int n = static_cast<int>(common.size());
  out.resize(n, com != nullptr);
  std::vector<std::size_t> cursor(sd.size(), 0);
  for (int k = 0; k < n; ++k) {
    const Timestamp t = common[static_cast<std::size_t>(k)];
    out.t[static_cast<std::size_t>(k)] = t;
    for (std::size_t i = 0; i < sd.size(); ++i) {
      const StreamData& d = *sd[i];
      while (d.t[cursor[i]] < t) ++cursor[i];  // t is in every stream, so this stops at it
      const double* v = d.v.data() + cursor[i] * kSegmentKinematicsChannels;
      const std::size_t at = out.index(k, static_cast<int>(i));
      out.q_GB[at] = Quaterniond(v[0], v[1], v[2], v[3]);
      out.p_G[at] = get3(v + 4);
      out.v_G[at] = get3(v + 7);
      out.a_G[at] = get3(v + 10);
      out.w_G[at] = get3(v + 13);
      out.dw_G[at] = get3(v + 16);
    }
    const auto ks = static_cast<std::size_t>(k);
    if (com != nullptr) {
      const double* v = com->v.data() + static_cast<std::size_t>(find_time(*com, t)) * kCentreOfMassChannels;
      out.com_p_G[ks] = get3(v);
      out.com_v_G[ks] = get3(v + 3);
      out.com_a_G[ks] = get3(v + 6);
    }
    if (con != nullptr) {
      const std::size_t m = out.contact_names.size();
      const double* v = con->v.data() + static_cast<std::size_t>(find_time(*con, t)) * m;
      for (std::size_t c = 0; c < m; ++c) out.contacts[ks * m + c] = v[c] > 0.5 ? 1 : 0;
    }
  }
  return out;
}

}  // namespace kt::io
