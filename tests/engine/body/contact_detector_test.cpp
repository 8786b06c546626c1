#include "engine/body/contact_detector.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "config/config.h"
#include "sim/aiding/contact_truth.h"
#include "sim/kinematic_source.h"
#include "sim/motion_truth.h"
#include "sim/skeleton_mapping.h"

namespace kt::body {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

constexpr double kRateHz = 120.0;  // the bundled walk's mocap rate
constexpr double kGravity = 9.81;

const model::SkeletonModel& human23() {
  static const model::SkeletonModel m = model::SkeletonModel::load(model::default_model_path("human23"), {});
  return m;
}

const sim::MotionTruth& walk() {
  static const sim::MotionTruth t =
      sim::MotionTruth::from_file(std::string(KINETRACK_SOURCE_DIR) + "/data/mocap/cmu_02_01_walk.bvh",
                                  sim::load_skeleton_mapping(sim::default_mapping_path("cmu_to_human23")));
  return t;
}

void to_kinematics(const std::vector<sim::SegmentState>& in, std::vector<io::SegmentKinematics>& out) {
  out.resize(in.size());
  for (std::size_t i = 0; i < in.size(); ++i) {
    out[i].q_GB = in[i].q_GB;
    out[i].p_G = in[i].p_G;
    out[i].v_G = in[i].v_G;
    out[i].a_G = in[i].a_G;
    out[i].w_G = in[i].q_GB * in[i].w_B;
    out[i].dw_G = in[i].q_GB * in[i].dw_B;
  }
}

// The reference pose (standing, floor at z = 0, facing north) translated rigidly by `offset`, moving with v and a.
std::vector<io::SegmentKinematics> rigid_pose(const Vector3d& offset, const Vector3d& v = Vector3d::Zero(),
                                              const Vector3d& a = Vector3d::Zero()) {
  const model::ReferencePose ref = model::reference_pose(human23());
  model::PoseData pose(human23());
  model::forward_kinematics(human23(), ref.p_G_root + offset, ref.q_parent_child, pose);
  std::vector<io::SegmentKinematics> out(static_cast<std::size_t>(human23().segment_count()));
  for (std::size_t i = 0; i < out.size(); ++i) {
    out[i].q_GB = pose.q_GB[i];
    out[i].p_G = pose.p_G[i];
    out[i].v_G = v;
    out[i].a_G = a;
  }
  return out;
}

Timestamp at(double t_s) { return Timestamp::from_seconds(t_s); }

ContactDetectorConfig from_yaml(const std::string& text, const std::string& name = "body.yaml") {
  const YAML::Node root = config::load_string(text, name);
  return load_contact_config(root["contacts"], name);
}

struct Score {
  int tp = 0, fp = 0, fn = 0, tn = 0;
  double precision() const { return tp + fp > 0 ? static_cast<double>(tp) / (tp + fp) : 1.0; }
  double recall() const { return tp + fn > 0 ? static_cast<double>(tp) / (tp + fn) : 1.0; }
};

struct WalkRun {
  Score heel, toe;
  int truth_contact_frames = 0;
  ContactSummary summary;
  std::optional<double> floor_m;
  double max_slip_m = 0.0;  // largest horizontal distance of a foot site in contact from its contact point
};

// Perturbation of the truth as an inertial estimate would have it.
struct Perturbation {
  double height_drift_m = 0.0;  // linear over the clip, every segment
  double velocity_noise_mps = 0.0;  // white, per component, per segment and frame
  // A sensor that drops out: the segment's estimate is NaN on [dropout_start_s, dropout_end_s).
  std::string dropout_segment;
  double dropout_start_s = 0.0, dropout_end_s = 0.0;
};

// Runs the detector over the walk's truth at 120 Hz and scores its heel and toe decisions frame by frame against the
// contact truth (sim/aiding/contact_truth.h: height < 3 cm and speed < 0.25 m/s). The height is taken relative to
// the lowest foot landmark of the frame, not to z = 0: the bundled clip's floor is tilted by about 1 deg (some cm
// over the walk), and in a walk one foot is always on the floor, so the lowest foot landmark is on it.
WalkRun run_walk(const Perturbation& perturb = {}, ContactDetectorConfig config = {}) {
  const sim::MotionTruth& truth = walk();
  const model::SkeletonModel& model = truth.model();
  ContactDetector detector(model, config);
  const sim::aiding::ContactTruth contact_truth(model);
  std::vector<int> truth_to_site;
  for (const model::LandmarkIndex l : contact_truth.landmarks()) {
    truth_to_site.push_back(detector.find_site(model.landmark(l).name));
  }
  std::vector<sim::SegmentState> states;
  std::vector<io::SegmentKinematics> seg;
  std::vector<sim::aiding::LandmarkContact> lc;
  std::mt19937 rng(20240604);
  std::normal_distribution<double> noise(0.0, 1.0);
  WalkRun run;
  const double t_end = truth.t_end_s();
  for (int k = 0; k / kRateHz <= t_end; ++k) {
    const double t = k / kRateHz;
    truth.evaluate(t, states);
    contact_truth.evaluate(states, lc);
    to_kinematics(states, seg);
    for (io::SegmentKinematics& s : seg) {
      s.p_G.z() += perturb.height_drift_m * t / t_end;
      s.v_G.z() += perturb.height_drift_m / t_end;
      for (int c = 0; c < 3; ++c) s.v_G[c] += perturb.velocity_noise_mps * noise(rng);
    }
    if (!perturb.dropout_segment.empty() && t >= perturb.dropout_start_s && t < perturb.dropout_end_s) {
      seg[model.find_segment(perturb.dropout_segment)->slot()].p_G.setConstant(std::numeric_limits<double>::quiet_NaN());
    }
    const ContactFrame& f = detector.update(at(t), seg);
    double z_low = std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < lc.size(); ++i) {
      const std::string& name = model.landmark(contact_truth.landmarks()[i]).name;
      if (name.find("Heel") != std::string::npos || name.find("ToeTip") != std::string::npos) {
        z_low = std::min(z_low, lc[i].p_G.z());
      }
    }
    for (std::size_t i = 0; i < lc.size(); ++i) {
      const std::string& name = model.landmark(contact_truth.landmarks()[i]).name;
      const bool heel = name.find("Heel") != std::string::npos;
      const bool toe = name.find("ToeTip") != std::string::npos;
      if (!heel && !toe) continue;
      const bool truth_in = lc[i].p_G.z() - z_low < contact_truth.params().height_threshold_m &&
                            lc[i].speed_mps < contact_truth.params().speed_threshold_mps;
      const SiteContact& sc = f.sites[static_cast<std::size_t>(truth_to_site[i])];
      const bool detected = sc.in_contact;
      if (detected) run.max_slip_m = std::max(run.max_slip_m, (sc.p_G - sc.p_contact_G).head<2>().norm());
      Score& s = heel ? run.heel : run.toe;
      s.tp += truth_in && detected;
      s.fp += !truth_in && detected;
      s.fn += truth_in && !detected;
      s.tn += !truth_in && !detected;
      run.truth_contact_frames += truth_in;
    }
  }
  run.summary = detector.summary();
  run.floor_m = detector.frame().floor_m;
  return run;
}

void print(const char* what, const WalkRun& r) {
  std::printf("[ figures  ] %s: heel precision %.3f recall %.3f (tp %d fp %d fn %d); toe precision %.3f recall %.3f "
              "(tp %d fp %d fn %d)\n",
              what, r.heel.precision(), r.heel.recall(), r.heel.tp, r.heel.fp, r.heel.fn, r.toe.precision(),
              r.toe.recall(), r.toe.tp, r.toe.fp, r.toe.fn);
  std::printf("[ figures  ] %s: largest horizontal slip in contact %.4f m\n", what, r.max_slip_m);
}

// ---- the walk: decisions against the contact truth ------------------------------------------------------------------

TEST(ContactDetector, WalkTruthPrecisionAndRecall) {
  const WalkRun r = run_walk();
  print("walk, truth", r);
  ASSERT_GT(r.truth_contact_frames, 200);  // the clip has stance phases to score (2.9 s, 4 foot landmarks)
  // The detector's thresholds are smooth versions of the truth's (1/2 at 4 cm, 0.3 m/s) plus hysteresis and a
  // minimum duration, so disagreement is confined to a few frames at each touch-down and lift-off (the truth's
  // hard thresholds are crossed a frame or two earlier or later). Achieved figures are printed above; the bounds
  // are regression guards well below them, at the level where a filter would be pinned to a moving foot.
  EXPECT_GT(r.heel.precision(), 0.85);
  EXPECT_GT(r.heel.recall(), 0.80);
  EXPECT_GT(r.toe.precision(), 0.85);
  EXPECT_GT(r.toe.recall(), 0.80);
  // Where the filter would pin a foot site, the truth site stays within a few cm horizontally of its contact point
  // over the whole contact. The truth heel is not still in stance: the rigid model foot rolls over it and creeps
  // forward at 0.03-0.1 m/s (measured: 3-4 cm over a 0.5 s stance, 4.2 cm at most), which is what the filter's
  // contact noise must allow; 6 cm is that plus margin, and far below a swinging foot (> 0.5 m per stance time).
  EXPECT_LT(r.max_slip_m, 0.06);
  // Every stance of both feet is found (the walk has at least one heel strike per foot).
  for (const char* name : {"RightHeel", "LeftHeel", "RightToeTip", "LeftToeTip"}) {
    ContactDetector d(walk().model(), {});
    const int i = d.find_site(name);
    ASSERT_GE(i, 0) << name;
    EXPECT_GE(r.summary.contacts_started[static_cast<std::size_t>(i)], 1) << name;
  }
  // No hand or knee touches the floor in a walk.
  ContactDetector d(walk().model(), {});
  for (const char* name : {"RightKnee", "LeftKnee", "RightPalm", "LeftPalm", "RightFingerTip", "LeftFingerTip"}) {
    EXPECT_EQ(r.summary.contacts_started[static_cast<std::size_t>(d.find_site(name))], 0) << name;
  }
}

TEST(ContactDetector, WalkWithADroppedOutFootSensor) {
  // The right foot's estimate is NaN for 0.4 s in the middle of the clip: its heel is never in contact then, the
  // drop-out is counted, every other site is unaffected and the heel is detected again afterwards.
  Perturbation p;
  p.dropout_segment = "RightFoot";
  p.dropout_start_s = 1.0;
  p.dropout_end_s = 1.4;
  const WalkRun r = run_walk(p);
  print("walk, right foot dropped out 1.0-1.4 s", r);
  EXPECT_EQ(r.summary.invalid_site_frames, 48);  // 0.4 s at 120 Hz, one site (RightHeel) on the foot
  ContactDetector d(walk().model(), {});
  const std::size_t heel = static_cast<std::size_t>(d.find_site("RightHeel"));
  for (const ContactPhase& ph : r.summary.phases) {
    if (ph.site != static_cast<int>(heel)) continue;
    const bool overlaps = ph.start < at(1.4) && (!ph.end.is_valid() || ph.end > at(1.0));
    if (overlaps) {
      EXPECT_LE(ph.end, at(1.0 + 0.5 / kRateHz)) << "a heel contact lasted into the drop-out";
    }
  }
  EXPECT_GT(r.toe.precision(), 0.85);  // the toes are on the toe segments: as without the drop-out
  EXPECT_GT(r.toe.recall(), 0.80);
  EXPECT_GT(r.heel.precision(), 0.85);  // only the heel's recall suffers (it is lost during the drop-out)
}

TEST(ContactDetector, WalkWithHeightDriftAndVelocityNoise) {
  // A realistic inertial estimate: the whole body drifts up 5 cm over the clip and every velocity has 0.05 m/s of
  // white noise per axis. Relative heights (to the lowest landmark) make the height drift irrelevant; the noise
  // (0.09 m/s in speed) is well below the speed scale (0.3 m/s, where L = 1/2).
  const WalkRun truth = run_walk();
  Perturbation p;
  p.height_drift_m = 0.05;
  p.velocity_noise_mps = 0.05;
  const WalkRun r = run_walk(p);
  print("walk, drift 5 cm + velocity noise 0.05 m/s", r);
  // Regression guards: at most a few points below the noise-free run (noise moves the speed crossings by a frame).
  EXPECT_GT(r.heel.precision(), 0.80);
  EXPECT_GT(r.heel.recall(), 0.75);
  EXPECT_GT(r.toe.precision(), 0.80);
  EXPECT_GT(r.toe.recall(), 0.75);
  EXPECT_GT(r.heel.recall(), truth.heel.recall() - 0.1);
  EXPECT_GT(r.toe.recall(), truth.toe.recall() - 0.1);
  // The floor was learnt from contacts and follows the drift slowly: between the first contact's height and the
  // drifted one (0.05 m at the end), never below the true floor by more than the clip's tilt (a few cm).
  ASSERT_TRUE(r.floor_m.has_value());
  ASSERT_TRUE(truth.floor_m.has_value());
  EXPECT_GT(*r.floor_m, *truth.floor_m - 0.005);
  EXPECT_LT(*r.floor_m, *truth.floor_m + 0.05 + 0.005);
}

// The floor of flat_floor: fixed at the first contact's height by default, whatever the estimate's height does (the
// estimate drifts 5 cm up here); with floor_tau_s > 0 it follows the sites in contact.
TEST(ContactDetector, TheFloorIsFixedByDefaultAndFollowsOnlyWithATimeConstant) {
  Perturbation p;
  p.height_drift_m = 0.05;
  const WalkRun exact = run_walk();
  const WalkRun fixed = run_walk(p);
  ASSERT_TRUE(exact.floor_m.has_value());
  ASSERT_TRUE(fixed.floor_m.has_value());
  EXPECT_NEAR(*fixed.floor_m, *exact.floor_m, 1e-9);  // the first contact is at t = 0, before any drift
  ContactDetectorConfig follow_config;
  follow_config.params.floor_tau_s = 10.0;
  const WalkRun follow = run_walk(p, follow_config);
  ASSERT_TRUE(follow.floor_m.has_value());
  // Over the ~6 s clip a 10 s time constant follows a quarter of the 5 cm ramp: clearly above the fixed floor,
  // below the drifted height.
  EXPECT_GT(*follow.floor_m, *fixed.floor_m + 0.005);
  EXPECT_LT(*follow.floor_m, *fixed.floor_m + 0.05);
}

// ---- synthetic poses ------------------------------------------------------------------------------------------------

// Standing on the floor (z = 0, which the first contact defines), then 0.3 s in the air (free fall: the acceleration
// cue ends every contact), then standing still on a platform 0.25 m up: the feet are contacts again, pinned at their
// own height (raised), while the floor stays at 0; with raised_contacts false the floor term vetoes them (0.25 m
// above a 0.10 m tolerance) and nothing is in contact on the platform.
TEST(ContactDetector, AStillFootAboveTheFloorIsARaisedContactAtItsOwnHeight) {
  for (const bool raised : {true, false}) {
    ContactDetectorConfig config;
    config.params.raised_contacts = raised;
    ContactDetector d(human23(), config);
    int k = 0;
    for (; k < 60; ++k) d.update(at(k / kRateHz), rigid_pose(Vector3d::Zero()));
    const Vector3d falling(0.0, 0.0, -9.81);
    for (; k < 96; ++k) d.update(at(k / kRateHz), rigid_pose(Vector3d(0, 0, 0.5), Vector3d::Zero(), falling));
    EXPECT_EQ(d.frame().in_contact, 0) << raised;  // in the air
    for (; k < 180; ++k) d.update(at(k / kRateHz), rigid_pose(Vector3d(0, 0, 0.25)));
    const ContactFrame& f = d.frame();
    ASSERT_TRUE(f.floor_m.has_value());
    EXPECT_NEAR(*f.floor_m, 0.0, 1e-9);
    for (const char* name : {"RightHeel", "LeftHeel", "RightToeTip", "LeftToeTip"}) {
      const SiteContact& c = f.sites[static_cast<std::size_t>(d.find_site(name))];
      EXPECT_EQ(c.in_contact, raised) << name;
      if (!raised) continue;
      EXPECT_TRUE(c.raised) << name;
      EXPECT_NEAR(c.p_contact_G.z(), 0.25, 1e-9) << name;  // the touch-down point, its height included
      EXPECT_NEAR(c.surface_height_m, 0.25, 1e-9) << name;
    }
  }
}

TEST(ContactDetector, StandingHasAllFourFootLandmarksInContact) {
  ContactDetector d(human23(), {});
  const auto pose = rigid_pose(Vector3d::Zero());
  for (int k = 0; k < 60; ++k) d.update(at(k / kRateHz), pose);
  const ContactFrame& f = d.frame();
  for (const char* name : {"RightHeel", "LeftHeel", "RightToeTip", "LeftToeTip"}) {
    const SiteContact& c = f.sites[static_cast<std::size_t>(d.find_site(name))];
    EXPECT_TRUE(c.in_contact) << name;
    EXPECT_NEAR(c.probability, 1.0, 1e-9) << name;  // at rest on the lowest level: every likelihood is 1
    // The reference pose stands on z = 0 (model::reference_pose): the floor is learnt there.
    EXPECT_NEAR(c.p_contact_G.z(), 0.0, 1e-9) << name;
    EXPECT_NEAR(c.surface_height_m, 0.0, 1e-9) << name;
    EXPECT_NEAR((c.p_contact_G.head<2>() - c.p_G.head<2>()).norm(), 0.0, 1e-9) << name;
  }
  for (const char* name : {"RightKnee", "LeftKnee", "RightPalm", "LeftPalm", "RightFingerTip", "LeftFingerTip"}) {
    EXPECT_FALSE(f.sites[static_cast<std::size_t>(d.find_site(name))].in_contact) << name;
  }
  EXPECT_EQ(f.in_contact, 4);
  ASSERT_TRUE(f.floor_m.has_value());
  EXPECT_NEAR(*f.floor_m, 0.0, 1e-9);
  // One contact each, open, started at the first frame.
  EXPECT_EQ(d.summary().phases.size(), 4u);
  for (const ContactPhase& p : d.summary().phases) {
    EXPECT_EQ(p.start, at(0.0));
    EXPECT_FALSE(p.end.is_valid());
  }
}

// Standing, then a ballistic jump of 0.3 m (take-off speed sqrt(2 g 0.3) = 2.43 m/s, 0.49 s of flight), then
// standing again. Returns per frame the number of sites in contact and whether the body is airborne.
struct JumpTrace {
  std::vector<int> in_contact;
  std::vector<bool> airborne;
};
JumpTrace jump(ContactDetector& d, double start_z, double land_z) {
  const double v0 = std::sqrt(2.0 * kGravity * 0.3);
  // z(t) = start_z + v0 t - g t^2 / 2 until it reaches land_z on the way down.
  const double disc = v0 * v0 + 2.0 * kGravity * (start_z - land_z);
  const double t_flight = (v0 + std::sqrt(disc)) / kGravity;
  JumpTrace tr;
  const double t0 = 1.0;
  for (int k = 0; k / kRateHz < t0 + t_flight + 1.0; ++k) {
    const double t = k / kRateHz;
    std::vector<io::SegmentKinematics> pose;
    bool air = false;
    if (t < t0) {
      pose = rigid_pose(Vector3d(0, 0, start_z));
    } else if (t < t0 + t_flight) {
      const double s = t - t0;
      // Flying forward at 1 m/s too.
      pose = rigid_pose(Vector3d(1.0 * s, 0, start_z + v0 * s - 0.5 * kGravity * s * s),
                        Vector3d(1.0, 0, v0 - kGravity * s), Vector3d(0, 0, -kGravity));
      air = true;
    } else {
      pose = rigid_pose(Vector3d(1.0 * t_flight, 0, land_z));
    }
    tr.in_contact.push_back(d.update(at(t), pose).in_contact);
    tr.airborne.push_back(air);
  }
  return tr;
}

TEST(ContactDetector, JumpFlightPhaseHasNoContact) {
  ContactDetector d(human23(), {});
  const JumpTrace tr = jump(d, 0.0, 0.0);
  int flight_frames = 0;
  for (std::size_t k = 0; k < tr.in_contact.size(); ++k) {
    if (tr.airborne[k]) {
      ++flight_frames;
      // In flight every site moves (>= 1 m/s) and accelerates at g, and the lowest is up to 0.3 m above the
      // learnt floor (at the apex, where the speed is lowest): no contact at any flight frame, the first included
      // (the contacts' minimum duration was long over).
      EXPECT_EQ(tr.in_contact[k], 0) << "frame " << k;
    }
  }
  EXPECT_GT(flight_frames, 50);
  EXPECT_EQ(tr.in_contact[100], 4);        // standing before
  EXPECT_EQ(tr.in_contact.back(), 4);      // landed: the four foot landmarks again
  EXPECT_EQ(d.summary().phases.size(), 8u);  // 4 before, 4 after
}

// Gliding on ice at 8 m/s: the flat floor ends every contact after max_slip (0.1 m: 12 ms); sliding keeps the four
// foot landmarks in contact for the whole glide, their contact points following them at the floor's height.
TEST(ContactDetector, SlidingContactsFollowTheGlide) {
  ContactDetectorConfig sliding;
  sliding.params.scenario = "sliding";
  ContactDetector d(human23(), sliding), flat(human23(), {});
  const Vector3d v(8.0, 0.0, 0.0);  // m/s
  int flat_in_contact = 0;
  for (int k = 0; k < 240; ++k) {
    const double t = k / kRateHz;
    const auto pose = rigid_pose(Vector3d(8.0 * t, 0.0, 0.0), v);
    d.update(at(t), pose);
    flat_in_contact += flat.update(at(t), pose).in_contact;
  }
  const ContactFrame& f = d.frame();
  EXPECT_EQ(f.in_contact, 4);
  for (const char* name : {"RightHeel", "LeftHeel", "RightToeTip", "LeftToeTip"}) {
    const SiteContact& c = f.sites[static_cast<std::size_t>(d.find_site(name))];
    EXPECT_TRUE(c.in_contact) << name;
    EXPECT_NEAR((c.p_contact_G.head<2>() - c.p_G.head<2>()).norm(), 0.0, 1e-9) << name;
    EXPECT_NEAR(c.p_contact_G.z(), 0.0, 1e-9) << name;  // the floor learnt at the first contact
  }
  EXPECT_EQ(d.summary().phases.size(), 4u);  // one contact each, never ended by slip
  // The flat floor ends each contact after 0.1 m (two frames at 8 m/s and 120 Hz) and starts it again: each of the
  // four sites restarts every third frame, 80 times in 2 s; more than 100 phases in all.
  EXPECT_GT(flat.summary().phases.size(), 100u);
  EXPECT_GT(flat_in_contact, 0);
  EXPECT_EQ(d.scenario(), ContactScenario::kSliding);
}

// Contacts off: nothing takes part, nothing is ever in contact, and the model needs no contact site.
TEST(ContactDetector, NoneScenarioNeverReportsAContact) {
  const ContactDetectorConfig none = from_yaml("contacts:\n  scenario: none\n");
  ContactDetector d(human23(), none);
  for (const ContactSite& s : d.sites()) EXPECT_FALSE(s.takes_part) << s.name;
  const auto pose = rigid_pose(Vector3d::Zero());
  for (int k = 0; k < 60; ++k) EXPECT_EQ(d.update(at(k / kRateHz), pose).in_contact, 0);
  EXPECT_TRUE(d.summary().phases.empty());
}

TEST(ContactDetector, HeightScenarioFiresAtTheTableNotAtTheFloor) {
  // A jump from a table (0.75 m) to the floor, with the height scenario: contacts on the table, none on the floor.
  const ContactDetectorConfig c = from_yaml("contacts:\n  scenario: height\n  surface_height_m: 0.75\n");
  ContactDetector d(human23(), c);
  const JumpTrace tr = jump(d, 0.75, 0.0);
  EXPECT_EQ(tr.in_contact[100], 4);  // on the table
  const SiteContact& heel = d.frame().sites[static_cast<std::size_t>(d.find_site("RightHeel"))];
  EXPECT_FALSE(heel.in_contact);
  std::size_t landed = 0;
  for (std::size_t k = 0; k < tr.in_contact.size(); ++k) {
    if (tr.airborne[k]) {
      EXPECT_EQ(tr.in_contact[k], 0) << "frame " << k;
      landed = k + 1;
    }
  }
  for (std::size_t k = landed; k < tr.in_contact.size(); ++k) EXPECT_EQ(tr.in_contact[k], 0) << "frame " << k;
  // The table contacts were at the table height.
  ASSERT_EQ(d.summary().phases.size(), 4u);
  for (const ContactPhase& p : d.summary().phases) EXPECT_TRUE(p.end.is_valid());
  ContactDetector again(human23(), c);
  const ContactFrame& f = again.update(at(0.0), rigid_pose(Vector3d(0, 0, 0.75)));
  EXPECT_NEAR(f.sites[static_cast<std::size_t>(again.find_site("LeftToeTip"))].p_contact_G.z(), 0.75, 1e-12);
  EXPECT_NEAR(f.sites[static_cast<std::size_t>(again.find_site("LeftToeTip"))].surface_height_m, 0.75, 1e-12);
}

TEST(ContactDetector, PointScenarioPinsTheHandToTheBar) {
  // A high bar at the right finger tip of a hanging body (the pose is the reference pose lifted 1 m: arms down,
  // but only the geometry matters); the bar is 1 cm from the finger tip.
  const auto pose = rigid_pose(Vector3d(0, 0, 1.0));
  ContactDetector probe(human23(), {});
  const Vector3d tip = probe.update(at(0), pose).sites[static_cast<std::size_t>(probe.find_site("RightFingerTip"))].p_G;
  ContactDetectorConfig c;
  c.params.scenario = "point";
  c.points = {tip + Vector3d(0, 0, 0.01), Vector3d(10, 10, 2)};
  ContactDetector d(human23(), c);
  for (int k = 0; k < 30; ++k) d.update(at(k / kRateHz), pose);
  const ContactFrame& f = d.frame();
  const SiteContact& hand = f.sites[static_cast<std::size_t>(d.find_site("RightFingerTip"))];
  EXPECT_TRUE(hand.in_contact);
  EXPECT_NEAR((hand.p_contact_G - c.points[0]).norm(), 0.0, 1e-12);  // pinned at the configured point itself
  // The feet (1 m above the floor, far from both points) are not in contact.
  EXPECT_FALSE(f.sites[static_cast<std::size_t>(d.find_site("RightHeel"))].in_contact);
  EXPECT_FALSE(f.sites[static_cast<std::size_t>(d.find_site("LeftFingerTip"))].in_contact);  // 0.3+ m away
}

TEST(ContactDetector, PelvisFixedAlwaysReportsThePelvis) {
  const ContactDetectorConfig c = from_yaml("contacts:\n  scenario: pelvis_fixed\n  landmarks: []\n");
  const sim::MotionTruth& truth = walk();
  ContactDetector d(truth.model(), c);
  const int pelvis = d.find_site("Pelvis");
  ASSERT_GE(pelvis, 0);
  EXPECT_TRUE(d.sites()[static_cast<std::size_t>(pelvis)].fixed);
  std::vector<sim::SegmentState> states;
  std::vector<io::SegmentKinematics> seg;
  Vector3d first = Vector3d::Zero();
  for (int k = 0; k / kRateHz <= truth.t_end_s(); ++k) {
    truth.evaluate(k / kRateHz, states);
    to_kinematics(states, seg);
    const ContactFrame& f = d.update(at(k / kRateHz), seg);
    const SiteContact& p = f.sites[static_cast<std::size_t>(pelvis)];
    ASSERT_TRUE(p.in_contact) << "frame " << k;
    EXPECT_EQ(p.probability, 1.0);
    if (k == 0) first = seg[0].p_G;
    EXPECT_EQ(p.p_contact_G, first);  // fixed in space at its first position
    EXPECT_EQ(f.in_contact, 1);        // landmarks: [] -> nothing else
  }
  EXPECT_EQ(d.summary().contacts_started[static_cast<std::size_t>(pelvis)], 1);
}

TEST(ContactDetector, PelvisFixedAtANamedLandmark) {
  // `fixed` may name a landmark (a saddle point under the pelvis, here the right ASIS); the feet still take part
  // and, standing, touch the (learnt) floor.
  const ContactDetectorConfig c = from_yaml("contacts:\n  scenario: pelvis_fixed\n  fixed: RightASIS\n");
  ContactDetector d(human23(), c);
  const int asis = d.find_site("RightASIS");
  ASSERT_GE(asis, 0);
  EXPECT_TRUE(d.sites()[static_cast<std::size_t>(asis)].fixed);
  EXPECT_EQ(d.find_site("Pelvis"), -1);
  const ContactFrame& f = d.update(at(0.0), rigid_pose(Vector3d::Zero()));
  EXPECT_TRUE(f.sites[static_cast<std::size_t>(asis)].in_contact);
  EXPECT_EQ(f.in_contact, 5);  // the fixed point and the four foot landmarks
}

// ---- bad input ------------------------------------------------------------------------------------------------------

TEST(ContactDetector, NonFiniteInputEndsTheContactAndIsCounted) {
  ContactDetector d(human23(), {});
  const auto pose = rigid_pose(Vector3d::Zero());
  const std::size_t foot = human23().find_segment("RightFoot")->slot();
  const std::size_t heel = static_cast<std::size_t>(d.find_site("RightHeel"));
  const std::size_t toe = static_cast<std::size_t>(d.find_site("RightToeTip"));
  for (int k = 0; k < 30; ++k) d.update(at(k / kRateHz), pose);
  ASSERT_TRUE(d.frame().sites[heel].in_contact);
  auto bad = pose;
  bad[foot].v_G.x() = std::numeric_limits<double>::quiet_NaN();
  const ContactFrame& f = d.update(at(30 / kRateHz), bad);
  EXPECT_FALSE(f.sites[heel].in_contact);
  EXPECT_TRUE(f.sites[heel].just_ended);
  EXPECT_FALSE(f.sites[heel].valid);
  EXPECT_EQ(f.sites[heel].probability, 0.0);
  EXPECT_TRUE(f.sites[toe].in_contact);  // on the toe segment: unaffected
  bad[foot].q_GB = Quaterniond(0, 0, 0, 0);
  bad[foot].v_G.x() = 0.0;
  d.update(at(31 / kRateHz), bad);
  EXPECT_EQ(d.summary().invalid_site_frames, 2);
  // Time going backwards and an invalid time: counted, no crash.
  d.update(at(0.0), pose);
  d.update(Timestamp::invalid(), pose);
  EXPECT_EQ(d.summary().time_errors, 2);
  // The input recovers: the heel is in contact again.
  d.update(at(1.0), pose);
  EXPECT_TRUE(d.frame().sites[heel].in_contact);
  // A wrong segment count is a programming error.
  EXPECT_THROW(d.update(at(2.0), std::span<const io::SegmentKinematics>(pose.data(), 3)), std::invalid_argument);
}

// ---- force evidence (pressure insoles through BodyAidingHost::report_contact) ------------------------------------

ContactEvidence evidence(const char* segment, double t_s, ForceState state, const Vector3d& cop_B) {
  ContactEvidence e;
  e.segment = *human23().find_segment(segment);
  e.t = at(t_s);
  e.state = state;
  e.force_N = state == ForceState::kStance ? 600.0 : 0.0;
  e.cop_B = cop_B;
  return e;
}

// Where a site is in the frame of segment `seg` for a pose (what the detector measures the CoP distance in).
Vector3d site_in(const std::vector<io::SegmentKinematics>& pose, const ContactDetector& d, const char* site,
                 const char* seg) {
  const ContactSite& s = d.sites()[static_cast<std::size_t>(d.find_site(site))];
  const io::SegmentKinematics& k = pose[s.segment.slot()];
  const io::SegmentKinematics& f = pose[human23().find_segment(seg)->slot()];
  return f.q_GB.conjugate() * (k.p_G + k.q_GB * s.r_B - f.p_G);
}

// In free fall (|a| = g: L = 0.06 < p_on) the kinematics see no contact; a stance report of the right foot makes
// the site nearest its centre of pressure a contact (P = 1), and only that one (the toe tip is 0.2 m from a CoP
// at the heel, beyond cop_radius_m); when the CoP moves to the toe, the toe tip takes over and the heel, back on
// its kinematics, ends after the minimum duration.
TEST(ContactDetector, ForceStanceMakesTheSiteNearestTheCopAContact) {
  ContactDetector d(human23(), {});
  const auto pose = rigid_pose(Vector3d::Zero(), Vector3d(1.0, 0.0, 0.0), Vector3d(0.0, 0.0, -kGravity));
  const std::size_t heel = static_cast<std::size_t>(d.find_site("RightHeel"));
  const std::size_t toe = static_cast<std::size_t>(d.find_site("RightToeTip"));
  const std::size_t left_heel = static_cast<std::size_t>(d.find_site("LeftHeel"));
  for (int k = 0; k < 10; ++k) EXPECT_EQ(d.update(at(k / kRateHz), pose).in_contact, 0);
  const Vector3d cop_heel = site_in(pose, d, "RightHeel", "RightFoot");
  const Vector3d cop_toe = site_in(pose, d, "RightToeTip", "RightFoot");
  ASSERT_GT((cop_toe - cop_heel).norm(), 0.15);  // human23: heel to toe tip ~0.25 m
  for (int k = 10; k < 20; ++k) {
    const double t = k / kRateHz;
    const ContactEvidence e[] = {evidence("RightFoot", t, ForceState::kStance, cop_heel + Vector3d(0.01, 0, 0))};
    const ContactFrame& f = d.update(at(t), pose, e);
    EXPECT_TRUE(f.sites[heel].in_contact) << k;
    EXPECT_EQ(f.sites[heel].probability, 1.0);
    EXPECT_EQ(f.sites[heel].force, ForceState::kStance);
    EXPECT_FALSE(f.sites[toe].in_contact) << k;
    EXPECT_LT(f.sites[toe].probability, 0.1);  // its kinematic P (free fall)
    EXPECT_EQ(f.sites[toe].force, ForceState::kUndecided);
    EXPECT_FALSE(f.sites[left_heel].in_contact);  // the other foot: kinematics
    EXPECT_EQ(f.in_contact, 1);
  }
  // The CoP at the ball of the foot: the toe tip (on the toe segment, a descendant of the foot) is nearest.
  for (int k = 20; k < 50; ++k) {
    const double t = k / kRateHz;
    const ContactEvidence e[] = {evidence("RightFoot", t, ForceState::kStance, cop_toe - Vector3d(0.02, 0, 0))};
    const ContactFrame& f = d.update(at(t), pose, e);
    EXPECT_TRUE(f.sites[toe].in_contact) << k;
    EXPECT_EQ(f.sites[toe].force, ForceState::kStance);
    // The heel's contact (started at frame 10) lasts min_duration_s (0.1 s = 12 frames), then its P (0.06) ends it.
    if (k >= 23) {
      EXPECT_FALSE(f.sites[heel].in_contact) << k;
    }
  }
  EXPECT_EQ(d.summary().force_stance_frames, 40);
  // cop_radius_m: with 0.3 m both sites of the foot are within reach of a mid-foot CoP.
  ContactDetectorConfig wide;
  wide.params.cop_radius_m = 0.3;
  ContactDetector w(human23(), wide);
  const ContactEvidence e[] = {evidence("RightFoot", 0.0, ForceState::kStance, 0.5 * (cop_heel + cop_toe))};
  const ContactFrame& f = w.update(at(0.0), pose, e);
  EXPECT_TRUE(f.sites[heel].in_contact);
  EXPECT_TRUE(f.sites[toe].in_contact);
}

// Standing, every foot site is in contact; a swing report of the right foot (its load below stance_off) ends the
// right heel's and toe tip's contacts at once (no minimum duration) and keeps them off; the left foot stays.
TEST(ContactDetector, ForceSwingForbidsTheFootsContacts) {
  ContactDetector d(human23(), {});
  const auto pose = rigid_pose(Vector3d::Zero());
  const std::size_t heel = static_cast<std::size_t>(d.find_site("RightHeel"));
  const std::size_t toe = static_cast<std::size_t>(d.find_site("RightToeTip"));
  for (int k = 0; k < 30; ++k) d.update(at(k / kRateHz), pose);
  ASSERT_EQ(d.frame().in_contact, 4);
  for (int k = 30; k < 60; ++k) {
    const double t = k / kRateHz;
    const ContactEvidence e[] = {evidence("RightFoot", t - 0.004, ForceState::kSwing, Vector3d::Zero())};
    const ContactFrame& f = d.update(at(t), pose, e);
    EXPECT_FALSE(f.sites[heel].in_contact) << k;
    EXPECT_FALSE(f.sites[toe].in_contact) << k;
    EXPECT_EQ(f.sites[heel].probability, 0.0);
    EXPECT_EQ(f.sites[toe].force, ForceState::kSwing);
    if (k == 30) {
      EXPECT_TRUE(f.sites[heel].just_ended && f.sites[toe].just_ended);
    }
    EXPECT_EQ(f.in_contact, 2);  // the left heel and toe tip
  }
  EXPECT_EQ(d.summary().force_swing_frames, 30);
}

// Evidence that is stale (older than force_timeout_s: a dropout, a stopped stream), ahead of the frame or
// undecided (a load between the thresholds) leaves the kinematics to decide: the standing contacts stay, counted.
TEST(ContactDetector, StaleOrUndecidedForceFallsBackToTheKinematics) {
  ContactDetector d(human23(), {});
  const auto pose = rigid_pose(Vector3d::Zero());
  for (int k = 0; k < 30; ++k) d.update(at(k / kRateHz), pose);
  ASSERT_EQ(d.frame().in_contact, 4);
  const double t = 30 / kRateHz;
  const ContactEvidence stale[] = {evidence("RightFoot", t - 0.15, ForceState::kSwing, Vector3d::Zero())};
  EXPECT_EQ(d.update(at(t), pose, stale).in_contact, 4);
  const double t2 = 31 / kRateHz;
  const ContactEvidence ahead[] = {evidence("RightFoot", t2 + 0.01, ForceState::kSwing, Vector3d::Zero())};
  EXPECT_EQ(d.update(at(t2), pose, ahead).in_contact, 4);
  const double t3 = 32 / kRateHz;
  const ContactEvidence undecided[] = {evidence("RightFoot", t3, ForceState::kUndecided, Vector3d::Zero())};
  const ContactFrame& f = d.update(at(t3), pose, undecided);
  EXPECT_EQ(f.in_contact, 4);
  for (const SiteContact& c : f.sites) EXPECT_EQ(c.force, ForceState::kUndecided);
  EXPECT_EQ(d.summary().force_stale_frames, 2);
  EXPECT_EQ(d.summary().force_undecided_frames, 1);
  EXPECT_EQ(d.summary().force_swing_frames, 0);
  // A fresh swing report just inside the time-out still counts.
  const double t4 = 33 / kRateHz;
  const ContactEvidence fresh[] = {evidence("RightFoot", t4 - 0.099, ForceState::kSwing, Vector3d::Zero())};
  EXPECT_EQ(d.update(at(t4), pose, fresh).in_contact, 2);
  // Evidence for a segment the model lacks is a programming error.
  ContactEvidence bad = fresh[0];
  bad.segment = model::SegmentIndex(99);
  EXPECT_THROW(d.update(at(1.0), pose, std::span<const ContactEvidence>(&bad, 1)), std::invalid_argument);
}

// A stance report without a centre of pressure (NaN): the lowest site of the foot is the contact.
TEST(ContactDetector, ForceStanceWithoutCopTakesTheLowestSite) {
  ContactDetector d(human23(), {});
  auto pose = rigid_pose(Vector3d::Zero(), Vector3d::Zero(), Vector3d(0.0, 0.0, -kGravity));
  // Heel up: the right foot and toe pitched 20 deg about the ankle's right axis (B's z; negative: toes down).
  const std::size_t foot = human23().find_segment("RightFoot")->slot();
  const std::size_t toe_seg = human23().find_segment("RightToe")->slot();
  const Quaterniond pitch(Eigen::AngleAxisd(-20.0 * std::numbers::pi / 180.0, pose[foot].q_GB * Vector3d::UnitZ()));
  pose[toe_seg].p_G = pose[foot].p_G + pitch * (pose[toe_seg].p_G - pose[foot].p_G);
  pose[foot].q_GB = pitch * pose[foot].q_GB;
  pose[toe_seg].q_GB = pitch * pose[toe_seg].q_GB;
  const ContactEvidence e[] = {
      evidence("RightFoot", 0.0, ForceState::kStance, Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()))};
  const ContactFrame& f = d.update(at(0.0), pose, e);
  const SiteContact& heel = f.sites[static_cast<std::size_t>(d.find_site("RightHeel"))];
  const SiteContact& toe = f.sites[static_cast<std::size_t>(d.find_site("RightToeTip"))];
  ASSERT_LT(toe.p_G.z(), heel.p_G.z() - 0.02);  // the pitch put the toe tip lowest
  EXPECT_TRUE(toe.in_contact);
  EXPECT_FALSE(heel.in_contact);
}

// Stale evidence changes nothing: over the whole walk, every probability and decision equals the run without
// evidence bit for bit (what makes a recording without insoles process as before).
TEST(ContactDetector, StaleEvidenceLeavesTheWalkBitIdentical) {
  const sim::MotionTruth& truth = walk();
  ContactDetector plain(truth.model(), {});
  ContactDetector with(truth.model(), {});
  std::vector<sim::SegmentState> states;
  std::vector<io::SegmentKinematics> seg;
  for (int k = 0; k / kRateHz <= truth.t_end_s(); ++k) {
    const double t = k / kRateHz;
    truth.evaluate(t, states);
    to_kinematics(states, seg);
    const ContactEvidence e[] = {evidence("RightFoot", t - 0.2, ForceState::kSwing, Vector3d::Zero()),
                                 evidence("LeftFoot", t - 0.5, ForceState::kStance, Vector3d::Zero())};
    const ContactFrame& a = plain.update(at(t), seg);
    const ContactFrame& b = with.update(at(t), seg, e);
    ASSERT_EQ(a.in_contact, b.in_contact) << k;
    for (std::size_t i = 0; i < a.sites.size(); ++i) {
      ASSERT_EQ(a.sites[i].probability, b.sites[i].probability) << k << " " << i;
      ASSERT_EQ(a.sites[i].in_contact, b.sites[i].in_contact) << k << " " << i;
      ASSERT_EQ(a.sites[i].p_contact_G, b.sites[i].p_contact_G) << k << " " << i;
    }
  }
  EXPECT_GT(with.summary().force_stale_frames, 600);  // two per frame
}

TEST(ContactDetector, YamlKeysLoad) {
  const ContactDetectorConfig c = from_yaml(
      "contacts:\n"
      "  scenario: point\n"
      "  p_on: 0.7\n"
      "  p_off: 0.2\n"
      "  min_duration_s: 0.05\n"
      "  speed_scale_mps: 0.4\n"
      "  landmarks: [RightFingerTip, LeftFingerTip, RightPalm]\n"
      "  points: [[0, 0, 2.5], [0, -0.4, 2.5]]\n");
  EXPECT_EQ(c.scenario(), ContactScenario::kPoint);
  EXPECT_EQ(c.params.p_on, 0.7);
  EXPECT_EQ(c.params.p_off, 0.2);
  EXPECT_EQ(c.params.min_duration_s, 0.05);
  EXPECT_EQ(c.params.speed_scale_mps, 0.4);
  ASSERT_TRUE(c.landmarks.has_value());
  EXPECT_EQ(c.landmarks->size(), 3u);
  ASSERT_EQ(c.points.size(), 2u);
  EXPECT_EQ(c.points[1], Vector3d(0, -0.4, 2.5));
  ContactDetector d(human23(), c);
  int taking_part = 0;
  for (const ContactSite& s : d.sites()) taking_part += s.takes_part;
  EXPECT_EQ(taking_part, 3);
  // Defaults when the section is absent.
  const ContactDetectorConfig none = from_yaml("other: 1\n");
  EXPECT_EQ(none.scenario(), ContactScenario::kFlatFloor);
  EXPECT_FALSE(none.landmarks.has_value());
  // The schema dump loads back (every key documented with its unit and default).
  std::ostringstream os;
  contact_detector_schema().dump(ContactDetectorParams{}, os);
  EXPECT_NE(os.str().find("speed_scale_mps"), std::string::npos);
}

// Expects a ConfigError whose message starts with "body.yaml:LINE:" and names `key`.
void expect_config_error(const std::string& text, int line, const std::string& key, bool at_construction = false) {
  try {
    const ContactDetectorConfig c = from_yaml(text);
    if (!at_construction) ADD_FAILURE() << "no error for:\n" << text;
    ContactDetector d(human23(), c);
    ADD_FAILURE() << "no error at construction for:\n" << text;
  } catch (const config::ConfigError& e) {
    EXPECT_EQ(e.file(), "body.yaml") << e.what();
    EXPECT_EQ(e.line(), line) << e.what();
    EXPECT_EQ(e.key(), key) << e.what();
    EXPECT_NE(std::string(e.what()).find("body.yaml:" + std::to_string(line) + ":"), std::string::npos) << e.what();
  }
}

TEST(ContactDetector, BadYamlNamesFileLineAndKey) {
  expect_config_error("contacts:\n  p_onn: 0.5\n", 2, "contacts.p_onn");                 // unknown key
  expect_config_error("contacts:\n  scenario: floor\n", 2, "contacts.scenario");          // not an allowed value
  expect_config_error("contacts:\n  p_on: 1.5\n", 2, "contacts.p_on");                    // out of range
  expect_config_error("contacts:\n  speed_scale_mps: fast\n", 2, "contacts.speed_scale_mps");  // wrong type
  expect_config_error("contacts:\n  p_on: 0.3\n  p_off: 0.5\n", 3, "contacts.p_off");     // no hysteresis
  expect_config_error("contacts:\n  p_on: 0.5\n  scenario: point\n", 3, "contacts.points");  // no points
  expect_config_error("contacts:\n  scenario: point\n  points: [[0, 1]]\n", 3, "contacts.points[0]");
  expect_config_error("contacts:\n  p_on: 0.5\n  scenario: height\n", 3, "contacts.surface_height_m");
  expect_config_error("contacts:\n  landmarks: RightHeel\n", 2, "contacts.landmarks");   // not a list
  expect_config_error("contacts:\n  landmarks: [RightHeel, RightHeel]\n", 2, "contacts.landmarks[1]");
  // Names resolve against the model when the detector is built, still at the line they were written on.
  expect_config_error("contacts:\n  landmarks:\n    - RightHeel\n    - RightHeal\n", 4, "contacts.landmarks[1]", true);
  expect_config_error("contacts:\n  scenario: pelvis_fixed\n  fixed: Pelvs\n", 3, "contacts.fixed", true);
}

}  // namespace
}  // namespace kt::body
