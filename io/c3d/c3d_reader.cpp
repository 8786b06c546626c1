// C3D reader (io/c3d/c3d.h, docs/c3d.md): Intel, DEC and MIPS files; every structural problem is a C3dFormatError
// naming the file and the byte offset.
#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>

#include "io/c3d/c3d.h"
#include "io/c3d/c3d_detail.h"

namespace kt::io {

using namespace c3d_detail;

namespace {

std::string upper(std::string s) {
  for (char& c : s) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return s;
}

class Reader {
 public:
  Reader(std::string path, std::vector<std::uint8_t> bytes, const C3dReadOptions& options)
      : path_(std::move(path)), bytes_(std::move(bytes)), options_(options) {}

  C3dFile read() {
    read_header_and_parameters();
    derive_fields();
    read_data();
    return std::move(file_);
  }

 private:
  [[noreturn]] void fail(std::uint64_t offset, const std::string& message) const {
    throw C3dFormatError(path_, offset, message);
  }
  void warn(std::string message) { file_.warnings.push_back(std::move(message)); }

  std::size_t size() const { return bytes_.size(); }
  const std::uint8_t* at(std::size_t offset) const { return bytes_.data() + offset; }
  std::uint16_t header_u16(int w) const { return order_.u16(at(word(w))); }
  float header_f32(int w) const { return order_.f32(at(word(w))); }

  void read_header_and_parameters() {
    if (size() < kBlock) {
      fail(size(), fmt::format("truncated header: the file has {} bytes, the C3D header needs {}", size(), kBlock));
    }
    const int parameter_block = bytes_[0];
    if (parameter_block == 0) fail(0, "parameter section pointer is 0 (blocks count from 1)");
    if (bytes_[1] != kKey) fail(1, fmt::format("bad key 0x{:02X}: a C3D header's second byte is 0x50", bytes_[1]));
    parameter_offset_ = static_cast<std::size_t>(parameter_block - 1) * kBlock;
    if (parameter_offset_ + 4 > size()) {
      fail(0, fmt::format("parameter section pointer (block {}, byte {}) is past the end of the file ({} bytes)",
                          parameter_block, parameter_offset_, size()));
    }
    if (parameter_block == 1) fail(0, "parameter section pointer 1 points at the header itself");
    const int processor = bytes_[parameter_offset_ + 3];
    if (processor < kProcessorBase + 1 || processor > kProcessorBase + 3) {
      fail(parameter_offset_ + 3, fmt::format("unknown processor type byte {} (84 Intel, 85 DEC, 86 MIPS)",
                                              processor));
    }
    order_.processor = static_cast<C3dProcessor>(processor - kProcessorBase);
    file_.processor = order_.processor;
    const int blocks = bytes_[parameter_offset_ + 2];
    std::size_t end = parameter_offset_ + static_cast<std::size_t>(blocks) * kBlock;
    if (blocks == 0) {
      warn("parameter header block count is 0; reading parameters up to the end of the file");
      end = size();
    } else if (end > size()) {
      warn(fmt::format("parameter section of {} blocks runs past the end of the file ({} bytes)", blocks, size()));
      end = size();
    }
    parameter_end_ = end;
    parse_records();
  }

  void parse_records() {
    std::map<int, std::size_t> group_index;  // group id -> index in file_.groups
    struct Pending {
      int group;
      C3dParameter parameter;
      std::size_t offset;
    };
    std::vector<Pending> pending;
    std::size_t pos = parameter_offset_ + 4;
    while (pos + 2 <= parameter_end_) {
      const auto length_byte = static_cast<std::int8_t>(bytes_[pos]);
      if (length_byte == 0) break;  // end of the records
      const int name_length = std::abs(static_cast<int>(length_byte));
      const int id = static_cast<std::int8_t>(bytes_[pos + 1]);
      if (id == 0) fail(pos + 1, "group/parameter id 0");
      const std::size_t name_at = pos + 2;
      const std::size_t offset_at = name_at + static_cast<std::size_t>(name_length);
      if (offset_at + 2 > parameter_end_) fail(pos, "record runs past the end of the parameter section");
      std::string name(reinterpret_cast<const char*>(at(name_at)), static_cast<std::size_t>(name_length));
      const int next_offset = order_.i16(at(offset_at));
      std::size_t cursor = offset_at + 2;
      auto need = [&](std::size_t n, const char* what) {
        if (cursor + n > parameter_end_) {
          fail(cursor, fmt::format("{} of '{}' runs past the end of the parameter section (byte {})", what, name,
                                   parameter_end_));
        }
      };
      std::string description;
      auto read_description = [&] {
        need(1, "description length");
        const std::size_t n = bytes_[cursor];
        ++cursor;
        need(n, "description");
        description.assign(reinterpret_cast<const char*>(at(cursor)), n);
        cursor += n;
      };
      if (id < 0) {
        read_description();
        C3dGroup g;
        g.name = upper(name);
        g.description = description;
        g.id = -id;
        g.locked = length_byte < 0;
        if (group_index.count(-id)) fail(pos + 1, fmt::format("group id {} used twice ('{}')", -id, name));
        group_index[-id] = file_.groups.size();
        file_.groups.push_back(std::move(g));
      } else {
        need(2, "type and dimension count");
        const int type = static_cast<std::int8_t>(bytes_[cursor]);
        if (type != -1 && type != 1 && type != 2 && type != 4) {
          fail(cursor, fmt::format("parameter '{}': bad type {} (-1 char, 1 byte, 2 int16, 4 float)", name, type));
        }
        const int dim_count = bytes_[cursor + 1];
        if (dim_count > 7) {
          fail(cursor + 1, fmt::format("parameter '{}': bad dimension count {} (0..7)", name, dim_count));
        }
        cursor += 2;
        need(static_cast<std::size_t>(dim_count), "dimensions");
        C3dParameter p;
        p.name = upper(name);
        p.type = static_cast<C3dType>(type);
        p.locked = length_byte < 0;
        for (int d = 0; d < dim_count; ++d) p.dims.push_back(bytes_[cursor + static_cast<std::size_t>(d)]);
        cursor += static_cast<std::size_t>(dim_count);
        const std::size_t count = p.element_count();
        const std::size_t element = type == -1 ? 1 : static_cast<std::size_t>(type);
        need(count * element, "data");
        if (type == -1) {
          p.chars.assign(reinterpret_cast<const char*>(at(cursor)), count);
        } else {
          p.numbers.reserve(count);
          for (std::size_t i = 0; i < count; ++i) {
            const std::uint8_t* v = at(cursor + i * element);
            if (type == 1) p.numbers.push_back(static_cast<std::int8_t>(v[0]));
            if (type == 2) p.numbers.push_back(order_.i16(v));
            if (type == 4) p.numbers.push_back(order_.f32(v));
          }
        }
        cursor += count * element;
        read_description();
        p.description = description;
        pending.push_back({id, std::move(p), pos});
      }
      if (next_offset == 0) break;  // the last record
      const long next = static_cast<long>(offset_at) + next_offset;
      if (next <= static_cast<long>(pos)) {
        fail(offset_at, fmt::format("record '{}': next-record offset {} points backwards", name, next_offset));
      }
      if (static_cast<std::size_t>(next) > parameter_end_) {
        fail(offset_at, fmt::format("record '{}': next-record offset {} points past the parameter section (byte {})",
                                    name, next_offset, parameter_end_));
      }
      pos = static_cast<std::size_t>(next);
    }
    for (auto& pend : pending) {
      auto it = group_index.find(pend.group);
      if (it == group_index.end()) {
        warn(fmt::format("parameter '{}' (byte {}) belongs to group id {}, which is not defined", pend.parameter.name,
                         pend.offset, pend.group));
        C3dGroup g;
        g.name = fmt::format("GROUP{}", pend.group);
        g.id = pend.group;
        group_index[pend.group] = file_.groups.size();
        file_.groups.push_back(std::move(g));
        it = group_index.find(pend.group);
      }
      file_.groups[it->second].parameters.push_back(std::move(pend.parameter));
    }
  }

  const C3dParameter* param(const char* group, const char* name) const { return file_.parameter(group, name); }

  // LABELS, LABELS2, ... concatenated.
  std::vector<std::string> numbered_strings(const char* group, const std::string& base) const {
    std::vector<std::string> out;
    for (int k = 0;; ++k) {
      const C3dParameter* p = file_.parameter(group, numbered(base, k));
      if (!p) break;
      const std::vector<std::string> s = p->strings();
      out.insert(out.end(), s.begin(), s.end());
    }
    return out;
  }

  // The count of a 16-bit parameter that is really unsigned (FRAMES, DATA_START, USED).
  static long unsigned_value(const C3dParameter& p) {
    if (p.type == C3dType::kChar || p.numbers.empty()) return -1;
    const double v = p.numbers[0];
    if (p.type == C3dType::kInt16 && v < 0) return static_cast<long>(v) + 65536;
    if (p.type == C3dType::kByte && v < 0) return static_cast<long>(v) + 256;
    if (!(v >= 0.0 && v < 2147483647.0)) return -1;  // NaN, negative floats, absurd counts
    return std::lround(v);
  }

  void derive_fields() {
    // Points per frame.
    const int header_points = header_u16(2);
    long points = header_points;
    if (const C3dParameter* used = param("POINT", "USED")) {
      points = unsigned_value(*used);
      if (points < 0) fail(parameter_offset_, "POINT:USED is not a number");
      if (points > kMaxCount) {
        fail(parameter_offset_, fmt::format("POINT:USED {} is more than a C3D file can count ({})", points, kMaxCount));
      }
      if (points != header_points) {
        warn(fmt::format("header word 2 says {} points, POINT:USED {}: using POINT:USED", header_points, points));
      }
    } else {
      warn(fmt::format("no POINT:USED parameter: using header word 2 ({} points)", header_points));
    }
    // Rate.
    const double header_rate = header_f32(11);
    double rate = header_rate;
    if (const C3dParameter* r = param("POINT", "RATE"); r && r->type != C3dType::kChar && !r->numbers.empty()) {
      rate = r->numbers[0];
      if (std::abs(rate - header_rate) > 1e-3 * std::max(1.0, std::abs(rate))) {
        warn(fmt::format("header frame rate {} Hz differs from POINT:RATE {} Hz: using POINT:RATE", header_rate, rate));
      }
    } else {
      warn(fmt::format("no POINT:RATE parameter: using the header frame rate ({} Hz)", header_rate));
    }
    if (!std::isfinite(rate) || rate < 0) fail(word(11), fmt::format("invalid frame rate {}", rate));
    file_.point_rate_hz = rate;
    // Scale and storage.
    scale_ = header_f32(7);
    if (const C3dParameter* s = param("POINT", "SCALE"); s && s->type != C3dType::kChar && !s->numbers.empty()) {
      const double ps = s->numbers[0];
      if ((ps < 0) != (scale_ < 0) && scale_ != 0) {
        warn(fmt::format("header scale {} and POINT:SCALE {} disagree in sign: using POINT:SCALE", scale_, ps));
      }
      scale_ = ps;
    }
    if (!std::isfinite(scale_)) fail(word(7), "POINT:SCALE is not finite");
    floats_ = scale_ < 0;
    // Frames: POINT:FRAMES (int16 read unsigned, or float), LONG_FRAMES and the TRIAL fields beyond 65535.
    long frames = -1;
    if (const C3dParameter* f = param("POINT", "FRAMES")) frames = unsigned_value(*f);
    if (frames < 0) {
      frames = static_cast<long>(header_u16(5)) - static_cast<long>(header_u16(4)) + 1;
      warn(fmt::format("no usable POINT:FRAMES: using header words 4-5 ({} frames)", std::max(frames, 0L)));
      frames = std::max(frames, 0L);
    }
    if (frames >= 65535) {
      if (const C3dParameter* lf = param("POINT", "LONG_FRAMES")) {
        const long v = unsigned_value(*lf);
        if (v > frames) frames = v;
      }
      const C3dParameter* s = param("TRIAL", "ACTUAL_START_FIELD");
      const C3dParameter* e = param("TRIAL", "ACTUAL_END_FIELD");
      if (s && e && s->numbers.size() >= 2 && e->numbers.size() >= 2) {
        auto u = [](double v) { return static_cast<long>(v < 0 ? v + 65536 : v); };
        const long first = u(s->numbers[0]) + 65536 * u(s->numbers[1]);
        const long last = u(e->numbers[0]) + 65536 * u(e->numbers[1]);
        if (last - first + 1 > frames) frames = last - first + 1;
      }
    }
    frames_ = frames;
    file_.first_frame = header_u16(4);
    // Data start.
    long data_start = header_u16(9);
    if (const C3dParameter* ds = param("POINT", "DATA_START")) {
      const long v = unsigned_value(*ds);
      if (v != data_start) {
        warn(fmt::format("header word 9 says data block {}, POINT:DATA_START {}: using POINT:DATA_START", data_start,
                         v));
      }
      data_start = v;
    }
    if (data_start < 1) fail(word(9), fmt::format("data start block {} (blocks count from 1)", data_start));
    data_offset_ = static_cast<std::size_t>(data_start - 1) * kBlock;
    if (data_offset_ < parameter_offset_ + 4) {
      fail(word(9), fmt::format("data start block {} lies before the parameter section", data_start));
    }
    if (data_offset_ > size()) {
      fail(word(9), fmt::format("data start block {} (byte {}) is past the end of the file ({} bytes)", data_start,
                                data_offset_, size()));
    }
    // Labels and descriptions.
    file_.point_labels = numbered_strings("POINT", "LABELS");
    file_.point_descriptions = numbered_strings("POINT", "DESCRIPTIONS");
    if (file_.point_labels.size() < static_cast<std::size_t>(points)) {
      warn(fmt::format("{} point labels for {} points: the others are named P<n>", file_.point_labels.size(), points));
    }
    file_.point_labels.resize(static_cast<std::size_t>(points));
    for (std::size_t i = 0; i < file_.point_labels.size(); ++i) {
      if (file_.point_labels[i].empty()) file_.point_labels[i] = fmt::format("P{}", i + 1);
    }
    file_.point_descriptions.resize(static_cast<std::size_t>(points));
    if (const C3dParameter* u = param("POINT", "UNITS")) file_.point_units = u->string();
    // Analog.
    const int header_values = header_u16(3);
    const int header_spf = header_u16(10);
    long channels = 0;
    int spf = std::max(header_spf, 1);
    if (const C3dParameter* used = param("ANALOG", "USED")) {
      channels = unsigned_value(*used);
      if (channels < 0) fail(parameter_offset_, "ANALOG:USED is not a number");
      if (channels > kMaxCount) {
        fail(parameter_offset_,
             fmt::format("ANALOG:USED {} is more than a C3D file can count ({})", channels, kMaxCount));
      }
    } else if (header_values > 0) {
      channels = header_values / spf;
      warn(fmt::format("no ANALOG:USED parameter: {} channels from header words 3 and 10", channels));
    }
    if (channels > 0) {
      if (header_spf == 0) {
        if (const C3dParameter* ar = param("ANALOG", "RATE"); ar && !ar->numbers.empty() && rate > 0) {
          spf = static_cast<int>(std::clamp(std::round(ar->numbers[0] / rate), 1.0, 65535.0));
        }
        warn(fmt::format("header word 10 (analog samples per frame) is 0: using {}", spf));
      }
      if (header_values != channels * spf) {
        warn(fmt::format("header word 3 says {} analog values per frame, ANALOG:USED x samples = {}", header_values,
                         channels * spf));
      }
      if (const C3dParameter* ar = param("ANALOG", "RATE"); ar && !ar->numbers.empty() && rate > 0) {
        const double ratio = ar->numbers[0] / rate;
        if (std::abs(ratio - spf) > 1e-3 * spf) {
          warn(fmt::format("ANALOG:RATE {} Hz is not {} x POINT:RATE {} Hz: using header word 10", ar->numbers[0],
                           spf, rate));
        }
      }
    }
    channels_ = channels;
    file_.analog_samples_per_frame = spf;
    file_.analog_labels = numbered_strings("ANALOG", "LABELS");
    file_.analog_descriptions = numbered_strings("ANALOG", "DESCRIPTIONS");
    if (const C3dParameter* u = param("ANALOG", "UNITS")) file_.analog_units = u->strings();
    file_.analog_labels.resize(static_cast<std::size_t>(channels));
    for (std::size_t i = 0; i < file_.analog_labels.size(); ++i) {
      if (file_.analog_labels[i].empty()) file_.analog_labels[i] = fmt::format("A{}", i + 1);
    }
    file_.analog_descriptions.resize(static_cast<std::size_t>(channels));
    file_.analog_units.resize(static_cast<std::size_t>(channels));
    analog_scale_.assign(static_cast<std::size_t>(channels), 1.0);
    analog_offset_.assign(static_cast<std::size_t>(channels), 0.0);
    if (const C3dParameter* s = param("ANALOG", "SCALE"); s && s->type != C3dType::kChar) {
      for (std::size_t c = 0; c < analog_scale_.size() && c < s->numbers.size(); ++c) analog_scale_[c] = s->numbers[c];
    }
    if (const C3dParameter* o = param("ANALOG", "OFFSET"); o && o->type != C3dType::kChar) {
      for (std::size_t c = 0; c < analog_offset_.size() && c < o->numbers.size(); ++c) {
        analog_offset_[c] = o->numbers[c];
      }
    }
    if (const C3dParameter* g = param("ANALOG", "GEN_SCALE"); g && g->type != C3dType::kChar && !g->numbers.empty()) {
      gen_scale_ = g->numbers[0];
    }
    if (const C3dParameter* f = param("ANALOG", "FORMAT")) unsigned_analog_ = upper(f->string()) == "UNSIGNED";
    // Header events.
    if (header_u16(150) == kEventKey) {
      int events = header_u16(151);
      if (events > kMaxHeaderEvents) {
        warn(fmt::format("header event count {} > 18: reading 18", events));
        events = kMaxHeaderEvents;
      }
      for (int e = 0; e < events; ++e) {
        C3dEvent ev;
        ev.time_s = order_.f32(at(word(153) + 4 * static_cast<std::size_t>(e)));
        ev.display = bytes_[word(189) + static_cast<std::size_t>(e)] == 0;
        std::string label(reinterpret_cast<const char*>(at(word(199) + 4 * static_cast<std::size_t>(e))), 4);
        while (!label.empty() && (label.back() == ' ' || label.back() == '\0')) label.pop_back();
        ev.label = label;
        file_.events.push_back(ev);
      }
    }
  }

  void read_data() {
    const std::size_t word_bytes = floats_ ? 4 : 2;
    const auto points = static_cast<std::size_t>(file_.point_labels.size());
    const auto channels = static_cast<std::size_t>(channels_);
    const auto spf = static_cast<std::size_t>(file_.analog_samples_per_frame);
    const std::size_t frame_bytes = (points * 4 + channels * spf) * word_bytes;
    auto frames = static_cast<std::size_t>(std::max(frames_, 0L));
    if (frame_bytes == 0) frames = 0;
    if (frame_bytes > 0) {
      const std::size_t available = (size() - data_offset_) / frame_bytes;
      if (available < frames) {
        const std::string message = fmt::format(
            "data section truncated: {} frames of {} bytes declared from byte {}, the file ends at byte {} (frame {} "
            "incomplete)",
            frames, frame_bytes, data_offset_, size(), available + 1);
        if (!options_.allow_truncated_data) fail(data_offset_ + available * frame_bytes, message);
        warn(message + fmt::format("; kept {} complete frames", available));
        frames = available;
      }
    }
    file_.point_xyz.resize(frames * points * 3);
    file_.point_residual.resize(frames * points);
    file_.point_cameras.resize(frames * points);
    file_.analog.resize(frames * channels * spf);
    const double abs_scale = std::abs(scale_);
    const float nan = std::numeric_limits<float>::quiet_NaN();
    std::size_t pos = data_offset_;
    for (std::size_t k = 0; k < frames; ++k) {
      for (std::size_t i = 0; i < points; ++i) {
        const std::size_t at_point = k * points + i;
        double x = 0, y = 0, z = 0;
        int w = 0;
        if (floats_) {
          x = order_.f32(at(pos));
          y = order_.f32(at(pos + 4));
          z = order_.f32(at(pos + 8));
          const float wf = order_.f32(at(pos + 12));
          w = std::isfinite(wf) ? static_cast<int>(std::lround(std::clamp(wf, -32768.0f, 32767.0f))) : -1;
          pos += 16;
        } else {
          x = order_.i16(at(pos)) * abs_scale;
          y = order_.i16(at(pos + 2)) * abs_scale;
          z = order_.i16(at(pos + 4)) * abs_scale;
          w = order_.i16(at(pos + 6));
          pos += 8;
        }
        if (w < 0) {
          file_.point_xyz[3 * at_point] = file_.point_xyz[3 * at_point + 1] = file_.point_xyz[3 * at_point + 2] = nan;
          file_.point_residual[at_point] = -1.0f;
          file_.point_cameras[at_point] = 0;
        } else {
          file_.point_xyz[3 * at_point] = static_cast<float>(x);
          file_.point_xyz[3 * at_point + 1] = static_cast<float>(y);
          file_.point_xyz[3 * at_point + 2] = static_cast<float>(z);
          file_.point_residual[at_point] = static_cast<float>((w & 0xff) * abs_scale);
          file_.point_cameras[at_point] = static_cast<std::uint8_t>((w >> 8) & 0x7f);
        }
      }
      for (std::size_t s = 0; s < spf; ++s) {
        for (std::size_t c = 0; c < channels; ++c) {
          double raw = 0;
          if (floats_) {
            raw = order_.f32(at(pos));
            pos += 4;
          } else {
            raw = unsigned_analog_ ? static_cast<double>(order_.u16(at(pos))) : static_cast<double>(order_.i16(at(pos)));
            pos += 2;
          }
          file_.analog[(k * spf + s) * channels + c] =
              static_cast<float>((raw - analog_offset_[c]) * analog_scale_[c] * gen_scale_);
        }
      }
    }
  }

  std::string path_;
  std::vector<std::uint8_t> bytes_;
  C3dReadOptions options_;
  C3dFile file_;
  ByteOrder order_;
  std::size_t parameter_offset_ = 0;
  std::size_t parameter_end_ = 0;
  std::size_t data_offset_ = 0;
  double scale_ = 0.0;
  bool floats_ = false;
  long frames_ = 0;
  long channels_ = 0;
  std::vector<double> analog_scale_, analog_offset_;
  double gen_scale_ = 1.0;
  bool unsigned_analog_ = false;
};

}  // namespace

C3dFile read_c3d(const std::string& path, const C3dReadOptions& options) {
  std::ifstream in = open_for_reading(path);
  in.seekg(0, std::ios::end);
  const std::streamoff length = in.tellg();
  in.seekg(0, std::ios::beg);
  std::vector<std::uint8_t> bytes(static_cast<std::size_t>(std::max<std::streamoff>(length, 0)));
  if (!bytes.empty()) in.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  if (!in) throw FileError(path, "read failed");
  return parse_c3d(std::move(bytes), path, options);
}

C3dFile parse_c3d(std::vector<std::uint8_t> bytes, const std::string& name, const C3dReadOptions& options) {
  return Reader(name, std::move(bytes), options).read();
}

}  // namespace kt::io
