#pragma once
// The bundled human23 model at the default body dimensions, loaded once per test binary, and the site names of
// its sensor sets: the fixture most full-body tests start from.
#include <string>
#include <vector>

#include "models/skeleton_model.h"

namespace kt::test {

inline const model::SkeletonModel& human23() {
  static const model::SkeletonModel m =
      model::SkeletonModel::load(model::default_model_path("human23"), model::BodyDimensions{});
  return m;
}

// The sensor site names of one of the model's sets ("full_body", "lower_body", "upper_body").
inline std::vector<std::string> sensor_set_sites(const model::SkeletonModel& m, const std::string& set) {
  std::vector<std::string> names;
  for (const model::SensorSiteIndex i : m.sensor_set(set)) names.push_back(m.sensor_site(i).name);
  return names;
}

}  // namespace kt::test
