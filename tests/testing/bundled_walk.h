#pragma once
// The bundled CMU walk (data/mocap/cmu_02_01_walk.bvh) mapped onto human23, loaded once per test binary: the clip
// most simulator tests start from. Needs KINETRACK_SOURCE_DIR (every test target defines it).
#include <string>

#include "sim/motion_truth.h"
#include "sim/skeleton_mapping.h"

namespace kt::test {

inline const std::string& bundled_walk_path() {
  static const std::string path = std::string(KINETRACK_SOURCE_DIR) + "/data/mocap/cmu_02_01_walk.bvh";
  return path;
}

inline const sim::MotionTruth& bundled_walk_truth() {
  static const sim::MotionTruth t = sim::MotionTruth::from_file(
      bundled_walk_path(), sim::load_skeleton_mapping(sim::default_mapping_path("cmu_to_human23")));
  return t;
}

}  // namespace kt::test
