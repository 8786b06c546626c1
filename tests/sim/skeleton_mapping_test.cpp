#include "sim/skeleton_mapping.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <stdexcept>
#include <string>

#include "config/config.h"
#include "io/bvh.h"
#include "models/skeleton_model.h"
#include "sim/motion_truth.h"

namespace kt::sim {
namespace {

const std::string kCmuClip = std::string(KINETRACK_SOURCE_DIR) + "/data/mocap/cmu_02_01_walk.bvh";

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

std::string replace_all(std::string s, const std::string& from, const std::string& to) {
  for (std::size_t at = s.find(from); at != std::string::npos; at = s.find(from, at + to.size())) {
    s.replace(at, from.size(), to);
  }
  return s;
}

// Writes `text` to a file of its own in the test's temporary folder and returns the path.
std::string write_temp(const std::string& name, const std::string& text) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / "kinetrack_sim_test";
  std::filesystem::create_directories(dir);
  const std::filesystem::path p = dir / name;
  std::ofstream(p) << text;
  return p.string();
}

// The line (1-based) of the first occurrence of `needle` in `text`.
int line_of(const std::string& text, const std::string& needle) {
  const std::size_t at = text.find(needle);
  EXPECT_NE(at, std::string::npos) << needle;
  return 1 + static_cast<int>(std::count(text.begin(), text.begin() + static_cast<std::ptrdiff_t>(at), '\n'));
}

model::SkeletonModel human23() { return model::SkeletonModel::load(model::default_model_path("human23"), {}); }

io::BvhClip cmu_clip() {
  return io::read_bvh(kCmuClip, load_skeleton_mapping(default_mapping_path("cmu_to_human23")).bvh_options());
}

TEST(SkeletonMapping, CmuMappingLoads) {
  const SkeletonMapping m = load_skeleton_mapping(default_mapping_path("cmu_to_human23"));
  EXPECT_EQ(m.name, "cmu_to_human23");
  EXPECT_EQ(m.model.name, "human23");
  EXPECT_DOUBLE_EQ(m.length_unit_m, 0.0564444);
  EXPECT_EQ(m.up_axis, UpAxis::kY);
  EXPECT_EQ(m.calibration_frame, 0);
  EXPECT_EQ(m.motion_start_frame, 1);
  EXPECT_EQ(m.height_from, HeightFrom::kHipHeight);
  EXPECT_EQ(m.floor_from, FloorFrom::kStancePlane);
  EXPECT_EQ(m.calibration_pose_name, "t_pose");
  ASSERT_EQ(m.calibration_pose.size(), 2u);
  EXPECT_EQ(m.segments.size(), 23u);
  const auto l3 = std::find_if(m.segments.begin(), m.segments.end(), [](const auto& s) { return s.segment == "L3"; });
  ASSERT_NE(l3, m.segments.end());
  EXPECT_EQ(l3->joint.name, "LowerBack");
  EXPECT_EQ(l3->joint_b.name, "Spine");
  EXPECT_DOUBLE_EQ(l3->fraction, 0.5);
  EXPECT_EQ(m.bvh_options().length_unit_m, 0.0564444);
  ASSERT_EQ(m.finger_tips.size(), 2u);
  EXPECT_EQ(m.finger_tips[0].alternatives.size(), 1u);  // LFingers_End for cmu_01_01's conversion
}

TEST(SkeletonMapping, MvnMappingIsOneToOne) {
  const SkeletonMapping m = load_skeleton_mapping(default_mapping_path("mvn_to_human23"));
  const model::SkeletonModel model = human23();
  ASSERT_EQ(m.segments.size(), 23u);
  for (const SegmentSource& s : m.segments) {
    EXPECT_EQ(s.segment, s.joint.name);
    EXPECT_TRUE(s.joint_b.name.empty());
    EXPECT_TRUE(model.find_segment(s.segment).has_value()) << s.segment;
  }
  EXPECT_EQ(m.floor_from, FloorFrom::kCalibrationFrame);
  EXPECT_EQ(m.height_from, HeightFrom::kHeadTop);
}

// R_GW for BVH (Y up): G.x = W.z, G.y = W.x, G.z = W.y. A proper rotation (det +1, orthonormal): the conversion
// is a change of axes, never a reflection, so a right-handed BVH world stays right-handed in NWU.
TEST(SkeletonMapping, BvhToNwuIsAProperRotation) {
  const Eigen::Matrix3d R = rotation_G_from_source(UpAxis::kY);
  EXPECT_NEAR(R.determinant(), 1.0, 1e-15);
  EXPECT_TRUE((R.transpose() * R).isApprox(Eigen::Matrix3d::Identity(), 1e-15));
  EXPECT_TRUE((R * Eigen::Vector3d::UnitY()).isApprox(Eigen::Vector3d::UnitZ()));  // up stays up
  EXPECT_TRUE((R * Eigen::Vector3d::UnitZ()).isApprox(Eigen::Vector3d::UnitX()));  // W.z (forward) is north
  EXPECT_TRUE((R * Eigen::Vector3d::UnitX()).isApprox(Eigen::Vector3d::UnitY()));  // W.x (left) is west
  EXPECT_TRUE(rotation_G_from_source(UpAxis::kZ).isIdentity());
}

TEST(SkeletonMapping, BindsToTheBundledCmuClip) {
  const SkeletonMapping m = load_skeleton_mapping(default_mapping_path("cmu_to_human23"));
  const io::BvhClip clip = cmu_clip();
  const BoundMapping b = bind_mapping(m, clip, human23());
  ASSERT_EQ(b.segments.size(), 23u);
  for (const BoundSegmentSource& s : b.segments) EXPECT_GE(s.joint, 0);
  EXPECT_EQ(clip.joints[static_cast<std::size_t>(b.root_joint)].name, "Hips");
  EXPECT_EQ(clip.joints[static_cast<std::size_t>(b.segments[2].joint)].name, "LowerBack");  // L3
  EXPECT_EQ(clip.joints[static_cast<std::size_t>(b.segments[2].joint_b)].name, "Spine");
  EXPECT_EQ(b.floor.size(), 2u);
  EXPECT_EQ(b.model_floor.size(), 4u);
  EXPECT_EQ(b.calibration_pose.size(), 2u);
}

// An error in a mapping file names the file, the line of the entry and what is wrong.
void expect_error(const std::string& mapping_text, const std::string& name, const std::string& clip_text,
                  int line, const std::vector<std::string>& fragments) {
  const std::string path = write_temp(name, mapping_text);
  try {
    const SkeletonMapping m = load_skeleton_mapping(path);
    std::istringstream in(clip_text);
    const io::BvhClip clip = io::read_bvh(in, "clip.bvh", m.bvh_options());
    bind_mapping(m, clip, human23());
    FAIL() << "no error for " << name;
  } catch (const config::ConfigError& e) {
    EXPECT_EQ(e.file(), path) << e.what();
    EXPECT_EQ(e.line(), line) << e.what();
    for (const std::string& f : fragments) EXPECT_NE(std::string(e.what()).find(f), std::string::npos) << e.what();
  }
}

TEST(SkeletonMappingErrors, UnknownJointInTheMappingNamesItsLine) {
  const std::string original = read_text(default_mapping_path("cmu_to_human23"));
  const std::string text = replace_all(original, "T12: Spine ", "T12: Spine2 ");
  expect_error(text, "typo_joint.yaml", read_text(kCmuClip), line_of(text, "T12: Spine2"),
               {"segments.T12", "'Spine2'", "not in the BVH 'clip.bvh'", "did you mean 'Spine'"});
}

TEST(SkeletonMappingErrors, UnknownSegmentInTheMappingNamesItsLine) {
  const std::string text = replace_all(read_text(default_mapping_path("cmu_to_human23")), "  LeftUpperArm: LeftArm",
                                       "  LeftUperArm: LeftArm");
  expect_error(text, "typo_segment.yaml", read_text(kCmuClip), line_of(text, "LeftUperArm: LeftArm"),
               {"segment 'LeftUperArm' is not in the model 'human23'", "did you mean 'LeftUpperArm'"});
}

TEST(SkeletonMappingErrors, ASegmentWithoutSourceIsNamed) {
  const std::string text =
      replace_all(read_text(default_mapping_path("cmu_to_human23")), "  RightToe: RightToeBase", "");
  // The error points at the segments map (its first entry).
  expect_error(text, "missing_segment.yaml", read_text(kCmuClip), line_of(text, "  Pelvis: Hips"),
               {"segments: no source for the model segment(s) RightToe"});
}

// A BVH that lacks a joint the mapping uses (here the CMU clip with its left toe joint renamed).
TEST(SkeletonMappingErrors, ABvhMissingAMappedJointIsNamed) {
  const std::string text = read_text(default_mapping_path("cmu_to_human23"));
  const std::string clip = replace_all(read_text(kCmuClip), "JOINT LeftToeBase", "JOINT LeftToes");
  expect_error(text, "cmu_copy.yaml", clip, line_of(text, "LeftToe: LeftToeBase"),
               {"segments.LeftToe", "joint 'LeftToeBase' is not in the BVH 'clip.bvh'"});
}

// The MVN mapping against a CMU clip: the first MVN name the clip lacks is reported.
TEST(SkeletonMappingErrors, TheWrongSkeletonIsReported) {
  const std::string text = read_text(default_mapping_path("mvn_to_human23"));
  expect_error(text, "mvn_copy.yaml", read_text(kCmuClip), line_of(text, "Pelvis: Pelvis"),
               {"segments.Pelvis", "joint 'Pelvis' is not in the BVH"});
}

TEST(SkeletonMappingErrors, FileContentErrorsNameTheirLine) {
  const std::string original = read_text(default_mapping_path("cmu_to_human23"));
  struct Case {
    std::string from, to, fragment;
  };
  const std::vector<Case> cases = {
      {"fraction: 0.5}       # no CMU", "fraction: 1.5}       # no CMU", "fraction 1.5 outside [0, 1]"},
      {"  up_axis: y", "  up_axis: x", "up_axis"},
      {"  calibration_frame: 0", "  calibration_frame: 0\n  calibration_frames: 0", "unknown key"},
      {"model_landmarks:", "model_landmark:", "unknown key"},
      {"angle_deg: -90}", "angle_deg: -90, axes: [1, 0, 0]}", "unknown key"},
      {"floor: [LeftToeBase_End, RightToeBase_End]", "floor: []", "expected 1 to 16 names"},
  };
  for (const Case& c : cases) {
    ASSERT_NE(original.find(c.from), std::string::npos) << c.from;
    const std::string text = replace_all(original, c.from, c.to);
    const std::string path = write_temp("bad.yaml", text);
    try {
      load_skeleton_mapping(path);
      ADD_FAILURE() << "no error for " << c.to;
    } catch (const config::ConfigError& e) {
      const std::string first_line = c.to.substr(0, c.to.find('\n'));
      const std::string marker = c.to.find('\n') == std::string::npos ? first_line : c.to.substr(c.to.find('\n') + 1);
      EXPECT_EQ(e.line(), line_of(text, marker)) << e.what();
      EXPECT_NE(std::string(e.what()).find(c.fragment), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("bad.yaml:"), std::string::npos) << e.what();
    }
  }
  EXPECT_THROW(load_skeleton_mapping("/nonexistent/mapping.yaml"), config::ConfigError);
}

// source.floor_from takes calibration_frame, lowest_in_motion and stance_plane; a misspelt value is an error at its
// line that lists the values and names the closest.
TEST(SkeletonMappingErrors, FloorFromValues) {
  const std::string original = read_text(default_mapping_path("cmu_to_human23"));
  ASSERT_NE(original.find("floor_from: stance_plane"), std::string::npos);
  for (const auto& [value, expected] : {std::pair<std::string, FloorFrom>{"calibration_frame", FloorFrom::kCalibrationFrame},
                                        {"lowest_in_motion", FloorFrom::kLowestInMotion},
                                        {"stance_plane", FloorFrom::kStancePlane}}) {
    const std::string path = write_temp("floor_" + value + ".yaml",
                                        replace_all(original, "floor_from: stance_plane", "floor_from: " + value));
    EXPECT_EQ(load_skeleton_mapping(path).floor_from, expected) << value;
  }
  const std::string text = replace_all(original, "floor_from: stance_plane", "floor_from: stance_plain");
  const std::string path = write_temp("floor_typo.yaml", text);
  try {
    load_skeleton_mapping(path);
    FAIL() << "no error";
  } catch (const config::ConfigError& e) {
    EXPECT_EQ(e.file(), path);
    EXPECT_EQ(e.line(), line_of(text, "floor_from: stance_plain")) << e.what();
    EXPECT_EQ(e.key(), "source.floor_from") << e.what();
    EXPECT_NE(std::string(e.what()).find("'stance_plain' is not one of: calibration_frame, lowest_in_motion, "
                                         "stance_plane; did you mean 'stance_plane'?"),
              std::string::npos)
        << e.what();
  }
}

// A clip with fewer than 4 motion frames (the CMU walk cut to a T-pose and three frames) cannot carry a quintic
// truth: a clear error naming the clip.
TEST(SkeletonMappingErrors, AClipShorterThanFourFramesIsRejected) {
  const std::string text = read_text(kCmuClip);
  std::istringstream in(text);
  const io::BvhClip full =
      io::read_bvh(in, "short.bvh", load_skeleton_mapping(default_mapping_path("cmu_to_human23")).bvh_options());
  io::BvhClip clip = full;
  clip.frames.conservativeResize(4, Eigen::NoChange);
  const SkeletonMapping m = load_skeleton_mapping(default_mapping_path("cmu_to_human23"));
  try {
    MotionTruth::from_clip(clip, m);
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("short.bvh: 3 frames from the motion start frame 1"), std::string::npos)
        << e.what();
  }
  clip = full;  // (growing a resized matrix would leave its new row uninitialised)
  clip.frames.conservativeResize(5, Eigen::NoChange);  // 4 motion frames: the minimum
  EXPECT_NO_THROW(MotionTruth::from_clip(clip, m));
}

}  // namespace
}  // namespace kt::sim
