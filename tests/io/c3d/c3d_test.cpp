// The generic C3D layer (io/c3d/c3d.h): round trips in float and integer storage and in the three processor
// formats, the header and parameter bytes checked against the C3D.org user guide's rules, labels beyond 255,
// more than 65535 frames, and C3dFormatError offsets for truncated and corrupted files.
#include "io/c3d/c3d.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "tests/testing/temp_dir_test.h"

namespace kt::io {
namespace {

// A small file: 3 points over 10 frames (point 1 invalid in frame 3; point 2 measured by cameras 1, 3, 5 with a
// residual), 2 analog channels at 2 samples per frame, events and a custom group.
C3dFile small_file(int frames = 10) {
  C3dFile f;
  f.point_rate_hz = 100.0;
  f.point_labels = {"LASI", "RASI", "CentreOfMass"};
  f.point_descriptions = {"left ASIS", "right ASIS", ""};
  f.analog_samples_per_frame = 2;
  f.analog_labels = {"Pelvis_GyrX", "Pelvis_AccZ"};
  f.analog_descriptions = {"gyro x", "acc z"};
  f.analog_units = {"rad/s", "m/s^2"};
  f.resize(frames);
  for (int k = 0; k < frames; ++k) {
    for (int p = 0; p < 3; ++p) {
      const auto at = static_cast<std::size_t>(k * 3 + p);
      f.point_xyz[3 * at] = 100.25f * static_cast<float>(p + 1) + static_cast<float>(k);
      f.point_xyz[3 * at + 1] = -2000.5f + 10.0f * static_cast<float>(k);
      f.point_xyz[3 * at + 2] = 950.0f + 0.125f * static_cast<float>(k * p);
      f.point_residual[at] = p == 2 ? 1.5f : 0.0f;
      f.point_cameras[at] = p == 2 ? 0x15 : 0;
    }
    if (k == 3) f.point_residual[static_cast<std::size_t>(k * 3 + 1)] = -1.0f;
    for (int j = 0; j < 2; ++j) {
      const auto s = static_cast<std::size_t>(k * 2 + j);
      f.analog[2 * s] = 0.01f * static_cast<float>(s) - 0.3f;
      f.analog[2 * s + 1] = 9.81f + 0.5f * std::sin(static_cast<float>(s));
    }
  }
  f.events = {{"RHS1", 0.05, true}, {"LTO", 0.07, false}};
  f.set_parameter("SUBJECTS", C3dParameter::texts("NAMES", {"synthetic"}, "subject"));
  f.set_parameter("SUBJECTS", C3dParameter::floats("HEIGHT", {1.82}, "m"));
  return f;
}

std::vector<std::uint8_t> bytes_of(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}
void write_bytes(const std::string& path, const std::vector<std::uint8_t>& b) {
  std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(b.data()),
                                              static_cast<std::streamsize>(b.size()));
}
std::uint16_t u16(const std::vector<std::uint8_t>& b, std::size_t at) {
  return static_cast<std::uint16_t>(b[at] | (b[at + 1] << 8));
}
float f32(const std::vector<std::uint8_t>& b, std::size_t at) {
  std::uint32_t v = 0;
  std::memcpy(&v, &b[at], 4);
  return std::bit_cast<float>(v);
}
// Header word w (1-based, as the spec numbers them) starts at byte 2 (w - 1).
std::size_t word(int w) { return static_cast<std::size_t>(w - 1) * 2; }

class C3dTest : public test::TempDirTest {};

void expect_same_points(const C3dFile& a, const C3dFile& b, double tolerance) {
  ASSERT_EQ(a.point_labels, b.point_labels);
  ASSERT_EQ(a.frame_count(), b.frame_count());
  for (std::size_t i = 0; i < a.point_residual.size(); ++i) {
    if (a.point_residual[i] < 0) {
      EXPECT_LT(b.point_residual[i], 0) << i;
      EXPECT_TRUE(std::isnan(b.point_xyz[3 * i])) << "invalid points read as NaN";
      continue;
    }
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(a.point_xyz[3 * i + c], b.point_xyz[3 * i + c], tolerance) << i;
    EXPECT_EQ(a.point_cameras[i], b.point_cameras[i]) << i;
  }
}

TEST_F(C3dTest, FloatRoundTripIsExact) {
  const C3dFile f = small_file();
  write_c3d(path("a.c3d"), f);
  const C3dFile r = read_c3d(path("a.c3d"));
  EXPECT_TRUE(r.warnings.empty()) << r.warnings.front();
  EXPECT_EQ(r.processor, C3dProcessor::kIntel);
  EXPECT_EQ(r.point_rate_hz, 100.0);
  EXPECT_EQ(r.point_units, "mm");
  EXPECT_EQ(r.point_descriptions, f.point_descriptions);
  expect_same_points(f, r, 0.0);  // floats stored as floats: bit exact
  // Residual: quantised to |POINT:SCALE| steps (auto scale = max |coordinate| / 32000).
  const double scale = 2000.5 / 32000.0;  // the largest |coordinate| is the y of frame 0
  EXPECT_NEAR(r.point_residual[2], 1.5, scale / 2 + 1e-6);
  EXPECT_EQ(r.point_residual[0], 0.0f) << "computed points keep residual 0";
  EXPECT_EQ(r.analog_samples_per_frame, 2);
  EXPECT_EQ(r.analog_rate_hz(), 200.0);
  EXPECT_EQ(r.analog_labels, f.analog_labels);
  EXPECT_EQ(r.analog_units, f.analog_units);
  EXPECT_EQ(r.analog_descriptions, f.analog_descriptions);
  EXPECT_EQ(r.analog, f.analog);  // scale 1, offset 0: exact
  ASSERT_EQ(r.events.size(), 2u);
  EXPECT_EQ(r.events[0].label, "RHS1");
  EXPECT_FLOAT_EQ(static_cast<float>(r.events[1].time_s), 0.07f);
  EXPECT_FALSE(r.events[1].display);
  const C3dParameter* names = r.parameter("subjects", "names");  // case-insensitive
  ASSERT_NE(names, nullptr);
  EXPECT_EQ(names->strings(), std::vector<std::string>{"synthetic"});
  EXPECT_FLOAT_EQ(static_cast<float>(r.parameter("SUBJECTS", "HEIGHT")->number()), 1.82f);
}

TEST_F(C3dTest, PointsInMetresForAiding) {
  C3dFile f = small_file();
  const auto p = c3d_point_m(f, 0, 0);
  ASSERT_TRUE(p.has_value());
  EXPECT_NEAR(p->x(), 0.10025, 1e-9);
  EXPECT_NEAR(p->y(), -2.0005, 1e-9);
  EXPECT_FALSE(c3d_point_m(f, 3, 1).has_value()) << "invalid in frame 4";
  f.point_units = "CM";
  EXPECT_NEAR(c3d_point_m(f, 0, 0)->z(), 9.5, 1e-9);
  f.point_units = "inch";
  EXPECT_FALSE(c3d_point_m(f, 0, 0).has_value()) << "unknown units: no guess";
  EXPECT_THROW(c3d_point_m(f, 10, 0), std::out_of_range);
}

TEST_F(C3dTest, IntegerRoundTripWithinHalfAStep) {
  const C3dFile f = small_file();
  C3dWriteOptions o;
  o.storage = C3dStorage::kInteger;
  write_c3d(path("i.c3d"), f, o);
  const C3dFile r = read_c3d(path("i.c3d"));
  const double scale = r.parameter("POINT", "SCALE")->number();
  EXPECT_GT(scale, 0.0) << "integer storage: positive POINT:SCALE";
  EXPECT_NEAR(scale, 2000.5 / 32000.0, 1e-7);
  expect_same_points(f, r, scale / 2 + 1e-3);  // rounding to the nearest step (+ float arithmetic)
  const C3dParameter* as = r.parameter("ANALOG", "SCALE");
  ASSERT_NE(as, nullptr);
  for (std::size_t k = 0; k < f.analog.size(); ++k) {
    EXPECT_NEAR(f.analog[k], r.analog[k], as->number(k % 2) / 2 + 1e-6) << k;
  }
  // File size: header + parameter blocks + 10 frames x (3 points x 4 + 2 x 2) int16 words, padded to a block.
  const auto b = bytes_of(path("i.c3d"));
  const std::size_t data = (u16(b, word(9)) - 1u) * 512;
  EXPECT_EQ(b.size(), (data + 10 * (12 + 4) * 2 + 511) / 512 * 512);
}

TEST_F(C3dTest, HeaderAndParameterBytesFollowTheSpecification) {
  write_c3d(path("h.c3d"), small_file());
  const auto b = bytes_of(path("h.c3d"));
  ASSERT_GE(b.size(), 1024u);
  EXPECT_EQ(b[0], 2) << "parameter section starts at block 2";
  EXPECT_EQ(b[1], 0x50) << "the C3D key";
  EXPECT_EQ(u16(b, word(2)), 3) << "points per frame";
  EXPECT_EQ(u16(b, word(3)), 4) << "analog values per frame = 2 channels x 2 samples";
  EXPECT_EQ(u16(b, word(4)), 1) << "first frame";
  EXPECT_EQ(u16(b, word(5)), 10) << "last frame";
  EXPECT_EQ(u16(b, word(6)), 0) << "max interpolation gap";
  EXPECT_LT(f32(b, word(7)), 0.0f) << "float storage: negative scale";
  EXPECT_EQ(u16(b, word(10)), 2) << "analog samples per frame";
  EXPECT_EQ(f32(b, word(11)), 100.0f) << "frame rate";
  for (int w = 13; w <= 147; ++w) EXPECT_EQ(u16(b, word(w)), 0) << "reserved word " << w;
  EXPECT_EQ(u16(b, word(148)), 0) << "no label/range section";
  EXPECT_EQ(u16(b, word(150)), 0x3039) << "4-character event labels";
  EXPECT_EQ(u16(b, word(151)), 2) << "event count";
  EXPECT_FLOAT_EQ(f32(b, word(153)), 0.05f);
  EXPECT_EQ(b[word(189)], 0) << "event 1 displayed (0 = on)";
  EXPECT_EQ(b[word(189) + 1], 1) << "event 2 hidden";
  EXPECT_EQ(std::string(b.begin() + static_cast<long>(word(199)), b.begin() + static_cast<long>(word(199)) + 8),
            "RHS1LTO ") << "labels padded with spaces to 4 characters";

  // Parameter header at byte 512: reserved, reserved, block count, 83 + 1 (Intel).
  const std::size_t ps = 512;
  const int blocks = b[ps + 2];
  EXPECT_EQ(b[ps + 3], 84);
  const int data_start = u16(b, word(9));
  EXPECT_EQ(data_start, 2 + blocks) << "data follows the parameter blocks";

  // Walk the records by their next-record offsets: every offset lands exactly on the next record, the last is 0,
  // groups have negative ids, parameters positive ids of an existing group.
  std::size_t pos = ps + 4;
  std::vector<int> group_ids;
  int records = 0;
  bool saw_point_used = false, saw_labels = false, saw_data_start = false;
  while (true) {
    const int n = std::abs(static_cast<std::int8_t>(b[pos]));
    ASSERT_GT(n, 0) << "record at " << pos;
    const int id = static_cast<std::int8_t>(b[pos + 1]);
    const std::string name(b.begin() + static_cast<long>(pos) + 2, b.begin() + static_cast<long>(pos) + 2 + n);
    const std::size_t off_at = pos + 2 + static_cast<std::size_t>(n);
    const auto next = static_cast<std::int16_t>(u16(b, off_at));
    std::size_t end = 0;  // computed end of this record
    if (id < 0) {
      group_ids.push_back(-id);
      end = off_at + 2 + 1 + b[off_at + 2];
    } else {
      EXPECT_NE(std::find(group_ids.begin(), group_ids.end(), id), group_ids.end()) << name;
      const int type = static_cast<std::int8_t>(b[off_at + 2]);
      const int dims = b[off_at + 3];
      ASSERT_TRUE(type == -1 || type == 1 || type == 2 || type == 4) << name;
      ASSERT_LE(dims, 7);
      std::size_t count = 1;
      for (int d = 0; d < dims; ++d) count *= b[off_at + 4 + static_cast<std::size_t>(d)];
      const std::size_t data_at = off_at + 4 + static_cast<std::size_t>(dims);
      const std::size_t desc_at = data_at + count * static_cast<std::size_t>(std::abs(type));
      end = desc_at + 1 + b[desc_at];
      if (id == 1 && name == "USED") {
        saw_point_used = true;
        EXPECT_EQ(type, 2);
        EXPECT_EQ(dims, 0);
        EXPECT_EQ(u16(b, data_at), 3);
      }
      if (id == 1 && name == "LABELS") {
        saw_labels = true;
        EXPECT_EQ(type, -1);
        EXPECT_EQ(dims, 2);
        EXPECT_EQ(b[off_at + 5], 3) << "3 labels";
        EXPECT_EQ(std::string(b.begin() + static_cast<long>(data_at), b.begin() + static_cast<long>(data_at) + 4),
                  "LASI");
      }
      if (id == 1 && name == "DATA_START") {
        saw_data_start = true;
        EXPECT_EQ(u16(b, data_at), data_start) << "POINT:DATA_START equals header word 9";
      }
    }
    ++records;
    if (next == 0) {
      EXPECT_LE(end, ps + static_cast<std::size_t>(blocks) * 512);
      for (std::size_t i = end; i < ps + static_cast<std::size_t>(blocks) * 512; ++i) {
        ASSERT_EQ(b[i], 0) << "unused parameter bytes are 0x00";
      }
      break;
    }
    EXPECT_EQ(off_at + static_cast<std::size_t>(next), end) << "offset of " << name << " points at the next record";
    pos = off_at + static_cast<std::size_t>(next);
  }
  EXPECT_EQ(group_ids.front(), 1) << "POINT is group 1";
  EXPECT_TRUE(saw_point_used && saw_labels && saw_data_start);
  // POINT + 8 (USED FRAMES DATA_START SCALE RATE UNITS LABELS DESCRIPTIONS), ANALOG + 10 (USED RATE GEN_SCALE
  // SCALE OFFSET FORMAT BITS LABELS DESCRIPTIONS UNITS), TRIAL + 2, SUBJECTS + 2.
  EXPECT_EQ(records, 9 + 11 + 3 + 3);
  // Data: the first point of frame 1 as floats right at the data start block.
  const std::size_t data = static_cast<std::size_t>(data_start - 1) * 512;
  EXPECT_EQ(f32(b, data), 100.25f);
  EXPECT_EQ(f32(b, data + 4), -2000.5f);
  EXPECT_EQ(f32(b, data + 12), 0.0f) << "residual word 0: computed";
  // Point 3: cameras 0x15 in the high byte, residual 1.5 / scale in the low byte.
  const float w3 = f32(b, data + 2 * 16 + 12);
  const int word3 = static_cast<int>(w3);
  EXPECT_EQ(word3 >> 8, 0x15);
  EXPECT_EQ(word3 & 0xff, static_cast<int>(std::lround(1.5 / (2000.5 / 32000.0))));
  EXPECT_EQ(b.size() % 512, 0u);
}

TEST_F(C3dTest, InvalidPointIsMinusOneWithZeroCoordinates) {
  C3dWriteOptions o;
  o.storage = C3dStorage::kInteger;
  write_c3d(path("i.c3d"), small_file(), o);
  const auto b = bytes_of(path("i.c3d"));
  const std::size_t data = (u16(b, word(9)) - 1u) * 512;
  const std::size_t frame_bytes = (3 * 4 + 4) * 2;
  const std::size_t p = data + 3 * frame_bytes + 1 * 8;  // frame 4 (index 3), point 2
  EXPECT_EQ(static_cast<std::int16_t>(u16(b, p + 6)), -1);
  EXPECT_EQ(u16(b, p), 0);
  EXPECT_EQ(u16(b, p + 2), 0);
  EXPECT_EQ(u16(b, p + 4), 0);
}

TEST(C3dDecFloat, KnownEncodingsAndRoundTrip) {
  std::uint8_t b[4];
  encode_dec_float(1.0f, b);  // VAX F_floating 1.0 = 0x4080 0x0000 (words), bytes 80 40 00 00
  EXPECT_EQ(b[0], 0x80);
  EXPECT_EQ(b[1], 0x40);
  EXPECT_EQ(b[2], 0x00);
  EXPECT_EQ(b[3], 0x00);
  EXPECT_EQ(decode_dec_float(b), 1.0f);
  encode_dec_float(-0.5f, b);  // sign bit, exponent 128: 0xC000
  EXPECT_EQ(b[0], 0x00);
  EXPECT_EQ(b[1], 0xC0);
  EXPECT_EQ(decode_dec_float(b), -0.5f);
  encode_dec_float(0.0f, b);
  EXPECT_EQ(decode_dec_float(b), 0.0f);
  for (const float v : {3.14159f, -1234.5678f, 1e-30f, 6e37f, 100.0f}) {
    encode_dec_float(v, b);
    EXPECT_EQ(decode_dec_float(b), v) << v;
  }
}

TEST_F(C3dTest, DecAndMipsFilesReadBackIdentically) {
  const C3dFile f = small_file();
  for (const C3dProcessor p : {C3dProcessor::kDec, C3dProcessor::kMips}) {
    for (const C3dStorage s : {C3dStorage::kFloat, C3dStorage::kInteger}) {
      C3dWriteOptions o;
      o.processor = p;
      o.storage = s;
      const std::string file = path("p.c3d");
      write_c3d(file, f, o);
      const auto b = bytes_of(file);
      EXPECT_EQ(b[512 + 3], 83 + static_cast<int>(p));
      if (p == C3dProcessor::kMips) {
        EXPECT_EQ(b[word(2)], 0) << "big-endian: high byte first";
      }
      const C3dFile r = read_c3d(file);
      EXPECT_EQ(r.processor, p);
      EXPECT_TRUE(r.warnings.empty());
      const C3dFile intel_ref = [&] {
        C3dWriteOptions io = o;
        io.processor = C3dProcessor::kIntel;
        write_c3d(path("ref.c3d"), f, io);
        return read_c3d(path("ref.c3d"));
      }();
      expect_same_points(intel_ref, r, 0.0);  // the same values whatever the byte order
      EXPECT_EQ(intel_ref.analog, r.analog);
      EXPECT_EQ(r.point_labels, f.point_labels);
    }
  }
}

TEST_F(C3dTest, MoreThan255LabelsUseLabels2) {
  C3dFile f;
  f.point_rate_hz = 50;
  for (int i = 0; i < 300; ++i) f.point_labels.push_back(fmt::format("M{}", i));
  f.resize(2);
  for (std::size_t i = 0; i < f.point_residual.size(); ++i) {
    f.point_residual[i] = 0;
    f.point_xyz[3 * i] = static_cast<float>(i);
  }
  write_c3d(path("l.c3d"), f);
  const C3dFile r = read_c3d(path("l.c3d"));
  ASSERT_NE(r.parameter("POINT", "LABELS2"), nullptr);
  EXPECT_EQ(r.parameter("POINT", "LABELS")->strings().size(), 255u);
  EXPECT_EQ(r.parameter("POINT", "LABELS2")->strings().size(), 45u);
  EXPECT_EQ(r.point_labels, f.point_labels);
  EXPECT_EQ(r.point_xyz, f.point_xyz);
}

TEST_F(C3dTest, MoreThan65535Frames) {
  C3dFile f;
  f.point_rate_hz = 120;
  f.point_labels = {"P"};
  const int frames = 70001;
  f.resize(frames);
  for (int k = 0; k < frames; ++k) {
    f.point_residual[static_cast<std::size_t>(k)] = 0;
    f.point_xyz[3 * static_cast<std::size_t>(k)] = static_cast<float>(k);
  }
  write_c3d(path("long.c3d"), f);
  const auto b = bytes_of(path("long.c3d"));
  EXPECT_EQ(u16(b, word(5)), 65535) << "header last frame saturates";
  const C3dFile r = read_c3d(path("long.c3d"));
  EXPECT_EQ(r.frame_count(), frames);
  EXPECT_EQ(r.point_xyz[3 * (frames - 1)], static_cast<float>(frames - 1));
  const C3dParameter* fr = r.parameter("POINT", "FRAMES");
  ASSERT_NE(fr, nullptr);
  EXPECT_EQ(fr->type, C3dType::kFloat) << "the spec's recommended storage beyond 65535";
  EXPECT_EQ(fr->number(), frames);
  EXPECT_EQ(r.parameter("POINT", "LONG_FRAMES")->number(), frames);
  const C3dParameter* end = r.parameter("TRIAL", "ACTUAL_END_FIELD");
  ASSERT_NE(end, nullptr);
  const auto low = static_cast<long>(end->number(0) < 0 ? end->number(0) + 65536 : end->number(0));
  EXPECT_EQ(low + 65536 * static_cast<long>(end->number(1)), frames) << "32-bit last frame, low word first";
}

TEST_F(C3dTest, TrialFieldsAloneGiveTheFrameCount) {
  // A Vicon-style file: POINT:FRAMES an int16 65535 and the count only in TRIAL. Written as such by patching the
  // float FRAMES record of a long file into an int16 of the same record size is not possible, so build the
  // layout directly: a 65535-frame int16 FRAMES file whose TRIAL fields say 65537 frames, then append 2 frames.
  C3dFile f;
  f.point_rate_hz = 100;
  f.point_labels = {"P"};
  f.resize(65535);
  for (auto& r : f.point_residual) r = 0;
  write_c3d(path("v.c3d"), f);
  auto b = bytes_of(path("v.c3d"));
  const std::size_t data = (u16(b, word(9)) - 1u) * 512;
  b.resize(data + 65537 * 16, 0);  // two more frames (zeros: valid points at the origin)
  // Patch TRIAL:ACTUAL_END_FIELD from 65535 (0xFFFF, 0) to 65537 (0x0001, 0x0001).
  const std::string key = "ACTUAL_END_FIELD";
  const auto it = std::search(b.begin(), b.end(), key.begin(), key.end());
  ASSERT_NE(it, b.end());
  const std::size_t data_at = static_cast<std::size_t>(it - b.begin()) + key.size() + 2 + 2 + 1;
  b[data_at] = 1;
  b[data_at + 1] = 0;
  b[data_at + 2] = 1;
  b[data_at + 3] = 0;
  write_bytes(path("v2.c3d"), b);
  const C3dFile r = read_c3d(path("v2.c3d"));
  EXPECT_EQ(r.frame_count(), 65537);
}

TEST_F(C3dTest, MalformedFilesNameTheByteOffset) {
  write_c3d(path("ok.c3d"), small_file());
  const auto good = bytes_of(path("ok.c3d"));
  auto expect_error = [&](std::vector<std::uint8_t> b, std::uint64_t offset, const std::string& words) {
    write_bytes(path("bad.c3d"), b);
    try {
      read_c3d(path("bad.c3d"));
      ADD_FAILURE() << "no error for: " << words;
    } catch (const C3dFormatError& e) {
      EXPECT_EQ(e.offset(), offset) << e.what();
      EXPECT_NE(std::string(e.what()).find(path("bad.c3d")), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(words), std::string::npos) << e.what();
    }
  };
  expect_error(std::vector<std::uint8_t>(good.begin(), good.begin() + 100), 100, "truncated header");
  auto b = good;
  b[1] = 0x51;
  expect_error(b, 1, "bad key");
  b = good;
  b[0] = 200;
  expect_error(b, 0, "past the end");
  b = good;
  b[0] = 0;
  expect_error(b, 0, "pointer is 0");
  b = good;
  b[512 + 3] = 90;
  expect_error(b, 512 + 3, "processor");
  // A dimension count of 9 in the first parameter (POINT:USED, right after the POINT group record).
  b = good;
  const std::size_t group_end = 512 + 4 + 2 + 5 + 2 + 1 + b[512 + 4 + 2 + 5 + 2];
  const std::size_t dims_at = group_end + 2 + 4 + 2 + 1;  // length, id, "USED", offset, type
  ASSERT_EQ(std::string(b.begin() + static_cast<long>(group_end) + 2, b.begin() + static_cast<long>(group_end) + 6),
            "USED");
  b[dims_at] = 9;
  expect_error(b, dims_at, "dimension count");
  b = good;
  b[dims_at - 1] = 3;  // type 3 does not exist
  expect_error(b, dims_at - 1, "bad type");
  // A next-record offset far past the parameter section.
  b = good;
  const std::size_t offset_at = group_end + 2 + 4;
  b[offset_at] = 0xff;
  b[offset_at + 1] = 0x7f;
  expect_error(b, offset_at, "past the parameter section");
  // Truncated data: the last frame cut in half.
  const std::size_t frame_bytes = (3 * 4 + 4) * 4;
  const std::size_t data = (u16(good, word(9)) - 1u) * 512;
  b.assign(good.begin(), good.begin() + static_cast<long>(data + 9 * frame_bytes + frame_bytes / 2));
  expect_error(b, data + 9 * frame_bytes, "truncated");
  write_bytes(path("cut.c3d"), b);
  C3dReadOptions tolerant;
  tolerant.allow_truncated_data = true;
  const C3dFile r = read_c3d(path("cut.c3d"), tolerant);
  EXPECT_EQ(r.frame_count(), 9);
  ASSERT_FALSE(r.warnings.empty());
  EXPECT_NE(r.warnings.back().find("truncated"), std::string::npos);
}

// A fuzzer-found file (kept in the seed corpus) whose POINT:USED is the float 662700160: the reader once resized the
// label list to that count (24 GB). Counts beyond the 16-bit header words are a format error naming the parameter.
TEST_F(C3dTest, AbsurdPointCountIsAnErrorNotAnAllocation) {
  const std::string file =
      std::string(KINETRACK_SOURCE_DIR) + "/tests/io/c3d/corpus_c3d/regress-point-used-662700160.c3d";
  for (const bool tolerant : {false, true}) {
    C3dReadOptions o;
    o.allow_truncated_data = tolerant;
    try {
      read_c3d(file, o);
      ADD_FAILURE() << "no error";
    } catch (const C3dFormatError& e) {
      EXPECT_NE(std::string(e.what()).find("POINT:USED 662700160 is more than a C3D file can count"),
                std::string::npos)
          << e.what();
    }
  }
}

TEST_F(C3dTest, WriterRejectsBadInput) {
  C3dFile f = small_file();
  f.point_rate_hz = 0;
  EXPECT_THROW(write_c3d(path("x.c3d"), f), std::invalid_argument);
  f = small_file();
  f.set_parameter("bad group", C3dParameter::text("X", "y"));
  EXPECT_THROW(write_c3d(path("x.c3d"), f), std::invalid_argument);
  f = small_file();
  f.point_xyz.pop_back();
  EXPECT_THROW(write_c3d(path("x.c3d"), f), std::invalid_argument);
  C3dFile layout = small_file();
  C3dWriter w(path("w.c3d"), layout, 2, {}, {});
  const std::vector<float> xyz(9, 1.0f), res(3, 0.0f), analog(4, 0.0f);
  w.write_frame(xyz.data(), res.data(), nullptr, analog.data());
  EXPECT_THROW(w.finish(), std::logic_error) << "one of two announced frames written";
}

}  // namespace
}  // namespace kt::io
