#include "sim/aiding/contact_truth.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace kt::sim::aiding {

namespace {
constexpr double kRaisedMargin = 0.01;  // m: off the floor when every candidate is this far above the threshold
constexpr double kFreeFall = 4.903;     // m/s^2, half of g: a supported landmark accelerates less than this
}  // namespace

double smoothstep(double x) {
  const double c = std::clamp(x, 0.0, 1.0);
  return c * c * (3.0 - 2.0 * c);
}

ContactTruth::ContactTruth(const model::SkeletonModel& model, const ContactParams& params)
    : model_(&model), params_(params), landmarks_(model.contact_candidates()) {
  if (!(params.height_threshold_m > 0.0) || !(params.speed_threshold_mps > 0.0) || !std::isfinite(params.floor_z_m)) {
    throw std::invalid_argument(fmt::format("contact truth: thresholds must be positive (height {} m, speed {} m/s)",
                                            params.height_threshold_m, params.speed_threshold_mps));
  }
}

std::vector<std::string> ContactTruth::landmark_names() const {
  std::vector<std::string> names;
  for (const model::LandmarkIndex l : landmarks_) names.push_back(model_->landmark(l).name);
  return names;
}

void ContactTruth::evaluate(const std::vector<SegmentState>& states, std::vector<LandmarkContact>& out) const {
  if (states.size() != static_cast<std::size_t>(model_->segment_count())) {
    throw std::invalid_argument(fmt::format("contact truth: {} segment states for a model of {} segments",
                                            states.size(), model_->segment_count()));
  }
  if (out.size() != landmarks_.size()) out.resize(landmarks_.size());
  const double h0 = params_.height_threshold_m;
  const double s0 = params_.speed_threshold_mps;
  thread_local std::vector<double> accel;
  accel.resize(landmarks_.size());
  double low = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < landmarks_.size(); ++i) {
    const model::Landmark& l = model_->landmark(landmarks_[i]);
    const PointState p = point_state(states[l.segment.slot()], l.p_B);
    LandmarkContact& c = out[i];
    c.p_G = p.p_G;
    c.height_m = p.p_G.z() - params_.floor_z_m;
    c.speed_mps = p.v_G.norm();
    accel[i] = p.a_G.norm();
    if (std::isfinite(c.height_m)) low = std::min(low, c.height_m);
  }
  // Raised ground: nothing within reach of the floor, so the lowest candidate stands on something (or flies).
  const bool raised = params_.raised_ground && std::isfinite(low) && low > h0 + kRaisedMargin;
  for (std::size_t i = 0; i < landmarks_.size(); ++i) {
    LandmarkContact& c = out[i];
    double supported = 1.0;
    if (raised) {
      c.height_m -= low;
      supported = smoothstep(1.0 - accel[i] / (2.0 * kFreeFall));
      c.in_contact = c.height_m < h0 && c.speed_mps < s0 && accel[i] < kFreeFall;
    } else {
      c.in_contact = c.height_m < h0 && c.speed_mps < s0;
    }
    c.weight = smoothstep(1.0 - std::max(c.height_m, 0.0) / (2.0 * h0)) * smoothstep(1.0 - c.speed_mps / (2.0 * s0)) *
               supported;
  }
}

FootContact ContactTruth::foot(model::SegmentIndex foot_segment) const {
  FootContact f;
  f.segment = foot_segment;
  for (std::size_t i = 0; i < landmarks_.size(); ++i) {
    // On the foot or a descendant: walk up the parents (parents come first, so this ends).
    for (model::SegmentIndex s = model_->landmark(landmarks_[i]).segment; s.valid(); s = model_->segment(s).parent) {
      if (s == foot_segment) {
        f.members.push_back(i);
        break;
      }
    }
  }
  if (f.members.empty()) {
    throw std::invalid_argument(fmt::format("segment '{}' of model '{}' has no contact landmark (on it or below it)",
                                            model_->segment(foot_segment).name, model_->name()));
  }
  return f;
}

void ContactTruth::weigh(FootContact& foot, const std::vector<LandmarkContact>& contacts) {
  foot.weight = 0.0;
  for (const std::size_t i : foot.members) foot.weight += contacts[i].weight;
}

bool ContactTruth::in_stance(const FootContact& foot, const std::vector<LandmarkContact>& contacts) {
  return std::any_of(foot.members.begin(), foot.members.end(), [&](std::size_t i) { return contacts[i].in_contact; });
}

}  // namespace kt::sim::aiding
