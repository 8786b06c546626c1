#pragma once
// The measurement models of the full-body filter (engine/body/body_filter.h), as free functions of the error
// state, each Jacobian-checked against finite differences (tests/engine/body/body_measurements_test.cpp).
//
// Per sensor s the state has q_GS (SO(3), right error dtheta_s), p_s (m, the sensor point in G), v_s (m/s) and
// b_g,s (rad/s, gyroscope bias). A segment X's orientation is a function of the sensors' (BodyLayout rules); its
// right perturbation is linear in theirs:
//   q_GB(X) = q_hat_GB(X) Exp(eta_X),  eta_X = sum_k M_k dtheta_{s_k}
//     sensored by s:      M = R_BS                              (q_GS q_BS^-1 = q_GB Exp(R_BS dtheta))
//     rigid to X' (s):    M = R_BS of s
//     between A and D:    Q = q_A^-1 q_D, phi = Log(Q), q = q_A Exp(alpha phi);
//                         M_A = [R(alpha phi)^T - alpha J_r(alpha phi) J_r^-1(phi) R_Q^T] R_BS(A)
//                         M_D = alpha J_r(alpha phi) J_r^-1(phi) R_BS(D)
// and a vector fixed in X moves as d(R_X u) = -R_X [u]x eta_X.
//
//   link (MVN eqs. 6-8, C = [I -I]): the far segment B's origin from its own sensor and from A's chain agree,
//     h = (p_b - R_B r_b) - (p_a - R_A r_a + sum_steps sign R_k o_k) = 0,   noise sum over the path's joints of
//     (laxity position_sigma)^2 I;
//   contact velocity: a landmark rigid to sensor s's segment, lever arm l_S in S, is still:
//     h = v_s + R_GS ((w_S - b_g) x l_S) = 0;
//   contact position: the landmark is at p_c (its touch-down point; or only at height z_c):
//     h = p_s + R_GS l_S = p_c;
//   heading: the horizontal direction of the magnetometer's field in G matches the reference field's:
//     h = beta(R_GS m_S) = atan2(m_G.y, m_G.x),  z = beta_ref,  H_dtheta = e_z^T R_GS (heading only: a field error
//     never tilts the sensor; the inclination comes from the accelerations through the joints and contacts).
#include <Eigen/Core>
#include <Eigen/Geometry>

#include <array>
#include <span>

#include "engine/body/body_layout.h"
#include "engine/core/eskf.h"

namespace kt::body {

struct SensorBlocks {
  eskf::BlockRef<eskf::So3> q;
  eskf::BlockRef<eskf::Rn<3>> p, v, bg;
};

// eta_X = sum of M dtheta over at most two sensors.
struct OrientationTerm {
  int sensor = -1;
  Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
};
struct SegmentOrientation {
  Eigen::Quaterniond q_GB = Eigen::Quaterniond::Identity();
  std::array<OrientationTerm, 2> terms;
  int n_terms = 0;
};
// The segment's orientation and its perturbation terms, from the sensors' current q_GS (suit order).
SegmentOrientation segment_orientation(const BodyLayout& layout, model::SegmentIndex segment,
                                       std::span<const Eigen::Quaterniond> q_GS);

// The sensors' nominal orientations, read from the state (suit order).
void read_orientations(const eskf::State& state, std::span<const SensorBlocks> blocks,
                       std::vector<Eigen::Quaterniond>& q_GS);

eskf::Measurement<3> link_measurement(const BodyLayout& layout, const SensorLink& link, const eskf::State& state,
                                      std::span<const SensorBlocks> blocks, double sigma_m);

// Velocity link: the far segment's origin moves with the same velocity seen from either end,
//   h = (v_b - w_B x R_B r_b) - (v_a - w_A x R_A r_a + sum_steps sign w_k x R_k o_k) = 0,
// with each segment's global rate from its rule (sensored: R_GS (w_S - b_g); interpolated: the alpha mix; rigid: its
// reference's). Jacobians: exact in v, b_g and the orientations of sensored and rigid segments (w x R u =
// R_GS (w_S x R_SB u) for a segment that moves with sensor s); the orientation dependence of the lever terms of
// interpolated segments (second order: an orientation error times a rate times a lever arm) is left out, and so is
// their bias dependence. gyro_S: every sensor's latest raw rate (suit order).
eskf::Measurement<3> link_velocity_measurement(const BodyLayout& layout, const SensorLink& link,
                                               const eskf::State& state, std::span<const SensorBlocks> blocks,
                                               std::span<const Eigen::Vector3d> gyro_S, double sigma_mps);

// The contact point of a landmark and its lever arm from a sensor, in the sensor frame: the landmark itself on a
// sensored segment; for a landmark on an unsensored segment rigid to a sensored one (the toe tip on the rigid toe),
// the joint where that rigid chain attaches (the ball of the foot: a real toe bends, the tip stays down while the
// foot rolls over the ball). Returns false (and leaves l_S) for a landmark on an interpolated segment.
// offset_B, when given: the landmark minus that contact point in the sensored segment's axes, through the rigid
// chain (the ball to the toe tip; zero for a landmark on a sensored segment). A contact of the landmark is a contact
// of the point `offset_B` behind it: the detector's touch-down point and surface height are the landmark's.
bool landmark_lever_arm(const BodyLayout& layout, model::LandmarkIndex landmark, int& sensor, Eigen::Vector3d& l_S,
                        Eigen::Vector3d* offset_B = nullptr);

eskf::Measurement<3> contact_velocity_measurement(const eskf::State& state, const SensorBlocks& b,
                                                  const Eigen::Vector3d& gyro_S, const Eigen::Vector3d& l_S,
                                                  double sigma_mps);
// Sliding contact (ice, flat snow): the vertical velocity of the landmark is zero, its horizontal velocity free,
//   h = e_z^T (v_s + R_GS ((w_S - b_g) x l_S)) = 0   (the third row of contact_velocity_measurement).
eskf::Measurement<1> contact_vertical_velocity_measurement(const eskf::State& state, const SensorBlocks& b,
                                                           const Eigen::Vector3d& gyro_S, const Eigen::Vector3d& l_S,
                                                           double sigma_mps);
// Position pin (all three axes: sigma_xy horizontally, sigma_z vertically).
eskf::Measurement<3> contact_position_measurement(const eskf::State& state, const SensorBlocks& b,
                                                  const Eigen::Vector3d& l_S, const Eigen::Vector3d& p_contact_G,
                                                  double sigma_xy, double sigma_z);
// Height only.
eskf::Measurement<1> contact_height_measurement(const eskf::State& state, const SensorBlocks& b,
                                                const Eigen::Vector3d& l_S, double z_contact, double sigma_z);

// Inclination from the low-passed specific force f_lp_S (body_filter.h): its direction against the expected specific
// force in G, f_expected_G = LP(a_G) - g_G (for a sensor at rest, -g_G: up). The residual compares directions only,
// at the expected magnitude (the accelerometer's scale and soft tissue do not tilt the estimate):
//   r = f_lp_S |f_e| / |f_lp_S| - R_SG f_e,  H_theta = [R_SG f_e]x  (right error on q_GS),
// projected on the plane normal to the measured direction (B, 2 x 3, orthonormal rows): r2 = B r, H2 = B H_theta.
// The third row (along the direction) has no Jacobian, so it carries no information and cost a full covariance
// downdate of the dense body (a third of the gravity updates' cost).
eskf::Measurement<2> gravity_measurement(const eskf::State& state, eskf::BlockRef<eskf::So3> q,
                                         const Eigen::Vector3d& f_lp_S, const Eigen::Vector3d& f_expected_G,
                                         double sigma_mps2);

// Heading from the field direction (m_S in any unit; only its direction matters). beta_ref: the reference field's
// heading in G (rad). sigma_rad: the heading noise.
eskf::Measurement<1> heading_measurement(const eskf::State& state, const SensorBlocks& b, const Eigen::Vector3d& m_S,
                                         double beta_ref, double sigma_rad);

}  // namespace kt::body
