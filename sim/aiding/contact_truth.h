#pragma once
// Contact truth: which contact-candidate landmarks of the model (SkeletonModel::contact_candidates(): heels, toe
// tips, knees, finger tips, palms) touch the floor at a time t. It is the reference against which contact detection
// is scored (precision/recall), so its definition is exact and simple (docs/aiding_synthesis.md, "Contact truth"):
//
//   landmark l with position p_l(t) = p_G + R_GB r_B and velocity v_l(t) (point_state, exact):
//     height h_l = p_l,z - floor_z            (m, above the floor plane z = floor_z of G)
//     speed  s_l = |v_l|                       (m/s, full 3-D speed)
//     in_contact_l  <=>  h_l < height_threshold_m  AND  s_l < speed_threshold_mps
//
// Raised ground (raised_ground, default true): when no candidate is within height_threshold_m + 1 cm of the floor
// (stairs, a step, raised ground, flight), h_l counts from the lowest candidate instead, and contact also needs
// |a_l| < g / 2 (a point in free fall accelerates at g: the apex of a jump is slow but not supported); the weight
// then carries S(1 - |a_l| / g) as well.
// Defaults: 0.03 m and 0.25 m/s (why: docs/aiding_synthesis.md). The per-foot load weight used by the insoles is a
// smooth version of the same test, so that the simulated force has no steps:
//     w_l = S(1 - max(h_l, 0) / (2 height_threshold_m)) * S(1 - s_l / (2 speed_threshold_mps)),
//     S(x) = x^2 (3 - 2 x) on [0, 1] (clamped),  w_foot = sum of w_l over the foot's contact landmarks.
// w_l = 1/4 exactly on the thresholds of both tests, > 1/4 well inside, 0 beyond twice a threshold.
#include <Eigen/Core>

#include <array>
#include <string>
#include <vector>

#include "models/skeleton_model.h"
#include "sim/aiding/aiding_config.h"
#include "sim/kinematic_source.h"

namespace kt::sim::aiding {

struct LandmarkContact {
  bool in_contact = false;
  double height_m = 0.0;   // above the floor plane
  double speed_mps = 0.0;  // |v_G| of the landmark
  double weight = 0.0;     // the smooth load weight w_l in [0, 1]
  Eigen::Vector3d p_G = Eigen::Vector3d::Zero();
};

// One foot: its segment and the contact landmarks on it or on its descendants (human23: heel on the foot, toe tip
// on the toe).
struct FootContact {
  model::SegmentIndex segment;
  std::vector<std::size_t> members;  // indices into ContactTruth::landmarks()
  double weight = 0.0;               // sum of the members' weights, filled by ContactTruth::feet()
};

class ContactTruth {
 public:
  // std::invalid_argument for non-positive thresholds.
  ContactTruth(const model::SkeletonModel& model, const ContactParams& params = {});

  const ContactParams& params() const { return params_; }
  // The contact candidates, in model landmark order.
  const std::vector<model::LandmarkIndex>& landmarks() const { return landmarks_; }
  std::vector<std::string> landmark_names() const;

  // Every candidate from one states vector (SegmentState of every model segment). Resizes `out` only when its size
  // is not landmarks().size(): a reused vector makes it allocation-free.
  void evaluate(const std::vector<SegmentState>& states, std::vector<LandmarkContact>& out) const;

  // The foot made of `foot_segment` (its contact landmarks: those on it and on its descendants). std::invalid_argument
  // when the foot has no contact landmark.
  FootContact foot(model::SegmentIndex foot_segment) const;
  // Fills foot.weight from an evaluated `contacts`.
  static void weigh(FootContact& foot, const std::vector<LandmarkContact>& contacts);
  // The stance of a foot: any of its landmarks in contact.
  static bool in_stance(const FootContact& foot, const std::vector<LandmarkContact>& contacts);

 private:
  const model::SkeletonModel* model_;
  ContactParams params_;
  std::vector<model::LandmarkIndex> landmarks_;
};

// The smoothstep S(x) = x^2 (3 - 2x) of x clamped to [0, 1].
double smoothstep(double x);

}  // namespace kt::sim::aiding
