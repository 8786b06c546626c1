// Force evidence from an aiding module into the full body's contact detector (issue 5): an insole instance
// (aiding/insoles.h) reports stance and swing through aiding::Host::report_contact, BodyAidingHost holds the
// latest report per foot (engine/body/body_aiding_host.h), and the tracker's contact detector
// (engine/body/contact_detector.h, "Force evidence") uses it while it is fresh; a late report is applied by rewind
// and replay with the evidence restored from the checkpoints.
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <string>
#include <vector>

#include "aiding/aiding_set.h"
#include "aiding/registry.h"
#include "engine/body/body_aiding_host.h"
#include "engine/body/body_tracker.h"
#include "tests/testing/human23.h"
#include "tests/testing/standing_start.h"

namespace kt::body {
namespace {

using Eigen::Vector3d;

constexpr double kRateHz = 60.0;
constexpr double kInsoleHz = 100.0;

aiding::StreamDescription insole_stream(const std::string& foot) {
  aiding::StreamDescription d;
  d.name = "insole_right";
  d.type = "insole";
  d.site = foot;
  d.channel_names = {"force", "cop_x", "cop_y", "cop_z"};
  d.channel_units = {"N", "m", "m", "m"};
  return d;
}

// The insole's script: swing (0 N) on [1, 1.5) s, nothing on [1.5, 2) s (a dropout), stance (600 N: 0.82 of the
// body weight, above stance_on 0.2) with the CoP at the heel on [2, 2.5) s, nothing after.
struct Insole {
  double t_s;
  std::vector<double> values;
};
std::vector<Insole> script(const Vector3d& cop_heel_B) {
  std::vector<Insole> out;
  for (int k = 0; k / kInsoleHz < 2.5; ++k) {
    const double t = k / kInsoleHz + 0.003;  // between frames
    if (t >= 1.0 && t < 1.5) out.push_back({t, {0.0, 0.0, 0.0, 0.0}});
    if (t >= 2.0 && t < 2.5) out.push_back({t, {600.0, cop_heel_B.x(), cop_heel_B.y(), cop_heel_B.z()}});
  }
  return out;
}

struct ForceRun {
  // Per frame: the right heel's and toe tip's decisions and the force state that decided the heel.
  std::vector<bool> heel, toe, left_heel;
  std::vector<ForceState> heel_force;
  ContactSummary summary;
  std::uint64_t reports = 0, replays = 0;
};

// A standing body (its kinematics: every foot site in contact) with one right insole, samples pushed at their
// arrival (validity + latency_s).
ForceRun run(double latency_s) {
  const model::SkeletonModel& m = test::human23();
  const TrackerStart start = test::standing_start(m);
  aiding::Registry registry = aiding::Registry::with_builtins();
  aiding::AidingSet set(registry);
  set.load(YAML::Load("- type: insoles\n  name: insole_right\n  segment: RightFoot\n  zero_velocity: false\n"
                      "  latency_s: " +
                      std::to_string(latency_s) + "\n"),
           "test.yaml");
  set.bind(0, insole_stream("RightFoot"));
  BodyTracker tracker(m, start, TrackerOptions{}, kRateHz);
  tracker.set_aiding(&set);
  const ContactDetector& d = tracker.detector();
  const std::size_t heel = static_cast<std::size_t>(d.find_site("RightHeel"));
  const std::size_t toe = static_cast<std::size_t>(d.find_site("RightToeTip"));
  const std::size_t left_heel = static_cast<std::size_t>(d.find_site("LeftHeel"));
  const Vector3d cop_heel = m.landmark(*m.find_landmark("RightHeel")).p_B;  // on the foot segment itself
  const std::vector<Insole> samples = script(cop_heel);
  std::vector<FrameSample> imu(start.q_GS.size());
  for (std::size_t i = 0; i < imu.size(); ++i) {
    imu[i].valid = true;
    imu[i].f_S = start.q_GS[i].conjugate() * Vector3d(0.0, 0.0, 9.81);
  }
  ForceRun r;
  std::size_t next = 0;
  for (int k = 0; k < static_cast<int>(3.0 * kRateHz); ++k) {
    const double t = k / kRateHz;
    for (; next < samples.size() && samples[next].t_s + latency_s <= t; ++next)
      tracker.push_aiding(0, aiding::Sample{Timestamp::from_seconds(samples[next].t_s), samples[next].values, 0});
    tracker.step(Timestamp::from_seconds(t), imu);
    const ContactFrame& f = tracker.contacts();
    r.heel.push_back(f.sites[heel].in_contact);
    r.toe.push_back(f.sites[toe].in_contact);
    r.left_heel.push_back(f.sites[left_heel].in_contact);
    r.heel_force.push_back(f.sites[heel].force);
  }
  r.summary = tracker.detector().summary();
  r.reports = tracker.aiding_host()->contact_reports();
  r.replays = tracker.aiding_counters().replays;
  return r;
}

int frame(double t_s) { return static_cast<int>(t_s * kRateHz + 0.5); }

TEST(ContactForce, InsoleReportsReachTheDetector) {
  const ForceRun r = run(0.0);
  EXPECT_EQ(r.reports, 100u);  // 50 swing + 50 stance samples, each reported
  // Standing, no reports: the kinematics put the heel and toe tip in contact.
  EXPECT_TRUE(r.heel[static_cast<std::size_t>(frame(0.9))]);
  EXPECT_TRUE(r.toe[static_cast<std::size_t>(frame(0.9))]);
  // Swing reports: the right foot's contacts end at the first report's frame and stay off; the left heel stays.
  for (int k = frame(1.02); k < frame(1.5); ++k) {
    EXPECT_FALSE(r.heel[static_cast<std::size_t>(k)]) << k;
    EXPECT_FALSE(r.toe[static_cast<std::size_t>(k)]) << k;
    EXPECT_EQ(r.heel_force[static_cast<std::size_t>(k)], ForceState::kSwing) << k;
    EXPECT_TRUE(r.left_heel[static_cast<std::size_t>(k)]) << k;
  }
  // The dropout: the last report (1.493 s) is stale after force_timeout_s (0.1 s), and the kinematics (at rest)
  // bring both sites back.
  for (int k = frame(1.62); k < frame(2.0); ++k) {
    EXPECT_TRUE(r.heel[static_cast<std::size_t>(k)]) << k;
    EXPECT_TRUE(r.toe[static_cast<std::size_t>(k)]) << k;
    EXPECT_EQ(r.heel_force[static_cast<std::size_t>(k)], ForceState::kUndecided) << k;
  }
  // Stance with the CoP at the heel: the heel is the force's contact.
  for (int k = frame(2.02); k < frame(2.5); ++k) {
    EXPECT_TRUE(r.heel[static_cast<std::size_t>(k)]) << k;
    EXPECT_EQ(r.heel_force[static_cast<std::size_t>(k)], ForceState::kStance) << k;
  }
  EXPECT_GT(r.summary.force_swing_frames, 25);
  EXPECT_GT(r.summary.force_stance_frames, 25);
  EXPECT_GT(r.summary.force_stale_frames, 25);
}

// The same reports 40 ms late: each is applied by rewind and replay, the host's evidence restored with the
// checkpoint, so the detector's contact phases (the summary, revised by the replays) are those of the in-order run.
TEST(ContactForce, LateReportsReplayToTheInOrderContacts) {
  const ForceRun now = run(0.0);
  const ForceRun late = run(0.04);
  EXPECT_EQ(now.replays, 0u);
  EXPECT_GT(late.replays, 50u);
  ASSERT_EQ(now.summary.phases.size(), late.summary.phases.size());
  for (std::size_t i = 0; i < now.summary.phases.size(); ++i) {
    EXPECT_EQ(now.summary.phases[i].site, late.summary.phases[i].site) << i;
    EXPECT_EQ(now.summary.phases[i].start, late.summary.phases[i].start) << i;
    EXPECT_EQ(now.summary.phases[i].end, late.summary.phases[i].end) << i;
  }
  EXPECT_EQ(now.summary.force_swing_frames, late.summary.force_swing_frames);
  EXPECT_EQ(now.summary.force_stance_frames, late.summary.force_stance_frames);
}

// With contact_evidence: false the module reports nothing and the detector decides from the kinematics alone.
TEST(ContactForce, ContactEvidenceOffReportsNothing) {
  const model::SkeletonModel& m = test::human23();
  const TrackerStart start = test::standing_start(m);
  aiding::Registry registry = aiding::Registry::with_builtins();
  aiding::AidingSet set(registry);
  set.load(YAML::Load("- type: insoles\n  segment: RightFoot\n  stream: insole_right\n  contact_evidence: false\n"),
           "test.yaml");
  set.bind(0, insole_stream("RightFoot"));
  BodyTracker tracker(m, start, TrackerOptions{}, kRateHz);
  tracker.set_aiding(&set);
  std::vector<FrameSample> imu(start.q_GS.size());
  for (std::size_t i = 0; i < imu.size(); ++i) {
    imu[i].valid = true;
    imu[i].f_S = start.q_GS[i].conjugate() * Vector3d(0.0, 0.0, 9.81);
  }
  const std::vector<double> swing = {0.0, 0.0, 0.0, 0.0};
  for (int k = 1; k < 60; ++k) {
    tracker.push_aiding(0, aiding::Sample{Timestamp::from_seconds(k / kRateHz - 0.005), swing, 0});
    tracker.step(Timestamp::from_seconds(k / kRateHz), imu);
  }
  EXPECT_EQ(tracker.aiding_host()->contact_reports(), 0u);
  EXPECT_TRUE(tracker.aiding_host()->contact_evidence().empty());
  EXPECT_TRUE(tracker.contacts().sites[static_cast<std::size_t>(tracker.detector().find_site("RightHeel"))].in_contact);
}

}  // namespace
}  // namespace kt::body
