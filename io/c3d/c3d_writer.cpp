// C3D writer (io/c3d/c3d.h, docs/c3d.md): header block, parameter section, frames streamed one at a time.
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <fstream>
#include <limits>
#include <set>
#include <stdexcept>

#include "io/c3d/c3d.h"
#include "io/c3d/c3d_detail.h"

namespace kt::io {

using namespace c3d_detail;

namespace {

void check_name(const std::string& name, const char* what) {
  if (name.empty() || name.size() > 127) {
    throw std::invalid_argument(fmt::format("C3D {} name '{}': must have 1 to 127 characters", what, name));
  }
  for (const char c : name) {
    const auto u = static_cast<unsigned char>(c);
    if (!(std::isalnum(u) || c == '_') || u >= 0x80) {
      throw std::invalid_argument(
          fmt::format("C3D {} name '{}': only A-Z, 0-9 and _ are allowed (7-bit ASCII)", what, name));
    }
  }
}

// Is `name` (in group `group`) one of the parameters the writer generates?
bool generated(const std::string& group, const std::string& name) {
  auto is_numbered = [&](std::string_view base) {
    if (name.size() < base.size() || !iequal(std::string_view(name).substr(0, base.size()), base)) return false;
    for (std::size_t i = base.size(); i < name.size(); ++i) {
      if (!std::isdigit(static_cast<unsigned char>(name[i]))) return false;
    }
    return true;
  };
  if (iequal(group, "POINT")) {
    for (const char* n : {"USED", "FRAMES", "DATA_START", "SCALE", "RATE", "UNITS", "LONG_FRAMES"}) {
      if (iequal(name, n)) return true;
    }
    return is_numbered("LABELS") || is_numbered("DESCRIPTIONS");
  }
  if (iequal(group, "ANALOG")) {
    for (const char* n : {"USED", "UNITS", "RATE", "SCALE", "OFFSET", "GEN_SCALE", "FORMAT", "BITS"}) {
      if (iequal(name, n)) return true;
    }
    return is_numbered("LABELS") || is_numbered("DESCRIPTIONS");
  }
  if (iequal(group, "TRIAL")) return iequal(name, "ACTUAL_START_FIELD") || iequal(name, "ACTUAL_END_FIELD");
  return false;
}

// Appends LABELS, LABELS2, ... (255 strings each) of `values` to `g`. At least one (possibly empty) parameter.
void add_numbered_texts(C3dGroup& g, const std::string& base, const std::vector<std::string>& values,
                        const std::string& description) {
  const int count = static_cast<int>(values.size());
  for (int k = 0; k == 0 || k * kLabelsPerParameter < count; ++k) {
    const auto from = values.begin() + std::min(count, k * kLabelsPerParameter);
    const auto to = values.begin() + std::min(count, (k + 1) * kLabelsPerParameter);
    g.parameters.push_back(C3dParameter::texts(numbered(base, k), std::vector<std::string>(from, to), description));
  }
}

std::vector<std::string> or_blank(const std::vector<std::string>& v, std::size_t n) {
  return v.empty() ? std::vector<std::string>(n, std::string()) : v;
}

// Little helper that appends encoded bytes.
struct Bytes {
  ByteOrder order;
  std::vector<std::uint8_t> data;
  void u8(int v) { data.push_back(static_cast<std::uint8_t>(v)); }
  void i16(int v) {
    data.resize(data.size() + 2);
    order.put_i16(data.data() + data.size() - 2, v);
  }
  void f32(float v) {
    data.resize(data.size() + 4);
    order.put_f32(data.data() + data.size() - 4, v);
  }
  void text(const std::string& s) { data.insert(data.end(), s.begin(), s.end()); }
};

void serialize_parameter(Bytes& b, const C3dParameter& p, int group_id, bool last) {
  check_name(p.name, "parameter");
  if (p.dims.size() > 7) throw std::invalid_argument(fmt::format("C3D parameter {}: more than 7 dimensions", p.name));
  for (const int d : p.dims) {
    if (d < 0 || d > 255) {
      throw std::invalid_argument(fmt::format("C3D parameter {}: dimension {} outside 0..255", p.name, d));
    }
  }
  if (p.description.size() > 255) {
    throw std::invalid_argument(fmt::format("C3D parameter {}: description over 255 bytes", p.name));
  }
  const std::size_t n = p.element_count();
  const int size = p.type == C3dType::kChar ? 1 : static_cast<int>(p.type);
  if (p.type == C3dType::kChar ? p.chars.size() != n : p.numbers.size() != n) {
    throw std::invalid_argument(fmt::format("C3D parameter {}: {} values for {} elements", p.name,
                                            p.type == C3dType::kChar ? p.chars.size() : p.numbers.size(), n));
  }
  const std::size_t record_rest = 2 + 1 + 1 + p.dims.size() + n * static_cast<std::size_t>(size) + 1 +
                                  p.description.size();
  if (record_rest > 32767) throw std::invalid_argument(fmt::format("C3D parameter {}: over 32 KiB of data", p.name));
  const int name_length = static_cast<int>(p.name.size());
  b.u8(p.locked ? -name_length : name_length);
  b.u8(group_id);
  b.text(p.name);
  b.i16(last ? 0 : static_cast<int>(record_rest));
  b.u8(static_cast<int>(p.type));
  b.u8(static_cast<int>(p.dims.size()));
  for (const int d : p.dims) b.u8(d);
  switch (p.type) {
    case C3dType::kChar: b.text(p.chars); break;
    case C3dType::kByte:
      for (const double v : p.numbers) b.u8(static_cast<int>(std::lround(v)));
      break;
    case C3dType::kInt16:
      for (const double v : p.numbers) {
        const long iv = std::lround(v);
        if (iv < -32768 || iv > 65535) {
          throw std::invalid_argument(fmt::format("C3D parameter {}: value {} outside the 16-bit range", p.name, v));
        }
        b.i16(static_cast<int>(iv));
      }
      break;
    case C3dType::kFloat:
      for (const double v : p.numbers) b.f32(static_cast<float>(v));
      break;
  }
  b.u8(static_cast<int>(p.description.size()));
  b.text(p.description);
}

}  // namespace

struct C3dWriter::Impl {
  std::string path;
  std::ofstream out;
  std::vector<char> stream_buffer;
  ByteOrder order;
  bool floats = true;
  int points = 0;
  int channels = 0;
  int samples_per_frame = 1;
  int frames_expected = 0;
  int frames_written = 0;
  double scale = 0.1;
  std::vector<double> analog_scale;  // per channel (physical units per stored unit)
  std::vector<std::uint8_t> frame;   // scratch, one frame
  std::uint64_t bytes_written = 0;
  bool finished = false;
};

C3dWriter::C3dWriter(const std::string& path, const C3dFile& layout, int frames, const C3dWriteOptions& options,
                     const std::vector<double>& analog_scale)
    : impl_(new Impl) {
  try {
    Impl& w = *impl_;
    w.path = path;
    w.order.processor = options.processor;
    w.floats = options.storage == C3dStorage::kFloat;
    w.points = layout.point_count();
    w.channels = layout.analog_count();
    w.samples_per_frame = layout.analog_samples_per_frame;
    w.frames_expected = frames;
    if (frames < 0) throw std::invalid_argument("C3D writer: negative frame count");
    if (!(layout.point_rate_hz > 0.0) || !std::isfinite(layout.point_rate_hz)) {
      throw std::invalid_argument(fmt::format("C3D writer: point rate {} Hz must be > 0", layout.point_rate_hz));
    }
    if (w.samples_per_frame < 1 || w.samples_per_frame > 65535) {
      throw std::invalid_argument(
          fmt::format("C3D writer: {} analog samples per frame (1..65535)", w.samples_per_frame));
    }
    if (!layout.point_descriptions.empty() && layout.point_descriptions.size() != layout.point_labels.size()) {
      throw std::invalid_argument("C3D writer: point descriptions and labels differ in count");
    }
    if ((!layout.analog_descriptions.empty() && layout.analog_descriptions.size() != layout.analog_labels.size()) ||
        (!layout.analog_units.empty() && layout.analog_units.size() != layout.analog_labels.size())) {
      throw std::invalid_argument("C3D writer: analog descriptions/units and labels differ in count");
    }
    if (w.points > kMaxCount || static_cast<long>(w.channels) * w.samples_per_frame > kMaxCount) {
      throw std::invalid_argument("C3D writer: more than 65535 points or analog values per frame");
    }
    if (options.point_scale < 0 || !std::isfinite(options.point_scale)) {
      throw std::invalid_argument("C3D writer: point_scale must be >= 0 (its sign follows the storage)");
    }
    if (options.point_scale > 0) {
      w.scale = options.point_scale;
    } else if (!w.floats && w.points > 0) {
      throw std::invalid_argument("C3D writer: integer storage needs options.point_scale (> 0)");
    }
    point_scale_ = w.scale;
    if (analog_scale.empty()) {
      if (!w.floats && w.channels > 0) throw std::invalid_argument("C3D writer: integer storage needs analog scales");
      w.analog_scale.assign(static_cast<std::size_t>(w.channels), 1.0);
    } else {
      if (analog_scale.size() != static_cast<std::size_t>(w.channels)) {
        throw std::invalid_argument("C3D writer: one analog scale per channel expected");
      }
      for (const double s : analog_scale) {
        if (!(s > 0) || !std::isfinite(s)) throw std::invalid_argument("C3D writer: analog scales must be > 0");
      }
      w.analog_scale = analog_scale;
    }

    // ---- Parameters: the generated POINT / ANALOG / TRIAL records first, then every other group as given. ----
    const double signed_scale = w.floats ? -w.scale : w.scale;
    const int last_frame_number = layout.first_frame + std::max(frames, 1) - 1;
    std::vector<C3dGroup> groups;
    auto given = [&](const char* name) -> const C3dGroup* { return layout.group(name); };
    for (const char* name : {"POINT", "ANALOG", "TRIAL"}) {
      C3dGroup g;
      g.name = name;
      if (const C3dGroup* src = given(name)) {
        g.description = src->description;
        g.id = src->id;
        g.locked = src->locked;
        for (const auto& p : src->parameters) {
          if (!generated(name, p.name)) g.parameters.push_back(p);
        }
      }
      groups.push_back(std::move(g));
    }
    C3dGroup& point = groups[0];
    C3dGroup& analog = groups[1];
    C3dGroup& trial = groups[2];
    if (point.description.empty()) point.description = "3-D point parameters";
    if (analog.description.empty()) analog.description = "Analog data parameters";
    if (trial.description.empty()) trial.description = "Trial frame range (32-bit frame numbers)";
    std::vector<C3dParameter> point_generated;
    point_generated.push_back(C3dParameter::int16("USED", {w.points}, "Number of 3-D points per frame"));
    if (frames <= 65535) {
      point_generated.push_back(C3dParameter::int16("FRAMES", {frames}, "Number of frames"));
    } else {
      point_generated.push_back(C3dParameter::floats("FRAMES", {static_cast<double>(frames)}, "Number of frames"));
    }
    point_generated.push_back(C3dParameter::int16("DATA_START", {0}, "Number of the first block of the data"));
    point_generated.push_back(C3dParameter::floats("SCALE", {signed_scale}, "3-D scale factor (< 0: float data)"));
    point_generated.push_back(C3dParameter::floats("RATE", {layout.point_rate_hz}, "3-D frame rate (Hz)"));
    point_generated.push_back(C3dParameter::text("UNITS", layout.point_units, "3-D point units"));
    if (frames > 65535) {
      point_generated.push_back(
          C3dParameter::floats("LONG_FRAMES", {static_cast<double>(frames)}, "Number of frames (> 65535)"));
    }
    point.parameters.insert(point.parameters.begin(), point_generated.begin(), point_generated.end());
    add_numbered_texts(point, "LABELS", layout.point_labels, "Point labels");
    add_numbered_texts(point, "DESCRIPTIONS", or_blank(layout.point_descriptions, layout.point_labels.size()),
                       "Point descriptions");

    std::vector<C3dParameter> analog_generated;
    analog_generated.push_back(C3dParameter::int16("USED", {w.channels}, "Number of analog channels"));
    analog_generated.push_back(C3dParameter::floats(
        "RATE", {layout.point_rate_hz * w.samples_per_frame}, "Analog sample rate (Hz)"));
    analog_generated.push_back(C3dParameter::floats("GEN_SCALE", {1.0}, "General analog scale factor"));
    std::vector<double> scales = w.analog_scale;
    analog_generated.push_back(C3dParameter::floats("SCALE", scales, "Channel scale: units per stored value",
                                                    {w.channels}));
    analog_generated.push_back(C3dParameter::int16("OFFSET", std::vector<int>(static_cast<std::size_t>(w.channels), 0),
                                                   "Channel zero offset", {w.channels}));
    analog_generated.push_back(C3dParameter::text("FORMAT", "SIGNED", "Integer analog data are signed"));
    analog_generated.push_back(C3dParameter::int16("BITS", {16}, "Analog resolution (bits)"));
    analog.parameters.insert(analog.parameters.begin(), analog_generated.begin(), analog_generated.end());
    add_numbered_texts(analog, "LABELS", layout.analog_labels, "Channel labels");
    add_numbered_texts(analog, "DESCRIPTIONS", or_blank(layout.analog_descriptions, layout.analog_labels.size()),
                       "Channel descriptions");
    analog.parameters.push_back(C3dParameter::texts(
        "UNITS", or_blank(layout.analog_units, layout.analog_labels.size()), "Channel units"));

    auto split32 = [](long v) {
      return std::vector<int>{static_cast<int>(v & 0xffff), static_cast<int>((v >> 16) & 0xffff)};
    };
    trial.parameters.insert(trial.parameters.begin(),
                            {C3dParameter::int16("ACTUAL_START_FIELD", split32(layout.first_frame),
                                                 "First frame (low word, high word)", {2}),
                             C3dParameter::int16("ACTUAL_END_FIELD", split32(last_frame_number),
                                                 "Last frame (low word, high word)", {2})});
    for (const auto& g : layout.groups) {
      if (iequal(g.name, "POINT") || iequal(g.name, "ANALOG") || iequal(g.name, "TRIAL")) continue;
      for (const auto& other : groups) {
        if (iequal(other.name, g.name)) throw std::invalid_argument(fmt::format("C3D group {} given twice", g.name));
      }
      groups.push_back(g);
    }
    // Group ids: keep a given unique id in 1..127, number the others from 1 up.
    std::set<int> used;
    for (auto& g : groups) {
      if (g.id >= 1 && g.id <= 127 && used.insert(g.id).second) continue;
      g.id = 0;
    }
    int next = 1;
    for (auto& g : groups) {
      if (g.id != 0) continue;
      while (used.count(next)) ++next;
      if (next > 127) throw std::invalid_argument("C3D writer: more than 127 groups");
      g.id = next;
      used.insert(next);
    }

    auto serialize = [&](int data_start) {
      Bytes b{w.order, {}};
      b.u8(0x01);  // the two reserved bytes: the values an ADTech parameter file would hold there
      b.u8(kKey);
      b.u8(0);     // block count, patched below
      b.u8(kProcessorBase + static_cast<int>(options.processor));
      std::size_t records = 0;
      for (const auto& g : groups) records += 1 + g.parameters.size();
      std::size_t index = 0;
      for (const auto& g : groups) {
        check_name(g.name, "group");
        if (g.description.size() > 255) {
          throw std::invalid_argument(fmt::format("C3D group {}: description over 255 bytes", g.name));
        }
        const bool last_group_record = ++index == records;
        const int length = static_cast<int>(g.name.size());
        b.u8(g.locked ? -length : length);
        b.u8(-g.id);
        b.text(g.name);
        b.i16(last_group_record ? 0 : static_cast<int>(2 + 1 + g.description.size()));
        b.u8(static_cast<int>(g.description.size()));
        b.text(g.description);
        for (const auto& p : g.parameters) {
          const bool last = ++index == records;
          if (iequal(g.name, "POINT") && iequal(p.name, "DATA_START")) {
            C3dParameter ds = p;
            ds.numbers = {static_cast<double>(data_start)};
            serialize_parameter(b, ds, g.id, last);
          } else {
            serialize_parameter(b, p, g.id, last);
          }
        }
      }
      const std::size_t blocks = (b.data.size() + kBlock - 1) / kBlock;
      if (blocks > 255) {
        throw std::invalid_argument(fmt::format("C3D writer: parameter section of {} bytes exceeds 255 blocks",
                                                b.data.size()));
      }
      b.data.resize(blocks * kBlock, 0);
      b.data[2] = static_cast<std::uint8_t>(blocks);
      return b.data;
    };
    const std::vector<std::uint8_t> probe = serialize(0);
    const int parameter_blocks = static_cast<int>(probe.size() / kBlock);
    const int data_start = 2 + parameter_blocks;
    const std::vector<std::uint8_t> parameters = serialize(data_start);

    // ---- Header block. ----
    std::array<std::uint8_t, kBlock> header{};
    header[0] = 2;
    header[1] = kKey;
    w.order.put_u16(&header[word(2)], static_cast<std::uint16_t>(w.points));
    w.order.put_u16(&header[word(3)], static_cast<std::uint16_t>(w.channels * w.samples_per_frame));
    w.order.put_u16(&header[word(4)], static_cast<std::uint16_t>(std::clamp(layout.first_frame, 0, 65535)));
    w.order.put_u16(&header[word(5)], static_cast<std::uint16_t>(std::clamp(last_frame_number, 0, 65535)));
    w.order.put_u16(&header[word(6)], static_cast<std::uint16_t>(std::clamp(options.max_interpolation_gap, 0, 65535)));
    w.order.put_f32(&header[word(7)], static_cast<float>(signed_scale));
    w.order.put_u16(&header[word(9)], static_cast<std::uint16_t>(data_start));
    w.order.put_u16(&header[word(10)], static_cast<std::uint16_t>(w.samples_per_frame));
    w.order.put_f32(&header[word(11)], static_cast<float>(layout.point_rate_hz));
    w.order.put_u16(&header[word(150)], kEventKey);
    const int events = std::min(static_cast<int>(layout.events.size()), kMaxHeaderEvents);
    w.order.put_u16(&header[word(151)], static_cast<std::uint16_t>(events));
    for (int e = 0; e < events; ++e) {
      const C3dEvent& ev = layout.events[static_cast<std::size_t>(e)];
      w.order.put_f32(&header[word(153) + 4 * static_cast<std::size_t>(e)], static_cast<float>(ev.time_s));
      header[word(189) + static_cast<std::size_t>(e)] = ev.display ? 0 : 1;  // 0 = on, 1 = off (the spec's flags)
      std::string label = ev.label.substr(0, 4);
      label.resize(4, ' ');
      std::copy(label.begin(), label.end(), header.begin() + static_cast<std::ptrdiff_t>(word(199) + 4 * e));
    }

    w.out.open(path, std::ios::binary | std::ios::trunc);
    if (!w.out) throw FileError(path, "cannot open for writing");
    w.stream_buffer.resize(1 << 20);
    w.out.rdbuf()->pubsetbuf(w.stream_buffer.data(), static_cast<std::streamsize>(w.stream_buffer.size()));
    w.out.write(reinterpret_cast<const char*>(header.data()), static_cast<std::streamsize>(header.size()));
    w.out.write(reinterpret_cast<const char*>(parameters.data()), static_cast<std::streamsize>(parameters.size()));
    w.bytes_written = header.size() + parameters.size();
    const std::size_t word_bytes = w.floats ? 4 : 2;
    w.frame.resize((static_cast<std::size_t>(w.points) * 4 +
                    static_cast<std::size_t>(w.channels) * static_cast<std::size_t>(w.samples_per_frame)) *
                   word_bytes);
    if (!w.out) throw FileError(path, "write failed");
  } catch (...) {
    delete impl_;
    impl_ = nullptr;
    throw;
  }
}

C3dWriter::~C3dWriter() { delete impl_; }

void C3dWriter::write_frame(const float* xyz, const float* residual, const std::uint8_t* cameras,
                            const float* analog) {
  Impl& w = *impl_;
  if (w.finished) throw std::logic_error("C3D writer: write_frame after finish");
  if (w.frames_written >= w.frames_expected) {
    throw std::invalid_argument(fmt::format("C3D writer: more than the {} frames announced", w.frames_expected));
  }
  if ((w.points > 0 && (!xyz || !residual)) || (w.channels > 0 && !analog)) {
    throw std::invalid_argument("C3D writer: missing frame data");
  }
  std::uint8_t* p = w.frame.data();
  auto to_int16 = [&](double v) {
    const double r = std::round(v);
    if (!(r >= -32768.0 && r <= 32767.0)) {
      ++clamped_;
      return r > 0 ? 32767 : -32768;  // NaN goes to -32768 too (and is counted)
    }
    return static_cast<int>(r);
  };
  for (int i = 0; i < w.points; ++i) {
    const float x = xyz[3 * i], y = xyz[3 * i + 1], z = xyz[3 * i + 2];
    const float r = residual[i];
    const bool valid = r >= 0.0f && std::isfinite(x) && std::isfinite(y) && std::isfinite(z) && std::isfinite(r);
    int word = -1;
    if (valid) {
      long steps = std::lround(static_cast<double>(r) / w.scale);
      if (r > 0.0f) steps = std::max(steps, 1L);  // a measured residual never reads as "computed"
      const int cam = cameras ? (cameras[i] & 0x7f) : 0;
      word = (cam << 8) | static_cast<int>(std::clamp(steps, 0L, 255L));
    }
    if (w.floats) {
      w.order.put_f32(p, valid ? x : 0.0f);
      w.order.put_f32(p + 4, valid ? y : 0.0f);
      w.order.put_f32(p + 8, valid ? z : 0.0f);
      w.order.put_f32(p + 12, static_cast<float>(word));
      p += 16;
    } else {
      w.order.put_i16(p, valid ? to_int16(x / w.scale) : 0);
      w.order.put_i16(p + 2, valid ? to_int16(y / w.scale) : 0);
      w.order.put_i16(p + 4, valid ? to_int16(z / w.scale) : 0);
      w.order.put_i16(p + 6, word);
      p += 8;
    }
  }
  const std::size_t values = static_cast<std::size_t>(w.channels) * static_cast<std::size_t>(w.samples_per_frame);
  for (std::size_t k = 0; k < values; ++k) {
    const double stored = static_cast<double>(analog[k]) / w.analog_scale[k % static_cast<std::size_t>(w.channels)];
    if (w.floats) {
      w.order.put_f32(p, static_cast<float>(stored));
      p += 4;
    } else {
      w.order.put_i16(p, to_int16(stored));
      p += 2;
    }
  }
  w.out.write(reinterpret_cast<const char*>(w.frame.data()), static_cast<std::streamsize>(w.frame.size()));
  w.bytes_written += w.frame.size();
  ++w.frames_written;
}

void C3dWriter::finish() {
  Impl& w = *impl_;
  if (w.finished) return;
  w.finished = true;
  if (w.frames_written != w.frames_expected) {
    w.out.close();
    throw std::logic_error(fmt::format("C3D writer {}: {} frames written, {} announced", w.path, w.frames_written,
                                       w.frames_expected));
  }
  const std::size_t pad = (kBlock - w.bytes_written % kBlock) % kBlock;  // end on a block boundary
  const std::vector<char> zeros(pad, 0);
  w.out.write(zeros.data(), static_cast<std::streamsize>(zeros.size()));
  w.out.flush();
  if (!w.out) throw FileError(w.path, "write failed");
  w.out.close();
}

void write_c3d(const std::string& path, const C3dFile& file, const C3dWriteOptions& options) {
  if (const std::string problem = file.check(); !problem.empty()) {
    throw std::invalid_argument("write_c3d " + path + ": " + problem);
  }
  const int frames = file.frame_count();
  C3dWriteOptions o = options;
  const auto points = static_cast<std::size_t>(file.point_count());
  if (o.point_scale == 0.0) {
    double max_abs = 0.0;
    for (std::size_t i = 0; i < file.point_residual.size(); ++i) {
      if (!(file.point_residual[i] >= 0.0f)) continue;
      for (int a = 0; a < 3; ++a) {
        const double v = std::abs(static_cast<double>(file.point_xyz[3 * i + static_cast<std::size_t>(a)]));
        if (std::isfinite(v)) max_abs = std::max(max_abs, v);
      }
    }
    o.point_scale = max_abs > 0.0 ? max_abs / 32000.0 : 0.1;
  }
  std::vector<double> analog_scale;
  const auto channels = static_cast<std::size_t>(file.analog_count());
  if (o.storage == C3dStorage::kInteger && channels > 0) {
    std::vector<double> max_abs(channels, 0.0);
    for (std::size_t k = 0; k < file.analog.size(); ++k) {
      const double v = std::abs(static_cast<double>(file.analog[k]));
      if (std::isfinite(v)) max_abs[k % channels] = std::max(max_abs[k % channels], v);
    }
    for (const double m : max_abs) analog_scale.push_back(m > 0.0 ? m / 32000.0 : 1.0);
  }
  C3dWriter writer(path, file, frames, o, analog_scale);
  const std::size_t analog_per_frame = channels * static_cast<std::size_t>(file.analog_samples_per_frame);
  for (int k = 0; k < frames; ++k) {
    const auto ks = static_cast<std::size_t>(k);
    writer.write_frame(points ? file.point_xyz.data() + ks * points * 3 : nullptr,
                       points ? file.point_residual.data() + ks * points : nullptr,
                       file.point_cameras.empty() ? nullptr : file.point_cameras.data() + ks * points,
                       channels ? file.analog.data() + ks * analog_per_frame : nullptr);
  }
  writer.finish();
}

}  // namespace kt::io
