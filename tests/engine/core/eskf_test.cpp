// The generic ESKF core (engine/core/eskf.h) against dense textbook references, plus its gating and safety paths,
// and the shared measurement-Jacobian checker (tests/testing/jacobian_checker.h) on a nonlinear model.
//
// Tolerances: the references compute the same posterior with different (dense, textbook) formulas. With O(1)
// covariances and states, each step rounds by ~1e-15 per entry (more for the 207-state case: ~N ulp); 1e-10 leaves
// a margin of several orders over a few dozen steps, while any algebraic mistake (a missing term, a wrong block, a
// transposed Jacobian) errs by > 1e-3.
#include "engine/core/eskf.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "engine/core/chi2.h"
#include "tests/testing/jacobian_checker.h"

namespace kt::eskf {
namespace {

using math::Mat3;
using math::Quat;
using math::Vec3;
using Eigen::MatrixXd;
using Eigen::VectorXd;

constexpr double kRefTol = 1e-10;  // see the file comment

MatrixXd random_matrix(int rows, int cols, std::mt19937& rng, double sigma = 1.0) {
  std::normal_distribution<double> g(0.0, sigma);
  MatrixXd A(rows, cols);
  for (int j = 0; j < cols; ++j)
    for (int i = 0; i < rows; ++i) A(i, j) = g(rng);
  return A;
}
// SPD with eigenvalues in roughly [floor, 4 + floor]: well conditioned, so the references stay accurate.
MatrixXd random_spd(int n, std::mt19937& rng, double floor = 0.1) {
  const MatrixXd A = random_matrix(n, n, rng);
  MatrixXd P = A * A.transpose() / n + floor * MatrixXd::Identity(n, n);
  return 0.5 * (P + P.transpose());
}
Vec3 random_vec3(std::mt19937& rng, double sigma = 1.0) { return random_matrix(3, 1, rng, sigma); }
Quat random_quat(std::mt19937& rng) { return Quat(Eigen::Vector4d(random_matrix(4, 1, rng))).normalized(); }

// "prefix<i>". (Not "q" + std::to_string(i): GCC 12 raises a false -Wrestrict on it at -O3, GCC bug 105329.)
std::string indexed(const char* prefix, int i) {
  std::string name(prefix);
  name += std::to_string(i);
  return name;
}

double max_abs(const MatrixXd& a) { return a.size() ? a.cwiseAbs().maxCoeff() : 0.0; }
double min_eigenvalue(const MatrixXd& P) { return Eigen::SelfAdjointEigenSolver<MatrixXd>(P).eigenvalues().minCoeff(); }

// The dense textbook update of the error state: S = H P H^T + R, K = P H^T S^-1, dx = K r, P = (I - K H) P, then
// injection (State::plus) and the SO(3) reset P = G P G^T with G_b = I - [dtheta_b]x / 2 (Sola 2017, sec. 7.2).
VectorXd dense_update(State& s, const MatrixXd& H, const VectorXd& r, const MatrixXd& R) {
  MatrixXd& P = s.covariance();
  const int n = static_cast<int>(P.rows());
  const MatrixXd S = H * P * H.transpose() + R;
  const MatrixXd K = P * H.transpose() * S.inverse();
  const VectorXd dx = K * r;
  P = ((MatrixXd::Identity(n, n) - K * H) * P).eval();
  s.plus(dx);
  MatrixXd G = MatrixXd::Identity(n, n);
  for (const BlockInfo& b : s.blocks())
    if (b.is_so3) G.block<3, 3>(b.err_offset, b.err_offset) -= 0.5 * math::skew(dx.segment<3>(b.err_offset));
  P = (G * P * G.transpose()).eval();
  return dx;
}

// Every update form the core offers; each test that compares with a reference runs both.
constexpr UpdateForm kForms[] = {UpdateForm::kSymmetricDowndate, UpdateForm::kJoseph};
const char* form_name(UpdateForm f) { return f == UpdateForm::kJoseph ? "joseph" : "symmetric_downdate"; }

// ---------------------------------------------------------------------------------------------------------------
// (1) Linear-Gaussian systems: the ESKF is exactly the Kalman filter
// ---------------------------------------------------------------------------------------------------------------

TEST(EskfLinear, ScalarRandomWalkEqualsTextbookKf) {
  for (UpdateForm form : kForms) {
    std::mt19937 rng(101);
    std::normal_distribution<double> g(0.0, 1.0);
    State s0;
    const auto x = s0.add_scalar("x", 0.5, 2.0);
    Filter f(s0);
    f.set_update_form(form);
    const ChannelId ch = f.add_channel("x", 1, 0.0);
    double x_kf = 0.5, P_kf = 4.0, x_true = 1.3;
    const double q = 0.01, R = 0.25;
    Transition tr;
    for (int k = 0; k < 40; ++k) {
      x_true += std::sqrt(q) * g(rng);
      tr.clear();
      tr.add_noise(x, q);
      f.predict(tr);
      P_kf += q;
      const double z = x_true + std::sqrt(R) * g(rng);
      Measurement<1> m;
      m.residual << z - f.state().scalar(x);
      m.add_jacobian(x, Eigen::Matrix<double, 1, 1>(1.0));
      m.noise << R;
      ASSERT_TRUE(f.update(ch, m).accepted());
      const double K = P_kf / (P_kf + R);
      x_kf += K * (z - x_kf);
      P_kf = (1.0 - K) * P_kf;
      EXPECT_NEAR(f.state().scalar(x), x_kf, kRefTol) << form_name(form) << " step " << k;
      EXPECT_NEAR(f.state().covariance()(0, 0), P_kf, kRefTol) << form_name(form) << " step " << k;
    }
    EXPECT_EQ(f.stats(ch).accepted, 40u);
    EXPECT_EQ(f.covariance_repairs(), 0u);
  }
}

// An R^3 random walk (full process noise) measured by scalar projections and by full 3D measurements.
TEST(EskfLinear, Vector3RandomWalkEqualsTextbookKf) {
  for (UpdateForm form : kForms) {
    std::mt19937 rng(104);
    State s0;
    const auto x = s0.add_vector<3>("x", Vec3(0.2, -0.1, 0.4), 1.5);
    Filter f(s0);
    f.set_update_form(form);
    const ChannelId c1 = f.add_channel("projection", 1, 0.0);
    const ChannelId c3 = f.add_channel("direct", 3, 0.0);
    Vec3 x_kf = s0.vec(x), x_true = random_vec3(rng);
    Mat3 P_kf = s0.cov_block(x);
    const Mat3 Q = 0.01 * random_spd(3, rng);
    const Eigen::LLT<Mat3> Q_sqrt(Q);
    Transition tr;
    for (int k = 0; k < 40; ++k) {
      x_true += Q_sqrt.matrixL() * random_vec3(rng);
      tr.clear();
      tr.add_noise(x, x, Q);
      f.predict(tr);
      P_kf += Q;
      UpdateResult res;
      Eigen::MatrixXd H, R;
      VectorXd z;
      if (k % 2 == 0) {
        H = random_matrix(1, 3, rng);
        R = MatrixXd::Constant(1, 1, 0.04);
        z = H * x_true + random_matrix(1, 1, rng, 0.2);
        Measurement<1> m;
        m.residual = z - H * f.state().vec(x);
        m.add_jacobian(x, Eigen::Matrix<double, 1, 3>(H));
        m.noise = R;
        res = f.update(c1, m);
      } else {
        H = Mat3::Identity();
        R = 0.05 * random_spd(3, rng);
        z = x_true + random_vec3(rng, 0.2);
        Measurement<3> m;
        m.residual = z - f.state().vec(x);
        m.add_jacobian(x, Mat3(H));
        m.noise = R;
        res = f.update(c3, m);
      }
      ASSERT_TRUE(res.accepted());
      const MatrixXd S = H * P_kf * H.transpose() + R;
      const MatrixXd K = P_kf * H.transpose() * S.inverse();
      x_kf += K * (z - H * x_kf);
      P_kf = (Mat3::Identity() - K * H) * P_kf;
      EXPECT_LT(max_abs(f.state().vec(x) - x_kf), kRefTol) << form_name(form) << " step " << k;
      EXPECT_LT(max_abs(f.state().covariance() - P_kf), kRefTol) << form_name(form) << " step " << k;
    }
    EXPECT_EQ(f.covariance_repairs(), 0u);
  }
}

// A constant-velocity model in R^3 (position and velocity blocks, F with an off-diagonal block), measured through
// scalar, 2D and 3D measurements with full Jacobians and correlated noise.
TEST(EskfLinear, ConstantVelocity3dEqualsTextbookKf) {
  for (UpdateForm form : kForms) {
    std::mt19937 rng(102);
    State s0;
    const auto p = s0.add_vector<3>("p", Vec3(0.1, -0.2, 0.3), 1.0);
    const auto v = s0.add_vector<3>("v", Vec3(0.0, 0.5, 0.0), 0.5);
    Filter f(s0);
    f.set_update_form(form);
    const ChannelId c1 = f.add_channel("range_like", 1, 0.0);
    const ChannelId c2 = f.add_channel("xy", 2, 0.0);
    const ChannelId c3 = f.add_channel("pos", 3, 0.0);

    VectorXd x_kf = s0.nominal();
    MatrixXd P_kf = s0.covariance();
    const double dt = 0.1;
    MatrixXd F = MatrixXd::Identity(6, 6);
    F.block<3, 3>(0, 3) = dt * Mat3::Identity();
    const Mat3 Qv = 0.01 * random_spd(3, rng);
    MatrixXd Q = MatrixXd::Zero(6, 6);
    Q.block<3, 3>(3, 3) = Qv;

    Transition tr;
    for (int k = 0; k < 30; ++k) {
      // Predict: the model propagates the nominal itself; the core propagates P.
      tr.clear();
      tr.set(p, v, Mat3(dt * Mat3::Identity()));
      tr.add_noise(v, v, Mat3(Qv));
      f.predict(tr);
      f.state().vec(p) += dt * f.state().vec(v);
      x_kf = F * x_kf;
      P_kf = F * P_kf * F.transpose() + Q;

      // Update with a measurement of dimension 1, 2 or 3 in turn: z = H x + noise.
      const int dim = 1 + k % 3;
      const MatrixXd H = random_matrix(dim, 6, rng);
      const MatrixXd R = 0.1 * random_spd(dim, rng);
      const VectorXd z = H * x_kf + random_matrix(dim, 1, rng, 0.3);
      const VectorXd r = z - H * f.state().nominal();
      UpdateResult res;
      if (dim == 1) {
        Measurement<1> m;
        m.residual = r;
        m.add_jacobian(p, Eigen::Matrix<double, 1, 3>(H.leftCols<3>()));
        m.add_jacobian(v, Eigen::Matrix<double, 1, 3>(H.rightCols<3>()));
        m.noise = R;
        res = f.update(c1, m);
      } else if (dim == 2) {
        Measurement<2> m;
        m.residual = r;
        m.add_jacobian(v, Eigen::Matrix<double, 2, 3>(H.rightCols<3>()));  // blocks in any order
        m.add_jacobian(p, Eigen::Matrix<double, 2, 3>(H.leftCols<3>()));
        m.noise = R;
        res = f.update(c2, m);
      } else {
        Measurement<3> m;
        m.residual = r;
        m.add_jacobian(p, Mat3(H.leftCols<3>()));
        m.add_jacobian(v, Mat3(H.rightCols<3>()));
        m.noise = R;
        res = f.update(c3, m);
      }
      ASSERT_TRUE(res.accepted());
      const MatrixXd S = H * P_kf * H.transpose() + R;
      const MatrixXd K = P_kf * H.transpose() * S.inverse();
      EXPECT_NEAR(res.chi2, (z - H * x_kf).dot(S.inverse() * (z - H * x_kf)), kRefTol * std::max(1.0, res.chi2));
      x_kf += K * (z - H * x_kf);
      P_kf = (MatrixXd::Identity(6, 6) - K * H) * P_kf;
      EXPECT_LT(max_abs(f.state().nominal() - x_kf), kRefTol) << form_name(form) << " step " << k;
      EXPECT_LT(max_abs(f.state().covariance() - P_kf), kRefTol) << form_name(form) << " step " << k;
    }
    EXPECT_EQ(f.covariance_repairs(), 0u);
  }
}

// Both update forms give the same posterior (to rounding) on the same sequence.
TEST(EskfLinear, SymmetricDowndateAndJosephAgree) {
  std::mt19937 rng(103);
  State s0;
  const auto a = s0.add_vector<3>("a", Vec3::Zero(), 1.0);
  const auto b = s0.add_vector<2>("b", Eigen::Vector2d::Zero(), 1.0);
  s0.covariance() = random_spd(5, rng);
  Filter fd(s0), fj(s0);
  fj.set_update_form(UpdateForm::kJoseph);
  const ChannelId cd = fd.add_channel("m", 2, 0.0), cj = fj.add_channel("m", 2, 0.0);
  for (int k = 0; k < 20; ++k) {
    Measurement<2> m;
    m.residual = random_matrix(2, 1, rng);
    m.add_jacobian(a, Eigen::Matrix<double, 2, 3>(random_matrix(2, 3, rng)));
    m.add_jacobian(b, Eigen::Matrix<double, 2, 2>(random_matrix(2, 2, rng)));
    m.noise = 0.05 * random_spd(2, rng);
    ASSERT_TRUE(fd.update(cd, m).accepted());
    ASSERT_TRUE(fj.update(cj, m).accepted());
    EXPECT_LT(max_abs(fd.state().covariance() - fj.state().covariance()), kRefTol) << "step " << k;
    EXPECT_LT(max_abs(fd.state().nominal() - fj.state().nominal()), kRefTol) << "step " << k;
  }
}

// ---------------------------------------------------------------------------------------------------------------
// (2) Prediction with a sparse F with off-diagonal blocks: F P F^T + Q
// ---------------------------------------------------------------------------------------------------------------

TEST(EskfPredict, SparseTransitionEqualsDenseFPFtPlusQInAnyOrder) {
  std::mt19937 rng(201);
  State s0;
  const auto a = s0.add_so3("a", random_quat(rng), 0.1);          // touched, with a diagonal block
  const auto b = s0.add_vector<3>("b", Vec3::Zero(), 1.0);        // touched, identity diagonal kept
  const auto c = s0.add_vector<2>("c", Eigen::Vector2d::Zero(), 1.0);  // touched, with a diagonal block
  const auto d = s0.add_scalar("d", 0.0, 1.0);                    // touched, off-diagonal only
  const auto e = s0.add_vector<3>("e", Vec3::Zero(), 1.0);        // not touched (noise only)
  const int n = s0.error_dim();
  s0.covariance() = random_spd(n, rng);

  const Mat3 Faa = Mat3(random_matrix(3, 3, rng, 0.5)) + Mat3::Identity();
  const Mat3 Fab = random_matrix(3, 3, rng, 0.2);
  const Eigen::Matrix<double, 2, 3> Fca = random_matrix(2, 3, rng, 0.3);
  const Eigen::Matrix2d Fcc = Eigen::Matrix2d(random_matrix(2, 2, rng, 0.3)) + Eigen::Matrix2d::Identity();
  const Mat3 Fbe = random_matrix(3, 3, rng, 0.2);
  const Eigen::Matrix<double, 1, 2> Fdc = random_matrix(1, 2, rng, 0.4);
  const Mat3 Qbb = 0.01 * random_spd(3, rng);
  const Eigen::Matrix<double, 3, 2> Qbc = random_matrix(3, 2, rng, 0.001);
  const Eigen::Matrix2d Qcc = 0.02 * random_spd(2, rng);

  // Each step writes the sparse Transition and the dense F, Q it stands for.
  using Step = std::function<void(Transition&, MatrixXd&, MatrixXd&)>;
  std::vector<Step> steps = {
      [&](Transition& t, MatrixXd& F, MatrixXd&) { t.set(a, a, Faa); F.block<3, 3>(0, 0) = Faa; },
      [&](Transition& t, MatrixXd& F, MatrixXd&) { t.set(a, b, Fab); F.block<3, 3>(0, 3) = Fab; },
      [&](Transition& t, MatrixXd& F, MatrixXd&) { t.set(c, a, Fca); F.block<2, 3>(6, 0) = Fca; },
      [&](Transition& t, MatrixXd& F, MatrixXd&) { t.set(c, c, Fcc); F.block<2, 2>(6, 6) = Fcc; },
      [&](Transition& t, MatrixXd& F, MatrixXd&) { t.set(b, e, Fbe); F.block<3, 3>(3, 9) = Fbe; },
      [&](Transition& t, MatrixXd& F, MatrixXd&) { t.set(d, c, Fdc); F.block<1, 2>(8, 6) = Fdc; },
      [&](Transition& t, MatrixXd&, MatrixXd& Q) {
        t.add_noise(a, 1e-3);
        Q.block<3, 3>(0, 0) += 1e-3 * Mat3::Identity();
      },
      [&](Transition& t, MatrixXd&, MatrixXd& Q) { t.add_noise(b, b, Qbb); Q.block<3, 3>(3, 3) += Qbb; },
      [&](Transition& t, MatrixXd&, MatrixXd& Q) {
        t.add_noise(b, c, Qbc);
        Q.block<3, 2>(3, 6) += Qbc;
        Q.block<2, 3>(6, 3) += Qbc.transpose();
      },
      [&](Transition& t, MatrixXd&, MatrixXd& Q) { t.add_noise(c, c, Qcc); Q.block<2, 2>(6, 6) += Qcc; },
      [&](Transition& t, MatrixXd&, MatrixXd& Q) {
        t.add_noise(e, 0.5);
        Q.block<3, 3>(9, 9) += 0.5 * Mat3::Identity();
      },
  };
  ASSERT_EQ(d.err_offset, 8);
  ASSERT_EQ(e.err_offset, 9);

  Transition tr;
  for (int order = 0; order < 8; ++order) {
    if (order > 0) std::shuffle(steps.begin(), steps.end(), rng);
    Filter f(s0);
    MatrixXd F = MatrixXd::Identity(n, n), Q = MatrixXd::Zero(n, n);
    tr.clear();  // reused: clear() must forget the previous order's entries
    for (const Step& st : steps) st(tr, F, Q);
    f.predict(tr);
    const MatrixXd expected = F * s0.covariance() * F.transpose() + Q;
    // 12-dim products of O(1) entries: ~1e-15; 1e-12 still catches any wrong block.
    EXPECT_LT(max_abs(f.state().covariance() - expected), 1e-12) << "order " << order;
    EXPECT_EQ(f.state().covariance(), f.state().covariance().transpose()) << "exactly symmetric, order " << order;
    EXPECT_EQ(f.state().nominal(), s0.nominal()) << "predict leaves the nominal to the model";
    EXPECT_EQ(f.covariance_repairs(), 0u);
  }

  // An empty transition leaves P exactly as it was.
  Filter f(s0);
  tr.clear();
  f.predict(tr);
  EXPECT_EQ(f.state().covariance(), s0.covariance());
}

// The dense prediction works on F's block-diagonal spans (the ranges its entries couple) and the gaps between them
// (F = I there), with a fixed-size path for 12-wide spans (a body's sensor) and the entry-by-entry algorithm when a
// span is wider than the dense limit. Every case must be F P F^T + Q, exactly symmetric.
TEST(EskfPredict, SpansGapsAndWideCouplingsEqualDenseFPFt) {
  std::mt19937 rng(202);
  State s0;
  const auto g0 = s0.add_vector<2>("g0", Eigen::Vector2d::Zero(), 1.0);  // gap before the first span
  std::vector<BlockRef<So3>> q;
  std::vector<BlockRef<Rn<3>>> p, v, bg;
  for (int i = 0; i < 3; ++i) {  // three 12-wide spans: q, p, v, bg as a body's sensor
    q.push_back(s0.add_so3(indexed("q", i), random_quat(rng), 0.1));
    p.push_back(s0.add_vector<3>(indexed("p", i), Vec3::Zero(), 1.0));
    v.push_back(s0.add_vector<3>(indexed("v", i), Vec3::Zero(), 1.0));
    bg.push_back(s0.add_vector<3>(indexed("bg", i), Vec3::Zero(), 1.0));
  }
  const auto g1 = s0.add_scalar("g1", 0.0, 1.0);  // gap between spans (noise only)
  const auto cp = s0.add_vector<3>("cp", Vec3::Zero(), 1.0);  // a 6-wide span: cp <- cv
  const auto cv = s0.add_vector<3>("cv", Vec3::Zero(), 1.0);
  const auto g2 = s0.add_vector<6>("g2", Eigen::Matrix<double, 6, 1>::Zero(), 1.0);  // gap at the end
  const int n = s0.error_dim();
  s0.covariance() = random_spd(n, rng);
  MatrixXd F = MatrixXd::Identity(n, n), Q = MatrixXd::Zero(n, n);
  Transition tr;
  const auto set3 = [&](auto row, auto col, bool replace_diagonal) {
    const Mat3 m = replace_diagonal ? Mat3(Mat3::Identity() + Mat3(random_matrix(3, 3, rng, 0.1)))
                                    : Mat3(random_matrix(3, 3, rng, 0.2));
    tr.set(row, col, m);
    F.block<3, 3>(row.err_offset, col.err_offset) = m;
  };
  for (int i = 0; i < 3; ++i) {
    set3(q[i], q[i], true);
    set3(q[i], bg[i], false);
    set3(p[i], q[i], false);
    set3(p[i], v[i], false);
    set3(p[i], bg[i], false);
    set3(v[i], q[i], false);
    if (i != 1) set3(v[i], v[i], true);  // span 1 keeps the identity on v
  }
  set3(cp, cv, false);
  const Mat3 Qp = 0.01 * random_spd(3, rng);
  tr.add_noise(p[1], p[1], Qp);
  Q.block<3, 3>(p[1].err_offset, p[1].err_offset) += Qp;
  tr.add_noise(g1, 0.3);
  Q(g1.err_offset, g1.err_offset) += 0.3;
  tr.add_noise(g2, 0.2);
  Q.block<6, 6>(g2.err_offset, g2.err_offset) += 0.2 * Eigen::Matrix<double, 6, 6>::Identity();
  ASSERT_EQ(g0.err_offset, 0);
  ASSERT_EQ(n, 51);
  {
    Filter f(s0);
    f.predict(tr);
    const MatrixXd expected = F * s0.covariance() * F.transpose() + Q;
    EXPECT_LT(max_abs(f.state().covariance() - expected), 1e-12);
    EXPECT_EQ(f.state().covariance(), f.state().covariance().transpose());
  }
  // A coupling from the first span's orientation to the end's gap: one span [2, 51), 49 wide, beyond the dense
  // limit (48): the entry-by-entry algorithm.
  const Eigen::Matrix<double, 3, 6> Fqg = random_matrix(3, 6, rng, 0.2);
  tr.set(q[0], g2, Fqg);
  F.block<3, 6>(q[0].err_offset, g2.err_offset) = Fqg;
  {
    Filter f(s0);
    f.predict(tr);
    const MatrixXd expected = F * s0.covariance() * F.transpose() + Q;
    EXPECT_LT(max_abs(f.state().covariance() - expected), 1e-12);
    EXPECT_EQ(f.state().covariance(), f.state().covariance().transpose());
  }
}

// ---------------------------------------------------------------------------------------------------------------
// (3)-(5) Gating and safety: rejected measurements leave the state untouched and are counted
// ---------------------------------------------------------------------------------------------------------------

class EskfGate : public ::testing::Test {
 protected:
  EskfGate() {
    State s;
    x_ = s.add_vector<3>("x", Vec3(1.0, 2.0, 3.0), 1.0);
    filter_ = std::make_unique<Filter>(s);
    gated_ = filter_->add_channel("pos", 3, 0.99);
    free_ = filter_->add_channel("pos_free", 3, 0.0);
  }
  Measurement<3> position(const Vec3& residual, double sigma = 0.1) const {
    Measurement<3> m;
    m.residual = residual;
    m.add_jacobian(x_, Mat3(Mat3::Identity()));
    m.noise = sigma * sigma * Mat3::Identity();
    return m;
  }
  void expect_unchanged(const char* what) const {
    EXPECT_EQ(filter_->state().nominal(), nominal0_) << what;
    EXPECT_EQ(filter_->state().covariance(), P0_) << what;
  }
  void snapshot() {
    nominal0_ = filter_->state().nominal();
    P0_ = filter_->state().covariance();
  }

  BlockRef<Rn<3>> x_;
  std::unique_ptr<Filter> filter_;
  ChannelId gated_, free_;
  VectorXd nominal0_;
  MatrixXd P0_;
};

TEST_F(EskfGate, OutlierIsRejectedCountedAndLeavesTheStateUnchanged) {
  snapshot();
  const Measurement<3> m = position(Vec3(10.0, 0.0, 0.0));  // 10 sigma of S = 1.01 I
  const double chi2_expected = 100.0 / 1.01;
  const double threshold = chi2_quantile(3, 0.99);
  EXPECT_NEAR(filter_->mahalanobis2(m), chi2_expected, 1e-12 * chi2_expected);  // a 3x3 Cholesky solve: ulps
  expect_unchanged("mahalanobis2 must not modify the state");

  const UpdateResult r = filter_->update(gated_, m);
  EXPECT_EQ(r.decision, Decision::kRejectedGate);
  EXPECT_FALSE(r.accepted());
  EXPECT_NEAR(r.chi2, chi2_expected, 1e-12 * chi2_expected);
  EXPECT_EQ(r.threshold, threshold);
  EXPECT_GT(r.chi2, r.threshold);
  const ChannelStats& st = filter_->stats(gated_);
  EXPECT_EQ(st.rejected_gate, 1u);
  EXPECT_EQ(st.accepted, 0u);
  EXPECT_EQ(st.total(), 1u);
  EXPECT_EQ(st.nis_sum, 0.0);
  EXPECT_EQ(st.threshold, threshold);
  expect_unchanged("a gated measurement");
  EXPECT_STREQ(to_string(r.decision), "rejected_gate");
}

TEST_F(EskfGate, InlierIsAcceptedAndItsNisCounted) {
  const Measurement<3> m = position(Vec3(0.5, -0.5, 0.2));
  const UpdateResult r = filter_->update(gated_, m);
  ASSERT_TRUE(r.accepted());
  EXPECT_LT(r.chi2, r.threshold);
  EXPECT_EQ(filter_->stats(gated_).accepted, 1u);
  EXPECT_NEAR(filter_->stats(gated_).nis_sum, r.chi2, 0.0);
  EXPECT_NEAR(filter_->stats(gated_).mean_nis(), r.chi2, 0.0);
  // x <- x + P (P + R)^-1 r with P = I, R = 0.01 I: the 3x3 solve rounds by ulps.
  EXPECT_LT((filter_->state().vec(x_) - (Vec3(1.0, 2.0, 3.0) + m.residual / 1.01)).norm(), 1e-14);
}

TEST_F(EskfGate, GateFalseBypassesTheGate) {
  const Measurement<3> m = position(Vec3(10.0, 0.0, 0.0));
  const UpdateResult r = filter_->update(gated_, m, /*gate=*/false);
  EXPECT_TRUE(r.accepted());
  EXPECT_EQ(r.threshold, std::numeric_limits<double>::infinity());
  EXPECT_GT(r.chi2, chi2_quantile(3, 0.99));
  EXPECT_EQ(filter_->stats(gated_).accepted, 1u);
  EXPECT_EQ(filter_->stats(gated_).rejected_gate, 0u);
  EXPECT_LT((filter_->state().vec(x_) - (Vec3(1.0, 2.0, 3.0) + m.residual / 1.01)).norm(), 1e-14);
}

TEST_F(EskfGate, ZeroGateProbabilityDisablesGating) {
  EXPECT_EQ(filter_->stats(free_).threshold, std::numeric_limits<double>::infinity());
  const UpdateResult r = filter_->update(free_, position(Vec3(1e3, 0.0, 0.0)));  // a 1000-sigma residual
  EXPECT_TRUE(r.accepted());
  EXPECT_EQ(r.threshold, std::numeric_limits<double>::infinity());
  EXPECT_EQ(filter_->stats(free_).accepted, 1u);
  EXPECT_THAT(filter_->summary(), ::testing::HasSubstr("pos_free: 1 accepted, 0 gated"));
}

TEST_F(EskfGate, NonFiniteInputsAreRejected) {
  snapshot();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  Measurement<3> m = position(Vec3(0.1, nan, 0.0));
  EXPECT_EQ(filter_->update(gated_, m).decision, Decision::kRejectedNonFinite);
  EXPECT_EQ(filter_->update(gated_, m, /*gate=*/false).decision, Decision::kRejectedNonFinite);
  EXPECT_EQ(filter_->update(free_, m).decision, Decision::kRejectedNonFinite);
  Measurement<3> mj;
  mj.residual = Vec3(0.1, 0.0, 0.0);
  Mat3 J = Mat3::Identity();
  J(1, 2) = inf;
  mj.add_jacobian(x_, J);
  EXPECT_EQ(filter_->update(gated_, mj).decision, Decision::kRejectedNonFinite);
  Measurement<3> mn = position(Vec3(0.1, 0.0, 0.0));
  mn.noise(0, 0) = nan;
  EXPECT_EQ(filter_->update(gated_, mn).decision, Decision::kRejectedNonFinite);
  EXPECT_EQ(filter_->stats(gated_).rejected_nonfinite, 4u);
  EXPECT_EQ(filter_->stats(free_).rejected_nonfinite, 1u);
  EXPECT_EQ(filter_->stats(gated_).accepted, 0u);
  expect_unchanged("non-finite measurements");
  EXPECT_EQ(filter_->covariance_repairs(), 0u);
}

TEST_F(EskfGate, NonPositiveDefiniteInnovationIsRejected) {
  snapshot();
  Measurement<3> m = position(Vec3(0.1, 0.0, 0.0));
  m.noise = -10.0 * Mat3::Identity();  // S = P + R = -9 I
  UpdateResult r = filter_->update(gated_, m, /*gate=*/false);
  EXPECT_EQ(r.decision, Decision::kRejectedNumerical);
  // A measurement that observes nothing, with zero noise: S = 0, singular.
  Measurement<3> empty;
  empty.residual = Vec3(1.0, 0.0, 0.0);
  empty.noise.setZero();
  r = filter_->update(free_, empty);
  EXPECT_EQ(r.decision, Decision::kRejectedNumerical);
  EXPECT_EQ(filter_->stats(gated_).rejected_numerical, 1u);
  EXPECT_EQ(filter_->stats(free_).rejected_numerical, 1u);
  EXPECT_EQ(filter_->mahalanobis2(m), std::numeric_limits<double>::infinity());
  expect_unchanged("non-PD innovations");
  EXPECT_EQ(filter_->covariance_repairs(), 0u);
}

TEST(EskfChannels, BadChannelArgumentsThrow) {
  State s;
  s.add_scalar("x", 0.0, 1.0);
  Filter f(s);
  EXPECT_THROW(f.add_channel("a", 0, 0.9), std::invalid_argument);
  EXPECT_THROW(f.add_channel("a", 1, 1.0), std::invalid_argument);
  EXPECT_THROW(f.add_channel("a", 1, -0.1), std::invalid_argument);
  EXPECT_THROW(f.add_channel("a", 1, std::nan("")), std::invalid_argument);
  EXPECT_TRUE(f.channels().empty());
}

TEST(EskfMeasurement, CapacityAndInvalidBlocksThrow) {
  State s;
  std::vector<BlockRef<Scalar>> b;
  for (int i = 0; i < 9; ++i) b.push_back(s.add_scalar(indexed("s", i), 0.0, 1.0));
  Measurement<1> m;
  for (int i = 0; i < Measurement<1>::kMaxBlocks; ++i) m.add_jacobian(b[i], Eigen::Matrix<double, 1, 1>(1.0));
  EXPECT_THROW(m.add_jacobian(b[8], Eigen::Matrix<double, 1, 1>(1.0)), std::length_error);
  EXPECT_EQ(m.block_count(), Measurement<1>::kMaxBlocks);
  // Width: two 24-wide blocks fill the 48 columns.
  const auto w1 = s.add_vector<24>("w1", Eigen::Matrix<double, 24, 1>::Zero(), 1.0);
  const auto w2 = s.add_vector<24>("w2", Eigen::Matrix<double, 24, 1>::Zero(), 1.0);
  Measurement<1> mw;
  mw.add_jacobian(w1, Eigen::Matrix<double, 1, 24>::Ones());
  mw.add_jacobian(w2, Eigen::Matrix<double, 1, 24>::Ones());
  EXPECT_THROW(mw.add_jacobian(b[0], Eigen::Matrix<double, 1, 1>(1.0)), std::length_error);
  EXPECT_EQ(mw.H().cols(), 48);
  Measurement<1> mi;
  EXPECT_THROW(mi.add_jacobian(BlockRef<Scalar>{}, Eigen::Matrix<double, 1, 1>(1.0)), std::invalid_argument);
  mw.clear_jacobians();
  EXPECT_EQ(mw.block_count(), 0);
  EXPECT_EQ(mw.H().cols(), 0);
}

// ---------------------------------------------------------------------------------------------------------------
// (6) An SO(3) block measured directly
// ---------------------------------------------------------------------------------------------------------------

// r = Log(q_hat^-1 q_meas), H = I (q = q_hat Exp(dtheta)), with a gyro-bias-like block coupled in by F. The estimate
// converges to the truth and P stays exactly symmetric and PSD over many predict/update cycles.
TEST(EskfSo3, DirectOrientationMeasurementCorrectsAndKeepsPPsd) {
  for (UpdateForm form : kForms) {
    std::mt19937 rng(601);
    std::normal_distribution<double> g(0.0, 1.0);
    const Quat q_true = random_quat(rng);
    State s0;
    const auto q = s0.add_so3("q_GS", math::boxplus(q_true, Vec3(0.3, -0.4, 0.2)), 0.5);
    const auto bg = s0.add_vector<3>("gyr_bias", Vec3::Zero(), 0.01, BlockRole::kBias);
    Filter f(s0);
    f.set_update_form(form);
    const ChannelId ch = f.add_channel("orientation", 3, 0.999);
    const double sigma = 0.02, dt = 0.01;
    Transition tr;
    for (int k = 0; k < 400; ++k) {
      tr.clear();
      tr.set(q, bg, Mat3(-dt * Mat3::Identity()));
      tr.add_noise(q, 1e-5);
      tr.add_noise(bg, 1e-8);
      f.predict(tr);
      const Quat q_meas = math::boxplus(q_true, Vec3(sigma * g(rng), sigma * g(rng), sigma * g(rng)));
      Measurement<3> m;
      m.residual = math::boxminus(q_meas, f.state().quat(q));
      m.add_jacobian(q, Mat3(Mat3::Identity()));
      m.noise = sigma * sigma * Mat3::Identity();
      const double before = math::angle(f.state().quat(q).conjugate() * q_meas);
      ASSERT_TRUE(f.update(ch, m).accepted()) << form_name(form) << " step " << k;
      const double after = math::angle(f.state().quat(q).conjugate() * q_meas);
      // H = I and K_qq = P_qq (P_qq + R)^-1 with eigenvalues in (0, 1): every update moves toward q_meas.
      EXPECT_LT(after, before) << form_name(form) << " step " << k;
      if (k == 0) {
        // P_qq = 0.25 I against R = 4e-4 I: the first update moves ~99.8% of the way to q_meas (up to the
        // linearisation of Log at a 0.54 rad residual).
        EXPECT_LT(after, 0.05 * before) << form_name(form);
      }
      const MatrixXd& P = f.state().covariance();
      ASSERT_EQ(P, P.transpose()) << "exactly symmetric, " << form_name(form) << " step " << k;
      // Rounding of O(1e-4) entries: far below 1e-12.
      ASSERT_GE(min_eigenvalue(P), -1e-12) << form_name(form) << " step " << k;
    }
    // Steady state: sigma_theta ~ 1.3e-2 rad per axis (R = 4e-4, Q = 1e-5 per step): 0.08 rad is > 3.5 sigma of the
    // error norm, and the run is deterministic.
    EXPECT_LT(math::angle(f.state().quat(q).conjugate() * q_true), 0.08) << form_name(form);
    EXPECT_EQ(f.covariance_repairs(), 0u);
    EXPECT_EQ(f.stats(ch).accepted, 400u);
  }
}

// ---------------------------------------------------------------------------------------------------------------
// (7) A body-sized state against a dense reference
// ---------------------------------------------------------------------------------------------------------------

// 23 segments x (orientation, position, velocity) = 69 blocks, 207 error states, fully correlated P; 3D
// measurements between random pairs of blocks (like joint constraints), interleaved with predictions that couple
// position and velocity. Every step equals the dense textbook ESKF (dense_update above).
TEST(EskfLarge, SparseMeasurementsOnA207StateEqualDenseReference) {
  for (UpdateForm form : kForms) {
    std::mt19937 rng(701);
    State s0;
    std::vector<BlockRef<So3>> qs;
    std::vector<BlockRef<Rn<3>>> ps, vs;
    for (int i = 0; i < 23; ++i) {
      qs.push_back(s0.add_so3(indexed("q", i), random_quat(rng), 0.1));
      ps.push_back(s0.add_vector<3>(indexed("p", i), random_vec3(rng), 0.1));
      vs.push_back(s0.add_vector<3>(indexed("v", i), random_vec3(rng), 0.1));
    }
    const int n = s0.error_dim();
    ASSERT_EQ(n, 207);
    s0.covariance() = 0.1 * random_spd(n, rng, 0.5);
    Filter f(s0);
    f.set_update_form(form);
    const ChannelId ch = f.add_channel("pair", 3, 0.0);
    State ref = s0;

    std::uniform_int_distribution<int> seg(0, 22), kind(0, 2);
    Transition tr;
    for (int k = 0; k < 30; ++k) {
      if (k % 10 == 5) {
        // p += dt v for every segment, noise on v.
        const double dt = 0.01;
        tr.clear();
        MatrixXd F = MatrixXd::Identity(n, n), Q = MatrixXd::Zero(n, n);
        for (int i = 0; i < 23; ++i) {
          tr.set(ps[i], vs[i], Mat3(dt * Mat3::Identity()));
          tr.add_noise(vs[i], 1e-4);
          F.block<3, 3>(ps[i].err_offset, vs[i].err_offset) = dt * Mat3::Identity();
          Q.block<3, 3>(vs[i].err_offset, vs[i].err_offset) = 1e-4 * Mat3::Identity();
        }
        f.predict(tr);
        ref.covariance() = F * ref.covariance() * F.transpose() + Q;
      }
      // A 3D measurement between two different blocks with random Jacobians.
      int i = seg(rng), j = seg(rng);
      if (j == i) j = (i + 1) % 23;
      const int ki = kind(rng), kj = kind(rng);
      auto err_offset = [&](int s, int kd) {
        return kd == 0 ? qs[s].err_offset : kd == 1 ? ps[s].err_offset : vs[s].err_offset;
      };
      const Mat3 Hi = random_matrix(3, 3, rng), Hj = random_matrix(3, 3, rng);
      Measurement<3> m;
      m.residual = random_vec3(rng, 0.3);
      auto add = [&](int s, int kd, const Mat3& J) {
        if (kd == 0) m.add_jacobian(qs[s], J);
        else if (kd == 1) m.add_jacobian(ps[s], J);
        else m.add_jacobian(vs[s], J);
      };
      add(i, ki, Hi);
      add(j, kj, Hj);
      m.noise = 0.01 * Mat3::Identity();
      MatrixXd H = MatrixXd::Zero(3, n);
      H.middleCols<3>(err_offset(i, ki)) = Hi;
      H.middleCols<3>(err_offset(j, kj)) = Hj;

      ASSERT_TRUE(f.update(ch, m).accepted());
      const VectorXd dx = dense_update(ref, H, m.residual, m.noise);
      // The core skips the reset of a block whose correction is below 1e-8 rad; the reference never does. With a
      // fully correlated P every block moves by far more, so the comparison is exact up to rounding.
      for (const auto& qb : qs) ASSERT_GT(dx.segment<3>(qb.err_offset).norm(), 1e-7);
      EXPECT_LT(max_abs(f.state().covariance() - ref.covariance()), kRefTol) << form_name(form) << " step " << k;
      // Symmetric to rounding. (Not asserted bit for bit here: at this size the downdate P - W W^T takes Eigen's
      // blocked GEMM, whose edge and interior kernels may round an entry and its mirror differently when built
      // with FMA. The 6-state test above, on the coefficient-wise path, asserts exact symmetry.)
      EXPECT_LT(max_abs(f.state().covariance() - f.state().covariance().transpose()), 1e-15)
          << form_name(form) << " step " << k;
      EXPECT_LT(max_abs(f.state().minus(ref)), kRefTol) << form_name(form) << " step " << k;
    }
    EXPECT_EQ(f.covariance_repairs(), 0u);
  }
}

// ---------------------------------------------------------------------------------------------------------------
// (8) The shared measurement-Jacobian checker on a nonlinear model
// ---------------------------------------------------------------------------------------------------------------

// h = R_GS^T (g_G + b_G): a global vector (gravity plus a global-frame offset block) seen in the sensor frame. With
// q_GS = q_hat Exp(dtheta): h(dtheta) ~= h - [dtheta]x h, so J_h_dtheta_GS = [h]x and J_h_b = R_GS^T.
class EskfJacobianChecker : public ::testing::Test {
 protected:
  EskfJacobianChecker() {
    std::mt19937 rng(801);
    clock_ = state_.add_scalar("clock", 0.3, 1.0);  // so the blocks under test do not start at column 0
    q_ = state_.add_so3("q_GS", random_quat(rng), 0.1);
    b_ = state_.add_vector<3>("b_G", random_vec3(rng, 0.5), 0.1);
    unused_ = state_.add_vector<3>("unused", random_vec3(rng), 1.0);
    z_ = random_vec3(rng);
  }

  // The model, with the Jacobian variants the tests need.
  enum class Variant { kCorrect, kWrongSign, kMissingBias, kBiasOnWrongBlock, kTransposedRotation, kGlobalError,
                       kSplitBias };
  Measurement<3> build(const State& s, Variant v) const {
    const Mat3 R_GS = s.quat(q_).toRotationMatrix();
    const Vec3 gb = g_G_ + s.vec(b_);
    const Vec3 h = R_GS.transpose() * gb;
    Measurement<3> m;
    m.residual = z_ - h;
    m.noise = 0.01 * Mat3::Identity();
    const Mat3 J_h_dtheta_GS = math::skew(h);
    const Mat3 J_h_b = R_GS.transpose();
    switch (v) {
      case Variant::kCorrect:
        m.add_jacobian(q_, J_h_dtheta_GS);
        m.add_jacobian(b_, J_h_b);
        break;
      case Variant::kWrongSign:
        m.add_jacobian(q_, Mat3(-J_h_dtheta_GS));
        m.add_jacobian(b_, J_h_b);
        break;
      case Variant::kMissingBias: m.add_jacobian(q_, J_h_dtheta_GS); break;
      case Variant::kBiasOnWrongBlock:
        m.add_jacobian(q_, J_h_dtheta_GS);
        m.add_jacobian(unused_, J_h_b);
        break;
      case Variant::kTransposedRotation:
        m.add_jacobian(q_, J_h_dtheta_GS);
        m.add_jacobian(b_, Mat3(R_GS));
        break;
      case Variant::kGlobalError:
        // The Jacobian for a global (left) error q = Exp(dtheta) q_hat: a convention mix-up.
        m.add_jacobian(q_, Mat3(R_GS.transpose() * math::skew(gb)));
        m.add_jacobian(b_, J_h_b);
        break;
      case Variant::kSplitBias:
        // The same block twice: the parts add up, as in the filter.
        m.add_jacobian(q_, J_h_dtheta_GS);
        m.add_jacobian(b_, Mat3(0.25 * J_h_b));
        m.add_jacobian(b_, Mat3(0.75 * J_h_b));
        break;
    }
    return m;
  }
  auto builder(Variant v) const {
    return [this, v](const State& s) { return build(s, v); };
  }

  // Entries up to |g| ~ 10: the checker's relative tolerance applies; 1e-8 is two orders above its noise.
  static constexpr double kTol = 1e-8;
  State state_;
  BlockRef<Scalar> clock_;
  BlockRef<So3> q_;
  BlockRef<Rn<3>> b_, unused_;
  Vec3 z_;
  const Vec3 g_G_ = Vec3(0.0, 0.0, 9.81);
};

TEST_F(EskfJacobianChecker, CorrectJacobianPasses) {
  EXPECT_TRUE(test::expect_measurement_jacobian(state_, builder(Variant::kCorrect), kTol));
  EXPECT_TRUE(test::expect_measurement_jacobian(state_, builder(Variant::kSplitBias), kTol));
  // The dense H has the blocks at their err_offsets and zeros elsewhere.
  const MatrixXd H = test::dense_jacobian<3>(build(state_, Variant::kCorrect), state_.error_dim());
  EXPECT_EQ(H.col(clock_.err_offset), Vec3::Zero());
  EXPECT_EQ(H.middleCols<3>(unused_.err_offset), Mat3::Zero());
  EXPECT_EQ(H.middleCols<3>(b_.err_offset), state_.quat(q_).toRotationMatrix().transpose());
}

TEST_F(EskfJacobianChecker, WrongJacobiansFail) {
  for (Variant v : {Variant::kWrongSign, Variant::kMissingBias, Variant::kBiasOnWrongBlock,
                    Variant::kTransposedRotation, Variant::kGlobalError}) {
    const ::testing::AssertionResult r = test::expect_measurement_jacobian(state_, builder(v), kTol);
    EXPECT_FALSE(r) << "variant " << static_cast<int>(v);
    EXPECT_THAT(r.message(), ::testing::HasSubstr("worst scaled error"));
  }
}

TEST_F(EskfJacobianChecker, ScalarMeasurementAndOutOfStateBlocks) {
  // A scalar projection of the same model, u^T h: the M = 1 (row-major) Jacobian path.
  const Vec3 u = Vec3(0.3, -0.4, 0.5).normalized();
  auto scalar = [&](const State& s) {
    const Mat3 R_GS = s.quat(q_).toRotationMatrix();
    const Vec3 h = R_GS.transpose() * (g_G_ + s.vec(b_));
    Measurement<1> m;
    m.residual << u.dot(z_) - u.dot(h);
    m.add_jacobian(q_, Eigen::Matrix<double, 1, 3>(u.transpose() * math::skew(h)));
    m.add_jacobian(b_, Eigen::Matrix<double, 1, 3>(u.transpose() * R_GS.transpose()));
    return m;
  };
  EXPECT_TRUE(test::expect_measurement_jacobian(state_, scalar, kTol));

  // A block handle from a bigger state lies outside this one: the checker refuses it instead of reading past P.
  State bigger = state_;
  const auto extra = bigger.add_vector<3>("extra", Vec3::Zero(), 1.0);
  auto outside = [&](const State&) {
    Measurement<1> m;
    m.add_jacobian(extra, Eigen::Matrix<double, 1, 3>::Ones());
    return m;
  };
  const ::testing::AssertionResult r = test::expect_measurement_jacobian(state_, outside, kTol);
  EXPECT_FALSE(r);
  EXPECT_THAT(r.message(), ::testing::HasSubstr("outside"));
}

}  // namespace
}  // namespace kt::eskf

// ---- grouped covariance -------------------------------------------------------------------------------------------

namespace kt::eskf {
namespace {

// Three "sensors" of (q, p, v): 9 error dims each.
struct Grouped {
  State s;
  std::vector<BlockRef<So3>> q;
  std::vector<BlockRef<Rn<3>>> p, v;
  std::vector<Filter::CovarianceGroup> groups;
  explicit Grouped(std::mt19937& rng) {
    for (int i = 0; i < 3; ++i) {
      q.push_back(s.add_so3(indexed("q", i), random_quat(rng), 0.1));
      p.push_back(s.add_vector<3>(indexed("p", i), random_vec3(rng), 0.1));
      v.push_back(s.add_vector<3>(indexed("v", i), random_vec3(rng), 0.1));
      groups.push_back({9 * i, 9});
    }
    // Block-diagonal SPD prior: each sensor correlated within itself only.
    s.covariance().setZero();
    for (int i = 0; i < 3; ++i) s.covariance().block(9 * i, 9 * i, 9, 9) = 0.05 * random_spd(9, rng, 0.3);
  }
};

// From a block-diagonal prior, a grouped update gives exactly the dense filter's state and the dense posterior's
// diagonal blocks of the touched groups (the gain only sees the touched groups' covariance, which is the same), and
// zero cross-group covariance; an untouched group is unchanged. A second update then differs from the dense one
// (the dropped correlation): the documented approximation.
TEST(EskfGrouped, OneUpdateEqualsTheDenseFilterOnTheTouchedGroups) {
  std::mt19937 rng(17);
  Grouped g(rng);
  Filter dense(g.s), grouped(g.s);
  grouped.set_covariance_groups(g.groups);
  ASSERT_TRUE(grouped.grouped());
  const ChannelId cd = dense.add_channel("link", 3, 0.0), cg = grouped.add_channel("link", 3, 0.0);
  Measurement<3> m;
  m.residual = random_vec3(rng, 0.2);
  m.add_jacobian(g.q[0], Mat3(random_matrix(3, 3, rng)));
  m.add_jacobian(g.p[0], Mat3(-Mat3::Identity()));
  m.add_jacobian(g.p[1], Mat3(Mat3::Identity()));
  m.noise = 0.01 * Mat3::Identity();
  ASSERT_TRUE(dense.update(cd, m).accepted());
  ASSERT_TRUE(grouped.update(cg, m).accepted());
  EXPECT_LT(max_abs(dense.state().minus(grouped.state())), kRefTol);
  const MatrixXd& Pd = dense.state().covariance();
  const MatrixXd& Pg = grouped.state().covariance();
  for (int a = 0; a < 2; ++a) EXPECT_LT(max_abs(Pd.block(9 * a, 9 * a, 9, 9) - Pg.block(9 * a, 9 * a, 9, 9)), kRefTol);
  EXPECT_GT(max_abs(Pd.block(0, 9, 9, 9)), 1e-4);  // the dense filter correlates the two sensors ...
  EXPECT_EQ(max_abs(Pg.block(0, 9, 9, 9)), 0.0);   // ... the grouped one drops it
  EXPECT_EQ(max_abs(Pg.block(18, 18, 9, 9) - g.s.covariance().block(18, 18, 9, 9)), 0.0);  // untouched
  // The same measurement again: now the dense prior has the correlation, the grouped one does not.
  ASSERT_TRUE(dense.update(cd, m).accepted());
  ASSERT_TRUE(grouped.update(cg, m).accepted());
  EXPECT_GT(max_abs(dense.state().minus(grouped.state())), 1e-6);
  EXPECT_EQ(grouped.covariance_repairs(), 0u);
}

// Prediction is applied per group and equals the dense F P F^T + Q on each diagonal block; a transition or noise
// that couples groups is a programming error.
TEST(EskfGrouped, PredictionPerGroupAndCouplingsRejected) {
  std::mt19937 rng(18);
  Grouped g(rng);
  Filter dense(g.s), grouped(g.s);
  grouped.set_covariance_groups(g.groups);
  Transition tr;
  for (int i = 0; i < 3; ++i) {
    tr.set(g.p[i], g.v[i], Mat3(0.01 * Mat3::Identity()));
    tr.set(g.v[i], g.q[i], Mat3(random_matrix(3, 3, rng, 0.1)));
    tr.add_noise(g.v[i], 1e-4);
  }
  dense.predict(tr);
  grouped.predict(tr);
  for (int a = 0; a < 3; ++a) {
    EXPECT_LT(max_abs(dense.state().covariance().block(9 * a, 9 * a, 9, 9) -
                      grouped.state().covariance().block(9 * a, 9 * a, 9, 9)),
              kRefTol);
  }
  Transition bad;
  bad.set(g.p[0], g.v[1], Mat3(Mat3::Identity()));
  EXPECT_THROW(grouped.predict(bad), std::invalid_argument);
  Transition bad_noise;
  bad_noise.add_noise(g.p[0], g.v[1], Mat3(1e-3 * Mat3::Identity()));
  EXPECT_THROW(grouped.predict(bad_noise), std::invalid_argument);
}

// UpdateScope::kLocal on a dense, fully correlated prior (vector blocks: no SO(3) reset, so the comparison is
// exact): the same state correction as the full update (every correlated block moves), the same rows and columns for
// the measured block, the prior elsewhere, and the difference to the full posterior is W_o W_o^T (PSD: an upper
// bound, never over-confident).
TEST(EskfLocal, LocalUpdateHasTheFullGainAndAnUpperBoundCovariance) {
  std::mt19937 rng(23);
  State s;
  std::vector<BlockRef<Rn<3>>> b;
  for (int i = 0; i < 6; ++i) b.push_back(s.add_vector<3>(indexed("x", i), random_vec3(rng), 0.1));
  s.covariance() = 0.05 * random_spd(18, rng, 0.2);  // dense: every block correlated with every other
  const MatrixXd P0 = s.covariance();
  Filter full(s), local(s);
  const ChannelId cf = full.add_channel("m", 3, 0.0), cl = local.add_channel("m", 3, 0.0);
  Measurement<3> m;
  m.residual = random_vec3(rng, 0.2);
  m.add_jacobian(b[2], Mat3(random_matrix(3, 3, rng)));
  m.noise = 0.01 * Mat3::Identity();
  ASSERT_TRUE(full.update(cf, m).accepted());
  ASSERT_TRUE(local.update(cl, m, true, UpdateScope::kLocal).accepted());
  EXPECT_LT(max_abs(full.state().minus(local.state())), kRefTol);
  EXPECT_GT(max_abs(local.state().minus(s)), 1e-3);  // the unmeasured blocks moved too (the correlated gain)
  const MatrixXd& Pf = full.state().covariance();
  const MatrixXd& Pl = local.state().covariance();
  EXPECT_LT(max_abs(Pf.middleRows(6, 3) - Pl.middleRows(6, 3)), kRefTol);
  EXPECT_LT(max_abs(Pf.middleCols(6, 3) - Pl.middleCols(6, 3)), kRefTol);
  EXPECT_EQ(max_abs(Pl - Pl.transpose()), 0.0);
  EXPECT_EQ(max_abs(Pl.topLeftCorner(6, 6) - P0.topLeftCorner(6, 6)), 0.0);   // unmeasured x unmeasured: the prior
  EXPECT_EQ(max_abs(Pl.bottomRightCorner(9, 9) - P0.bottomRightCorner(9, 9)), 0.0);
  // Pl - Pf == W_o W_o^T with W = P H^T L^-T restricted to the unmeasured rows.
  const MatrixXd H = [&] {
    MatrixXd h = MatrixXd::Zero(3, 18);
    h.middleCols(6, 3) = m.H();
    return h;
  }();
  const MatrixXd S = H * P0 * H.transpose() + MatrixXd(m.noise);
  const MatrixXd L = S.llt().matrixL();
  MatrixXd W = P0 * H.transpose() * L.transpose().inverse();
  W.middleRows(6, 3).setZero();
  EXPECT_LT(max_abs(Pl - Pf - W * W.transpose()), kRefTol);
  const Eigen::SelfAdjointEigenSolver<MatrixXd> eig(Pl - Pf);
  EXPECT_GT(eig.eigenvalues().minCoeff(), -kRefTol);
  EXPECT_GT(eig.eigenvalues().maxCoeff(), 1e-4);  // it does leave information out
  EXPECT_EQ(local.covariance_repairs(), 0u);
}

// set_reset_min_angle: the orientations a dense update does not measure are reset only beyond the threshold; the
// measured one always. Below every correction the threshold changes nothing; above, the unmeasured block keeps its
// pre-reset covariance, which differs from the reset one by O(|dtheta|) relatively.
TEST(EskfLocal, ResetThresholdSkipsOnlyTheSmallUnmeasuredResets) {
  std::mt19937 rng(29);
  State s;
  std::vector<BlockRef<So3>> q;
  for (int i = 0; i < 3; ++i) q.push_back(s.add_so3(indexed("q", i), random_quat(rng), 0.1));
  s.covariance() = 0.01 * random_spd(9, rng, 0.2);
  Measurement<3> m;
  m.residual = random_vec3(rng, 0.05);
  m.add_jacobian(q[0], Mat3(Mat3::Identity()));
  m.noise = 0.01 * Mat3::Identity();
  Filter always(s), tiny(s), large(s);
  tiny.set_reset_min_angle(1e-9);
  large.set_reset_min_angle(1.0);
  for (Filter* f : {&always, &tiny, &large}) ASSERT_TRUE(f->update(f->add_channel("m", 3, 0.0), m).accepted());
  const Eigen::VectorXd dx = always.state().minus(s);
  ASSERT_GT(dx.segment<3>(3).norm(), 1e-6);  // q1 is corrected through its correlation
  EXPECT_EQ(max_abs(always.state().covariance() - tiny.state().covariance()), 0.0);
  const MatrixXd& Pa = always.state().covariance();
  const MatrixXd& Pb = large.state().covariance();
  EXPECT_EQ(max_abs(Pa.block(0, 0, 3, 3) - Pb.block(0, 0, 3, 3)), 0.0);  // the measured block: reset in both
  const double d = dx.segment<6>(3).norm();
  const double diff = max_abs(Pa.block(3, 3, 6, 6) - Pb.block(3, 3, 6, 6));
  EXPECT_GT(diff, 0.0);
  EXPECT_LT(diff, 2.0 * d * max_abs(Pb.block(3, 3, 6, 6)));  // |G P G^T - P| <= ~|dtheta| |P|
}

// Four orientations and four velocities (24 error states) with random values and a dense random covariance: the
// prior of the deferred-update tests.
struct FourPairs {
  State s;
  std::vector<BlockRef<So3>> q;
  std::vector<BlockRef<Rn<3>>> v;
  explicit FourPairs(std::mt19937& rng) {
    for (int i = 0; i < 4; ++i) {
      q.push_back(s.add_so3(indexed("q", i), random_quat(rng), 0.1));
      v.push_back(s.add_vector<3>(indexed("v", i), random_vec3(rng), 0.1));
    }
    s.covariance() = 0.02 * random_spd(24, rng, 0.2);
  }
};

// Deferred downdates (Filter::begin_deferred): a sequence of full updates of sizes 1, 2 and 3 on a dense prior with
// orientation blocks (every SO(3) reset, measured and not), a gated outlier and a mahalanobis2 query in the middle,
// then a local update (which flushes) and a prediction: the same decisions, state and covariance as the sequential
// updates, up to rounding (1e-12 on O(0.1) entries: the rank-k product sums in another order); P exactly
// symmetric after the flush.
TEST(EskfDeferred, SameDecisionsStateAndCovarianceAsSequentialUpdates) {
  std::mt19937 rng(31);
  const FourPairs prior(rng);
  const auto& [s, q, v] = prior;
  Filter seq(s), def(s);
  const ChannelId c1s = seq.add_channel("m1", 1, 0.99), c2s = seq.add_channel("m2", 2, 0.99),
                  c3s = seq.add_channel("m3", 3, 0.99);
  const ChannelId c1d = def.add_channel("m1", 1, 0.99), c2d = def.add_channel("m2", 2, 0.99),
                  c3d = def.add_channel("m3", 3, 0.99);
  def.begin_deferred();
  std::normal_distribution<double> g(0.0, 1.0);
  for (int k = 0; k < 12; ++k) {
    const int a = k % 4, b = (k + 1) % 4;
    if (k % 3 == 0) {
      Measurement<3> m;
      m.residual = random_vec3(rng, k == 6 ? 5.0 : 0.05);  // k = 6: an outlier for the gate
      m.add_jacobian(q[a], Mat3(random_matrix(3, 3, rng)));
      m.add_jacobian(v[b], Mat3(random_matrix(3, 3, rng)));
      m.noise = 0.01 * Mat3::Identity();
      EXPECT_NEAR(seq.mahalanobis2(m), def.mahalanobis2(m), 1e-9 * seq.mahalanobis2(m));
      const UpdateResult rs = seq.update(c3s, m), rd = def.update(c3d, m);
      EXPECT_EQ(rs.decision, rd.decision) << k;
      EXPECT_NEAR(rs.chi2, rd.chi2, 1e-9 * (1.0 + rs.chi2)) << k;
    } else if (k % 3 == 1) {
      Measurement<2> m;
      m.residual = Eigen::Vector2d(0.05 * g(rng), 0.05 * g(rng));
      m.add_jacobian(q[a], Eigen::Matrix<double, 2, 3>(random_matrix(2, 3, rng)));
      m.noise = 0.01 * Eigen::Matrix2d::Identity();
      EXPECT_EQ(seq.update(c2s, m).decision, def.update(c2d, m).decision) << k;
    } else {
      Measurement<1> m;
      m.residual(0) = 0.05 * g(rng);
      m.add_jacobian(v[a], Eigen::Matrix<double, 1, 3>(random_matrix(1, 3, rng)));
      m.add_jacobian(q[b], Eigen::Matrix<double, 1, 3>(random_matrix(1, 3, rng)));
      m.noise(0, 0) = 0.01;
      EXPECT_EQ(seq.update(c1s, m).decision, def.update(c1d, m).decision) << k;
    }
  }
  EXPECT_EQ(def.stats(c3d).rejected_gate, 1u);
  EXPECT_EQ(seq.stats(c3s).rejected_gate, 1u);
  EXPECT_GT(def.deferred_rank(), 20);  // 3 x 3 + 4 x 2 + 4 x 1 accepted rows pending
  EXPECT_EQ(def.deferred_resets(), 4);  // every orientation was corrected: its reset is pending in G
  EXPECT_LT(max_abs(seq.state().minus(def.state())), 1e-12);
  // A local update flushes first (it downdates the measured rows of the real P).
  Measurement<3> local;
  local.residual = random_vec3(rng, 0.05);
  local.add_jacobian(q[2], Mat3(Mat3::Identity()));
  local.noise = 0.01 * Mat3::Identity();
  ASSERT_TRUE(seq.update(c3s, local, true, UpdateScope::kLocal).accepted());
  ASSERT_TRUE(def.update(c3d, local, true, UpdateScope::kLocal).accepted());
  EXPECT_EQ(def.deferred_rank(), 0);
  EXPECT_LT(max_abs(seq.state().covariance() - def.state().covariance()), 1e-12);
  // More deferred updates, then a prediction (which flushes).
  Measurement<3> m;
  m.residual = random_vec3(rng, 0.05);
  m.add_jacobian(q[1], Mat3(random_matrix(3, 3, rng)));
  m.noise = 0.01 * Mat3::Identity();
  ASSERT_TRUE(seq.update(c3s, m).accepted());
  ASSERT_TRUE(def.update(c3d, m).accepted());
  EXPECT_EQ(def.deferred_rank(), 3);
  Transition F;
  F.set(v[0], q[0], Mat3(0.1 * random_matrix(3, 3, rng)));
  F.add_noise(v[0], 1e-4);
  seq.predict(F);
  def.predict(F);
  EXPECT_EQ(def.deferred_rank(), 0);
  EXPECT_TRUE(def.deferred());
  def.end_deferred();
  EXPECT_FALSE(def.deferred());
  const MatrixXd& Pd = def.state().covariance();
  EXPECT_LT(max_abs(seq.state().covariance() - Pd), 1e-12);
  EXPECT_LT(max_abs(seq.state().minus(def.state())), 1e-12);
  EXPECT_EQ(max_abs(Pd - Pd.transpose()), 0.0);
  EXPECT_EQ(def.covariance_repairs(), 0u);
}

// A copy of a filter is its value: the working storage is not copied (a checkpoint taken every frame would copy it
// all), but the pending deferred downdates and resets are. A copy taken in the middle of deferred updates, by copy
// construction and by assignment over a filter with scratch of its own and a deferred factor of another rank, then
// driven through the same updates and prediction as the original, ends bit for bit equal to it.
TEST(EskfDeferred, ACopyInTheMiddleOfDeferredUpdatesContinuesExactlyAsTheOriginal) {
  std::mt19937 rng(37);
  const FourPairs prior(rng);
  const auto& [s, q, v] = prior;
  const auto measurement = [&](int k) {
    Measurement<3> m;
    m.residual = random_vec3(rng, 0.05);
    m.add_jacobian(q[k % 4], Mat3(random_matrix(3, 3, rng)));
    m.add_jacobian(v[(k + 1) % 4], Mat3(random_matrix(3, 3, rng)));
    m.noise = 0.01 * Mat3::Identity();
    return m;
  };
  Filter a(s);
  const ChannelId ch = a.add_channel("m", 3, 0.99);
  a.begin_deferred();
  for (int k = 0; k < 3; ++k) ASSERT_TRUE(a.update(ch, measurement(k)).accepted());
  ASSERT_EQ(a.deferred_rank(), 9);
  ASSERT_GT(a.deferred_resets(), 0);
  Filter b(a);  // copy construction
  Filter c(s);  // assignment over a filter that has used its scratch and holds a deferred factor of rank 3
  c.add_channel("m", 3, 0.99);
  c.begin_deferred();
  ASSERT_TRUE(c.update(ch, measurement(7)).accepted());
  ASSERT_EQ(c.deferred_rank(), 3);
  c = a;
  EXPECT_EQ(b.deferred_rank(), 9);
  EXPECT_EQ(c.deferred_rank(), 9);
  EXPECT_EQ(c.deferred_resets(), a.deferred_resets());
  Transition F;
  F.set(v[0], q[0], Mat3(0.1 * random_matrix(3, 3, rng)));
  F.add_noise(v[0], 1e-4);
  for (int k = 3; k < 8; ++k) {
    const Measurement<3> m = measurement(k);
    for (Filter* f : {&a, &b, &c}) ASSERT_TRUE(f->update(ch, m).accepted()) << k;
    if (k == 5) {
      for (Filter* f : {&a, &b, &c}) f->predict(F);
    }
  }
  for (Filter* f : {&a, &b, &c}) f->end_deferred();
  EXPECT_EQ(max_abs(b.state().covariance() - a.state().covariance()), 0.0);
  EXPECT_EQ(max_abs(c.state().covariance() - a.state().covariance()), 0.0);
  EXPECT_EQ(max_abs(b.state().minus(a.state())), 0.0);
  EXPECT_EQ(max_abs(c.state().minus(a.state())), 0.0);
  EXPECT_EQ(c.stats(ch).accepted, a.stats(ch).accepted);
}

TEST(EskfGrouped, GroupsMustCoverTheStateWithoutSplittingBlocks) {
  std::mt19937 rng(19);
  Grouped g(rng);
  Filter f(g.s);
  EXPECT_THROW(f.set_covariance_groups({{0, 9}, {9, 9}}), std::invalid_argument);             // 18..26 uncovered
  EXPECT_THROW(f.set_covariance_groups({{0, 10}, {9, 9}, {18, 9}}), std::invalid_argument);   // overlap
  EXPECT_THROW(f.set_covariance_groups({{0, 4}, {4, 14}, {18, 9}}), std::invalid_argument);   // splits p0
  EXPECT_NO_THROW(f.set_covariance_groups({{0, 27}}));
}

}  // namespace
}  // namespace kt::eskf
