// Full-body metrics (eval/body_metrics.h) on synthetic known errors: a constant 5 deg rotation gives 5 deg, a 2 cm
// offset gives 2 cm, 1 m of drift over 100 m is 1 %, contacts with known TP/FP/FN, the phase window, time matching.
#include "eval/body_metrics.h"
#include "tests/testing/human23.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <string>
#include <vector>

namespace kt::eval {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

constexpr double kDeg = std::numbers::pi / 180.0;

using test::human23;

// 100 s of walking north at 1 m/s, sampled at 10 Hz (1001 samples): the model's FK with the knees flexing
// sinusoidally, two heel contacts alternating every second, and a motion phase from 20 s to 80 s.
io::BodyKinematics make_truth() {
  const model::SkeletonModel& m = human23();
  io::BodyKinematics b;
  b.model = m.name();
  b.body = m.body();
  b.rate_hz = 10.0;
  for (const model::Segment& s : m.segments()) b.segment_names.push_back(s.name);
  b.contact_names = {"RightHeel", "LeftHeel"};
  const int n = 1001;
  b.resize(n, false);
  model::PoseData pose(m);
  const model::SegmentIndex rk = *m.find_segment("RightLowerLeg"), lk = *m.find_segment("LeftLowerLeg");
  for (int k = 0; k < n; ++k) {
    const double t = 0.1 * k;
    b.t[static_cast<std::size_t>(k)] = Timestamp::from_ns(100'000'000LL * k);
    model::ReferencePose ref = model::reference_pose(m, 0.0, Vector3d(t, 0.0, 0.0));
    ref.q_parent_child[rk.slot()] = Quaterniond(Eigen::AngleAxisd(-0.5 * (1 - std::cos(t)), Vector3d::UnitZ()));
    ref.q_parent_child[lk.slot()] = Quaterniond(Eigen::AngleAxisd(-0.5 * (1 + std::cos(t)), Vector3d::UnitZ()));
    model::forward_kinematics(m, ref.p_G_root, ref.q_parent_child, pose);
    for (int i = 0; i < m.segment_count(); ++i) {
      b.q_GB[b.index(k, i)] = pose.q_GB[static_cast<std::size_t>(i)];
      b.p_G[b.index(k, i)] = pose.p_G[static_cast<std::size_t>(i)];
    }
    const bool right = (k / 10) % 2 == 0;
    b.contacts[static_cast<std::size_t>(k) * 2] = right ? 1 : 0;
    b.contacts[static_cast<std::size_t>(k) * 2 + 1] = right ? 0 : 1;
  }
  b.events = {{Timestamp::from_ns(20'000'000'000LL), io::EventKind::kPhaseStart, "motion", {}},
              {Timestamp::from_ns(80'000'000'000LL), io::EventKind::kPhaseEnd, "motion", {}}};
  return b;
}

const io::BodyKinematics& truth() {
  static const io::BodyKinematics t = make_truth();
  return t;
}

BodyMetricsOptions all() {
  BodyMetricsOptions o;
  o.phase = "all";
  return o;
}

const SegmentMetrics& segment(const BodyMetrics& m, const std::string& name) {
  for (const SegmentMetrics& s : m.segments)
    if (s.name == name) return s;
  throw std::runtime_error("no segment " + name);
}
const JointMetrics& joint(const BodyMetrics& m, const std::string& name) {
  for (const JointMetrics& j : m.joints)
    if (j.name == name) return j;
  throw std::runtime_error("no joint " + name);
}

// Tolerances: the metrics of identical data are exactly zero up to rounding (1e-9 deg, 1e-12 m).
TEST(BodyMetrics, TruthAgainstItselfIsZero) {
  const BodyMetrics m = evaluate_body(truth(), truth(), human23(), all());
  EXPECT_EQ(m.scored_samples, 1001u);
  EXPECT_EQ(m.segments.size(), 23u);
  EXPECT_EQ(m.joints.size(), 22u);
  EXPECT_NEAR(m.orientation_total_rmse_deg, 0.0, 1e-9);
  EXPECT_NEAR(m.position_rmse_m, 0.0, 1e-12);
  EXPECT_NEAR(m.relative_position_rmse_m, 0.0, 1e-12);
  EXPECT_NEAR(m.joint_angle_rmse_deg, 0.0, 1e-9);
  EXPECT_NEAR(m.com_rmse_m, 0.0, 1e-12);
  EXPECT_EQ(m.com_source, "model");
  EXPECT_NEAR(m.root_path_length_m, 100.0, 1e-9);
  EXPECT_NEAR(m.drift_end_percent, 0.0, 1e-12);
  ASSERT_EQ(m.contacts.size(), 2u);
  EXPECT_EQ(m.contacts_overall.fp + m.contacts_overall.fn, 0u);
  EXPECT_DOUBLE_EQ(m.contacts_overall.precision(), 1.0);
  EXPECT_DOUBLE_EQ(m.contacts_overall.recall(), 1.0);
  const nlohmann::json j = to_json(m);
  EXPECT_EQ(j["summary"]["drift"]["root_segment"], "Pelvis");
  EXPECT_EQ(j["segments"].size(), 23u);
  EXPECT_EQ(j["joints"][0]["dofs"].size(), 3u);
}

// A constant 5 deg rotation of the right lower leg about its own Z axis: 5 deg total for that segment only, the
// knee's flexion error is 5 deg (and the ankle's, whose parent it is), the other DOFs 0. About the global vertical
// instead: 5 deg heading, 0 inclination.
TEST(BodyMetrics, AConstantRotationGivesItsAngle) {
  io::BodyKinematics est = truth();
  const int shank = est.find_segment("RightLowerLeg");
  for (int k = 0; k < est.sample_count(); ++k) {
    Quaterniond& q = est.q_GB[est.index(k, shank)];
    q = q * Quaterniond(Eigen::AngleAxisd(5 * kDeg, Vector3d::UnitZ()));
  }
  const BodyMetrics m = evaluate_body(truth(), est, human23(), all());
  EXPECT_NEAR(segment(m, "RightLowerLeg").orientation_total_rmse_deg, 5.0, 1e-9);
  EXPECT_NEAR(segment(m, "LeftLowerLeg").orientation_total_rmse_deg, 0.0, 1e-9);
  const JointMetrics& knee = joint(m, "jRightKnee");
  EXPECT_EQ(knee.dof_names[0], "flexion");
  EXPECT_NEAR(knee.rmse_deg[0], 5.0, 1e-9);
  EXPECT_NEAR(knee.rmse_deg[1], 0.0, 1e-9);
  EXPECT_NEAR(knee.rmse_deg[2], 0.0, 1e-9);
  EXPECT_NEAR(joint(m, "jRightAnkle").rmse_deg[0], 5.0, 1e-9);
  EXPECT_NEAR(joint(m, "jLeftKnee").rmse_deg[0], 0.0, 1e-9);

  io::BodyKinematics yaw = truth();
  const int pelvis = yaw.find_segment("Pelvis");
  for (int k = 0; k < yaw.sample_count(); ++k) {
    Quaterniond& q = yaw.q_GB[yaw.index(k, pelvis)];
    q = Quaterniond(Eigen::AngleAxisd(5 * kDeg, Vector3d::UnitZ())) * q;
  }
  const BodyMetrics y = evaluate_body(truth(), yaw, human23(), all());
  EXPECT_NEAR(segment(y, "Pelvis").orientation_total_rmse_deg, 5.0, 1e-9);
  EXPECT_NEAR(segment(y, "Pelvis").orientation_heading_rmse_deg, 5.0, 1e-9);
  EXPECT_NEAR(segment(y, "Pelvis").orientation_inclination_rmse_deg, 0.0, 1e-9);
  // Pooled over 23 segments of which one is off by 5 deg: sqrt(25 / 23).
  EXPECT_NEAR(y.orientation_total_rmse_deg, std::sqrt(25.0 / 23.0), 1e-9);
}

// The heading "from the start" removes the root's heading error at the first scored sample from every segment: the
// whole body turned by a constant 6 deg about the vertical (a field turned at the calibration spot) is 6 deg of
// heading error and 0 from the start; a body whose turn grows linearly from 6 deg by 0.1 deg/s over the 100 s adds
// that growth: RMS of 0.1 t over t = 0..100 s = 10 / sqrt(3) deg (sampled: sqrt(mean of (0.1 * 0.1 k)^2)).
TEST(BodyMetrics, HeadingFromTheStartRemovesTheBodysStartOffset) {
  for (const double rate_deg_s : {0.0, 0.1}) {
    io::BodyKinematics est = truth();
    for (int k = 0; k < est.sample_count(); ++k) {
      const double yaw = (6.0 + rate_deg_s * 0.1 * k) * kDeg;
      for (int i = 0; i < static_cast<int>(est.segment_names.size()); ++i) {
        Quaterniond& q = est.q_GB[est.index(k, i)];
        q = Quaterniond(Eigen::AngleAxisd(yaw, Vector3d::UnitZ())) * q;
      }
    }
    const BodyMetrics m = evaluate_body(truth(), est, human23(), all());
    EXPECT_NEAR(m.start_heading_offset_deg, 6.0, 1e-9);
    double expected = 0.0, total = 0.0;
    for (int k = 0; k < est.sample_count(); ++k) {
      expected += std::pow(rate_deg_s * 0.1 * k, 2);
      total += std::pow(6.0 + rate_deg_s * 0.1 * k, 2);
    }
    expected = std::sqrt(expected / est.sample_count());
    total = std::sqrt(total / est.sample_count());
    EXPECT_NEAR(segment(m, "Pelvis").orientation_heading_rmse_deg, total, 1e-9);
    EXPECT_NEAR(segment(m, "RightFoot").orientation_heading_from_start_rmse_deg, expected, 1e-9) << rate_deg_s;
    EXPECT_NEAR(m.orientation_heading_from_start_rmse_deg, expected, 1e-9) << rate_deg_s;
    if (rate_deg_s > 0.0) EXPECT_NEAR(expected, 10.0 / std::sqrt(3.0), 0.01);
  }
}

// 2 cm offsets: of the whole body (absolute 2 cm everywhere, pose shape 0), or of one segment (shape 2 cm there).
TEST(BodyMetrics, APositionOffsetGivesItsLength) {
  io::BodyKinematics est = truth();
  const Vector3d d(0.012, -0.016, 0.0);  // 2 cm
  for (Vector3d& p : est.p_G) p += d;
  BodyMetricsOptions unaligned = all();
  unaligned.align_start_horizontal = false;
  const BodyMetrics m = evaluate_body(truth(), est, human23(), unaligned);
  for (const SegmentMetrics& s : m.segments) {
    EXPECT_NEAR(s.position_rmse_m, 0.02, 1e-12) << s.name;
    EXPECT_NEAR(s.position_max_m, 0.02, 1e-12) << s.name;
    EXPECT_NEAR(s.relative_position_rmse_m, 0.0, 1e-12) << s.name;
  }
  EXPECT_NEAR(m.com_rmse_m, 0.02, 1e-12);  // the CoM moves with every segment
  EXPECT_NEAR(m.root_end_error_m, 0.02, 1e-12);
  // By default the horizontal start offset is removed (an inertial system's origin is arbitrary): exact again, and
  // the offset is reported; a vertical offset is never removed.
  const BodyMetrics aligned = evaluate_body(truth(), est, human23(), all());
  EXPECT_LT((aligned.start_offset_G - d).norm(), 1e-12);
  for (const SegmentMetrics& s : aligned.segments) EXPECT_NEAR(s.position_rmse_m, 0.0, 1e-12) << s.name;
  io::BodyKinematics up = truth();
  for (Vector3d& p : up.p_G) p.z() += 0.02;
  EXPECT_NEAR(segment(evaluate_body(truth(), up, human23(), all()), "Pelvis").position_rmse_m, 0.02, 1e-12);

  io::BodyKinematics one = truth();
  const int hand = one.find_segment("LeftHand");
  for (int k = 0; k < one.sample_count(); ++k) one.p_G[one.index(k, hand)].z() += 0.02;
  const BodyMetrics o = evaluate_body(truth(), one, human23(), all());
  EXPECT_NEAR(segment(o, "LeftHand").position_rmse_m, 0.02, 1e-12);
  EXPECT_NEAR(segment(o, "LeftHand").relative_position_rmse_m, 0.02, 1e-12);
  EXPECT_NEAR(segment(o, "Pelvis").position_rmse_m, 0.0, 1e-12);
}

// A root error growing linearly to 1 m sideways over the 100 m walk: 1 % at the end, 0.5 % on average.
TEST(BodyMetrics, DriftIsAPercentageOfTheDistanceTravelled) {
  io::BodyKinematics est = truth();
  for (int k = 0; k < est.sample_count(); ++k) {
    const double e = static_cast<double>(k) / (est.sample_count() - 1);  // 0 .. 1 m
    for (int i = 0; i < est.segment_count(); ++i) est.p_G[est.index(k, i)].y() += e;
  }
  const BodyMetrics m = evaluate_body(truth(), est, human23(), all());
  EXPECT_NEAR(m.root_path_length_m, 100.0, 1e-9);
  EXPECT_NEAR(m.root_end_error_m, 1.0, 1e-12);
  EXPECT_NEAR(m.drift_end_percent, 1.0, 1e-10);
  EXPECT_NEAR(m.drift_mean_percent, 0.5, 1e-10);
  const nlohmann::json j = to_json(m);
  EXPECT_NEAR(j["summary"]["drift"]["end_percent"].get<double>(), 1.0, 1e-10);
}

// Vertical drift: a height error of 3 cm plus 1.5 cm per minute (with a +-1 cm heave that has no slope)
// over the 100 s walk gives 1.5 cm/min and 2.5 cm of change; the constant 3 cm (a standing-height error) is not
// drift. A window shorter than 5 s gives no figure and says so.
TEST(BodyMetrics, VerticalDriftIsTheSlopeOfTheHeightError) {
  io::BodyKinematics est = truth();
  for (int k = 0; k < est.sample_count(); ++k) {
    const double t = 0.1 * k;
    // The heave, cos(2 pi t / 10 s), is even about the window's middle (50 s), so it has no slope (a sine would
    // have one: -0.1 cm/min here).
    const double dz = 0.03 + 0.015 / 60.0 * t + 0.01 * std::cos(2.0 * std::numbers::pi * t / 10.0);
    for (int i = 0; i < est.segment_count(); ++i) est.p_G[est.index(k, i)].z() += dz;
  }
  const BodyMetrics m = evaluate_body(truth(), est, human23(), all());
  EXPECT_NEAR(m.vertical_drift_cm_per_min, 1.5, 1e-9);
  EXPECT_NEAR(m.vertical_drift_change_m, 0.025, 1e-11);
  EXPECT_NEAR(to_json(m)["summary"]["drift"]["vertical_cm_per_min"].get<double>(), 1.5, 0.01);
  // Truth against itself: none.
  EXPECT_NEAR(evaluate_body(truth(), truth(), human23(), all()).vertical_drift_cm_per_min, 0.0, 1e-9);
  // 4 s of scored samples: no figure, a note.
  io::BodyKinematics shortest = est;
  shortest.resize(41, false);
  shortest.events.clear();
  const BodyMetrics s = evaluate_body(truth(), shortest, human23(), all());
  EXPECT_TRUE(std::isnan(s.vertical_drift_cm_per_min));
  bool noted = false;
  for (const std::string& n : s.notes) noted |= n.find("no vertical drift") != std::string::npos;
  EXPECT_TRUE(noted);
}

// Contacts with known counts. Truth: right heel on in samples 0-9, 20-29, ... (501 of 1001), left heel the rest.
// Estimate: right heel always on (FP = the 500 off samples), left heel never (FN = its 500 on samples).
TEST(BodyMetrics, ContactPrecisionAndRecall) {
  io::BodyKinematics est = truth();
  for (int k = 0; k < est.sample_count(); ++k) {
    est.contacts[static_cast<std::size_t>(k) * 2] = 1;
    est.contacts[static_cast<std::size_t>(k) * 2 + 1] = 0;
  }
  const BodyMetrics m = evaluate_body(truth(), est, human23(), all());
  ASSERT_EQ(m.contacts.size(), 2u);
  EXPECT_EQ(m.contacts[0].name, "RightHeel");
  EXPECT_EQ(m.contacts[0].tp, 501u);
  EXPECT_EQ(m.contacts[0].fp, 500u);
  EXPECT_EQ(m.contacts[0].fn, 0u);
  EXPECT_NEAR(m.contacts[0].precision(), 501.0 / 1001.0, 1e-15);
  EXPECT_DOUBLE_EQ(m.contacts[0].recall(), 1.0);
  EXPECT_EQ(m.contacts[1].tp, 0u);
  EXPECT_EQ(m.contacts[1].fn, 500u);
  EXPECT_EQ(m.contacts[1].tn, 501u);
  EXPECT_TRUE(std::isnan(m.contacts[1].precision()));  // never predicted
  EXPECT_DOUBLE_EQ(m.contacts[1].recall(), 0.0);
  EXPECT_EQ(m.contacts_overall.tp, 501u);
  EXPECT_EQ(m.contacts_overall.fp, 500u);
  EXPECT_EQ(m.contacts_overall.fn, 500u);
  EXPECT_TRUE(to_json(m)["contacts"][1]["precision"].is_null());
}

// The default window is the truth's motion phase (20 s .. 80 s: 601 samples); an error outside it does not count.
TEST(BodyMetrics, TheDefaultWindowIsTheMotionPhase) {
  io::BodyKinematics est = truth();
  for (int k = 0; k < 100; ++k)  // 0 .. 9.9 s: calibration, wildly wrong
    for (int i = 0; i < est.segment_count(); ++i) est.p_G[est.index(k, i)].z() += 1.0;
  const BodyMetrics m = evaluate_body(truth(), est, human23());
  EXPECT_EQ(m.phase, "motion");
  EXPECT_EQ(m.scored_samples, 601u);
  EXPECT_EQ(m.outside_window, 400u);
  EXPECT_NEAR(m.window_start_s, 20.0, 1e-12);
  EXPECT_NEAR(m.window_end_s, 80.0, 1e-12);
  EXPECT_NEAR(m.position_rmse_m, 0.0, 1e-12);
  EXPECT_NEAR(m.root_path_length_m, 60.0, 1e-9);
  const BodyMetrics a = evaluate_body(truth(), est, human23(), all());
  EXPECT_NEAR(segment(a, "Pelvis").position_rmse_m, std::sqrt(100.0 / 1001.0), 1e-12);
  // A label the truth does not have: everything is scored, and a note says so.
  BodyMetricsOptions o;
  o.phase = "npose";
  const BodyMetrics n = evaluate_body(truth(), est, human23(), o);
  EXPECT_EQ(n.scored_samples, 1001u);
  ASSERT_FALSE(n.notes.empty());
}

// An estimate at other times (every 0.25 s, between truth samples) over a sub-span: the truth is interpolated to
// its times. The root moves linearly, so its interpolated truth is exact; orientations are slerped (the pelvis
// does not rotate: exact too).
TEST(BodyMetrics, AnEstimateAtOtherTimesIsMatchedByInterpolation) {
  const io::BodyKinematics& tr = truth();
  io::BodyKinematics est;
  est.segment_names = {"Pelvis"};
  est.rate_hz = 4.0;
  for (int k = 0; k < 200; ++k) {
    const double t = 10.05 + 0.25 * k;
    est.t.push_back(Timestamp::from_seconds(t));
    est.p_G.push_back(Vector3d(t, 0.0, tr.p_G[tr.index(0, 0)].z()));
    est.q_GB.push_back(tr.q_GB[tr.index(0, 0)]);
  }
  est.v_G = est.a_G = est.w_G = est.dw_G = std::vector<Vector3d>(200, Vector3d::Zero());
  est.t.push_back(Timestamp::from_seconds(200.0));  // beyond the truth: not scored
  est.p_G.push_back(Vector3d::Zero());
  est.q_GB.push_back(Quaterniond::Identity());
  for (auto* v : {&est.v_G, &est.a_G, &est.w_G, &est.dw_G}) v->push_back(Vector3d::Zero());
  const BodyMetrics m = evaluate_body(tr, est, human23(), all());
  EXPECT_EQ(m.scored_samples, 200u);
  EXPECT_EQ(m.outside_truth, 1u);
  EXPECT_EQ(m.segments.size(), 1u);
  EXPECT_EQ(m.unscored_segments.size(), 22u);
  EXPECT_NEAR(segment(m, "Pelvis").position_rmse_m, 0.0, 1e-9);
  EXPECT_NEAR(segment(m, "Pelvis").orientation_total_rmse_deg, 0.0, 1e-6);
  EXPECT_TRUE(m.joints.empty());
  EXPECT_EQ(m.com_source, "");
  // No overlap at all: a clear error.
  io::BodyKinematics late = est;
  for (Timestamp& t : late.t) t = t + std::chrono::seconds(1000);
  EXPECT_THROW(evaluate_body(tr, late, human23(), all()), std::invalid_argument);
  io::BodyKinematics other = est;
  other.segment_names = {"Wing"};
  EXPECT_THROW(evaluate_body(tr, other, human23(), all()), std::invalid_argument);
}

}  // namespace
}  // namespace kt::eval
