// The full-body engine end to end on the virtual suit: the bundled CMU walk simulated, calibrated on its N-pose,
// tracked, and scored against the simulator's truth with eval::evaluate_body.
//
// The figures the tolerances guard (measured when the test was written, this build):
//   ideal sensors, per_sensor covariance: the 17 sensored segments' orientation RMSE 1.23 deg; dense 1.92 deg;
//   Xsens MTx errors with 3 deg random mounting misalignment: 1.29 deg; the forearm out for 1 s: the others 1.26.
// With the dense covariance at 30 Hz as the default (2026-12-13, docs/body_engine.md "The common-mode errors"):
//   ideal sensors 0.594 deg (the default and the explicit dense test alike), MTx 0.741, forearm out 0.609.
// The guards sit at about twice those: a regression of the filter, the calibration or the outputs (a frame late, a
// wrong lever arm, a sign) costs several degrees. Unsensored segments (spine, neck, toes) are inferred by the model
// and are not what these guard.
#include "engine/body/body_processor.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <string>
#include <vector>

#include "eval/body_metrics.h"
#include "io/recording.h"
#include "sim/simulation.h"
#include "tests/testing/temp_dir_test.h"

namespace kt::body {
namespace {

const std::string kWalk = std::string(KINETRACK_SOURCE_DIR) + "/data/mocap/cmu_02_01_walk.bvh";
const std::string kFixtures = std::string(KINETRACK_SOURCE_DIR) + "/tests/engine/body/fixtures/";

// The RMS over the sensored segments of their orientation RMSE (samples are equal per segment).
double sensored_rmse_deg(const eval::BodyMetrics& m, const std::vector<std::string>& sensored) {
  double sum = 0.0;
  int n = 0;
  for (const eval::SegmentMetrics& s : m.segments) {
    if (std::find(sensored.begin(), sensored.end(), s.name) == sensored.end()) continue;
    sum += s.orientation_total_rmse_deg * s.orientation_total_rmse_deg;
    ++n;
  }
  return n ? std::sqrt(sum / n) : std::nan("");
}

class BodyProcessorTest : public test::TempDirTest {
 protected:
  // Simulates the walk with `suit` into rec.ktr / truth.ktr.
  void simulate(const std::string& suit) {
    sim::SimulationSpec spec;
    spec.motion_path = kWalk;
    spec.suit = kFixtures + suit;
    spec.seed = 5;
    spec.created = "2026-01-01T00:00:00Z";
    sim::simulate(spec, path("rec.ktr"), path("truth.ktr"));
  }
  eval::BodyMetrics score(const ProcessResult& r) {
    const io::BodyKinematics truth = io::read_body_kinematics(path("truth.ktr"));
    const model::SkeletonModel model = model::SkeletonModel::load(model::default_model_path("human23"), r.body.body);
    return eval::evaluate_body(truth, r.body, model, {});
  }
  static ProcessOptions options() {
    ProcessOptions o;
    o.declination_deg = 3.0;  // the default scene's (sim/suit/magnetic_environment.h): outputs at true north
    return o;
  }
  const std::vector<std::string> sensored_ = {"Pelvis", "T8", "Head", "RightShoulder", "RightUpperArm",
                                              "RightForeArm", "RightHand", "LeftShoulder", "LeftUpperArm",
                                              "LeftForeArm", "LeftHand", "RightUpperLeg", "RightLowerLeg",
                                              "RightFoot", "LeftUpperLeg", "LeftLowerLeg", "LeftFoot"};
};

TEST_F(BodyProcessorTest, IdealSuitTracksTheWalk) {
  simulate("ideal_full_body.yaml");
  const ProcessResult r = process_recording(path("rec.ktr"), options());
  EXPECT_EQ(r.calibration.quality.grade, "good");
  EXPECT_EQ(r.sensors.size(), 17u);
  EXPECT_EQ(r.counters.link_rejected, 0u);
  EXPECT_GT(r.counters.contact_updates, 100u);  // the feet touch down throughout the walk
  const eval::BodyMetrics m = score(r);
  const double e = sensored_rmse_deg(m, sensored_);
  std::printf("ideal suit, default covariance: sensored orientation RMSE %.3f deg, relative position %.4f m\n", e,
              m.relative_position_rmse_m);
  EXPECT_LT(e, 2.0);
  EXPECT_LT(m.relative_position_rmse_m, 0.04);  // the skeleton's shape, inferred spine included
  // The results cover every frame from the end of the calibration window, at the suit's rate.
  EXPECT_EQ(r.frame_rate_hz, 120.0);
  EXPECT_GT(r.body.sample_count(), 600);
  EXPECT_TRUE(r.body.has_com());
}

TEST_F(BodyProcessorTest, DenseCovarianceIsTheReference) {
  simulate("ideal_full_body.yaml");
  ProcessOptions o = options();
  o.filter.covariance = "dense";
  const ProcessResult r = process_recording(path("rec.ktr"), o);
  const double e = sensored_rmse_deg(score(r), sensored_);
  std::printf("ideal suit, dense: sensored orientation RMSE %.3f deg\n", e);
  EXPECT_LT(e, 4.0);
}

TEST_F(BodyProcessorTest, RealisticSuitWithMountingErrors) {
  simulate("mtx_full_body.yaml");
  const ProcessResult r = process_recording(path("rec.ktr"), options());
  const double e = sensored_rmse_deg(score(r), sensored_);
  std::printf("MTx suit: sensored orientation RMSE %.3f deg\n", e);
  EXPECT_LT(e, 3.0);
}

// A sensor that drops out for a second mid-recording is flagged and propagated blind; tracking continues for
// every frame and every other segment keeps its accuracy.
TEST_F(BodyProcessorTest, ASensorDropoutIsFlaggedAndTrackingContinues) {
  simulate("ideal_full_body.yaml");
  // Copy the recording without imu_RightForeArm's samples between 6 and 7 s.
  {
    io::RecordingReader in(path("rec.ktr"));
    io::RecordingHeader h = in.header();
    h.created = "2026-01-01T00:00:00Z";
    io::RecordingWriter out(path("dropout.ktr"), h);
    const io::StreamInfo* fore = in.header().find_stream("imu_RightForeArm");
    ASSERT_NE(fore, nullptr);
    while (const io::Chunk* c = in.next_chunk()) {
      if (c->type == io::ChunkType::kEvent) out.mark_event(c->event);
      if (c->type != io::ChunkType::kSamples) continue;
      for (std::size_t i = 0; i < c->samples.size(); ++i) {
        const ImuSample s = c->samples.imu(i);
        if (c->samples.stream() == fore->id && s.t > Timestamp::from_seconds(6.0) && s.t < Timestamp::from_seconds(7.0)) {
          continue;
        }
        out.write(c->samples.stream(), s);
      }
    }
    out.close();
  }
  const ProcessResult r = process_recording(path("dropout.ktr"), options());
  const auto fore = std::find_if(r.sensors.begin(), r.sensors.end(),
                                 [](const SensorReport& s) { return s.name == "imu_RightForeArm"; });
  ASSERT_NE(fore, r.sensors.end());
  EXPECT_NEAR(static_cast<double>(fore->dropped), 120.0, 2.0);  // one second at 120 Hz
  bool warned = false;
  for (const std::string& w : r.warnings) warned = warned || w.find("imu_RightForeArm") != std::string::npos;
  EXPECT_TRUE(warned);
  for (const Eigen::Quaterniond& q : r.body.q_GB) ASSERT_TRUE(q.coeffs().allFinite());
  const eval::BodyMetrics m = score(r);
  std::vector<std::string> others = sensored_;
  others.erase(std::find(others.begin(), others.end(), "RightForeArm"));
  const double e = sensored_rmse_deg(m, others);
  std::printf("forearm out for 1 s: the other sensored segments' orientation RMSE %.3f deg\n", e);
  EXPECT_LT(e, 2.5);
}

TEST_F(BodyProcessorTest, ARecordingWithoutACalibrationPoseIsAClearError) {
  sim::SimulationSpec spec;
  spec.motion_path = kWalk;
  spec.suit = kFixtures + "ideal_full_body.yaml";
  spec.session.calibration_pose = "none";
  sim::simulate(spec, path("rec.ktr"), path("truth.ktr"));
  EXPECT_THROW(process_recording(path("rec.ktr"), options()), CalibrationError);
}

}  // namespace
}  // namespace kt::body
