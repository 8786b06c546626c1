#pragma once
// One RK4 step of dq/dt = q (0, w) / 2 (w in the body frame) from t to t + dt, with the rates at t, t + dt/2 and
// t + dt: the reference integrator of the self-consistency tests (error O(dt^4) per unit time).
#include <Eigen/Core>
#include <Eigen/Geometry>

namespace kt::test {

inline Eigen::Quaterniond rk4_quaternion_step(const Eigen::Quaterniond& q, const Eigen::Vector3d& w0,
                                              const Eigen::Vector3d& w_half, const Eigen::Vector3d& w1, double dt) {
  const auto f = [](const Eigen::Quaterniond& qa, const Eigen::Vector3d& w) {
    return Eigen::Vector4d(0.5 * (qa * Eigen::Quaterniond(0, w.x(), w.y(), w.z())).coeffs());
  };
  const Eigen::Vector4d k1 = f(q, w0);
  const Eigen::Vector4d k2 = f(Eigen::Quaterniond(Eigen::Vector4d(q.coeffs() + dt / 2 * k1)), w_half);
  const Eigen::Vector4d k3 = f(Eigen::Quaterniond(Eigen::Vector4d(q.coeffs() + dt / 2 * k2)), w_half);
  const Eigen::Vector4d k4 = f(Eigen::Quaterniond(Eigen::Vector4d(q.coeffs() + dt * k3)), w1);
  return Eigen::Quaterniond(Eigen::Vector4d(q.coeffs() + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4))).normalized();
}

}  // namespace kt::test
