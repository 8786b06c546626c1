// Recording metadata: the header's JSON mapping, stream-type defaults, names, phases, CRC-32 and the report text.
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <ctime>
#include <map>
#include <set>

#include <zlib.h>

#include "io/recording.h"
#include "io/recording_detail.h"

namespace kt::io {

namespace ktr {

std::uint32_t crc32(std::span<const std::uint8_t> bytes) {
  // zlib's crc32 is the same CRC (IEEE 802.3, reflected, init and final XOR 0xFFFFFFFF) at several GB/s, where a
  // byte-wise table (boost::crc_32_type) ran at a few hundred MB/s and took a third of a simulation's time. zlib
  // takes lengths as uInt: feed it in pieces.
  uLong crc = ::crc32(0L, Z_NULL, 0);
  const std::uint8_t* p = bytes.data();
  std::size_t left = bytes.size();
  while (left > 0) {
    const auto n = static_cast<uInt>(std::min<std::size_t>(left, 1u << 30));
    crc = ::crc32(crc, p, n);
    p += n;
    left -= n;
  }
  return static_cast<std::uint32_t>(crc);
}

namespace detail {

namespace {

struct TypeDefaults {
  std::string_view type;
  std::vector<std::string> names;  // empty: no default channel count
  std::vector<std::string> units;
  bool fixed = false;  // the channel count may not differ from the default
};

const std::vector<TypeDefaults>& type_defaults() {
  static const std::vector<TypeDefaults> table = {
      {"imu",
       {"w_S_x", "w_S_y", "w_S_z", "f_S_x", "f_S_y", "f_S_z", "m_S_x", "m_S_y", "m_S_z"},
       {"rad/s", "rad/s", "rad/s", "m/s^2", "m/s^2", "m/s^2", "any", "any", "any"},
       true},
      {"gnss", {"latitude", "longitude", "height"}, {"rad", "rad", "m"}, false},
      {"uwb_range", {"range"}, {"m"}, false},
      {"position", {"p_G_x", "p_G_y", "p_G_z"}, {"m", "m", "m"}, false},
      {"pressure", {"pressure"}, {"Pa"}, false},
      {"insole", {}, {}, false},
      {"marker", {"p_G_x", "p_G_y", "p_G_z"}, {"m", "m", "m"}, false},
      {"segment_pose",
       {"q_GB_w", "q_GB_x", "q_GB_y", "q_GB_z", "p_G_x", "p_G_y", "p_G_z"},
       {"", "", "", "", "m", "m", "m"},
       false},
  };
  return table;
}

const TypeDefaults* find_type(std::string_view type) {
  for (const TypeDefaults& d : type_defaults())
    if (d.type == type) return &d;
  return nullptr;
}

bool is_snake_case(std::string_view s) {
  if (s.empty() || !(s[0] >= 'a' && s[0] <= 'z')) return false;
  return std::all_of(s.begin(), s.end(),
                     [](char c) { return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_'; });
}

// Typed access to the metadata object, with errors that name the key path.
class Fields {
 public:
  Fields(const nlohmann::json& j, std::string path) : j_(j), path_(std::move(path)) {
    if (!j_.is_object()) fail("", "must be a JSON object");
  }
  [[noreturn]] void fail(const std::string& key, const std::string& message) const {
    std::string where = path_;
    if (!key.empty()) where += where.empty() ? key : "." + key;
    throw MetadataError(where.empty() ? message : where + ": " + message);
  }
  const nlohmann::json* find(const std::string& key) const {
    const auto it = j_.find(key);
    return it == j_.end() ? nullptr : &*it;
  }
  const nlohmann::json& require(const std::string& key) const {
    const nlohmann::json* v = find(key);
    if (v == nullptr) fail(key, "missing required key");
    return *v;
  }
  std::string string(const std::string& key, const std::string& fallback) const {
    const nlohmann::json* v = find(key);
    if (v == nullptr) return fallback;
    if (!v->is_string()) fail(key, "must be a string");
    return v->get<std::string>();
  }
  nlohmann::json object(const std::string& key) const {
    const nlohmann::json* v = find(key);
    if (v == nullptr) return nlohmann::json::object();
    if (!v->is_object()) fail(key, "must be a JSON object");
    return *v;
  }
  std::uint64_t unsigned_int(const std::string& key, std::uint64_t fallback, std::uint64_t max) const {
    const nlohmann::json* v = find(key);
    if (v == nullptr) return fallback;
    if (!v->is_number_integer() || (!v->is_number_unsigned() && v->get<std::int64_t>() < 0))
      fail(key, "must be a non-negative integer");
    const std::uint64_t u = v->get<std::uint64_t>();
    if (u > max) fail(key, fmt::format("{} exceeds the maximum {}", u, max));
    return u;
  }
  double number(const std::string& key, double fallback) const {
    const nlohmann::json* v = find(key);
    if (v == nullptr) return fallback;
    if (!v->is_number()) fail(key, "must be a number");
    return v->get<double>();
  }
  std::vector<std::string> strings(const std::string& key) const {
    const nlohmann::json* v = find(key);
    if (v == nullptr) return {};
    if (!v->is_array()) fail(key, "must be an array of strings");
    std::vector<std::string> out;
    for (const nlohmann::json& e : *v) {
      if (!e.is_string()) fail(key, "must be an array of strings");
      out.push_back(e.get<std::string>());
    }
    return out;
  }

 private:
  const nlohmann::json& j_;
  std::string path_;
};

}  // namespace

void complete_stream(StreamInfo& s) {
  const auto bad = [&](const std::string& message) {
    throw std::invalid_argument(fmt::format("stream \"{}\": {}", s.name, message));
  };
  if (s.name.empty()) bad("the name is empty");
  if (!is_snake_case(s.type)) bad(fmt::format("type \"{}\" is not a snake_case name", s.type));
  if (!std::isfinite(s.rate_hz) || s.rate_hz < 0.0) bad(fmt::format("rate_hz {} is not a finite rate >= 0", s.rate_hz));
  if (!s.device.is_object()) bad("device must be a JSON object");
  const TypeDefaults* d = find_type(s.type);
  const std::size_t n_default = d != nullptr ? d->names.size() : 0;
  if (s.channels == 0) s.channels = n_default;
  if (s.channels == 0) bad(fmt::format("type {} has no default channel count: set channels", s.type));
  if (s.channels > kMaxChannels) bad(fmt::format("{} channels exceed the maximum {}", s.channels, kMaxChannels));
  if (d != nullptr && d->fixed && s.channels != n_default)
    bad(fmt::format("type {} has exactly {} channels, not {}", s.type, n_default, s.channels));
  const bool defaults_apply = d != nullptr && s.channels == n_default;
  if (s.channel_names.empty()) {
    if (defaults_apply) {
      s.channel_names = d->names;
    } else {
      for (std::size_t k = 0; k < s.channels; ++k) s.channel_names.push_back(fmt::format("c{}", k));
    }
  }
  if (s.channel_units.empty()) s.channel_units = defaults_apply ? d->units : std::vector<std::string>(s.channels);
  if (s.channel_names.size() != s.channels)
    bad(fmt::format("{} channel names for {} channels", s.channel_names.size(), s.channels));
  if (s.channel_units.size() != s.channels)
    bad(fmt::format("{} channel units for {} channels", s.channel_units.size(), s.channels));
}

nlohmann::json stream_to_json(const StreamInfo& s) {
  return nlohmann::json{{"id", s.id.value},
                        {"name", s.name},
                        {"type", s.type},
                        {"site", s.site},
                        {"rate_hz", s.rate_hz},
                        {"channels", s.channels},
                        {"channel_names", s.channel_names},
                        {"channel_units", s.channel_units},
                        {"device", s.device}};
}

nlohmann::json header_to_json(const RecordingHeader& h) {
  nlohmann::json streams = nlohmann::json::array();
  for (const StreamInfo& s : h.streams) streams.push_back(stream_to_json(s));
  return nlohmann::json{{"kind", std::string(to_string(h.kind))},
                        {"creator", h.creator},
                        {"created", h.created},
                        {"session_epoch", h.session_epoch},
                        {"streams", std::move(streams)},
                        {"suit", h.suit},
                        {"body", h.body},
                        {"extra", h.extra}};
}

RecordingHeader header_from_json(const nlohmann::json& j) {
  const Fields f(j, "");
  RecordingHeader h;
  const nlohmann::json& kind = f.require("kind");
  if (!kind.is_string() || !parse_recording_kind(kind.get<std::string>()))
    f.fail("kind", "must be \"recording\" or \"truth\"");
  h.kind = *parse_recording_kind(kind.get<std::string>());
  h.creator = f.string("creator", "");
  h.created = f.string("created", "");
  h.session_epoch = f.string("session_epoch", "");
  h.suit = f.object("suit");
  h.body = f.object("body");
  h.extra = f.object("extra");
  const nlohmann::json& streams = f.require("streams");
  if (!streams.is_array()) f.fail("streams", "must be an array");
  std::set<std::uint16_t> ids;
  std::set<std::string> names;
  for (std::size_t i = 0; i < streams.size(); ++i) {
    const Fields s(streams[i], fmt::format("streams[{}]", i));
    StreamInfo info;
    if (s.find("id") == nullptr) s.fail("id", "missing required key");
    info.id = StreamId{static_cast<std::uint16_t>(s.unsigned_int("id", 0, 0xFFFF))};
    info.name = s.string("name", "");
    info.type = s.string("type", "");
    info.site = s.string("site", "");
    info.rate_hz = s.number("rate_hz", 0.0);
    if (s.find("channels") == nullptr) s.fail("channels", "missing required key");
    info.channels = static_cast<std::size_t>(s.unsigned_int("channels", 0, kMaxChannels));
    if (info.channels == 0) s.fail("channels", "must be at least 1");
    info.channel_names = s.strings("channel_names");
    info.channel_units = s.strings("channel_units");
    info.device = s.object("device");
    try {
      complete_stream(info);
    } catch (const std::invalid_argument& e) {
      s.fail("", e.what());
    }
    if (!ids.insert(info.id.value).second) s.fail("id", fmt::format("duplicate stream id {}", info.id.value));
    if (!names.insert(info.name).second) s.fail("name", fmt::format("duplicate stream name \"{}\"", info.name));
    h.streams.push_back(std::move(info));
  }
  return h;
}

std::string dump_json(const nlohmann::json& j) {
  try {
    return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::strict);
  } catch (const nlohmann::json::exception& e) {
    throw std::invalid_argument(std::string("metadata is not valid UTF-8 JSON: ") + e.what());
  }
}

std::string utc_now_iso8601() {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  std::array<char, 32> buf{};
  const std::size_t n = std::strftime(buf.data(), buf.size(), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return std::string(buf.data(), n);
}

}  // namespace detail
}  // namespace ktr

RecordingFormatError::RecordingFormatError(const std::string& file, std::uint64_t offset, const std::string& message)
    : FormatError(file, 0, fmt::format("byte {}: {}", offset, message)), offset_(offset) {}

std::string_view to_string(RecordingKind kind) { return kind == RecordingKind::kTruth ? "truth" : "recording"; }

std::optional<RecordingKind> parse_recording_kind(std::string_view s) {
  if (s == "recording") return RecordingKind::kRecording;
  if (s == "truth") return RecordingKind::kTruth;
  return std::nullopt;
}

std::string_view to_string(EventKind kind) {
  switch (kind) {
    case EventKind::kPhaseStart:
      return "phase_start";
    case EventKind::kPhaseEnd:
      return "phase_end";
    case EventKind::kMark:
      return "mark";
  }
  return "unknown";
}

const StreamInfo* RecordingHeader::find_stream(StreamId id) const {
  for (const StreamInfo& s : streams)
    if (s.id == id) return &s;
  return nullptr;
}

const StreamInfo* RecordingHeader::find_stream(std::string_view name) const {
  for (const StreamInfo& s : streams)
    if (s.name == name) return &s;
  return nullptr;
}

std::vector<Phase> pair_phases(const std::vector<RecordingEvent>& events) {
  std::vector<Phase> phases;
  std::map<std::string, std::vector<std::size_t>> open;  // label -> indices of unclosed phases, oldest first
  for (const RecordingEvent& e : events) {
    if (e.kind == EventKind::kPhaseStart) {
      open[e.label].push_back(phases.size());
      phases.push_back(Phase{e.label, e.t, Timestamp::invalid()});
    } else if (e.kind == EventKind::kPhaseEnd) {
      auto it = open.find(e.label);
      if (it == open.end() || it->second.empty()) continue;
      phases[it->second.front()].end = e.t;
      it->second.erase(it->second.begin());
    }
  }
  return phases;
}

std::string RecoveryReport::summary() const {
  std::string s = fmt::format("{}: {} chunk{} intact", source, intact_chunks, intact_chunks == 1 ? "" : "s");
  if (clean()) return s + "; clean";
  std::vector<std::string> parts;
  if (damaged_chunks > 0)
    parts.push_back(fmt::format("{} damaged chunk{}", damaged_chunks, damaged_chunks == 1 ? "" : "s"));
  if (resyncs > 0) parts.push_back(fmt::format("{} unreadable region{}", resyncs, resyncs == 1 ? "" : "s"));
  if (missing_chunks() > 0)
    parts.push_back(fmt::format("{} chunk{} missing", missing_chunks(), missing_chunks() == 1 ? "" : "s"));
  if (truncated) parts.push_back("truncated tail");
  if (!closed_cleanly()) parts.push_back(end_marker ? "data after the end marker" : "not closed");
  for (const std::string& p : parts) s += "; " + p;
  return s;
}

std::vector<std::string> RecoveryReport::warnings() const {
  std::vector<std::string> w;
  for (const Region& r : damaged)
    w.push_back(fmt::format("{}: byte {}: {} bytes skipped: {}", source, r.offset, r.length, r.reason));
  const std::size_t listed = damaged.size();
  if (damaged_chunks + resyncs > listed)
    w.push_back(fmt::format("{}: {} more damaged regions not listed ({} damaged bytes in all)", source,
                            damaged_chunks + resyncs - listed, damaged_bytes));
  if (missing_chunks() > 0)
    w.push_back(
        fmt::format("{}: the end marker counts {} chunks, {} were found", source, *end_chunk_count, chunks_before_end));
  if (truncated) {
    if (truncated_missing_bytes > 0)
      w.push_back(fmt::format("{}: byte {}: truncated inside a chunk: {} bytes present, {} missing; the chunk is lost",
                              source, truncated_offset, truncated_bytes, truncated_missing_bytes));
    else
      w.push_back(fmt::format("{}: byte {}: truncated inside a chunk header: {} bytes lost", source, truncated_offset,
                              truncated_bytes));
  }
  if (!end_marker)
    w.push_back(
        fmt::format("{}: no end marker: the writer did not close the file (killed, or still writing); "
                    "samples it had not yet written are not in the file",
                    source));
  else if (data_after_end)
    w.push_back(fmt::format("{}: data after the end marker", source));
  return w;
}

}  // namespace kt::io
