// Every body measurement model against finite differences (tests/testing/jacobian_checker.h), on a full-body
// layout in a random pose, so that interpolated spine segments, chains of several steps and rigid toes are all
// exercised. Tolerance 1e-7: the checker separates right and wrong Jacobians by orders of magnitude at 1e-8 for
// O(1) inputs (its header); the chains sum up to five lever arms of ~0.5 m, so the numeric side's rounding grows
// a few times.
#include "engine/body/body_measurements.h"

#include <gtest/gtest.h>

#include <random>
#include <string>
#include <vector>

#include "engine/math/so3.h"
#include "tests/testing/human23.h"
#include "tests/testing/jacobian_checker.h"

namespace kt::body {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

using test::human23;

std::vector<std::string> full_body() { return test::sensor_set_sites(human23(), "full_body"); }

struct Fixture {
  BodyLayout layout{human23(), nominal_alignments(human23(), full_body())};
  eskf::State state;
  std::vector<SensorBlocks> blocks;
  explicit Fixture(unsigned seed) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> g(0.0, 1.0);
    const auto rv = [&](double s) { return Vector3d(s * g(rng), s * g(rng), s * g(rng)); };
    for (int i = 0; i < layout.sensor_count(); ++i) {
      // Random but not absurd mountings and orientations (a few tens of degrees apart).
      layout.set_alignment(i, layout.sensor(i).q_BS * math::exp_quat(rv(0.2)), layout.sensor(i).r_B + rv(0.02));
      SensorBlocks b;
      const std::string n = std::to_string(i);
      b.q = state.add_so3("q" + n, model::q_GB_reference(0.4) * math::exp_quat(rv(0.5)) * layout.sensor(i).q_BS, 0.1);
      b.p = state.add_vector<3>("p" + n, rv(1.0), 0.1);
      b.v = state.add_vector<3>("v" + n, rv(1.0), 0.1);
      b.bg = state.add_vector<3>("bg" + n, rv(0.01), 0.01);
      blocks.push_back(b);
    }
  }
};

TEST(BodyMeasurements, LinkJacobiansForEveryLink) {
  const Fixture f(1);
  ASSERT_EQ(f.layout.links().size(), 16u);
  for (const SensorLink& link : f.layout.links()) {
    EXPECT_TRUE(test::expect_measurement_jacobian(
        f.state, [&](const eskf::State& s) { return link_measurement(f.layout, link, s, f.blocks, 0.01); }, 1e-7))
        << human23().segment(link.segment_a).name << " - " << human23().segment(link.segment_b).name;
  }
}

// The inclination update, 2 rows on the plane normal to the measured specific force: exact Jacobian, and at zero
// tilt error a zero residual; a tilt about an axis in that plane shows in the residual by its angle times |f|.
TEST(BodyMeasurements, GravityTwoRowsNormalToTheMeasuredDirection) {
  const Fixture f(3);
  const Vector3d f_e_G(0.3, -0.2, 9.81);
  for (std::size_t i = 0; i < f.blocks.size(); ++i) {
    const Vector3d truth_S = f.state.quat(f.blocks[i].q).conjugate() * f_e_G;
    const Vector3d f_lp_S = math::exp_quat(Vector3d(0.02, -0.01, 0.03)) * truth_S * 1.05;
    EXPECT_TRUE(test::expect_measurement_jacobian(
        f.state, [&](const eskf::State& s) { return gravity_measurement(s, f.blocks[i].q, f_lp_S, f_e_G, 0.5); },
        1e-7))
        << "sensor " << i;
    EXPECT_LT(gravity_measurement(f.state, f.blocks[i].q, truth_S * 0.9, f_e_G, 0.5).residual.norm(), 1e-12);
    const Vector3d axis = truth_S.unitOrthogonal();
    const Vector3d tilted = math::exp_quat(Vector3d(0.01 * axis)) * truth_S;
    EXPECT_NEAR(gravity_measurement(f.state, f.blocks[i].q, tilted, f_e_G, 0.5).residual.norm(),
                0.01 * f_e_G.norm(), 1e-4);
  }
}

// Velocity links: exact Jacobians on every link whose path has no interpolated segment (the documented
// approximation drops the interpolated segments' second-order lever terms).
TEST(BodyMeasurements, LinkVelocityJacobiansWithoutInterpolatedSegments) {
  const Fixture f(7);
  std::vector<Vector3d> gyro;
  for (int i = 0; i < f.layout.sensor_count(); ++i) gyro.push_back(Vector3d(0.5 * i - 3.0, 1.0, -0.7 * (i % 3)));
  int checked = 0;
  for (const SensorLink& link : f.layout.links()) {
    bool interpolated = false;
    for (const LinkStep& st : link.steps) interpolated |= f.layout.rule(st.segment).rule == OrientationRule::kInterpolated;
    if (interpolated) continue;
    EXPECT_TRUE(test::expect_measurement_jacobian(
        f.state,
        [&](const eskf::State& s) { return link_velocity_measurement(f.layout, link, s, f.blocks, gyro, 0.05); }, 1e-7))
        << human23().segment(link.segment_a).name << " - " << human23().segment(link.segment_b).name;
    ++checked;
  }
  EXPECT_GE(checked, 12);  // the limbs; the spine and neck links are interpolated
}

// In a consistent pose (every sensor where the model puts it) every link's residual is zero.
TEST(BodyMeasurements, LinksAreSatisfiedByAConsistentPose) {
  Fixture f(2);
  std::vector<Quaterniond> q_GB(static_cast<std::size_t>(human23().segment_count()));
  model::ReferencePose rp = model::reference_pose(human23(), 0.7);
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0.0, 0.3);
  for (std::size_t i = 1; i < rp.q_parent_child.size(); ++i) {
    rp.q_parent_child[i] = math::exp_quat(Vector3d(g(rng), g(rng), g(rng)));
  }
  model::PoseData pose(human23());
  model::forward_kinematics(human23(), rp.p_G_root, rp.q_parent_child, pose);
  // Interpolated segments must follow their rule for the pose to be consistent: recompute them from the sensors.
  std::vector<Quaterniond> q_GS;
  for (int i = 0; i < f.layout.sensor_count(); ++i) {
    q_GS.push_back(pose.q_GB[f.layout.sensor(i).segment.slot()] * f.layout.sensor(i).q_BS);
  }
  f.layout.segment_orientations(q_GS, q_GB);
  std::vector<Quaterniond> q_pc(q_GB.size());
  for (std::size_t i = 0; i < q_GB.size(); ++i) {
    const model::SegmentIndex parent = human23().segments()[i].parent;
    q_pc[i] = parent.valid() ? q_GB[parent.slot()].conjugate() * q_GB[i] : q_GB[i];
  }
  model::forward_kinematics(human23(), rp.p_G_root, q_pc, pose);
  for (int i = 0; i < f.layout.sensor_count(); ++i) {
    const SensorAlignment& s = f.layout.sensor(i);
    f.state.set_quat(f.blocks[static_cast<std::size_t>(i)].q, q_GS[static_cast<std::size_t>(i)]);
    f.state.vec(f.blocks[static_cast<std::size_t>(i)].p) = pose.p_G[s.segment.slot()] + pose.q_GB[s.segment.slot()] * s.r_B;
  }
  for (const SensorLink& link : f.layout.links()) {
    EXPECT_LT(link_measurement(f.layout, link, f.state, f.blocks, 0.01).residual.norm(), 1e-12);
  }
}

TEST(BodyMeasurements, ContactJacobians) {
  const Fixture f(4);
  int checked = 0;
  for (const model::LandmarkIndex l : human23().contact_candidates()) {
    int sensor = -1;
    Vector3d l_S;
    if (!landmark_lever_arm(f.layout, l, sensor, l_S)) continue;
    const SensorBlocks& b = f.blocks[static_cast<std::size_t>(sensor)];
    const Vector3d gyro(0.3, -1.2, 2.0);
    EXPECT_TRUE(test::expect_measurement_jacobian(
        f.state, [&](const eskf::State& s) { return contact_velocity_measurement(s, b, gyro, l_S, 0.02); }, 1e-7));
    EXPECT_TRUE(test::expect_measurement_jacobian(
        f.state,
        [&](const eskf::State& s) { return contact_position_measurement(s, b, l_S, Vector3d(1, 2, 0), 0.02, 0.01); },
        1e-7));
    EXPECT_TRUE(test::expect_measurement_jacobian(
        f.state, [&](const eskf::State& s) { return contact_height_measurement(s, b, l_S, 0.0, 0.01); }, 1e-7));
    EXPECT_TRUE(test::expect_measurement_jacobian(
        f.state,
        [&](const eskf::State& s) { return contact_vertical_velocity_measurement(s, b, gyro, l_S, 0.02); }, 1e-7));
    // The sliding constraint is the vertical row of the full velocity constraint.
    EXPECT_DOUBLE_EQ(contact_vertical_velocity_measurement(f.state, b, gyro, l_S, 0.02).residual(0),
                     contact_velocity_measurement(f.state, b, gyro, l_S, 0.02).residual(2));
    ++checked;
  }
  EXPECT_GE(checked, 8);  // heels, toe tips (rigid toes), knees, finger tips, palms
}

// A toe tip's contact from the foot sensor: the toe is rigid to the foot, so the contact is the ball of the foot
// (the toe's joint centre, in the foot's axes), not the tip a rigid toe would swing.
TEST(BodyMeasurements, ToeTipLeverArmThroughTheRigidToe) {
  const Fixture f(5);
  const model::LandmarkIndex tip = *human23().find_landmark("RightToeTip");
  int sensor = -1;
  Vector3d l_S;
  ASSERT_TRUE(landmark_lever_arm(f.layout, tip, sensor, l_S));
  EXPECT_EQ(f.layout.sensor(sensor).site, "RightFoot");
  const SensorAlignment& s = f.layout.sensor(sensor);
  const Vector3d expected_B = human23().segment(*human23().find_segment("RightToe")).joint_offset_parent - s.r_B;
  EXPECT_LT((s.q_BS * l_S - expected_B).norm(), 1e-12);
}

// Heading: exact where the field is horizontal (the projection drops only the dip's coupling to tilt).
TEST(BodyMeasurements, HeadingJacobianWithAHorizontalField) {
  Fixture f(6);
  const SensorBlocks& b = f.blocks[0];
  const Vector3d m_S = f.state.quat(b.q).conjugate() * Vector3d(0.8, -0.3, 0.0);
  EXPECT_TRUE(test::expect_measurement_jacobian(
      f.state, [&](const eskf::State& s) { return heading_measurement(s, b, m_S, 0.1, 0.05); }, 1e-7));
}

}  // namespace
}  // namespace kt::body
