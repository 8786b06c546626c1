#include "sim/aiding/contact_truth.h"

#include <gtest/gtest.h>

#include <string>

#include "tests/sim/aiding/aiding_test_support.h"

namespace kt::sim::aiding {
namespace {

using test::human23;
using test::RigidPoseSource;

RigidPoseSource::Motion lifted(double dz, Eigen::Vector3d v = Eigen::Vector3d::Zero()) {
  return {[=](double t) { return Eigen::Vector3d(v * t + Eigen::Vector3d(0, 0, dz)); },
          [=](double) { return v; }, [](double) { return Eigen::Vector3d::Zero().eval(); }};
}

std::vector<LandmarkContact> contacts_at(const KinematicSource& source, double t, const ContactParams& params = {}) {
  std::vector<SegmentState> states;
  source.evaluate(t, states);
  std::vector<LandmarkContact> out;
  ContactTruth(source.model(), params).evaluate(states, out);
  return out;
}
ContactParams floor_only() {
  ContactParams p;
  p.raised_ground = false;
  return p;
}

bool is_floor_landmark(const std::string& name) {
  return name.find("Heel") != std::string::npos || name.find("ToeTip") != std::string::npos;
}

TEST(ContactTruth, StandingPoseHasHeelsAndToesInContactOnly) {
  const ContactTruth truth(human23());
  const std::vector<std::string> names = truth.landmark_names();
  ASSERT_EQ(names.size(), 10u);  // heels, toe tips, knees, palms, finger tips
  const std::vector<LandmarkContact> c = contacts_at(RigidPoseSource(1.0), 0.5);
  for (std::size_t i = 0; i < names.size(); ++i) {
    EXPECT_EQ(c[i].in_contact, is_floor_landmark(names[i])) << names[i] << " at " << c[i].height_m << " m";
    if (is_floor_landmark(names[i])) {
      EXPECT_NEAR(c[i].height_m, 0.0, 1e-9);  // the reference pose stands on z = 0
      EXPECT_DOUBLE_EQ(c[i].weight, 1.0);
    }
  }
}

TEST(ContactTruth, ThresholdsAreStrictAndBothApply) {
  const ContactTruth truth(human23());
  const std::vector<std::string> names = truth.landmark_names();
  const auto heel = static_cast<std::size_t>(std::find(names.begin(), names.end(), "RightHeel") - names.begin());
  // Height: 29 mm is contact, 31 mm is not (threshold 30 mm).
  EXPECT_TRUE(contacts_at(RigidPoseSource(1.0, 0.0, lifted(0.029)), 0.0)[heel].in_contact);
  EXPECT_FALSE(contacts_at(RigidPoseSource(1.0, 0.0, lifted(0.031)), 0.0)[heel].in_contact);
  // Speed: sliding at 0.2 m/s on the floor is contact, at 0.3 m/s it is not (threshold 0.25 m/s).
  EXPECT_TRUE(contacts_at(RigidPoseSource(1.0, 0.0, lifted(0.0, {0.2, 0, 0})), 0.0)[heel].in_contact);
  const LandmarkContact fast = contacts_at(RigidPoseSource(1.0, 0.0, lifted(0.0, {0.3, 0, 0})), 0.0)[heel];
  EXPECT_FALSE(fast.in_contact);
  EXPECT_NEAR(fast.speed_mps, 0.3, 1e-12);
  // Smooth weight: 1/4 on both thresholds, 0 beyond twice a threshold.
  EXPECT_NEAR(contacts_at(RigidPoseSource(1.0, 0.0, lifted(0.03, {0.25, 0, 0})), 0.0)[heel].weight, 0.25, 1e-9);
  EXPECT_DOUBLE_EQ(contacts_at(RigidPoseSource(1.0, 0.0, lifted(0.061)), 0.0, floor_only())[heel].weight, 0.0);
  // A configured floor.
  ContactParams raised;
  raised.floor_z_m = 0.5;
  std::vector<SegmentState> states;
  RigidPoseSource(1.0, 0.0, lifted(0.5)).evaluate(0.0, states);
  std::vector<LandmarkContact> out;
  ContactTruth(human23(), raised).evaluate(states, out);
  EXPECT_TRUE(out[heel].in_contact);
  EXPECT_THROW(ContactTruth(human23(), ContactParams{0.0, -1.0, 0.25}), std::invalid_argument);
}

// Off the floor the lowest candidate is the ground: a subject standing still on a 0.3 m platform has its heels and
// toes in contact there (height 0 above it, full weight), as on the floor; in free fall at the same place and speed
// (the apex of a jump: at rest for an instant, accelerating at g) it has none; moving at 0.3 m/s it has none (the
// speed test still applies). raised_ground false: the floor plane only, nothing in contact up there.
TEST(ContactTruth, RaisedGroundIsTheLowestCandidateWhenNotInFreeFall) {
  const ContactTruth truth(human23());
  const std::vector<std::string> names = truth.landmark_names();
  const RigidPoseSource still(1.0, 0.0, lifted(0.3));
  const RigidPoseSource apex(1.0, 0.0,
                             {[](double t) { return Eigen::Vector3d(0, 0, 0.3 - 0.5 * 9.81 * t * t); },
                              [](double t) { return Eigen::Vector3d(0, 0, -9.81 * t); },
                              [](double) { return Eigen::Vector3d(0, 0, -9.81); }});
  const RigidPoseSource sliding(1.0, 0.0, lifted(0.3, {0.3, 0, 0}));
  const std::vector<LandmarkContact> up = contacts_at(still, 0.0), off = contacts_at(still, 0.0, floor_only());
  const std::vector<LandmarkContact> fall = contacts_at(apex, 0.0), fast = contacts_at(sliding, 0.0);
  for (std::size_t i = 0; i < names.size(); ++i) {
    EXPECT_EQ(up[i].in_contact, is_floor_landmark(names[i])) << names[i];
    EXPECT_FALSE(off[i].in_contact) << names[i];
    EXPECT_FALSE(fall[i].in_contact) << names[i];
    EXPECT_FALSE(fast[i].in_contact) << names[i];
    EXPECT_DOUBLE_EQ(fall[i].weight, 0.0) << names[i];
    if (is_floor_landmark(names[i])) {
      EXPECT_NEAR(up[i].height_m, 0.0, 1e-9) << names[i];
      EXPECT_DOUBLE_EQ(up[i].weight, 1.0) << names[i];
      EXPECT_NEAR(off[i].height_m, 0.3, 1e-9) << names[i];
      EXPECT_NEAR(up[i].p_G.z(), 0.3, 1e-9) << names[i];
    }
  }
  // Within 4 cm of the floor (the threshold plus 1 cm) the floor stays the ground: 3.5 cm up is not a contact.
  EXPECT_FALSE(contacts_at(RigidPoseSource(1.0, 0.0, lifted(0.035)), 0.0)[0].in_contact);
}

TEST(ContactTruth, EvaluateReusesItsOutput) {
  const ContactTruth truth(human23());
  std::vector<SegmentState> states;
  RigidPoseSource(1.0).evaluate(0.0, states);
  std::vector<LandmarkContact> out;
  truth.evaluate(states, out);
  const LandmarkContact* data = out.data();
  truth.evaluate(states, out);
  EXPECT_EQ(out.data(), data);  // no reallocation
  std::vector<SegmentState> wrong(3);
  EXPECT_THROW(truth.evaluate(wrong, out), std::invalid_argument);
}

TEST(ContactTruth, FeetCollectTheirLandmarks) {
  const ContactTruth truth(human23());
  const FootContact right = truth.foot(*human23().find_segment("RightFoot"));
  ASSERT_EQ(right.members.size(), 2u);  // the heel on the foot, the toe tip on the toe
  const std::vector<std::string> names = truth.landmark_names();
  EXPECT_EQ(names[right.members[0]], "RightHeel");
  EXPECT_EQ(names[right.members[1]], "RightToeTip");
  EXPECT_THROW(truth.foot(*human23().find_segment("Head")), std::invalid_argument);
}

TEST(ContactTruth, WalkAlternatesTheFeet) {
  const MotionTruth& walk = test::cmu_walk();
  // The bundled clip's floor is not level: the stance foot's sole rises from ~0.02 m to ~0.07 m above z = 0 over
  // the 2.4 m walked (a ~1.2 deg slope or a drift of the capture), so a flat-floor truth needs a 0.10 m height
  // threshold here; the speed test (0.25 m/s) still separates stance (< 0.2 m/s) from swing (1-4 m/s).
  const ContactTruth truth(walk.model(), ContactParams{0.0, 0.10, 0.25});
  FootContact right = truth.foot(*walk.model().find_segment("RightFoot"));
  FootContact left = truth.foot(*walk.model().find_segment("LeftFoot"));
  std::vector<SegmentState> states;
  std::vector<LandmarkContact> c;
  int right_only = 0, left_only = 0, both = 0, none = 0, right_changes = 0, left_changes = 0, n = 0;
  bool last_r = false, last_l = false;
  for (double t = 0.0; t <= walk.t_end_s(); t += 0.01, ++n) {
    walk.evaluate(t, states);
    truth.evaluate(states, c);
    const bool r = ContactTruth::in_stance(right, c), l = ContactTruth::in_stance(left, c);
    right_only += r && !l;
    left_only += l && !r;
    both += r && l;
    none += !r && !l;
    if (n > 0) {
      right_changes += r != last_r;
      left_changes += l != last_l;
    }
    last_r = r;
    last_l = l;
  }
  // A ~2.9 s walk at ~1 stride/s: each foot lifts off and lands at least once, and single support on either foot
  // (each ~40 % of a gait cycle) is seen for a good part of the clip.
  EXPECT_GE(right_changes, 2);
  EXPECT_GE(left_changes, 2);
  EXPECT_GT(right_only, n / 10);
  EXPECT_GT(left_only, n / 10);
  EXPECT_LT(none, n / 5);  // walking has no flight phase; only the truth's thresholds can miss a stance briefly
  RecordProperty("single_right", right_only);
  RecordProperty("single_left", left_only);
  RecordProperty("double", both);
  RecordProperty("none", none);
  std::printf("walk contact: right only %d, left only %d, both %d, none %d of %d\n", right_only, left_only, both, none,
              n);
}

}  // namespace
}  // namespace kt::sim::aiding
