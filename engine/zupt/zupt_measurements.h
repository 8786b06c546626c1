#pragma once
// Stance-phase pseudo-measurements for any filter (docs/zero_velocity.md, "Pseudo-measurements"): the foot's
// velocity is zero (ZUPT) and its angular rate is zero (ZARU) while a ZeroVelocityDetector says stance. Each helper
// returns the residual and its noise only; the filter builds its own Jacobian (STYLE.md: a measurement never touches
// the covariance), as given below for the usual error states.
//
// Noise. The detector statistic says how far the window is from perfect stillness: rho = T / threshold (0 still,
// 1 at the threshold; up to adaptive_hysteresis for the adaptive detector's hysteresis). The per-axis sigma grows
// with it:
//   sigma_v(rho)^2 = velocity_sigma_mps^2 + velocity_sigma_slope_mps^2 * rho       (m/s)
//   sigma_w(rho)^2 = rate_sigma_radps^2   + rate_sigma_slope_radps^2   * rho       (rad/s)
// so a barely-detected stance (rho near 1, the foot still rolling) pulls less than a quiet one. The defaults are
// fitted to the truth foot-sensor speed and the ideal angular rate during the detected stances of the simulated walk
// (docs/zero_velocity.md, "Noise fit"). rho is clamped below at 0 (T >= 0 anyway).
//
// ZUPT:  z = 0 (the sensor point's velocity in G),  h(x) = v_G_hat,  residual r = 0 - v_G_hat,  R = sigma_v^2 I.
//        With the error state v_G = v_G_hat + dv_G: J_res_dv_G = I (3x3), nothing else. A filter whose velocity is
//        that of another point adds the lever-arm term itself.
// Contact-point ZUPT (pivot_height_m = h > 0). In stance it is the foot's contact with the floor that does not
//        move; the foot rolls about it (heel strike: about the heel; heel-to-toe; toe-off: about the ball), and the
//        IMU, at r_CI_G from the contact point C, moves with v_G = v_C + w_G x r_CI_G. With r_CI_G = h e_z + r_h, h
//        the IMU's height above C and r_h the unknown horizontal offset of the pivot (the heel lies behind an instep
//        IMU, the ball ahead of it), r_h ~ N(0, s^2 diag(1, 1, 0)), s = pivot_spread_m:
//          z = 0 (v_C),  h(x) = v_G_hat - w_G x (h e_z),  residual r = w_G x (h e_z) - v_G_hat,
//          R = sigma_v(rho)^2 I + s^2 [w_G]x diag(1, 1, 0) [w_G]x^T.
//        A pitch rate w (about a horizontal axis) moves the IMU forward by h |w| whichever of heel or ball it rolls
//        over; that is what the classic ZUPT (h = 0) wrongly sets to zero, a stride-length bias of h times the
//        pitch angle swept inside the detected stance. The fore-aft offset only adds vertical velocity (and
//        horizontal velocity with a yaw rate): noise. w_G = R_GS (w_mean_S - b_w_S) is the filter's, taken as
//        given (its error terms are second order: h |w| ~ 0.1 m/s times an attitude or bias error).
//        J_res_dv_G = I as for the classic ZUPT.
// ZARU:  z = w_mean_S (the window's mean gyro reading: true rate 0, plus bias),  h(x) = b_w_S_hat,
//        residual r = w_mean_S - b_w_S_hat,  R = sigma_w^2 I.  With b_w_S = b_w_S_hat + db_w_S: J_res_db_w_S = I.
// Both are valid at the decision's time ZuptDecision::t, which lags the newest sample by the detector's latency: a
// filter applies them at that time (or to its state of that time), not at the arrival.
#include <Eigen/Core>

#include <optional>

#include "engine/zupt/zero_velocity.h"

namespace kt::zupt {

struct ZeroMeasurement {
  Timestamp t;                                                  // time of validity (the decision's sample)
  Eigen::Vector3d residual = Eigen::Vector3d::Zero();           // z - h(x_hat)
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Identity();     // R (sigma^2 per axis, plus the pivot term)
  double sigma = 0.0;                                           // per-axis sigma (m/s or rad/s)
};

// sigma_v(rho) and sigma_w(rho) of the model above (rho < 0 and NaN count as 0).
double zupt_sigma(double rho, const ZuptParams& params);
double zaru_sigma(double rho, const ZuptParams& params);

// The ZUPT of a stance decision (kDecided and stance), given the filter's velocity of the sensor point at d.t (m/s,
// G); nullopt for any other decision or a non-finite velocity.
std::optional<ZeroMeasurement> zupt_measurement(const ZuptDecision& d, const Eigen::Vector3d& v_G_hat,
                                                const ZuptParams& params);
// The contact-point ZUPT of a stance decision (model above), given the filter's velocity of the sensor point and its
// angular rate w_G (rad/s, G) at d.t; with pivot_height_m = 0 and pivot_spread_m = 0 it is zupt_measurement.
// nullopt as above (also for a non-finite w_G).
std::optional<ZeroMeasurement> contact_zupt_measurement(const ZuptDecision& d, const Eigen::Vector3d& v_G_hat,
                                                        const Eigen::Vector3d& w_G, const ZuptParams& params);
// The ZARU of a stance decision, given the filter's gyroscope bias (rad/s, S); nullopt as above.
std::optional<ZeroMeasurement> zaru_measurement(const ZuptDecision& d, const Eigen::Vector3d& b_w_S_hat,
                                                const ZuptParams& params);

}  // namespace kt::zupt
