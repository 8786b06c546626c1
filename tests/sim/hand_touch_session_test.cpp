// The hand-touch phase of the capture session (sim/session_truth.h, "Hand touch"; docs/session_truth.md) and the
// hand-touch calibration end to end on it (engine/body/calibration.h): a simulated recording whose header declares
// an arm span 5 % short, processed, must accept the hand touch and recover the true arm lengths.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <string>
#include <vector>

#include "engine/body/body_processor.h"
#include "engine/body/calibration.h"
#include "engine/body/body_layout.h"
#include "engine/math/so3.h"
#include "io/recording.h"
#include "sim/session_truth.h"
#include "sim/simulation.h"
#include "tests/testing/temp_dir_test.h"
#include "tests/testing/bundled_walk.h"

namespace kt::sim {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

constexpr double kDeg = M_PI / 180.0;
const std::string& kWalk = test::bundled_walk_path();
const MotionTruth& walk() { return test::bundled_walk_truth(); }

SessionOptions touch_options(double hand_touch_s) {
  SessionOptions o;
  o.hand_touch_s = hand_touch_s;
  return o;
}

const SessionPhase* find_phase(const SessionTruth& s, const std::string& label) {
  for (const SessionPhase& p : s.phases()) {
    if (p.label == label) return &p;
  }
  return nullptr;
}

Vector3d landmark_G(const model::SkeletonModel& m, const std::vector<SegmentState>& x, const std::string& name) {
  const model::Landmark& lm = m.landmark(*m.find_landmark(name));
  return point_state(x[lm.segment.slot()], lm.p_B).p_G;
}

TEST(HandTouchSession, PhasesFollowTheCalibrationPoseAndShiftTheClip) {
  const SessionTruth plain(walk(), SessionOptions{});
  const SessionTruth touch(walk(), touch_options(6.0));
  std::vector<std::string> labels;
  for (const SessionPhase& p : touch.phases()) labels.push_back(p.label);
  const std::vector<std::string> want = {"npose", "transition", "hand_touch", "transition", "transition", "motion"};
  EXPECT_EQ(labels, want);
  const SessionPhase* h = find_phase(touch, "hand_touch");
  ASSERT_NE(h, nullptr);
  EXPECT_DOUBLE_EQ(h->t_start_s, 3.0 + 2.0);  // calibration_s + transition_s
  EXPECT_DOUBLE_EQ(h->t_end_s, 3.0 + 2.0 + 6.0);
  EXPECT_EQ(h->clip_index, -1);
  EXPECT_DOUBLE_EQ(touch.hand_touch_start_s(), h->t_start_s);
  EXPECT_DOUBLE_EQ(touch.hand_touch_end_s(), h->t_end_s);
  // The clip plays H = 2 T_t + S later; off (the default) nothing changes.
  EXPECT_DOUBLE_EQ(touch.motion_start_s(), plain.motion_start_s() + 10.0);
  EXPECT_DOUBLE_EQ(touch.t_end_s(), plain.t_end_s() + 10.0);
  EXPECT_EQ(find_phase(plain, "hand_touch"), nullptr);
  ASSERT_EQ(plain.phases().size(), 3u);
  // The clip itself is unchanged: the same states H later (bitwise: the same evaluation).
  std::vector<SegmentState> a, b;
  plain.evaluate(plain.motion_start_s() + 2.5, a);
  touch.evaluate(touch.motion_start_s() + 2.5, b);
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].p_G, b[i].p_G);
    EXPECT_EQ(a[i].q_GB.coeffs(), b[i].q_GB.coeffs());
  }
}

TEST(HandTouchSession, PalmsTouchWhileTheArmsMoveAndTheFeetStayPlanted) {
  const SessionTruth s(walk(), touch_options(8.0));
  const model::SkeletonModel& m = s.model();
  const SessionPhase& h = *find_phase(s, "hand_touch");
  const std::size_t ua = m.find_segment("RightUpperArm")->slot(), t8 = m.find_segment("T8")->slot();
  std::vector<SegmentState> x, x0;
  s.evaluate(h.t_start_s, x0);
  const Vector3d heel0 = landmark_G(m, x0, "RightHeel"), toe0 = landmark_G(m, x0, "LeftToeTip");
  double gap_max = 0.0, foot_max = 0.0;
  Vector3d lo = Vector3d::Constant(1e9), hi = Vector3d::Constant(-1e9);
  std::vector<Quaterniond> rel;
  for (double t = h.t_start_s; t <= h.t_end_s; t += 0.01) {
    s.evaluate(t, x);
    const Vector3d r = landmark_G(m, x, "RightPalm"), l = landmark_G(m, x, "LeftPalm");
    gap_max = std::max(gap_max, (r - l).norm());
    foot_max = std::max({foot_max, (landmark_G(m, x, "RightHeel") - heel0).norm(),
                         (landmark_G(m, x, "LeftToeTip") - toe0).norm()});
    const Vector3d r_T8 = x[t8].q_GB.conjugate() * (r - x[t8].p_G);
    lo = lo.cwiseMin(r_T8);
    hi = hi.cwiseMax(r_T8);
    rel.push_back(x[t8].q_GB.conjugate() * x[ua].q_GB);
  }
  // The palm landmarks coincide by construction (closed-form IK): only rounding separates them.
  EXPECT_LT(gap_max, 1e-9);
  // The legs and pelvis keep the calibration pose: the feet do not move at all.
  EXPECT_LT(foot_max, 1e-12);
  // The palms' path in T8's frame: 0.5 L wide, 0.36 L high (L ~ 0.5 m for this subject): 15-30 cm.
  EXPECT_GT(hi.z() - lo.z(), 0.15);
  EXPECT_LT(hi.z() - lo.z(), 0.35);
  EXPECT_GT(hi.y() - lo.y(), 0.10);
  // Enough arm motion for the calibration (hand_touch_min_motion_deg 15): the upper arm's RMS rotation relative to
  // T8 about its mean.
  const Quaterniond mean = body::chordal_mean(rel);
  double s2 = 0.0;
  for (const Quaterniond& q : rel) s2 += std::pow(math::angle(mean.conjugate() * q), 2);
  EXPECT_GT(std::sqrt(s2 / static_cast<double>(rel.size())), 18.0 * kDeg);
}

// States continuous with two derivatives at every boundary of the hand touch, and the derivatives consistent with
// the states inside it (the central differences of the header comment).
TEST(HandTouchSession, ContinuousAtItsBoundariesAndDerivativesConsistent) {
  const SessionTruth s(walk(), touch_options(5.0));
  std::vector<double> bounds;
  for (const SessionPhase& p : s.phases()) {
    if (p.label == "hand_touch" || (p.label == "transition" && p.clip_index < 0)) {
      bounds.push_back(p.t_start_s);
      bounds.push_back(p.t_end_s);
    }
  }
  ASSERT_EQ(bounds.size(), 6u);
  std::vector<SegmentState> a, b;
  const double e = 1e-7;  // s either side: a C2 state changes by |third derivative| e^2 / 2 in its second derivative
  for (const double t : bounds) {
    s.evaluate(t - e, a);
    s.evaluate(t + e, b);
    for (std::size_t i = 0; i < a.size(); ++i) {
      SCOPED_TRACE(::testing::Message() << "t = " << t << " segment " << s.model().segments()[i].name);
      EXPECT_LT((a[i].p_G - b[i].p_G).norm(), 1e-9);
      EXPECT_LT((a[i].v_G - b[i].v_G).norm(), 1e-6);
      EXPECT_LT((a[i].a_G - b[i].a_G).norm(), 1e-4);
      EXPECT_LT(math::angle(a[i].q_GB.conjugate() * b[i].q_GB), 1e-9);
      EXPECT_LT((a[i].w_B - b[i].w_B).norm(), 1e-6);
      EXPECT_LT((a[i].dw_B - b[i].dw_B).norm(), 1e-4);
    }
  }
  // Inside: w_B against Log(q(t)^-1 q(t + d)) / d and dw_B, v_G, a_G against differences of the reported ones
  // (central, d = 1 ms: truncation d^2 / 6 of third derivatives of a few rad/s^3, i.e. ~1e-6; the tolerances hold
  // that with the FD bound of the synthesis itself).
  const double d = 1e-3;
  std::vector<SegmentState> m0, p0, c0;
  for (double t = s.hand_touch_start_s() + 0.3; t < s.hand_touch_end_s(); t += 0.77) {
    s.evaluate(t - d, m0);
    s.evaluate(t, c0);
    s.evaluate(t + d, p0);
    for (std::size_t i = 0; i < c0.size(); ++i) {
      SCOPED_TRACE(::testing::Message() << "t = " << t << " segment " << s.model().segments()[i].name);
      const Vector3d w_fd = math::log_quat(m0[i].q_GB.conjugate() * p0[i].q_GB) / (2.0 * d);
      EXPECT_LT((w_fd - c0[i].w_B).norm(), 1e-5);
      EXPECT_LT(((p0[i].w_B - m0[i].w_B) / (2.0 * d) - c0[i].dw_B).norm(), 1e-4);
      EXPECT_LT(((p0[i].p_G - m0[i].p_G) / (2.0 * d) - c0[i].v_G).norm(), 1e-5);
      EXPECT_LT(((p0[i].v_G - m0[i].v_G) / (2.0 * d) - c0[i].a_G).norm(), 1e-4);
    }
  }
}

TEST(HandTouchSession, OptionsAreValidated) {
  SessionOptions o = touch_options(4.0);
  o.calibration_pose = "none";
  EXPECT_NE(validate(o).find("hand_touch_s"), std::string::npos);
  EXPECT_THROW(SessionTruth(walk(), o), std::invalid_argument);
  o = touch_options(-1.0);
  EXPECT_NE(validate(o).find("hand_touch_s"), std::string::npos);
  const YAML::Node bad = YAML::Load("hand_touch: 4");
  SessionOptions out;
  try {
    load_session_options(bad, "scene.yaml", out);
    FAIL() << "an unknown key must be refused";
  } catch (const config::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("hand_touch_s"), std::string::npos) << e.what();  // did you mean
  }
  load_session_options(YAML::Load("{hand_touch_s: 4, declared_arm_span_m: 1.6}"), "scene.yaml", out);
  EXPECT_DOUBLE_EQ(out.hand_touch_s, 4.0);
  EXPECT_DOUBLE_EQ(out.declared_arm_span_m, 1.6);
}

// The session's hand touch on exact orientations (q_GS = q_GB q_BS_nominal) and the model of a body declared with
// a 5 % short arm span: the closure must correct the lengths and invent no alignment error (none exists).
TEST(HandTouchSession, ExactOrientationsGiveTheLengthsOnly) {
  const SessionTruth s(walk(), touch_options(8.0));
  const model::SkeletonModel& truth_model = s.model();
  model::BodyDimensions declared = truth_model.body();
  declared.arm_span *= 0.95;
  const model::SkeletonModel m = model::SkeletonModel::load(model::default_model_path("human23"), declared);
  const std::vector<std::string> sites = {"Pelvis", "T8", "Head", "RightShoulder", "RightUpperArm", "RightForeArm",
                                          "RightHand", "LeftShoulder", "LeftUpperArm", "LeftForeArm", "LeftHand"};
  const std::vector<body::SensorAlignment> nominal = body::nominal_alignments(m, sites);
  std::vector<body::OrientationFrame> frames;
  std::vector<SegmentState> x;
  for (double t = s.hand_touch_start_s(); t <= s.hand_touch_end_s(); t += 1.0 / 60.0) {
    s.evaluate(t, x);
    body::OrientationFrame f;
    f.t = Timestamp::from_seconds(t);
    for (const body::SensorAlignment& a : nominal) f.q_GS.push_back(x[a.segment.slot()].q_GB * a.q_BS);
    frames.push_back(std::move(f));
  }
  const body::HandTouchResult r = body::solve_hand_touch(m, nominal, frames);
  ASSERT_TRUE(r.accepted) << r.reason;
  // The palms close: from the two 5 % length errors (~15 mm RMS) to what the unobserved share leaves (measured
  // 4.2 mm); bound at half the start.
  EXPECT_LT(r.residual_after, 0.5 * r.residual_before);
  // Exact data: the forearm length is recovered to the closure's resolution (measured +9.5 of 10.2 mm); 2 mm bound.
  EXPECT_NEAR(r.lengths[1].before + r.lengths[1].correction, *truth_model.dimension("forearm_length"), 0.002);
  // The upper arm's length: on exact orientations the solver judges it unobserved (posterior 15.7 mm against the
  // 30 mm prior, docs/calibration.md "End to end") and must then leave it alone; when observed it must be right.
  const double upper = r.lengths[0].before + r.lengths[0].correction;
  if (r.lengths[0].observed) {
    EXPECT_NEAR(upper, *truth_model.dimension("upper_arm_length"), 0.002);
  } else {
    EXPECT_EQ(r.lengths[0].correction, 0.0);
  }
  // No alignment error exists: what the solver moves is the length error it absorbs (measured <= 1.6 deg); 2.5 deg.
  for (const body::HandTouchSensor& t : r.sensors) EXPECT_LT(t.delta_B.norm(), 2.5 * kDeg) << t.name;
  // hand_touch_alignments: keep holds every alignment: only the lengths move (the forearm's within 2 mm of the
  // truth; the upper arm's again judged unobserved, docs/calibration.md, and then left alone).
  body::CalibrationParams keep;
  keep.hand_touch_alignments = "keep";
  const body::HandTouchResult k = body::solve_hand_touch(m, nominal, frames, keep);
  ASSERT_TRUE(k.accepted) << k.reason;
  for (const body::HandTouchSensor& t : k.sensors) {
    EXPECT_EQ(t.delta_B, Vector3d::Zero()) << t.name;
    const Quaterniond& q0 = nominal[static_cast<std::size_t>(&t - k.sensors.data()) + 3].q_BS;  // arm sites 3..10
    EXPECT_LT(math::angle(q0.conjugate() * t.q_BS), 1e-9) << t.name;
  }
  if (k.lengths[0].observed) {
    EXPECT_NEAR(k.lengths[0].before + k.lengths[0].correction, *truth_model.dimension("upper_arm_length"), 0.002);
  } else {
    EXPECT_EQ(k.lengths[0].correction, 0.0);
  }
  EXPECT_NEAR(k.lengths[1].before + k.lengths[1].correction, *truth_model.dimension("forearm_length"), 0.002);
}

// End to end: simulate with the hand touch and a declared arm span 5 % short, process, and compare the arm lengths
// the hand touch measured with the truth's.
class HandTouchEndToEnd : public test::TempDirTest {};

TEST_F(HandTouchEndToEnd, RecoversADeclaredShortArm) {
  const model::SkeletonModel& truth_model = walk().model();
  SimulationSpec spec;
  spec.motion_path = kWalk;
  spec.suit = std::string(KINETRACK_SOURCE_DIR) + "/tests/engine/body/fixtures/mtx_full_body.yaml";
  spec.seed = 3;
  spec.created = "2026-01-01T00:00:00Z";
  spec.sensor_truth = false;
  spec.skate_report = false;
  spec.session.hand_touch_s = 8.0;
  spec.session.declared_arm_span_m = 0.95 * truth_model.body().arm_span;
  simulate(spec, path("rec.ktr"), path("truth.ktr"));
  {
    const io::RecordingReader r(path("rec.ktr"));
    EXPECT_NEAR(r.header().body.at("arm_span").get<double>(), spec.session.declared_arm_span_m, 1e-12);
  }
  body::ProcessOptions po;
  po.declination_deg = 3.0;
  const body::ProcessResult r = body::process_recording(path("rec.ktr"), po);
  ASSERT_TRUE(r.calibration.quality.hand_touch.has_value());
  const body::HandTouchResult& h = *r.calibration.quality.hand_touch;
  ASSERT_TRUE(h.accepted) << h.reason;
  EXPECT_LT(h.residual_after, h.residual_before);
  std::map<std::string, double> estimated;
  for (const body::HandTouchLength& l : h.lengths) estimated[l.name] = l.before + l.correction;
  const double true_upper = *truth_model.dimension("upper_arm_length");
  const double true_fore = *truth_model.dimension("forearm_length");
  const double declared_upper = estimated["upper_arm_length"] - h.lengths[0].correction;
  // The declared span puts each length 5 % (about 14 mm) short. Recovered within 6 mm: the closure sees the sum of
  // the two lengths well and their split less (a longer upper arm and a shorter forearm close nearly alike over
  // this motion); measured 15-20 % of the error left (docs/calibration.md), so 6 mm is a guard at about twice that,
  // and still well below the 14 mm error it must correct.
  EXPECT_GT(true_upper - declared_upper, 0.01);
  EXPECT_NEAR(estimated["upper_arm_length"], true_upper, 0.006);
  EXPECT_NEAR(estimated["forearm_length"], true_fore, 0.006);
  EXPECT_NEAR(estimated["upper_arm_length"] + estimated["forearm_length"], true_upper + true_fore, 0.006);
  // Applied (the default): the processed model carries the measured lengths.
  EXPECT_NEAR(*r.model->dimension("upper_arm_length"), estimated["upper_arm_length"], 1e-9);
}

}  // namespace
}  // namespace kt::sim
