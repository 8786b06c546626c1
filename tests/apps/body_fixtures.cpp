// Writes the .ktr files the `kinetrack evaluate body` CLI checks use (tests/apps/cli_check.sh): usage
//   kt_body_fixtures OUT_DIR
//   truth.ktr      the bundled CMU walk (data/mocap/cmu_02_01_walk.bvh) sampled at 60 Hz by sample_truth, kind
//                  truth, with a "motion" phase over the whole clip
//   offset.ktr     the same, kind recording, with a constant 5 deg rotation of RightLowerLeg about its own Z axis
//                  and a 2 cm offset of LeftHand (up): known errors the checks read back from the JSON
//   imu_only.ktr   a recording without segment streams
#include <cstdio>
#include <exception>
#include <string>

#include "io/body_kinematics.h"
#include "sim/motion_truth.h"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s OUT_DIR\n", argv[0]);
    return 2;
  }
  try {
    using namespace kt;
    const std::string dir = argv[1];
    const sim::SkeletonMapping mapping = sim::load_skeleton_mapping(sim::default_mapping_path("cmu_to_human23"));
    const sim::MotionTruth truth = sim::MotionTruth::from_file(
        std::string(KINETRACK_SOURCE_DIR) + "/data/mocap/cmu_02_01_walk.bvh", mapping);
    io::BodyKinematics b = sim::sample_truth(truth, 60.0);
    b.events = {{b.t.front(), io::EventKind::kPhaseStart, "motion", {}},
                {b.t.back(), io::EventKind::kPhaseEnd, "motion", {}}};
    const std::string created = "2024-05-01T12:00:00Z";
    io::write_body_kinematics(dir + "/truth.ktr", b, io::RecordingKind::kTruth, created);

    const int shank = b.find_segment("RightLowerLeg"), hand = b.find_segment("LeftHand");
    const Eigen::Quaterniond r(Eigen::AngleAxisd(5.0 * 3.14159265358979323846 / 180.0, Eigen::Vector3d::UnitZ()));
    for (int k = 0; k < b.sample_count(); ++k) {
      b.q_GB[b.index(k, shank)] = b.q_GB[b.index(k, shank)] * r;
      b.p_G[b.index(k, hand)].z() += 0.02;
    }
    b.com_p_G.clear();  // the estimate has no CoM: the metric computes both from the segments
    b.com_v_G.clear();
    b.com_a_G.clear();
    b.events.clear();
    io::write_body_kinematics(dir + "/offset.ktr", b, io::RecordingKind::kRecording, created);

    io::RecordingHeader h;
    h.created = created;
    io::StreamInfo imu;
    imu.name = "imu_pelvis";
    imu.type = "imu";
    h.streams.push_back(imu);
    io::RecordingWriter w(dir + "/imu_only.ktr", h);
    w.write(io::StreamId{0}, kt::ImuSample{kt::Timestamp::from_ns(0), {}, {}, {}, false});
    w.close();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "kt_body_fixtures: %s\n", e.what());
    return 1;
  }
  return 0;
}
