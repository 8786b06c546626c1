#include "engine/body/body_outputs.h"

#include <cmath>

namespace kt::body {

using Eigen::Quaterniond;
using Eigen::Vector3d;

BodyOutputs::BodyOutputs(const BodyLayout& layout, double frame_dt, const BodyOutputOptions& options)
    : layout_(&layout), dt_(frame_dt), options_(options), pose_(layout.model()) {
  const std::size_t n = static_cast<std::size_t>(layout.model().segment_count());
  segments_.resize(n);
  w_prev_.assign(n, Vector3d::Zero());
}

void BodyOutputs::update(std::span<const SensorEstimate> sensors) {
  const BodyLayout& L = *layout_;
  const model::SkeletonModel& m = L.model();
  const std::size_t n = segments_.size();
  q_GS_.resize(sensors.size());
  for (std::size_t i = 0; i < sensors.size(); ++i) q_GS_[i] = sensors[i].q_GS;
  L.segment_orientations(q_GS_, q_GB_);
  // Angular velocities by rule.
  const auto sensor_w_G = [&](int s) {
    return Vector3d(sensors[static_cast<std::size_t>(s)].q_GS * sensors[static_cast<std::size_t>(s)].w_S);
  };
  for (std::size_t k = 0; k < n; ++k) {
    const SegmentRule& r = L.rules()[k];
    io::SegmentKinematics& out = segments_[k];
    out.q_GB = q_GB_[k];
    if (r.rule == OrientationRule::kInterpolated) {
      out.w_G = (1.0 - r.alpha) * sensor_w_G(r.sensor) + r.alpha * sensor_w_G(r.sensor_b);
    } else {
      out.w_G = sensor_w_G(r.sensor);
    }
    if (first_) {
      out.dw_G.setZero();
    } else {
      const double a = dt_ / (options_.dw_tau_s + dt_);
      out.dw_G += a * ((out.w_G - w_prev_[k]) / dt_ - out.dw_G);
    }
    w_prev_[k] = out.w_G;
  }
  first_ = false;
  // The anchor segment's origin from its sensor.
  const int anchor = L.anchor_sensor();
  const SensorAlignment& as = L.sensor(anchor);
  const SensorEstimate& ae = sensors[static_cast<std::size_t>(anchor)];
  {
    io::SegmentKinematics& x = segments_[as.segment.slot()];
    const Vector3d r = x.q_GB * as.r_B;
    x.p_G = ae.p_G - r;
    x.v_G = ae.v_G - x.w_G.cross(r);
    x.a_G = ae.a_G - x.dw_G.cross(r) - x.w_G.cross(x.w_G.cross(r));
  }
  // Up from the anchor to the root: p_P = p_C - R_P o_C.
  for (model::SegmentIndex c = as.segment; m.segment(c).parent.valid(); c = m.segment(c).parent) {
    const model::SegmentIndex p = m.segment(c).parent;
    io::SegmentKinematics& P = segments_[p.slot()];
    const io::SegmentKinematics& C = segments_[c.slot()];
    const Vector3d r = P.q_GB * m.segment(c).joint_offset_parent;
    P.p_G = C.p_G - r;
    P.v_G = C.v_G - P.w_G.cross(r);
    P.a_G = C.a_G - P.dw_G.cross(r) - P.w_G.cross(P.w_G.cross(r));
  }
  // Down from the root to every segment not on the anchor's path (parents first, so a recomputation of the path's
  // segments gives them back exactly).
  for (std::size_t k = 1; k < n; ++k) {
    const model::SegmentIndex p = m.segments()[k].parent;
    const io::SegmentKinematics& P = segments_[p.slot()];
    io::SegmentKinematics& C = segments_[k];
    const Vector3d r = P.q_GB * m.segments()[k].joint_offset_parent;
    C.p_G = P.p_G + r;
    C.v_G = P.v_G + P.w_G.cross(r);
    C.a_G = P.a_G + P.dw_G.cross(r) + P.w_G.cross(P.w_G.cross(r));
  }
  // Centre of mass.
  Vector3d cp = Vector3d::Zero(), cv = Vector3d::Zero(), ca = Vector3d::Zero();
  double mass = 0.0;
  for (std::size_t k = 0; k < n; ++k) {
    const io::SegmentKinematics& s = segments_[k];
    const double mk = m.segment_mass(model::SegmentIndex(static_cast<int>(k)));
    const Vector3d r = s.q_GB * m.segments()[k].com_B;
    cp += mk * (s.p_G + r);
    cv += mk * (s.v_G + s.w_G.cross(r));
    ca += mk * (s.a_G + s.dw_G.cross(r) + s.w_G.cross(s.w_G.cross(r)));
    mass += mk;
  }
  if (mass > 0.0) com_ = {cp / mass, cv / mass, ca / mass};
  model::all_joint_angles(m, q_GB_, angles_);
}

}  // namespace kt::body
