#include "engine/body/body_measurements.h"

#include <array>
#include <cmath>
#include <vector>
#include <numbers>

#include "engine/math/so3.h"

namespace kt::body {

using Eigen::Matrix3d;
using Eigen::Quaterniond;
using Eigen::Vector3d;
using math::skew;

namespace {

Matrix3d R_BS(const BodyLayout& layout, int sensor) { return layout.sensor(sensor).q_BS.toRotationMatrix(); }

double wrap(double a) {
  while (a > std::numbers::pi) a -= 2.0 * std::numbers::pi;
  while (a < -std::numbers::pi) a += 2.0 * std::numbers::pi;
  return a;
}

Quaterniond sensored_q_GB(const BodyLayout& layout, int sensor, std::span<const Quaterniond> q_GS) {
  return (q_GS[static_cast<std::size_t>(sensor)] * layout.sensor(sensor).q_BS.conjugate()).normalized();
}

// Accumulates J_s += A M for every term of a segment orientation into per-sensor 3x3 Jacobians.
struct ThetaJacobians {
  std::array<int, 8> sensor{};
  std::array<Matrix3d, 8> J;
  int n = 0;
  void add(int s, const Matrix3d& A) {
    for (int i = 0; i < n; ++i) {
      if (sensor[static_cast<std::size_t>(i)] == s) {
        J[static_cast<std::size_t>(i)] += A;
        return;
      }
    }
    sensor[static_cast<std::size_t>(n)] = s;
    J[static_cast<std::size_t>(n)] = A;
    ++n;
  }
  // d(R_X u) = -R_X [u]x eta_X, times `sign`.
  void add_vector(const SegmentOrientation& o, const Vector3d& u, double sign) {
    const Matrix3d base = -sign * (o.q_GB.toRotationMatrix() * skew(u));
    for (int k = 0; k < o.n_terms; ++k)
      add(o.terms[static_cast<std::size_t>(k)].sensor, base * o.terms[static_cast<std::size_t>(k)].M);
  }
};

// The sensors' orientations a link reads, indexed by sensor (the others are not read): on the stack for suits of up
// to kInline sensors, so that the corrections' hot path does not allocate.
class OrientationBuffer {
 public:
  explicit OrientationBuffer(std::size_t n) : n_(n) {
    if (n > kInline) heap_.resize(n);
  }
  std::span<Quaterniond> span() { return n_ > kInline ? std::span<Quaterniond>(heap_) : std::span(inline_.data(), n_); }

 private:
  static constexpr std::size_t kInline = 32;
  std::size_t n_;
  std::array<Quaterniond, kInline> inline_;
  std::vector<Quaterniond> heap_;
};

}  // namespace

SegmentOrientation segment_orientation(const BodyLayout& layout, model::SegmentIndex segment,
                                       std::span<const Quaterniond> q_GS) {
  const SegmentRule& r = layout.rule(segment);
  SegmentOrientation o;
  if (r.rule == OrientationRule::kSensored || r.rule == OrientationRule::kRigid) {
    o.q_GB = sensored_q_GB(layout, r.sensor, q_GS);
    o.terms[0] = {r.sensor, R_BS(layout, r.sensor)};
    o.n_terms = 1;
    return o;
  }
  const Quaterniond qa = sensored_q_GB(layout, r.sensor, q_GS);
  const Quaterniond qd = sensored_q_GB(layout, r.sensor_b, q_GS);
  const Quaterniond Q = (qa.conjugate() * qd).normalized();
  const Vector3d phi = math::log_quat(Q);
  const Vector3d aphi = r.alpha * phi;
  o.q_GB = (qa * math::exp_quat(aphi)).normalized();
  const Matrix3d B = r.alpha * math::right_jacobian(aphi) * math::right_jacobian_inv(phi);
  o.terms[0] = {r.sensor,
                (math::exp_mat(aphi).transpose() - B * Q.toRotationMatrix().transpose()) * R_BS(layout, r.sensor)};
  o.terms[1] = {r.sensor_b, B * R_BS(layout, r.sensor_b)};
  o.n_terms = 2;
  return o;
}

void read_orientations(const eskf::State& state, std::span<const SensorBlocks> blocks, std::vector<Quaterniond>& q_GS) {
  if (q_GS.size() != blocks.size()) q_GS.resize(blocks.size());
  for (std::size_t i = 0; i < blocks.size(); ++i) q_GS[i] = state.quat(blocks[i].q);
}

eskf::Measurement<3> link_measurement(const BodyLayout& layout, const SensorLink& link, const eskf::State& state,
                                      std::span<const SensorBlocks> blocks, double sigma_m) {
  // The orientations of every sensor the link uses (the others are not read).
  OrientationBuffer buffer(blocks.size());
  const std::span<Quaterniond> q_GS = buffer.span();
  for (const int s : link.sensors)
    q_GS[static_cast<std::size_t>(s)] = state.quat(blocks[static_cast<std::size_t>(s)].q);
  for (const int s : {link.sensor_a, link.sensor_b}) {
    q_GS[static_cast<std::size_t>(s)] = state.quat(blocks[static_cast<std::size_t>(s)].q);
  }
  const SensorAlignment& A = layout.sensor(link.sensor_a);
  const SensorAlignment& Bs = layout.sensor(link.sensor_b);
  const SegmentOrientation oa = segment_orientation(layout, link.segment_a, q_GS);
  const SegmentOrientation ob = segment_orientation(layout, link.segment_b, q_GS);
  const Vector3d p_a = state.vec(blocks[static_cast<std::size_t>(link.sensor_a)].p);
  const Vector3d p_b = state.vec(blocks[static_cast<std::size_t>(link.sensor_b)].p);
  Vector3d chain = p_a - oa.q_GB * A.r_B;
  ThetaJacobians J;
  J.add_vector(oa, A.r_B, 1.0);  // h contains + R_A r_a
  for (const LinkStep& step : link.steps) {
    const SegmentOrientation os = segment_orientation(layout, step.segment, q_GS);
    chain += step.sign * (os.q_GB * step.offset_B);
    J.add_vector(os, step.offset_B, -step.sign);  // h contains - sign R_k o_k
  }
  const Vector3d from_b = p_b - ob.q_GB * Bs.r_B;
  J.add_vector(ob, Bs.r_B, -1.0);  // h contains - R_B r_b
  eskf::Measurement<3> m;
  m.residual = -(from_b - chain);
  m.add_jacobian(blocks[static_cast<std::size_t>(link.sensor_b)].p, Matrix3d::Identity());
  m.add_jacobian(blocks[static_cast<std::size_t>(link.sensor_a)].p, Matrix3d(-Matrix3d::Identity()));
  for (int i = 0; i < J.n; ++i) {
    m.add_jacobian(blocks[static_cast<std::size_t>(J.sensor[static_cast<std::size_t>(i)])].q,
                   J.J[static_cast<std::size_t>(i)]);
  }
  m.noise = sigma_m * sigma_m * Matrix3d::Identity();
  return m;
}

eskf::Measurement<3> link_velocity_measurement(const BodyLayout& layout, const SensorLink& link,
                                               const eskf::State& state, std::span<const SensorBlocks> blocks,
                                               std::span<const Vector3d> gyro_S, double sigma_mps) {
  OrientationBuffer buffer(blocks.size());
  const std::span<Quaterniond> q_GS = buffer.span();
  for (const int s : link.sensors)
    q_GS[static_cast<std::size_t>(s)] = state.quat(blocks[static_cast<std::size_t>(s)].q);
  for (const int s : {link.sensor_a, link.sensor_b}) {
    q_GS[static_cast<std::size_t>(s)] = state.quat(blocks[static_cast<std::size_t>(s)].q);
  }
  const auto w_S = [&](int s) {
    return Vector3d(gyro_S[static_cast<std::size_t>(s)] - Vector3d(state.vec(blocks[static_cast<std::size_t>(s)].bg)));
  };
  ThetaJacobians Jq;
  std::array<std::pair<int, Matrix3d>, 8> Jb{};
  int nb = 0;
  const auto add_b = [&](int s, const Matrix3d& M) {
    for (int i = 0; i < nb; ++i) {
      if (Jb[static_cast<std::size_t>(i)].first == s) {
        Jb[static_cast<std::size_t>(i)].second += M;
        return;
      }
    }
    Jb[static_cast<std::size_t>(nb++)] = {s, M};
  };
  // The velocity term w_X x R_X u of a vector u fixed in segment X, times `sign`, added to h, with its Jacobians.
  Vector3d h = Vector3d::Zero();
  const auto lever = [&](model::SegmentIndex X, const Vector3d& u, double sign) {
    const SegmentRule& r = layout.rule(X);
    if (r.rule == OrientationRule::kInterpolated) {
      const SegmentOrientation o = segment_orientation(layout, X, q_GS);
      const Vector3d w = (1.0 - r.alpha) * (q_GS[static_cast<std::size_t>(r.sensor)] * w_S(r.sensor)) +
                         r.alpha * (q_GS[static_cast<std::size_t>(r.sensor_b)] * w_S(r.sensor_b));
      h += sign * w.cross(o.q_GB * u);
      return;
    }
    const int s = r.sensor;
    const Matrix3d R = q_GS[static_cast<std::size_t>(s)].toRotationMatrix();
    const Vector3d u_S = layout.sensor(s).q_BS.conjugate() * u;
    const Vector3d c = w_S(s).cross(u_S);
    h += sign * (R * c);
    Jq.add(s, -sign * R * skew(c));
    add_b(s, sign * R * skew(u_S));  // d(w x u)/d(b) = [u]x
  };
  const SensorAlignment& A = layout.sensor(link.sensor_a);
  const SensorAlignment& B = layout.sensor(link.sensor_b);
  h += Vector3d(state.vec(blocks[static_cast<std::size_t>(link.sensor_b)].v));
  lever(link.segment_b, B.r_B, -1.0);
  h -= Vector3d(state.vec(blocks[static_cast<std::size_t>(link.sensor_a)].v));
  lever(link.segment_a, A.r_B, 1.0);
  for (const LinkStep& step : link.steps) lever(step.segment, step.offset_B, -step.sign);
  eskf::Measurement<3> m;
  m.residual = -h;
  m.add_jacobian(blocks[static_cast<std::size_t>(link.sensor_b)].v, Matrix3d::Identity());
  m.add_jacobian(blocks[static_cast<std::size_t>(link.sensor_a)].v, Matrix3d(-Matrix3d::Identity()));
  for (int i = 0; i < Jq.n; ++i) {
    m.add_jacobian(blocks[static_cast<std::size_t>(Jq.sensor[static_cast<std::size_t>(i)])].q,
                   Jq.J[static_cast<std::size_t>(i)]);
  }
  for (int i = 0; i < nb; ++i) {
    m.add_jacobian(blocks[static_cast<std::size_t>(Jb[static_cast<std::size_t>(i)].first)].bg,
                   Jb[static_cast<std::size_t>(i)].second);
  }
  m.noise = sigma_mps * sigma_mps * Matrix3d::Identity();
  return m;
}

bool landmark_lever_arm(const BodyLayout& layout, model::LandmarkIndex landmark, int& sensor, Vector3d& l_S,
                        Vector3d* offset_B) {
  const model::SkeletonModel& m = layout.model();
  const model::Landmark& L = m.landmark(landmark);
  // A landmark on a sensored segment: itself. On an unsensored segment rigid to a sensored parent (the toe tip on
  // the toe, rigid to the foot): the joint where that rigid chain attaches (the ball of the foot). The rigid toe
  // stands for a toe that really bends: at toe-off the tip stays on the floor while the foot rotates about the
  // ball, so pinning the tip through a rigid toe would tilt the foot; the ball is where the foot's own contact is.
  model::SegmentIndex seg = L.segment;
  Vector3d l_X = L.p_B;
  Vector3d offset = Vector3d::Zero();  // the landmark from l_X; a rigid segment has its parent's axes
  while (layout.sensor_on(seg) < 0) {
    const SegmentRule& r = layout.rule(seg);
    if (r.rule != OrientationRule::kRigid) return false;
    const model::SegmentIndex parent = m.segment(seg).parent;
    if (!parent.valid() || layout.rule(parent).sensor != r.sensor ||
        (layout.rule(parent).rule != OrientationRule::kSensored &&
         layout.rule(parent).rule != OrientationRule::kRigid)) {
      return false;
    }
    offset += l_X;
    l_X = m.segment(seg).joint_offset_parent;  // the joint centre, in the parent's frame
    seg = parent;
  }
  if (offset_B != nullptr) *offset_B = offset;
  sensor = layout.sensor_on(seg);
  const SensorAlignment& s = layout.sensor(sensor);
  l_S = s.q_BS.conjugate() * (l_X - s.r_B);
  return true;
}

eskf::Measurement<3> contact_velocity_measurement(const eskf::State& state, const SensorBlocks& b,
                                                  const Vector3d& gyro_S, const Vector3d& l_S, double sigma_mps) {
  const Quaterniond q = state.quat(b.q);
  const Matrix3d R = q.toRotationMatrix();
  const Vector3d w = gyro_S - Vector3d(state.vec(b.bg));
  const Vector3d wl = w.cross(l_S);
  eskf::Measurement<3> m;
  m.residual = -(Vector3d(state.vec(b.v)) + R * wl);
  m.add_jacobian(b.v, Matrix3d::Identity());
  m.add_jacobian(b.q, Matrix3d(-R * skew(wl)));
  m.add_jacobian(b.bg, Matrix3d(R * skew(l_S)));
  m.noise = sigma_mps * sigma_mps * Matrix3d::Identity();
  return m;
}

eskf::Measurement<1> contact_vertical_velocity_measurement(const eskf::State& state, const SensorBlocks& b,
                                                           const Vector3d& gyro_S, const Vector3d& l_S,
                                                           double sigma_mps) {
  const eskf::Measurement<3> full = contact_velocity_measurement(state, b, gyro_S, l_S, sigma_mps);
  const Matrix3d R = state.quat(b.q).toRotationMatrix();
  const Vector3d wl = (gyro_S - Vector3d(state.vec(b.bg))).cross(l_S);
  using Row = Eigen::Matrix<double, 1, 3>;
  eskf::Measurement<1> m;
  m.residual(0) = full.residual(2);
  m.add_jacobian(b.v, Row(0.0, 0.0, 1.0));
  m.add_jacobian(b.q, Row((-R * skew(wl)).row(2)));
  m.add_jacobian(b.bg, Row((R * skew(l_S)).row(2)));
  m.noise(0, 0) = sigma_mps * sigma_mps;
  return m;
}

eskf::Measurement<3> contact_position_measurement(const eskf::State& state, const SensorBlocks& b,
                                                  const Vector3d& l_S, const Vector3d& p_contact_G, double sigma_xy,
                                                  double sigma_z) {
  const Matrix3d R = state.quat(b.q).toRotationMatrix();
  eskf::Measurement<3> m;
  m.residual = p_contact_G - (Vector3d(state.vec(b.p)) + R * l_S);
  m.add_jacobian(b.p, Matrix3d::Identity());
  m.add_jacobian(b.q, Matrix3d(-R * skew(l_S)));
  m.noise = Vector3d(sigma_xy * sigma_xy, sigma_xy * sigma_xy, sigma_z * sigma_z).asDiagonal();
  return m;
}

eskf::Measurement<1> contact_height_measurement(const eskf::State& state, const SensorBlocks& b, const Vector3d& l_S,
                                                double z_contact, double sigma_z) {
  const Matrix3d R = state.quat(b.q).toRotationMatrix();
  eskf::Measurement<1> m;
  m.residual(0) = z_contact - (state.vec(b.p).z() + (R * l_S).z());
  m.add_jacobian(b.p, Eigen::Matrix<double, 1, 3>(0.0, 0.0, 1.0));
  m.add_jacobian(b.q, Eigen::Matrix<double, 1, 3>(-(R * skew(l_S)).row(2)));
  m.noise(0, 0) = sigma_z * sigma_z;
  return m;
}

eskf::Measurement<2> gravity_measurement(const eskf::State& state, eskf::BlockRef<eskf::So3> q, const Vector3d& f_lp_S,
                                         const Vector3d& f_expected_G, double sigma_mps2) {
  const Vector3d h = state.quat(q).conjugate() * f_expected_G;
  const double n = f_lp_S.norm();
  // The plane normal to the measured direction d (h's when nothing was measured): a basis fixed by the measurement,
  // so that the Jacobian is exact. The row left out is the one along d, which is h's direction up to the residual:
  // along h the 3-row residual has no Jacobian (h^T [h]x = 0), so it carried no information.
  const Vector3d d = n > 0.0 ? Vector3d(f_lp_S / n) : h.normalized();
  Eigen::Index least = 0;
  d.cwiseAbs().minCoeff(&least);
  const Vector3d u = d.cross(Vector3d::Unit(least)).normalized();
  Eigen::Matrix<double, 2, 3> B;
  B.row(0) = u.transpose();
  B.row(1) = d.cross(u).transpose();
  eskf::Measurement<2> m;
  m.residual = B * ((n > 0.0 ? Vector3d(f_lp_S * (f_expected_G.norm() / n)) : h) - h);
  m.add_jacobian(q, Eigen::Matrix<double, 2, 3>(B * skew(h)));
  m.noise = sigma_mps2 * sigma_mps2 * Eigen::Matrix2d::Identity();
  return m;
}

eskf::Measurement<1> heading_measurement(const eskf::State& state, const SensorBlocks& b, const Vector3d& m_S,
                                         double beta_ref, double sigma_rad) {
  const Matrix3d R = state.quat(b.q).toRotationMatrix();
  const Vector3d m_G = R * m_S;
  eskf::Measurement<1> m;
  m.residual(0) = wrap(beta_ref - std::atan2(m_G.y(), m_G.x()));
  // d beta / d(R dtheta) = [-m_z m_x / h^2, -m_z m_y / h^2, 1]; heading only keeps the vertical part: e_z^T R.
  m.add_jacobian(b.q, Eigen::Matrix<double, 1, 3>(R.row(2)));
  m.noise(0, 0) = sigma_rad * sigma_rad;
  return m;
}

}  // namespace kt::body
