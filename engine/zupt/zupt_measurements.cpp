#include "engine/zupt/zupt_measurements.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>

namespace kt::zupt {

namespace {

double grown_sigma(double rho, double sigma0, double slope) {
  const double r = std::isfinite(rho) ? std::max(rho, 0.0) : 0.0;
  return std::sqrt(sigma0 * sigma0 + slope * slope * r);
}

std::optional<ZeroMeasurement> make(const ZuptDecision& d, const Eigen::Vector3d& residual, double sigma) {
  if (d.status != DecisionStatus::kDecided || !d.stance || !residual.allFinite()) return std::nullopt;
  ZeroMeasurement m;
  m.t = d.t;
  m.residual = residual;
  m.sigma = sigma;
  m.covariance = Eigen::Matrix3d::Identity() * (sigma * sigma);
  return m;
}

}  // namespace

double zupt_sigma(double rho, const ZuptParams& p) {
  return grown_sigma(rho, p.velocity_sigma_mps, p.velocity_sigma_slope_mps);
}

double zaru_sigma(double rho, const ZuptParams& p) {
  return grown_sigma(rho, p.rate_sigma_radps, p.rate_sigma_slope_radps);
}

std::optional<ZeroMeasurement> zupt_measurement(const ZuptDecision& d, const Eigen::Vector3d& v_G_hat,
                                                const ZuptParams& params) {
  return make(d, -v_G_hat, zupt_sigma(d.ratio(), params));
}

std::optional<ZeroMeasurement> contact_zupt_measurement(const ZuptDecision& d, const Eigen::Vector3d& v_G_hat,
                                                        const Eigen::Vector3d& w_G, const ZuptParams& params) {
  if (!w_G.allFinite()) return std::nullopt;
  const Eigen::Vector3d roll = params.pivot_height_m * w_G.cross(Eigen::Vector3d::UnitZ());  // w_G x (h e_z)
  auto m = make(d, roll - v_G_hat, zupt_sigma(d.ratio(), params));
  if (!m) return m;
  const double s = params.pivot_spread_m;
  if (s > 0.0) {
    Eigen::Matrix3d W;  // [w_G]x
    W << 0.0, -w_G.z(), w_G.y(), w_G.z(), 0.0, -w_G.x(), -w_G.y(), w_G.x(), 0.0;
    const Eigen::Matrix3d P_h = Eigen::Vector3d(1.0, 1.0, 0.0).asDiagonal();
    m->covariance += s * s * W * P_h * W.transpose();
  }
  return m;
}

std::optional<ZeroMeasurement> zaru_measurement(const ZuptDecision& d, const Eigen::Vector3d& b_w_S_hat,
                                                const ZuptParams& params) {
  return make(d, d.w_mean_S - b_w_S_hat, zaru_sigma(d.ratio(), params));
}

}  // namespace kt::zupt
