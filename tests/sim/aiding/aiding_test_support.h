#pragma once
// Test sources for the aiding tests: the human23 model in its reference pose (standing, floor at z = 0) carried
// rigidly along an analytic root trajectory, and the bundled CMU walk.
#include <Eigen/Core>

#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include "models/skeleton_model.h"
#include "sim/kinematic_source.h"
#include "sim/motion_truth.h"

namespace kt::sim::aiding::test {

inline const model::SkeletonModel& human23() {
  static const model::SkeletonModel m = model::SkeletonModel::load(model::default_model_path("human23"), {});
  return m;
}

// The reference pose facing `heading_rad`, every segment rigidly translated by offset(t) (with its first and second
// derivatives given): exact kinematics.
class RigidPoseSource : public KinematicSource {
 public:
  struct Motion {
    std::function<Eigen::Vector3d(double)> p, v, a;
  };
  RigidPoseSource(double duration_s, double heading_rad = 0.0, Motion motion = still())
      : duration_(duration_s), motion_(std::move(motion)) {
    const model::ReferencePose ref = model::reference_pose(human23(), heading_rad);
    root_ = ref.p_G_root;
    q_GB_ = model::q_GB_reference(heading_rad);
  }
  static Motion still() {
    const auto zero = [](double) { return Eigen::Vector3d::Zero().eval(); };
    return {zero, zero, zero};
  }
  const model::SkeletonModel& model() const override { return human23(); }
  double t_end_s() const override { return duration_; }
  void evaluate(double t, std::vector<SegmentState>& out) const override {
    const std::size_t n = static_cast<std::size_t>(human23().segment_count());
    if (out.size() != n) out.resize(n);
    for (SegmentState& s : out) {
      s = SegmentState{};
      s.q_GB = q_GB_;
    }
    out[0].p_G = root_ + motion_.p(t);
    out[0].v_G = motion_.v(t);
    out[0].a_G = motion_.a(t);
    propagate_chain(human23(), out);
  }

 private:
  double duration_;
  Motion motion_;
  Eigen::Vector3d root_;
  Eigen::Quaterniond q_GB_;
};

inline const MotionTruth& cmu_walk() {
  static const MotionTruth t = MotionTruth::from_file(
      std::string(KINETRACK_SOURCE_DIR) + "/data/mocap/cmu_02_01_walk.bvh",
      load_skeleton_mapping(default_mapping_path("cmu_to_human23")));
  return t;
}

// Mean and sample standard deviation.
struct Moments {
  double mean = 0.0, std = 0.0;
  std::size_t n = 0;
};
inline Moments moments(const std::vector<double>& x) {
  Moments m;
  m.n = x.size();
  if (x.empty()) return m;
  for (double v : x) m.mean += v;
  m.mean /= static_cast<double>(x.size());
  double s = 0.0;
  for (double v : x) s += (v - m.mean) * (v - m.mean);
  m.std = x.size() > 1 ? std::sqrt(s / static_cast<double>(x.size() - 1)) : 0.0;
  return m;
}

}  // namespace kt::sim::aiding::test
