// The body-kinematics file (io/body_kinematics.h): round trip through .ktr, body dimensions JSON, alignment by time,
// damaged files and clear errors.
#include "io/body_kinematics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "io/csv.h"
#include "tests/testing/temp_dir_test.h"

namespace kt::io {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

// A small body: 3 segments, n samples at 100 Hz, every field distinct, CoM, 2 contacts and a motion phase.
BodyKinematics small_body(int n) {
  BodyKinematics b;
  b.model = "human23";
  b.body.height = 1.82;
  b.body.arm_span = 1.85;
  b.body.mass = 80.0;
  b.body.sex = "male";
  b.rate_hz = 100.0;
  b.segment_names = {"Pelvis", "L5", "RightUpperLeg"};
  b.contact_names = {"RightHeel", "LeftHeel"};
  b.resize(n, true);
  for (int k = 0; k < n; ++k) {
    const auto ks = static_cast<std::size_t>(k);
    b.t[ks] = Timestamp::from_ns(10'000'000LL * k);
    for (int i = 0; i < 3; ++i) {
      const std::size_t at = b.index(k, i);
      const double x = 0.01 * k + i;
      b.q_GB[at] = Quaterniond(Eigen::AngleAxisd(x, Vector3d(1, 2, 3).normalized()));
      b.p_G[at] = Vector3d(x, 2 * x, 3 * x);
      b.v_G[at] = Vector3d(-x, 0.5, 1e-3 * x);
      b.a_G[at] = Vector3d(0.1 * x, -9.0, x * x);
      b.w_G[at] = Vector3d(1, -x, 0.25);
      b.dw_G[at] = Vector3d(x, x + 1, x + 2);
    }
    b.com_p_G[ks] = Vector3d(k, 0, 1);
    b.com_v_G[ks] = Vector3d(0, k, 1);
    b.com_a_G[ks] = Vector3d(0, 0, k);
    b.contacts[ks * 2] = static_cast<std::uint8_t>(k % 2);
    b.contacts[ks * 2 + 1] = static_cast<std::uint8_t>(k % 3 == 0);
  }
  b.events = {{Timestamp::from_ns(100'000'000), EventKind::kPhaseStart, "motion", {}},
              {Timestamp::from_ns(400'000'000), EventKind::kPhaseEnd, "motion", {}}};
  return b;
}

void expect_equal(const BodyKinematics& a, const BodyKinematics& b) {
  EXPECT_EQ(a.model, b.model);
  EXPECT_EQ(a.body.height, b.body.height);
  EXPECT_EQ(a.body.arm_span, b.body.arm_span);
  EXPECT_EQ(a.body.mass, b.body.mass);
  EXPECT_EQ(a.body.sex, b.body.sex);
  EXPECT_EQ(a.rate_hz, b.rate_hz);
  EXPECT_EQ(a.segment_names, b.segment_names);
  EXPECT_EQ(a.t, b.t);
  ASSERT_EQ(a.q_GB.size(), b.q_GB.size());
  for (std::size_t i = 0; i < a.q_GB.size(); ++i) {  // f64 on disk: bit exact
    EXPECT_EQ(a.q_GB[i].coeffs(), b.q_GB[i].coeffs());
    EXPECT_EQ(a.p_G[i], b.p_G[i]);
    EXPECT_EQ(a.v_G[i], b.v_G[i]);
    EXPECT_EQ(a.a_G[i], b.a_G[i]);
    EXPECT_EQ(a.w_G[i], b.w_G[i]);
    EXPECT_EQ(a.dw_G[i], b.dw_G[i]);
  }
  EXPECT_EQ(a.com_p_G, b.com_p_G);
  EXPECT_EQ(a.com_v_G, b.com_v_G);
  EXPECT_EQ(a.com_a_G, b.com_a_G);
  EXPECT_EQ(a.contact_names, b.contact_names);
  EXPECT_EQ(a.contacts, b.contacts);
  EXPECT_EQ(a.events, b.events);
}

class BodyKinematicsFile : public test::TempDirTest {};

TEST_F(BodyKinematicsFile, RoundTripIsExact) {
  const BodyKinematics b = small_body(60);
  ASSERT_EQ(b.check(), "");
  write_body_kinematics(path("truth.ktr"), b, RecordingKind::kTruth, "2024-05-01T12:00:00Z");
  BodyKinematicsReadReport rep;
  const BodyKinematics r = read_body_kinematics(path("truth.ktr"), &rep);
  expect_equal(b, r);
  EXPECT_EQ(rep.kind, RecordingKind::kTruth);
  EXPECT_TRUE(rep.warnings.empty());
  EXPECT_EQ(rep.samples_dropped, 0u);
  // The layout the docs promise.
  RecordingReader reader(path("truth.ktr"));
  const RecordingHeader& h = reader.header();
  EXPECT_EQ(h.suit["model"], "human23");
  EXPECT_EQ(h.extra["content"], "body_kinematics");
  EXPECT_EQ(h.body["height"], 1.82);
  const StreamInfo* s = h.find_stream("segment_RightUpperLeg");
  ASSERT_NE(s, nullptr);
  EXPECT_EQ(s->type, "segment_kinematics");
  EXPECT_EQ(s->site, "RightUpperLeg");
  EXPECT_EQ(s->channels, 19u);
  EXPECT_EQ(s->channel_names.front(), "q_GB_w");
  EXPECT_EQ(s->channel_names.back(), "dw_G_z");
  EXPECT_EQ(s->channel_units.back(), "rad/s^2");
  ASSERT_NE(h.find_stream("centre_of_mass"), nullptr);
  ASSERT_NE(h.find_stream("contacts"), nullptr);
  EXPECT_EQ(h.find_stream("contacts")->channel_names, b.contact_names);
}

// The writer adds its streams to a file the caller owns, beside other streams, and a result file is kind recording.
TEST_F(BodyKinematicsFile, TheWriterSharesAFileWithOtherStreams) {
  RecordingHeader h;
  h.created = "2024-05-01T12:00:00Z";
  describe_body_kinematics(h, "human23", model::BodyDimensions{});
  RecordingWriter w(path("mixed.ktr"), h);
  StreamInfo imu;
  imu.name = "imu_pelvis";
  imu.type = "imu";
  const StreamId imu_id = w.add_stream(imu);
  BodyKinematicsWriter::Options o;
  o.rate_hz = 50.0;
  BodyKinematicsWriter bw(w, {"Pelvis", "L5"}, o);
  EXPECT_EQ(bw.segment_count(), 2);
  std::vector<SegmentKinematics> s(2);
  for (int k = 0; k < 10; ++k) {
    s[0].p_G = Vector3d(k, 0, 0);
    s[1].p_G = Vector3d(0, k, 0);
    w.write(imu_id, ImuSample{Timestamp::from_ns(k * 20'000'000LL), {}, {}, {}, false});
    bw.write(Timestamp::from_ns(k * 20'000'000LL), s);
  }
  EXPECT_THROW(bw.write(Timestamp::from_ns(1), std::vector<SegmentKinematics>(3)), std::invalid_argument);
  EXPECT_THROW(bw.write_com(Timestamp::from_ns(1), {}), std::logic_error);
  EXPECT_THROW(bw.write_contacts(Timestamp::from_ns(1), {}), std::logic_error);
  EXPECT_THROW(BodyKinematicsWriter(w, {"A", "A"}, {}), std::invalid_argument);
  w.close();
  const BodyKinematics r = read_body_kinematics(path("mixed.ktr"));
  EXPECT_EQ(r.segment_names, (std::vector<std::string>{"Pelvis", "L5"}));
  ASSERT_EQ(r.sample_count(), 10);
  EXPECT_EQ(r.p_G[r.index(9, 1)], Vector3d(0, 9, 0));
  EXPECT_EQ(r.rate_hz, 50.0);
  EXPECT_FALSE(r.has_com());
  EXPECT_FALSE(r.has_contacts());
}

TEST(BodyDimensionsJson, RoundTripAndErrors) {
  model::BodyDimensions b;
  b.height = 1.7;
  b.arm_span = 1.72;
  b.foot_length = 0.26;
  b.mass = 65;
  b.sex = "female";
  b.landmarks_measured["asis_width"] = 0.25;
  const nlohmann::json j = body_dimensions_to_json(b);
  EXPECT_EQ(j["height"], 1.7);
  EXPECT_EQ(j["foot_length"], 0.26);
  const model::BodyDimensions r = body_dimensions_from_json(j, "f.ktr");
  EXPECT_EQ(r.height, 1.7);
  EXPECT_EQ(r.arm_span, 1.72);
  EXPECT_EQ(r.foot_length, 0.26);
  EXPECT_EQ(r.mass, 65);
  EXPECT_EQ(r.sex, "female");
  EXPECT_EQ(r.landmarks_measured.at("asis_width"), 0.25);
  // The import's minimal object: only the height.
  EXPECT_EQ(body_dimensions_from_json({{"height", 1.6}}, "x").mass, model::BodyDimensions{}.mass);
  const auto message = [](const nlohmann::json& bad) {
    try {
      body_dimensions_from_json(bad, "f.ktr");
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(message({{"mass", 70}}), "f.ktr: body.height: missing required key");
  EXPECT_EQ(message({{"height", "tall"}}), "f.ktr: body.height: not a number");
  EXPECT_EQ(message({{"height", 1.7}, {"hieght", 1.7}}), "f.ktr: body.hieght: unknown key; did you mean 'height'?");
  EXPECT_NE(message({{"height", 17.0}}).find("f.ktr: body.height"), std::string::npos);
  EXPECT_EQ(message(nlohmann::json::array()), "f.ktr: body: not an object");
}

// A segment stream with an extra sample and one missing sample: the segments are aligned by time, the odd times
// dropped and reported.
TEST_F(BodyKinematicsFile, SegmentsAreAlignedByTime) {
  RecordingHeader h;
  describe_body_kinematics(h, "human23", model::BodyDimensions{});
  std::vector<SegmentKinematics> s(2);
  RecordingWriter w2(path("ragged2.ktr"), h);
  BodyKinematicsWriter bw2(w2, {"Pelvis", "L5"}, {});
  const std::vector<double> zeros(19, 0.0);
  for (int k = 0; k < 20; ++k) {
    s[0].p_G = Vector3d(k, 0, 0);
    s[1].p_G = Vector3d(k, 1, 0);
    if (k == 5) {  // Pelvis only at t = 5 us
      w2.write(StreamId{0}, Timestamp::from_ns(k * 1000), zeros);
      continue;
    }
    bw2.write(Timestamp::from_ns(k * 1000), s);
  }
  w2.close();
  BodyKinematicsReadReport rep;
  const BodyKinematics b = read_body_kinematics(path("ragged2.ktr"), &rep);
  EXPECT_EQ(b.sample_count(), 19);
  EXPECT_EQ(rep.samples_dropped, 1u);
  ASSERT_FALSE(rep.warnings.empty());
  EXPECT_NE(rep.warnings.back().find("1 sample times are missing"), std::string::npos) << rep.warnings.back();
  for (int k = 0; k < b.sample_count(); ++k) {  // rows still pair the same times
    EXPECT_EQ(b.p_G[b.index(k, 0)].x(), b.p_G[b.index(k, 1)].x());
    EXPECT_NE(b.t[static_cast<std::size_t>(k)].ns, 5000);
  }
}

// A truncated file (a killed writer): the intact chunks are read and the damage reported.
TEST_F(BodyKinematicsFile, ADamagedFileIsReadAsFarAsItIsIntact) {
  const BodyKinematics b = small_body(3000);  // several chunks per stream (256 samples each)
  write_body_kinematics(path("full.ktr"), b, RecordingKind::kTruth, "2024-05-01T12:00:00Z");
  const auto size = std::filesystem::file_size(path("full.ktr"));
  std::filesystem::copy_file(path("full.ktr"), path("cut.ktr"));
  std::filesystem::resize_file(path("cut.ktr"), size * 2 / 3);
  BodyKinematicsReadReport rep;
  const BodyKinematics r = read_body_kinematics(path("cut.ktr"), &rep);
  EXPECT_GT(r.sample_count(), 256);
  EXPECT_LT(r.sample_count(), 3000);
  EXPECT_FALSE(rep.warnings.empty());
  // What was read is the original data at those times.
  for (int k = 0; k < r.sample_count(); k += 97) {
    const auto ks = static_cast<std::size_t>(k);
    const int orig = static_cast<int>(r.t[ks].ns / 10'000'000LL);
    EXPECT_EQ(r.p_G[r.index(k, 2)], b.p_G[b.index(orig, 2)]);
  }
}

TEST_F(BodyKinematicsFile, ClearErrors) {
  // Not a recording.
  const std::string yaml = write("x.yaml", "a: 1\n");
  EXPECT_THROW(read_body_kinematics(yaml), RecordingFormatError);
  EXPECT_THROW(read_body_kinematics(path("missing.ktr")), FileError);
  // A recording without segment streams: FormatError naming the file and the streams it has.
  {
    RecordingHeader h;
    StreamInfo imu;
    imu.name = "imu_pelvis";
    imu.type = "imu";
    h.streams.push_back(imu);
    RecordingWriter w(path("imu.ktr"), h);
    w.write(StreamId{0}, ImuSample{Timestamp::from_ns(0), {}, {}, {}, false});
    w.close();
  }
  try {
    read_body_kinematics(path("imu.ktr"));
    FAIL() << "no error";
  } catch (const FormatError& e) {
    EXPECT_NE(std::string(e.what()).find("imu.ktr"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("no segment_kinematics stream"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("imu_pelvis (imu)"), std::string::npos) << e.what();
  }
  // A segment stream with the wrong channel count.
  {
    RecordingHeader h;
    StreamInfo s;
    s.name = "segment_Pelvis";
    s.type = "segment_kinematics";
    s.site = "Pelvis";
    s.channels = 7;
    h.streams.push_back(s);
    RecordingWriter w(path("seven.ktr"), h);
    w.close();
  }
  try {
    read_body_kinematics(path("seven.ktr"));
    FAIL() << "no error";
  } catch (const FormatError& e) {
    EXPECT_NE(std::string(e.what()).find("7 channels, expected 19"), std::string::npos) << e.what();
  }
  // A bad body object in the header.
  {
    RecordingHeader h;
    h.body = {{"height", -1.0}};
    RecordingWriter w(path("body.ktr"), h);
    BodyKinematicsWriter bw(w, {"Pelvis"}, {});
    bw.write(Timestamp::from_ns(0), std::vector<SegmentKinematics>(1));
    w.close();
  }
  EXPECT_THROW(read_body_kinematics(path("body.ktr")), FormatError);
}

}  // namespace
}  // namespace kt::io
