#pragma once
// A deterministic analytic foot-mounted IMU for the ZUPT navigation tests: a walker's foot that stands exactly still
// in every stance (v = 0, w = 0: what a ZUPT/ZARU navigator assumes) and swings between stances along a C2 curve,
// turning during the swing. The IMU readings are exact functions of the motion (optionally with seeded white noise
// and constant biases), so the navigator's error against this truth is the algorithm's and the sensors', nothing
// else (unlike a mocap foot, which skates: docs/navigation.md, "Foot-mounted mode").
//
// Stride k (period T = stance_s + swing_s): stance at p_k, heading psi_k, then a swing over u = (t - t_k) / swing_s
// in [0, 1] with S5(u) = 10u^3 - 15u^4 + 6u^5 and the bump B(u) = 64 u^3 (1 - u)^3 (value, first and second
// derivatives zero at both ends, B(1/2) = 1):
//   p(u) = p_k + L S5(u) d_k + (0, 0, h B(u)),   d_k = (cos psi_m, sin psi_m, 0), psi_m = psi_k + dpsi_k / 2
//   psi(u) = psi_k + dpsi_k S5(u),   pitch(u) = A B(u) (1 - 2u)   (about the foot's lateral axis: heel up after
//   toe-off, toe up before heel strike; the rate peaks at 2A / swing_s in mid-swing, as a real foot's does, where
//   the swing is at constant velocity: a foot that did not rotate there would look still to every detector)
//   q_GS = Rz(psi) Ry(-pitch) q_mount,   w_G = psi' e_z - pitch' Rz(psi) e_y,   w_S = R_GS^T w_G
//   f_S = R_GS^T (a_G - g_G),  g_G = (0, 0, -g)
// The turns: dpsi_k = turn_per_stride for strides inside a turn block (every turn_every strides, turn_strides long).
//
// Roll-over (heel_roll_rad, toe_roll_rad > 0): a real stance is not still at the IMU point. The foot lands toe up
// (pitch theta_h) and rolls about its HEEL to foot flat over the first roll_fraction of the stance, stays flat, and
// rolls about its BALL to heel up (pitch -theta_t) over the last roll_fraction: with f(theta; r) = Ry(-theta) r and
// r the IMU relative to the pivot in the heading frame (x forward, z up; heel_to_imu, ball_to_imu),
//   p = C + Rz(psi) f(theta; r_C),   C = p_flat - Rz(psi) r_C (the heel or the ball, still),
//   theta = theta_h (1 - S5(u / a)) early, -theta_t S5((u - 1 + a) / a) late (u over the stance, a = roll_fraction),
// so the IMU point moves with w x r although the foot's contact does not slide (the first stance, after the static
// stand, has no heel roll; the last no toe roll). The swing then starts at the toe-off
// pose and ends at the heel-strike pose: p(u) adds (1 - S5) Rz(psi_k) o_0 + S5 Rz(psi_k+1) o_1 with
// o_0 = f(-theta_t; r_ball) - r_ball, o_1 = f(theta_h; r_heel) - r_heel, and pitch(u) adds -theta_t +
// (theta_h + theta_t) S5(u); all C2 at the junctions (S5's derivatives vanish there). p_flat and the strides are
// those of the still gait. (Rolls with stance_yaw_rate != 0: the roll offsets follow the pivot's yaw only
// approximately; the tests do not combine them.)
#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include "engine/time/samples.h"
#include "tests/engine/nav/nav_test_motion.h"

namespace kt::test {

struct FootGait {
  double rate_hz = 120.0;
  double t_static = 3.0;         // s, standing still before the first stride
  int strides = 40;
  double stance_s = 0.55, swing_s = 0.55;
  double stride_m = 1.4;         // L
  double lift_m = 0.12;          // h
  double pitch_rad = 1.2;        // A (rad): mid-swing pitch rate 2A / swing_s = 4.4 rad/s
  double turn_per_stride = 0.0;  // rad, in a turn block
  int turn_every = 8, turn_strides = 3;
  double psi0 = 0.4;             // rad
  Eigen::Quaterniond q_mount = Eigen::Quaterniond(Eigen::AngleAxisd(0.05, Eigen::Vector3d::UnitX()) *
                                                  Eigen::AngleAxisd(-0.1, Eigen::Vector3d::UnitY()));
  // A pivot on the planted foot in every stance: yaw rate stance_yaw_rate B(u) (rad/s, u over the stance; mean
  // 16/35 of it): the foot stays in place but turns, which a ZARU must not take for gyro bias.
  double stance_yaw_rate = 0.0;
  // Roll-over in stance (above). Geometry of an instep IMU on human23 (a 1.75 m body: foot 0.26 m, the sensor site
  // 0.35 foot lengths ahead of the ankle and 0.7 ankle heights = 0.048 m above the sole; heel 0.22, ball 0.51 foot
  // lengths from the ankle).
  double heel_roll_rad = 0.0, toe_roll_rad = 0.0;  // theta_h, theta_t
  double roll_fraction = 0.3;                      // a
  Eigen::Vector3d heel_to_imu = Eigen::Vector3d(0.148, 0.0, 0.048);   // m, heading frame
  Eigen::Vector3d ball_to_imu = Eigen::Vector3d(-0.043, 0.0, 0.048);  // m, heading frame
  double g = 9.81;
  double gyr_noise = 0.0, acc_noise = 0.0;  // per-sample std
  Eigen::Vector3d gyr_bias = Eigen::Vector3d::Zero(), acc_bias = Eigen::Vector3d::Zero();
  // rad/s: the gyro bias changes by this at the end of the static start (a bias the alignment cannot see).
  Eigen::Vector3d gyr_bias_change = Eigen::Vector3d::Zero();
  // A magnetic disturbance (uT, G) added to the field between these times (s): a steel floor under some stances.
  Eigen::Vector3d field_disturbance_G = Eigen::Vector3d::Zero();
  double disturbance_from_s = 0.0, disturbance_to_s = 0.0;
  double mag_noise = 0.0;  // uT, per-sample std
  unsigned seed = 1;

  // The earth field (uT, G = NWU: north and down), for the magnetometer heading at alignment.
  static inline const Eigen::Vector3d kField_G = Eigen::Vector3d(20.0, 0.0, -44.0);

  double period() const { return stance_s + swing_s; }
  double duration() const { return t_static + strides * period() + stance_s + 1.0; }
  double turn_of(int k) const { return (k % turn_every) >= turn_every - turn_strides ? turn_per_stride : 0.0; }

  struct State {
    Eigen::Vector3d p, v, a, w_G;
    Eigen::Quaterniond q;
  };
  static void s5(double u, double& s, double& ds, double& dds) {
    s = u * u * u * (10.0 + u * (-15.0 + 6.0 * u));
    ds = 30.0 * u * u * (1.0 - u) * (1.0 - u);
    dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u);
  }
  static void bump(double u, double& b, double& db, double& ddb) {
    const double a = u * (1.0 - u), da = 1.0 - 2.0 * u;
    b = 64.0 * a * a * a;
    db = 192.0 * a * a * da;
    ddb = 192.0 * (2.0 * a * da * da - 2.0 * a * a);
  }
  State at(double t) const {
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    double psi = psi0;
    State st;
    st.v.setZero();
    st.a.setZero();
    double dpsi = 0.0, pitch = 0.0, dpitch = 0.0;
    const double T = period();
    double tl = t - t_static;
    int k = 0;
    for (; k < strides && tl >= T; ++k, tl -= T) {
      const double turn = turn_of(k);
      const double psi_m = psi + 0.5 * turn;
      p += stride_m * Eigen::Vector3d(std::cos(psi_m), std::sin(psi_m), 0.0);
      psi += turn;
    }
    int pivots_done = k;  // stances whose pivot is complete
    const bool rolls = heel_roll_rad != 0.0 || toe_roll_rad != 0.0;
    Eigen::Vector3d p_roll = Eigen::Vector3d::Zero(), v_roll = Eigen::Vector3d::Zero(), a_roll = Eigen::Vector3d::Zero();
    if (rolls && tl >= 0.0 && (tl <= stance_s || k == strides)) {  // stance k (or the last one): heel, flat, ball
      const double u = std::min(tl / stance_s, 1.0), a = roll_fraction, is = 1.0 / (a * stance_s);
      double s, ds, dds;
      double th = 0.0, dth = 0.0, ddth = 0.0;
      const Eigen::Vector3d* r = nullptr;
      if (u < a && k > 0) {  // (the first stance starts from the static stand, flat)
        s5(u / a, s, ds, dds);
        th = heel_roll_rad * (1.0 - s), dth = -heel_roll_rad * ds * is, ddth = -heel_roll_rad * dds * is * is;
        r = &heel_to_imu;
      } else if (u > 1.0 - a && k < strides) {
        s5((u - 1.0 + a) / a, s, ds, dds);
        th = -toe_roll_rad * s, dth = -toe_roll_rad * ds * is, ddth = -toe_roll_rad * dds * is * is;
        r = &ball_to_imu;
      }
      if (r != nullptr) {
        const Eigen::Matrix3d Rz = Eigen::AngleAxisd(psi, Eigen::Vector3d::UnitZ()).toRotationMatrix();
        Eigen::Vector3d f0, f1, f2;
        roll_offset(th, *r, f0, f1, f2);
        p_roll = Rz * (f0 - *r);
        v_roll = Rz * f1 * dth;
        a_roll = Rz * (f2 * dth * dth + f1 * ddth);
        pitch = th;
        dpitch = dth;
      }
    }
    if (tl > stance_s && k < strides) {  // swing of stride k
      const double u = (tl - stance_s) / swing_s;
      double s, ds, dds, b, db, ddb;
      s5(u, s, ds, dds);
      bump(u, b, db, ddb);
      const double turn = turn_of(k);
      const double psi_m = psi + 0.5 * turn;
      const Eigen::Vector3d d(std::cos(psi_m), std::sin(psi_m), 0.0);
      const double is = 1.0 / swing_s;
      p += stride_m * s * d + Eigen::Vector3d(0.0, 0.0, lift_m * b);
      st.v = stride_m * ds * is * d + Eigen::Vector3d(0.0, 0.0, lift_m * db * is);
      st.a = stride_m * dds * is * is * d + Eigen::Vector3d(0.0, 0.0, lift_m * ddb * is * is);
      dpsi = turn * ds * is;
      psi += turn * s;
      // pitch = A B(u) (1 - 2u): heel up after toe-off, toe up before heel strike, fastest in mid-swing
      pitch = pitch_rad * b * (1.0 - 2.0 * u);
      dpitch = pitch_rad * (db * (1.0 - 2.0 * u) - 2.0 * b) * is;
      if (rolls) {  // from the toe-off pose to the next heel strike
        const double psi_k = psi - turn * s, psi_k1 = psi_k + turn;
        const Eigen::Matrix3d R0 = Eigen::AngleAxisd(psi_k, Eigen::Vector3d::UnitZ()).toRotationMatrix();
        const Eigen::Matrix3d R1 = Eigen::AngleAxisd(psi_k1, Eigen::Vector3d::UnitZ()).toRotationMatrix();
        Eigen::Vector3d f0, f1, f2;
        roll_offset(-toe_roll_rad, ball_to_imu, f0, f1, f2);
        const Eigen::Vector3d o0 = R0 * (f0 - ball_to_imu);
        roll_offset(heel_roll_rad, heel_to_imu, f0, f1, f2);
        const Eigen::Vector3d o1 = R1 * (f0 - heel_to_imu);
        p += (1.0 - s) * o0 + s * o1;
        st.v += ds * is * (o1 - o0);
        st.a += dds * is * is * (o1 - o0);
        pitch += -toe_roll_rad + (heel_roll_rad + toe_roll_rad) * s;
        dpitch += (heel_roll_rad + toe_roll_rad) * ds * is;
      }
      pivots_done = k + 1;
    } else if (tl >= 0.0 && stance_yaw_rate != 0.0) {  // stance k (or the last one): the pivot
      const double u = std::min(tl / stance_s, 1.0);
      double b, db, ddb;
      bump(u, b, db, ddb);
      if (tl <= stance_s) dpsi = stance_yaw_rate * b;
      psi += pivot_until(u);
    }
    psi += pivots_done * pivot_until(1.0);
    const Eigen::Quaterniond qz(Eigen::AngleAxisd(psi, Eigen::Vector3d::UnitZ()));
    const Eigen::Quaterniond qp(Eigen::AngleAxisd(-pitch, Eigen::Vector3d::UnitY()));
    st.q = (qz * qp * q_mount).normalized();
    st.w_G = dpsi * Eigen::Vector3d::UnitZ() - dpitch * (qz * Eigen::Vector3d::UnitY());
    st.p = p + p_roll;
    st.v += v_roll;
    st.a += a_roll;
    return st;
  }
  // f(theta; r) = Ry(-theta) r in the heading frame (x forward, z up; theta > 0 toe up) and its first two
  // derivatives in theta.
  static void roll_offset(double th, const Eigen::Vector3d& r, Eigen::Vector3d& f, Eigen::Vector3d& df,
                          Eigen::Vector3d& ddf) {
    const double c = std::cos(th), sn = std::sin(th);
    f = Eigen::Vector3d(r.x() * c - r.z() * sn, r.y(), r.x() * sn + r.z() * c);
    df = Eigen::Vector3d(-r.x() * sn - r.z() * c, 0.0, r.x() * c - r.z() * sn);
    ddf = Eigen::Vector3d(-f.x(), 0.0, -f.z());
  }
  // Yaw turned by a stance pivot up to u (fraction of the stance): stance_yaw_rate stance_s int_0^u B.
  double pivot_until(double u) const {
    const double I = 64.0 * (std::pow(u, 4) / 4.0 - 3.0 * std::pow(u, 5) / 5.0 + std::pow(u, 6) / 2.0 -
                             std::pow(u, 7) / 7.0);
    return stance_yaw_rate * stance_s * I;
  }

  // IMU samples and the truth (p, v, q of the IMU point) at each sample.
  void generate(std::vector<ImuSample>& imu, std::vector<MotionTruth>& truth) const {
    std::mt19937 rng(seed);
    std::normal_distribution<double> n01(0.0, 1.0);
    const int n = static_cast<int>(duration() * rate_hz);
    const Eigen::Vector3d g_G(0.0, 0.0, -g);
    for (int i = 0; i <= n; ++i) {
      const double t = i / rate_hz;
      const State s = at(t);
      ImuSample x;
      x.t = Timestamp::from_seconds(t);
      x.w_S = s.q.conjugate() * s.w_G + gyr_bias + (t > t_static ? gyr_bias_change : Eigen::Vector3d::Zero());
      x.f_S = s.q.conjugate() * (s.a - g_G) + acc_bias;
      const bool disturbed = t >= disturbance_from_s && t < disturbance_to_s;
      x.m_S = s.q.conjugate() * (kField_G + (disturbed ? field_disturbance_G : Eigen::Vector3d::Zero()));
      x.has_mag = true;
      for (int j = 0; j < 3; ++j) {
        x.w_S[j] += gyr_noise * n01(rng);
        x.f_S[j] += acc_noise * n01(rng);
      }
      if (mag_noise > 0.0)
        for (int j = 0; j < 3; ++j) x.m_S[j] += mag_noise * n01(rng);
      imu.push_back(x);
      truth.push_back(MotionTruth{x.t, s.p, s.v, s.q});
    }
  }
  // Horizontal distance walked (sum of stride lengths).
  double distance() const { return strides * stride_m; }
};

}  // namespace kt::test
