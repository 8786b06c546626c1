#include "engine/body/calibration.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "config/config.h"
#include "engine/math/so3.h"
#include "io/recording.h"
#include "sim/simulation.h"
#include "tests/testing/temp_dir_test.h"
#include "tests/testing/human23.h"

namespace kt::body {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

constexpr double kDeg = M_PI / 180.0;
const std::string kWalk = std::string(KINETRACK_SOURCE_DIR) + "/data/mocap/cmu_02_01_walk.bvh";

// The bundled walk with a full-body suit of Xsens MTx sensors (3 deg random misalignment, 1 cm offsets), in the
// default (clean lab) scene, written to the test's scratch folder.
class CalibrationSimTest : public test::TempDirTest {
 protected:
  struct Sim {
    io::RecordingContents rec;
    std::map<std::string, Quaterniond> q_BS_true;  // by site
  };
  Sim simulate(const std::string& pose, const std::string& overrides = "", std::uint64_t seed = 11,
               const std::string& scene = "") {
    const std::string suit = write("suit.yaml",
                                   "model: human23\nsensors: full_body\nrate_hz: 120\nerror_preset: xsens_mtx\n"
                                   "mounting:\n  offset_sigma_m: 0.01\n  misalignment_sigma_deg: 3.0\n" +
                                       overrides);
    sim::SimulationSpec spec;
    spec.motion_path = kWalk;
    spec.suit = suit;
    spec.seed = seed;
    spec.created = "2026-01-01T00:00:00Z";
    spec.session.calibration_pose = pose;
    spec.scene = scene;
    const std::string rec = path("rec.ktr"), truth = path("truth.ktr");
    sim::simulate(spec, rec, truth);
    Sim s;
    s.rec = io::read_all_imu(rec);
    const io::RecordingReader t(truth);
    for (const nlohmann::json& e : t.header().suit.at("sensors")) {
      const std::vector<double> q = e.at("q_BS").get<std::vector<double>>();
      s.q_BS_true[e.at("site").get<std::string>()] = Quaterniond(q[0], q[1], q[2], q[3]).normalized();
    }
    return s;
  }
  static model::SkeletonModel model_of(const io::RecordingContents& rec) {
    return model_for_recording(rec.header, model::default_model_path("human23"));
  }
  // Alignment error angle(q_BS_est^-1 q_BS_true) per site (rad).
  static std::map<std::string, double> errors(const CalibrationResult& r, const Sim& s) {
    std::map<std::string, double> e;
    for (const SensorCalibration& c : r.sensors) {
      e[c.alignment.site] = math::angle(c.alignment.q_BS.conjugate() * s.q_BS_true.at(c.alignment.site));
    }
    return e;
  }
};

double max_of(const std::map<std::string, double>& m) {
  double x = 0.0;
  for (const auto& [k, v] : m) x = std::max(x, v);
  return x;
}
double rms_of(const std::map<std::string, double>& m) {
  double s = 0.0;
  for (const auto& [k, v] : m) s += v * v;
  return std::sqrt(s / static_cast<double>(m.size()));
}
bool mentions(const std::vector<std::string>& reasons, const std::string& what) {
  for (const std::string& r : reasons) {
    if (r.find(what) != std::string::npos) return true;
  }
  return false;
}

TEST_F(CalibrationSimTest, NPoseRecoversTheTrueMounting9D) {
  const Sim s = simulate("npose");
  const model::SkeletonModel model = model_of(s.rec);
  const CalibrationResult r = calibrate_recording(model, s.rec);
  ASSERT_EQ(r.sensors.size(), 17u);
  EXPECT_TRUE(r.magnetometer);
  EXPECT_EQ(r.window.pose, CalibrationPose::kNPose);
  const std::map<std::string, double> e = errors(r, s);
  std::printf("npose 9D: max %.3f deg, RMS %.3f deg\n%s", max_of(e) / kDeg, rms_of(e) / kDeg,
              r.quality.text().c_str());
  // The simulator's N-pose is exact; what remains is the subject's heading psi, shared by every sensor: the
  // robust mean of 17 heading priors, each off by its sensor's random yaw misalignment (3 deg per axis): its
  // standard error is about 3 / sqrt(17) = 0.75 deg, so 3 sigma 2.2 deg; per sensor the static TRIAD adds about
  // 0.3 deg (MTx bias and noise). Measured over seeds 1..6 and 11: max 0.8..2.2 deg, RMS 0.5..1.3 deg.
  EXPECT_LT(max_of(e), 3.5 * kDeg);
  EXPECT_LT(rms_of(e), 2.0 * kDeg);
  EXPECT_EQ(r.quality.grade, "good") << r.quality.text();
  EXPECT_EQ(r.quality.heading_sensors, 17);
  EXPECT_TRUE(r.quality.missing.empty());
  // Every sensor was still: what remains of MTx white noise (0.1 deg/s/sqrt(Hz)) in 0.1 s means is about
  // 0.1 / sqrt(0.1 s) * sqrt(3 axes) = 0.55 deg/s = 0.0096 rad/s (measured 0.010..0.016); bound 0.03, under the
  // default still_gyr_good 0.05. Accelerometer: measured 0.014 m/s^2; bound 0.05.
  for (const SensorQuality& q : r.quality.sensors) {
    EXPECT_LT(q.gyr_rms, 0.03) << q.name;
    EXPECT_LT(q.acc_std, 0.05) << q.name;
  }
  // The JSON report carries every sensor and the body dimensions, with the measured arm span marked.
  const nlohmann::json j = r.quality.to_json();
  EXPECT_EQ(j.at("sensors").size(), 17u);
  EXPECT_EQ(j.at("mode"), "9d");
  bool arm_span = false;
  for (const nlohmann::json& d : j.at("dimensions")) {
    if (d.at("name") == "arm_span") arm_span = d.at("source") == "measured";
  }
  EXPECT_TRUE(arm_span);
  // The alignments drive a BodyLayout.
  const BodyLayout layout(model, r.alignments());
  EXPECT_EQ(layout.sensor_count(), 17);
}

TEST_F(CalibrationSimTest, TPoseRecoversTheTrueMounting9D) {
  const Sim s = simulate("tpose");
  const CalibrationResult r = calibrate_recording(model_of(s.rec), s.rec);
  EXPECT_EQ(r.window.pose, CalibrationPose::kTPose);
  const std::map<std::string, double> e = errors(r, s);
  std::printf("tpose 9D: max %.3f deg, RMS %.3f deg\n", max_of(e) / kDeg, rms_of(e) / kDeg);
  // The same error budget as the N-pose (the simulator's T-pose is exact too).
  EXPECT_LT(max_of(e), 3.5 * kDeg);
  EXPECT_LT(rms_of(e), 2.0 * kDeg);
  EXPECT_EQ(r.quality.grade, "good") << r.quality.text();
  // Calibrating the T-pose recording as if it were an N-pose puts the arms' gravity 90 deg off: poor, named.
  CalibrationWindow wrong = r.window;
  wrong.pose = CalibrationPose::kNPose;
  const CalibrationResult bad = calibrate_recording(model_of(s.rec), s.rec, {}, {}, wrong);
  EXPECT_EQ(bad.quality.grade, "poor");
  EXPECT_TRUE(mentions(bad.quality.reasons, "imu_RightUpperArm: measured gravity is 9"));
}

// A sensor upside down (180 deg about its x axis). On the foot (x forward) gravity flips; on the forearm (x along
// the segment, vertical in the N-pose) gravity cannot see it, but the heading does (9D). Both are named, the grade
// is poor, and the 9D calibration still measures the true mounting.
TEST_F(CalibrationSimTest, UpsideDownSensorsAreFlagged) {
  const Sim s = simulate("npose",
                         "  overrides:\n    RightFoot: {misalignment_deg: [180, 0, 0]}\n"
                         "    LeftForeArm: {misalignment_deg: [180, 0, 0]}\n");
  const CalibrationResult r = calibrate_recording(model_of(s.rec), s.rec);
  EXPECT_EQ(r.quality.grade, "poor");
  EXPECT_TRUE(mentions(r.quality.reasons, "imu_RightFoot: measured gravity is 180 deg"));
  EXPECT_TRUE(mentions(r.quality.reasons, "imu_LeftForeArm: its heading is 1"));
  // No other sensor is downgraded, and the two are left out of the heading.
  for (const SensorQuality& q : r.quality.sensors) {
    const bool flipped = q.site == "RightFoot" || q.site == "LeftForeArm";
    EXPECT_EQ(q.grade, flipped ? "poor" : "good") << q.name;
    if (flipped) { EXPECT_EQ(q.heading_weight, 0.0) << q.name; }
    if (q.site == "LeftForeArm") { EXPECT_GT(std::abs(q.heading_residual), 170.0 * kDeg); }
  }
  const std::map<std::string, double> e = errors(r, s);
  EXPECT_LT(max_of(e), 3.5 * kDeg);  // as in the clean N-pose: psi is robust to the two outliers
}

// The N-pose on the steel floor (sim/scenes/steel_floor.yaml: 10-20 uT at the feet, about 1 uT at the pelvis): the
// sensors whose field is off the others' in magnitude or dip (the feet, a shank) are left out of the body's heading
// and take its heading as their mounting's, instead of absorbing their field's 30-50 deg into the alignment (the
// field's heading is that far from the body's). What remains of their alignment error is their true yaw
// misalignment (3 deg per axis: 3 sigma 9 deg); the body's own heading error (the field turned at the calibration
// spot, about 6 deg here, undetectable at the pelvis: 0.6 % and 0.3 deg off) is common to every sensor and so not
// in the alignments. The others see 1-2 uT at arm and leg height, a few degrees of turned TRIAD heading (measured,
// seed 11: at most 4.3 deg; the left-out ones at most 2.5 deg).
TEST_F(CalibrationSimTest, SensorsInADisturbedFieldGiveNoHeading) {
  const std::string steel = std::string(KINETRACK_SOURCE_DIR) + "/sim/scenes/steel_floor.yaml";
  const Sim s = simulate("npose", "", 11, steel);
  const CalibrationResult r = calibrate_recording(model_of(s.rec), s.rec);
  const std::map<std::string, double> e = errors(r, s);
  std::printf("steel floor: %s", r.quality.text().c_str());
  int excluded = 0;
  for (std::size_t i = 0; i < r.sensors.size(); ++i) {
    const SensorCalibration& c = r.sensors[i];
    const SensorQuality& q = r.quality.sensors[i];
    const bool off = std::abs(q.mag_norm_ratio - 1.0) > CalibrationParams{}.mag_norm_tolerance ||
                     std::abs(q.mag_dip_deviation) > CalibrationParams{}.mag_dip_tolerance_deg * kDeg;
    EXPECT_EQ(c.field_consistent, !off) << q.name;
    if (off) {
      ++excluded;
      EXPECT_EQ(q.heading_weight, 0.0) << q.name;
      EXPECT_TRUE(mentions(q.reasons, "left out of the body's heading")) << q.name;
    }
    std::printf("  %-18s alignment error %.2f deg%s\n", q.name.c_str(), e.at(c.alignment.site) / kDeg,
                off ? " (left out)" : "");
  }
  EXPECT_GE(excluded, 2);
  EXPECT_EQ(r.quality.heading_sensors, 17 - excluded);
  for (const SensorCalibration& c : r.sensors) {
    EXPECT_LT(e.at(c.alignment.site), (c.field_consistent ? 6.0 : 10.0) * kDeg) << c.alignment.site;
  }
}

// 6D: the magnetometer removed from every sample. The heading is arbitrary but common; the alignment's tilt (the
// segment's up axis Y_B in S) is still measured, and the rotation about the vertical is the nominal mounting's.
TEST_F(CalibrationSimTest, SixDGivesTheTiltWithACommonArbitraryHeading) {
  Sim s = simulate("npose");
  for (io::ImuStreamSamples& st : s.rec.imu) {
    for (ImuSample& x : st.samples) {
      x.m_S.setConstant(std::numeric_limits<double>::quiet_NaN());
      x.has_mag = false;
    }
  }
  const model::SkeletonModel model = model_of(s.rec);
  const CalibrationResult r = calibrate_recording(model, s.rec);
  EXPECT_FALSE(r.magnetometer);
  EXPECT_NE(r.quality.grade, "poor") << r.quality.text();
  EXPECT_TRUE(mentions(r.quality.notes, "6D"));
  double worst_tilt = 0.0, worst_yaw = 0.0;
  for (const SensorCalibration& c : r.sensors) {
    const Quaterniond& q_true = s.q_BS_true.at(c.alignment.site);
    const Vector3d y_est = c.alignment.q_BS.conjugate() * Vector3d::UnitY();
    const Vector3d y_true = q_true.conjugate() * Vector3d::UnitY();
    worst_tilt = std::max(worst_tilt, std::acos(std::clamp(y_est.dot(y_true), -1.0, 1.0)));
    // The rotation about Y_B left is the nominal one: est and nominal differ by a tilt only.
    const model::SensorSite& site = model.sensor_site(*model.find_sensor_site(c.alignment.site));
    const Vector3d d = math::log_quat(c.alignment.q_BS * site.q_BS_nominal.conjugate());
    worst_yaw = std::max(worst_yaw, std::abs(d.y()));
    // Every sensor's pose orientation is in the common frame: with its calibrated q_BS it faces psi.
    const Quaterniond q_GB = c.q_GS_pose * c.alignment.q_BS.conjugate();
    const Quaterniond q_GB_pose = pose_orientations(model, CalibrationPose::kNPose, r.heading)[c.alignment.segment.slot()];
    EXPECT_LT(math::angle(q_GB.conjugate() * q_GB_pose), 1e-9) << c.alignment.site;
  }
  std::printf("6D: worst tilt %.3f deg, worst yaw against nominal %.3f deg\n", worst_tilt / kDeg, worst_yaw / kDeg);
  // The tilt error is the accelerometer's (MTx bias 0.02 m/s^2: 0.12 deg) plus the pose's (exact): 0.5 deg bound.
  EXPECT_LT(worst_tilt, 0.5 * kDeg);
  // Tilt-only correction: in the N-pose every segment's Y_B is vertical, so the 6D correction of the nominal
  // mounting is a rotation about a horizontal axis of B and its Y component vanishes (to rounding).
  EXPECT_LT(worst_yaw, 1e-9);
}

TEST_F(CalibrationSimTest, ARecordingWithoutACalibrationPhaseIsAClearError) {
  Sim s = simulate("npose");
  s.rec.events.erase(std::remove_if(s.rec.events.begin(), s.rec.events.end(),
                                    [](const io::RecordingEvent& e) { return e.label == "npose"; }),
                     s.rec.events.end());
  try {
    calibrate_recording(model_of(s.rec), s.rec);
    FAIL() << "expected a CalibrationError";
  } catch (const CalibrationError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("no npose or tpose calibration phase"), std::string::npos) << m;
    EXPECT_NE(m.find("transition"), std::string::npos) << m;  // lists the phases it found
  }
  // A tpose asked of an npose recording: the same error, naming tpose.
  const Sim n = simulate("npose");
  CalibrationParams p;
  p.phase = "tpose";
  EXPECT_THROW(calibrate_recording(model_of(n.rec), n.rec, p), CalibrationError);
}

// A sensor whose samples are all NaN in the pose (dropped out) is reported missing, keeps its nominal alignment and
// makes the grade poor; the others calibrate as before.
TEST_F(CalibrationSimTest, ASensorWithoutDataIsMissingNotACrash) {
  Sim s = simulate("npose");
  for (io::ImuStreamSamples& st : s.rec.imu) {
    if (st.stream.site != "Head") continue;
    for (ImuSample& x : st.samples) {
      x.w_S.setConstant(std::numeric_limits<double>::quiet_NaN());
      x.f_S.setConstant(std::numeric_limits<double>::quiet_NaN());
    }
  }
  const CalibrationResult r = calibrate_recording(model_of(s.rec), s.rec);
  ASSERT_EQ(r.quality.missing.size(), 1u);
  EXPECT_EQ(r.quality.missing[0], "imu_Head");
  EXPECT_EQ(r.quality.grade, "poor");
  EXPECT_EQ(r.alignments().size(), 16u);
  for (const SensorCalibration& c : r.sensors) {
    if (c.alignment.site == "Head") { EXPECT_FALSE(c.calibrated); }
  }
  const std::map<std::string, double> e = errors(r, s);
  for (const auto& [site, err] : e) {
    if (site != "Head") { EXPECT_LT(err, 3.5 * kDeg) << site; }
  }
}

}  // namespace
}  // namespace kt::body

namespace kt::body {
namespace {

// ---- functional forearm axis on synthesised signals --------------------------------------------------------------

using test::human23;

// Exact IMU samples of a sensor with orientation q_GS(t) at rest in translation: w_S by a central difference of
// q_GS (h = 1e-5 s: error ~1e-9 rad/s), f_S = R_SG (0, 0, g), m_S = R_SG m_G.
template <class F>
std::vector<ImuSample> synthesise(F q_GS, double rate_hz, double duration_s) {
  const Vector3d m_G(20.0, 0.0, -43.0);
  std::vector<ImuSample> out;
  const double h = 1e-5;
  for (int k = 0; k <= static_cast<int>(duration_s * rate_hz); ++k) {
    const double t = k / rate_hz;
    const Quaterniond q = q_GS(t);
    ImuSample s;
    s.t = Timestamp::from_seconds(t);
    s.w_S = math::log_quat(q_GS(t - 0.5 * h).conjugate() * q_GS(t + 0.5 * h)) / h;
    s.f_S = q.conjugate() * Vector3d(0.0, 0.0, 9.81);
    s.m_S = q.conjugate() * m_G;
    s.has_mag = true;
    out.push_back(s);
  }
  return out;
}

struct ArmMotion {
  double pronation_amp = 1.2;   // rad, pro/supination about the forearm's Y
  double flexion_amp = 0.0;     // rad, elbow flexion oscillation about Z
  double shoulder_amp = 0.3;    // rad, shoulder flexion of the upper arm about Z
};

struct ArmSignals {
  std::vector<ImuSample> forearm, upper_arm;
  Quaterniond q_BS_forearm_true;
};

ArmSignals arm_signals(const ArmMotion& m) {
  const model::SkeletonModel& model = human23();
  const Quaterniond q_BS_u = model.sensor_site(*model.find_sensor_site("RightUpperArm")).q_BS_nominal;
  // The true forearm mounting: 10 deg about the sensor's z (skin normal) and 4 deg about its y off the nominal.
  const Quaterniond q_BS_f = model.sensor_site(*model.find_sensor_site("RightForeArm")).q_BS_nominal *
                             math::exp_quat(Vector3d(0.0, 4.0 * kDeg, 10.0 * kDeg));
  const auto q_GB_u = [m](double t) {
    return model::q_GB_reference(0.3) * math::exp_quat(Vector3d(0, 0, m.shoulder_amp * std::sin(2 * M_PI * 0.3 * t)));
  };
  const auto q_GB_f = [m, q_GB_u](double t) {
    return q_GB_u(t) * math::exp_quat(Vector3d(0, 0, 1.4 + m.flexion_amp * std::sin(2 * M_PI * 0.7 * t))) *
           math::exp_quat(Vector3d(0, m.pronation_amp * std::sin(2 * M_PI * 0.8 * t), 0));
  };
  ArmSignals s;
  s.q_BS_forearm_true = q_BS_f;
  s.forearm = synthesise([&](double t) { return q_GB_f(t) * q_BS_f; }, 100.0, 8.0);
  s.upper_arm = synthesise([&](double t) { return q_GB_u(t) * q_BS_u; }, 100.0, 8.0);
  return s;
}

const Quaterniond& nominal_forearm() {
  return human23().sensor_site(*human23().find_sensor_site("RightForeArm")).q_BS_nominal;
}

// The quality report carries every sensor's final alignment and its uncertainty proxy; functional calibrations
// listed in the parameters run on the recording and are reported (here a forearm-axis window in the walk, which has
// no pronation: refused with the reason, the alignment kept, the grade lowered to acceptable).
TEST_F(CalibrationSimTest, ReportsAlignmentsAndFunctionalRuns) {
  const Sim s = simulate("npose");
  const model::SkeletonModel model = model_of(s.rec);
  CalibrationResult r = calibrate_recording(model, s.rec);
  for (std::size_t i = 0; i < r.sensors.size(); ++i) {
    const SensorQuality& q = r.quality.sensors[i];
    EXPECT_EQ(q.alignment_source, "npose");
    EXPECT_LT(math::angle(q.q_BS.conjugate() * r.sensors[i].alignment.q_BS), 1e-12);
    // 9D: every axis observed; the proxy is at least the 3 deg pose floor and, for these still sensors with
    // small heading residuals, below 10 deg.
    for (int j = 0; j < 3; ++j) {
      EXPECT_GE(q.alignment_sigma_B(j), 3.0 * kDeg - 1e-9) << q.name;
      EXPECT_LT(q.alignment_sigma_B(j), 10.0 * kDeg) << q.name;
    }
  }
  EXPECT_EQ(r.quality.to_json().at("sensors")[0].at("alignment_sigma_rad").size(), 3u);
  Eigen::Quaterniond before = Eigen::Quaterniond::Identity();
  for (const SensorCalibration& c : r.sensors) {
    if (c.alignment.site == "RightForeArm") before = c.alignment.q_BS;
  }
  CalibrationParams p;
  p.functional.push_back({FunctionalKind::kForearmAxis, "", 6.0, 9.0, "right", ""});
  const std::vector<model::DimensionValue> dims = apply_functional_calibrations(model, s.rec, r, p);
  EXPECT_TRUE(dims.empty());
  ASSERT_EQ(r.quality.forearm_axis.size(), 1u);
  const ForearmAxisReport& f = r.quality.forearm_axis[0];
  EXPECT_EQ(f.sensor.find("RightForeArm") != std::string::npos, true) << f.sensor;
  EXPECT_FALSE(f.result.accepted);
  EXPECT_FALSE(f.result.reason.empty());
  EXPECT_TRUE(mentions(r.quality.reasons, "forearm axis"));
  EXPECT_NE(r.quality.grade, "good");
  EXPECT_NE(r.quality.text().find("forearm axis"), std::string::npos);
  EXPECT_EQ(r.quality.to_json().at("forearm_axis").size(), 1u);
  for (const SensorCalibration& c : r.sensors) {
    if (c.alignment.site == "RightForeArm") {
      EXPECT_LT(math::angle(c.alignment.q_BS.conjugate() * before), 1e-12);
    }
  }
}

TEST(ForearmAxis, PronationSupinationFindsTheLongAxis) {
  const ArmSignals s = arm_signals({});
  const ForearmAxisResult r = calibrate_forearm_axis(s.forearm, s.upper_arm, Timestamp::from_seconds(2.0),
                                                     Timestamp::from_seconds(8.0), nominal_forearm());
  ASSERT_TRUE(r.accepted) << r.reason;
  const Vector3d y_true = s.q_BS_forearm_true.conjugate() * Vector3d::UnitY();
  const double axis_err = std::acos(std::clamp(r.axis_S.dot(y_true), -1.0, 1.0));
  std::printf("forearm axis: error %.3f deg, correction %.2f deg, dominance %.4f, rate %.2f rad/s\n",
              axis_err / kDeg, r.correction / kDeg, r.dominance, r.rate_rms);
  // Exact signals: what is left is the AHRS's relative orientation error while the upper arm swings (its
  // rate enters w_rel through R_SfSu); 0.5 deg bound.
  EXPECT_LT(axis_err, 0.5 * kDeg);
  // The correction undoes the 10 deg / 4 deg mounting error of the long axis (10.8 deg together).
  EXPECT_NEAR(r.correction, math::angle(math::exp_quat(Vector3d(0.0, 4.0 * kDeg, 10.0 * kDeg))), 0.5 * kDeg);
  EXPECT_GT(r.dominance, 0.99);
  // The corrected q_BS maps the segment's Y onto the measured axis, by the smallest change.
  EXPECT_LT((r.q_BS.conjugate() * Vector3d::UnitY() - r.axis_S).norm(), 1e-9);
  EXPECT_NEAR(math::angle(r.q_BS.conjugate() * nominal_forearm()), r.correction, 1e-9);
}

TEST(ForearmAxis, RefusesWindowsWithoutPronation) {
  // Elbow flexion only: the dominant axis is the hinge (Z), 80 deg from Y: refused.
  ArmMotion flex;
  flex.pronation_amp = 0.0;
  flex.flexion_amp = 0.8;
  const ArmSignals f = arm_signals(flex);
  const ForearmAxisResult r = calibrate_forearm_axis(f.forearm, f.upper_arm, Timestamp::from_seconds(2.0),
                                                     Timestamp::from_seconds(8.0), nominal_forearm());
  EXPECT_FALSE(r.accepted);
  EXPECT_NE(r.reason.find("refused"), std::string::npos) << r.reason;
  EXPECT_TRUE(r.q_BS.isApprox(nominal_forearm()));
  // No relative motion at all: too little.
  ArmMotion still;
  still.pronation_amp = 0.0;
  const ArmSignals s = arm_signals(still);
  const ForearmAxisResult q = calibrate_forearm_axis(s.forearm, s.upper_arm, Timestamp::from_seconds(2.0),
                                                     Timestamp::from_seconds(8.0), nominal_forearm());
  EXPECT_FALSE(q.accepted);
  EXPECT_NE(q.reason.find("too little"), std::string::npos) << q.reason;
  // A window outside the data, and NaN samples: no crash, a reason.
  std::vector<ImuSample> nan = s.forearm;
  for (ImuSample& x : nan) x.w_S.setConstant(std::numeric_limits<double>::quiet_NaN());
  EXPECT_FALSE(calibrate_forearm_axis(nan, s.upper_arm, Timestamp::from_seconds(2.0), Timestamp::from_seconds(8.0),
                                      nominal_forearm()).accepted);
  EXPECT_FALSE(calibrate_forearm_axis(s.forearm, s.upper_arm, Timestamp::from_seconds(20.0),
                                      Timestamp::from_seconds(30.0), nominal_forearm()).accepted);
}

// ---- pieces ---------------------------------------------------------------------------------------------------------

TEST(Calibration, ChordalMeanIsSignFreeAndSkipsNaN) {
  std::mt19937 rng(5);
  std::normal_distribution<double> n(0.0, 0.02);
  const Quaterniond q0 = math::exp_quat(Vector3d(0.4, -1.0, 2.0));
  std::vector<Quaterniond> q;
  Vector3d sum = Vector3d::Zero();
  for (int i = 0; i < 200; ++i) {
    const Vector3d d(n(rng), n(rng), n(rng));
    sum += d;
    Quaterniond qi = q0 * math::exp_quat(d);
    if (i % 2 == 1) qi.coeffs() = -qi.coeffs();  // the same rotation
    q.push_back(qi);
  }
  q.push_back(Quaterniond(std::nan(""), 0, 0, 0));
  // For a small spread the chordal mean is q0 Exp(mean d) to second order (0.02^2 rad): 1e-3 rad bound.
  const Quaterniond m = chordal_mean(q);
  EXPECT_LT(math::angle(m.conjugate() * q0 * math::exp_quat(sum / 200.0)), 1e-3);
  EXPECT_TRUE(chordal_mean({}).isApprox(Quaterniond::Identity()));
}

TEST(Calibration, TPoseAbductsTheUpperArms) {
  const std::vector<Quaterniond> n = pose_orientations(human23(), CalibrationPose::kNPose, 0.0);
  const std::vector<Quaterniond> t = pose_orientations(human23(), CalibrationPose::kTPose, 0.0);
  const auto seg = [](const char* s) { return human23().find_segment(s)->slot(); };
  // The right arm's -Y (towards the hand) points right (-Y_G in NWU) and the left arm's left (+Y_G); the hand
  // follows the upper arm; the trunk is unchanged.
  EXPECT_LT((t[seg("RightUpperArm")] * -Vector3d::UnitY() - Vector3d(0, -1, 0)).norm(), 1e-12);
  EXPECT_LT((t[seg("LeftUpperArm")] * -Vector3d::UnitY() - Vector3d(0, 1, 0)).norm(), 1e-12);
  EXPECT_LT((t[seg("RightHand")] * -Vector3d::UnitY() - Vector3d(0, -1, 0)).norm(), 1e-12);
  EXPECT_TRUE(t[seg("Pelvis")].isApprox(n[seg("Pelvis")]));
  EXPECT_TRUE(n[seg("RightUpperArm")].isApprox(model::q_GB_reference(0.0)));
}

TEST(Calibration, WindowFromEvents) {
  using io::EventKind;
  const auto ts = [](double s) { return Timestamp::from_seconds(s); };
  std::vector<io::RecordingEvent> ev = {{ts(0), EventKind::kPhaseStart, "tpose", {}},
                                        {ts(3), EventKind::kPhaseEnd, "tpose", {}}};
  const CalibrationWindow w = find_calibration_window(ev);
  EXPECT_EQ(w.pose, CalibrationPose::kTPose);
  EXPECT_EQ(w.end, ts(3));
  ev.pop_back();
  try {
    find_calibration_window(ev);
    FAIL();
  } catch (const CalibrationError& e) {
    EXPECT_NE(std::string(e.what()).find("never closed"), std::string::npos) << e.what();
  }
  EXPECT_THROW(find_calibration_window({}, "sitting"), CalibrationError);
}

TEST(Calibration, YamlErrorsNameFileLineAndKey) {
  const YAML::Node doc = config::load_string("calibration:\n  still_window_s: 2\n  gravity_poor_deg: 400\n",
                                             "session.yaml");
  CalibrationParams p;
  try {
    calibration_schema().load(doc["calibration"], p, "session.yaml", "calibration");
    FAIL();
  } catch (const config::ConfigError& e) {
    EXPECT_EQ(e.line(), 3);
    EXPECT_EQ(e.key(), "calibration.gravity_poor_deg");
    EXPECT_NE(std::string(e.what()).find("session.yaml:3"), std::string::npos) << e.what();
  }
  EXPECT_DOUBLE_EQ(p.still_window_s, 2.0);
  CalibrationParams q;
  q.gravity_poor_deg = 10.0;  // below gravity_warn_deg 20
  EXPECT_NE(validate(q).find("gravity_poor_deg"), std::string::npos);
  EXPECT_EQ(validate(CalibrationParams{}), "");
}

}  // namespace
}  // namespace kt::body
