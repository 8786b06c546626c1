#include "sim/aiding/aiding_config.h"

#include <gtest/gtest.h>

#include <functional>
#include <string>

#include "config/config.h"
#include "sim/aiding/aiding_synthesis.h"
#include "tests/sim/aiding/aiding_test_support.h"

namespace kt::sim::aiding {
namespace {

using test::human23;
using test::RigidPoseSource;

AidingConfig from_text(const std::string& text) {
  return load_aiding_config(config::load_string(text, "scene.yaml"), "scene.yaml");
}

// The ConfigError `f` throws (a test failure when it throws none).
config::ConfigError error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const config::ConfigError& e) {
    return e;
  }
  ADD_FAILURE() << "no ConfigError";
  return config::ConfigError("", 0, 0, "", "");
}

TEST(AidingConfig, EveryPresetLoadsAndValidates) {
  const std::vector<std::string> names = aiding_preset_names();
  for (const char* expected : {"all", "gnss_ski", "insoles", "lab_markers", "lpm_ice_rink", "uwb_hall"}) {
    EXPECT_NE(std::find(names.begin(), names.end(), expected), names.end()) << expected;
  }
  for (const std::string& n : names) {
    const AidingConfig c = load_aiding_preset(n);
    EXPECT_EQ(validate(c), "") << n;
  }
  const AidingConfig all = load_aiding_preset("all");
  EXPECT_TRUE(all.gnss.enabled && all.uwb.enabled && all.lpm.enabled && all.baro.enabled && all.insoles.enabled &&
              all.markers.enabled);
  const AidingConfig ski = load_aiding_preset("gnss_ski");
  EXPECT_TRUE(ski.gnss.enabled);
  EXPECT_FALSE(ski.uwb.enabled);
  EXPECT_DOUBLE_EQ(ski.gnss.rate_hz, 10.0);
  EXPECT_FALSE(ski.gnss.outages.empty());
  EXPECT_GT(ski.gnss.multipath_rate_per_min, 0.0);
  const AidingConfig hall = load_aiding_preset("uwb_hall");
  EXPECT_EQ(uwb_readers(hall.uwb).size(), 9u);
}

TEST(AidingConfig, PresentSectionIsEnabledUnlessSwitchedOff) {
  const AidingConfig c = from_text("gnss: {rate_hz: 5}\nbaro: {enabled: false}\n");
  EXPECT_TRUE(c.gnss.enabled);
  EXPECT_DOUBLE_EQ(c.gnss.rate_hz, 5.0);
  EXPECT_FALSE(c.baro.enabled);
  EXPECT_FALSE(c.uwb.enabled);  // absent
  EXPECT_FALSE(c.markers.enabled);
  EXPECT_DOUBLE_EQ(c.gnss.sigma_h_m, GnssConfig{}.sigma_h_m);  // absent key: the default
}

TEST(AidingConfig, ListsAreRead) {
  const AidingConfig c = from_text(
      "gnss:\n  outages: [[10, 12.5], {start_s: 20, end_s: 30}]\n"
      "uwb:\n  mode: tdoa\n  reference_reader: B\n  readers:\n    - {name: A, position: [0, 0, 3]}\n"
      "    - {name: B, position: [10, 0, 3]}\n  tags:\n    - {name: back, landmark: T8}\n"
      "    - {name: head, segment: Head, lever_arm: [0, 0.25, 0]}\n"
      "markers:\n  landmarks: [RightHeel, LeftHeel]\n");
  ASSERT_EQ(c.gnss.outages.size(), 2u);
  EXPECT_DOUBLE_EQ(c.gnss.outages[0].end_s, 12.5);
  EXPECT_DOUBLE_EQ(c.gnss.outages[1].start_s, 20.0);
  ASSERT_EQ(c.uwb.readers.size(), 2u);
  EXPECT_EQ(c.uwb.readers[1].name, "B");
  EXPECT_DOUBLE_EQ(c.uwb.readers[1].p_G.x(), 10.0);
  ASSERT_EQ(c.uwb.tags.size(), 2u);
  EXPECT_EQ(c.uwb.tags[1].segment, "Head");
  EXPECT_EQ(c.markers.landmarks, (std::vector<std::string>{"RightHeel", "LeftHeel"}));
  EXPECT_EQ(c.where("markers.landmarks[1]").line, 13);
}

TEST(AidingConfig, UnknownSectionAndKeySuggestTheRightName) {
  const config::ConfigError section = error_of([] { from_text("gnss: {}\nuwbb: {}\n"); });
  EXPECT_EQ(section.file(), "scene.yaml");
  EXPECT_EQ(section.line(), 2);
  EXPECT_EQ(section.key(), "uwbb");
  EXPECT_NE(section.message().find("did you mean 'uwb'"), std::string::npos) << section.what();

  const config::ConfigError key = error_of([] { from_text("gnss:\n  rate_hz: 5\n  sigma_hh_m: 1\n"); });
  EXPECT_EQ(key.line(), 3);
  EXPECT_EQ(key.key(), "gnss.sigma_hh_m");
  EXPECT_NE(key.message().find("did you mean 'sigma_h_m'"), std::string::npos) << key.what();

  // A misspelt list key is suggested too.
  const config::ConfigError list = error_of([] { from_text("uwb:\n  reader: []\n"); });
  EXPECT_NE(list.message().find("did you mean 'readers'"), std::string::npos) << list.what();
}

TEST(AidingConfig, BadValuesNameFileLineAndKey) {
  const config::ConfigError sigma = error_of([] { from_text("lpm: {}\nuwb:\n  sigma_m: -0.1\n"); });
  EXPECT_EQ(sigma.line(), 3);
  EXPECT_EQ(sigma.key(), "uwb.sigma_m");

  const config::ConfigError mode = error_of([] { from_text("uwb:\n  mode: toa\n"); });
  EXPECT_EQ(mode.line(), 2);
  EXPECT_EQ(mode.key(), "uwb.mode");

  const config::ConfigError reader =
      error_of([] { from_text("uwb:\n  readers:\n    - {name: A, position: [0, 0, 3]}\n    - {name: B}\n"); });
  EXPECT_EQ(reader.line(), 4);
  EXPECT_EQ(reader.key(), "uwb.readers[1].position");

  const config::ConfigError short_pos =
      error_of([] { from_text("uwb:\n  readers:\n    - {name: A, position: [0, 0]}\n"); });
  EXPECT_EQ(short_pos.line(), 3);
  EXPECT_EQ(short_pos.key(), "uwb.readers[0].position");

  const config::ConfigError window = error_of([] { from_text("gnss:\n  outages:\n    - [30, 20]\n"); });
  EXPECT_EQ(window.line(), 3);
  EXPECT_EQ(window.key(), "gnss.outages[0]");

  const config::ConfigError not_a_list = error_of([] { from_text("markers:\n  landmarks: RightHeel\n"); });
  EXPECT_EQ(not_a_list.line(), 2);

  const config::ConfigError ref =
      error_of([] { from_text("uwb:\n  mode: tdoa\n  reference_reader: C\n  readers: [{name: A, position: [0, 0, 3]}, "
                              "{name: B, position: [1, 0, 3]}]\n"); });
  EXPECT_NE(std::string(ref.what()).find("no reader 'C'"), std::string::npos) << ref.what();

  const config::ConfigError preset = error_of([] { load_aiding_preset("gnss_sky"); });
  EXPECT_NE(preset.message().find("did you mean 'gnss_ski'"), std::string::npos) << preset.what();
}

TEST(AidingConfig, UnknownModelNamesAreReportedWhereTheyWereGiven) {
  const RigidPoseSource source(1.0);
  const AidingScene scene;
  const AidingConfig markers = from_text("markers:\n  landmarks:\n    - RightHeel\n    - LeftHeal\n");
  const config::ConfigError landmark = error_of([&] { generate_markers(source, markers, scene, 1); });
  EXPECT_EQ(landmark.file(), "scene.yaml");
  EXPECT_EQ(landmark.line(), 4);
  EXPECT_EQ(landmark.key(), "markers.landmarks[1]");
  EXPECT_NE(landmark.message().find("did you mean 'LeftHeel'"), std::string::npos) << landmark.what();

  const AidingConfig gnss = from_text("gnss:\n  landmark: \"\"\n  segment: Haed\n");
  const config::ConfigError segment = error_of([&] { generate_gnss(source, gnss, scene, 1); });
  EXPECT_EQ(segment.line(), 3);
  EXPECT_EQ(segment.key(), "gnss.segment");
  EXPECT_NE(segment.message().find("did you mean 'Head'"), std::string::npos) << segment.what();

  const AidingConfig tags = from_text("uwb:\n  tags:\n    - {name: a, landmark: T8}\n    - {name: b, landmark: C8}\n");
  const config::ConfigError tag = error_of([&] { generate_uwb(source, tags, scene, 1); });
  EXPECT_EQ(tag.line(), 4);
  EXPECT_EQ(tag.key(), "uwb.tags[1].landmark");

  const AidingConfig feet = from_text("insoles:\n  left_foot: LeftFot\n");
  const config::ConfigError foot = error_of([&] { generate_insoles(source, feet, scene, 1); });
  EXPECT_EQ(foot.line(), 2);
  EXPECT_EQ(foot.key(), "insoles.left_foot");
}

TEST(AidingConfig, DefaultMarkerSetIsWhatTheModelOffers) {
  const std::vector<std::string> set = default_marker_landmarks(human23());
  EXPECT_EQ(set.size(), 20u);
  EXPECT_NE(std::find(set.begin(), set.end(), "C7"), set.end());
  for (const std::string& n : set) EXPECT_TRUE(human23().find_landmark(n).has_value()) << n;
}

}  // namespace
}  // namespace kt::sim::aiding
