#include "engine/body/body_layout.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "engine/math/so3.h"
#include "tests/testing/human23.h"

namespace kt::body {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

using test::human23;

std::vector<std::string> site_names(const std::string& set) { return test::sensor_set_sites(human23(), set); }

model::SegmentIndex seg(const char* name) { return *human23().find_segment(name); }

TEST(BodyLayout, FullBodySpineNeckAndToes) {
  const BodyLayout l(human23(), nominal_alignments(human23(), site_names("full_body")));
  EXPECT_EQ(l.sensor_count(), 17);
  for (const char* s : {"L5", "L3", "T12"}) {
    const SegmentRule& r = l.rule(seg(s));
    EXPECT_EQ(r.rule, OrientationRule::kInterpolated) << s;
    EXPECT_EQ(r.from, seg("Pelvis"));
    EXPECT_EQ(r.to, seg("T8"));
  }
  // alpha grows up the spine, strictly between 0 and 1
  EXPECT_LT(0.0, l.rule(seg("L5")).alpha);
  EXPECT_LT(l.rule(seg("L5")).alpha, l.rule(seg("L3")).alpha);
  EXPECT_LT(l.rule(seg("L3")).alpha, l.rule(seg("T12")).alpha);
  EXPECT_LT(l.rule(seg("T12")).alpha, 1.0);
  EXPECT_EQ(l.rule(seg("Neck")).rule, OrientationRule::kInterpolated);
  EXPECT_EQ(l.rule(seg("Neck")).to, seg("Head"));
  EXPECT_EQ(l.rule(seg("RightToe")).rule, OrientationRule::kRigid);
  EXPECT_EQ(l.rule(seg("RightToe")).from, seg("RightFoot"));
  // 17 sensors in one tree: 16 links; the pelvis-sternum link runs through L5, L3, T12 (4 steps, 4 joints) and
  // touches only the two sensors (the spine is interpolated between them).
  ASSERT_EQ(l.links().size(), 16u);
  bool spine = false;
  for (const SensorLink& k : l.links()) {
    if (k.segment_b != seg("T8")) continue;
    spine = true;
    EXPECT_EQ(k.segment_a, seg("Pelvis"));
    EXPECT_EQ(k.steps.size(), 4u);
    EXPECT_EQ(k.joints.size(), 4u);
    EXPECT_EQ(k.sensors.size(), 2u);
  }
  EXPECT_TRUE(spine);
  EXPECT_EQ(l.anchor_sensor(), l.sensor_on(seg("Pelvis")));
}

TEST(BodyLayout, LowerBodyKeepsTheUpperBodyRigidToThePelvis) {
  const BodyLayout l(human23(), nominal_alignments(human23(), site_names("lower_body")));
  EXPECT_EQ(l.sensor_count(), 7);
  for (const char* s : {"L5", "T8", "Head", "RightHand", "LeftUpperArm"}) {
    EXPECT_EQ(l.rule(seg(s)).rule, OrientationRule::kRigid) << s;
    EXPECT_EQ(l.rule(seg(s)).from, seg("Pelvis")) << s;
  }
  EXPECT_EQ(l.links().size(), 6u);
}

// Two arm sensors and nothing else: both are top sensors, joined through their common ancestor (T8).
TEST(BodyLayout, DisconnectedTopSensorsAreLinkedThroughTheirCommonAncestor) {
  const BodyLayout l(human23(), nominal_alignments(human23(), {"RightUpperArm", "LeftUpperArm"}));
  ASSERT_EQ(l.links().size(), 1u);
  const SensorLink& k = l.links()[0];
  // up RightUpperArm -> RightShoulder -> T8, down T8 -> LeftShoulder -> LeftUpperArm
  EXPECT_EQ(k.steps.size(), 4u);
  EXPECT_EQ(k.steps[0].sign, -1.0);
  EXPECT_EQ(k.steps[3].sign, 1.0);
  EXPECT_EQ(l.rule(seg("Pelvis")).rule, OrientationRule::kRigid);
}

// In the N-pose every segment has the reference orientation; a sensor measuring q_GB_ref q_BS gives it back, and
// the interpolated spine follows a bend of the sternum by the fraction alpha.
TEST(BodyLayout, SegmentOrientationsFollowTheRules) {
  BodyLayout l(human23(), nominal_alignments(human23(), site_names("full_body")));
  const Quaterniond ref = model::q_GB_reference(0.3);
  std::vector<Quaterniond> q_GS;
  for (const SensorAlignment& s : l.sensors()) q_GS.push_back(ref * s.q_BS);
  std::vector<Quaterniond> q_GB;
  l.segment_orientations(q_GS, q_GB);
  for (std::size_t k = 0; k < q_GB.size(); ++k) EXPECT_LT(math::angle(q_GB[k].conjugate() * ref), 1e-12) << k;
  // Bend the sternum forward by 30 deg about its Z axis.
  const int t8 = l.sensor_on(seg("T8"));
  const Quaterniond bend(Eigen::AngleAxisd(0.5, Vector3d::UnitZ()));
  q_GS[static_cast<std::size_t>(t8)] = ref * bend * l.sensor(t8).q_BS;
  l.segment_orientations(q_GS, q_GB);
  for (const char* s : {"L5", "L3", "T12"}) {
    const double a = l.rule(seg(s)).alpha;
    EXPECT_NEAR(math::angle(ref.conjugate() * q_GB[seg(s).slot()]), a * 0.5, 1e-12) << s;
  }
  EXPECT_THROW(l.segment_orientations(std::span(q_GS).first(3), q_GB), std::invalid_argument);
}

TEST(BodyLayout, Errors) {
  EXPECT_THROW(BodyLayout(human23(), {}), std::invalid_argument);
  std::vector<SensorAlignment> two = nominal_alignments(human23(), {"Pelvis", "Pelvis"});
  EXPECT_THROW(BodyLayout(human23(), two), std::invalid_argument);
  EXPECT_THROW(nominal_alignments(human23(), {"Pelvs"}), std::invalid_argument);
}

}  // namespace
}  // namespace kt::body
