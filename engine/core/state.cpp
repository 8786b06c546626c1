#include "engine/core/state.h"

#include <stdexcept>

namespace kt::eskf {

BlockInfo& State::append(std::string name, BlockRole role, bool is_so3, int err_dim, int nom_dim, double sigma) {
  if (find(name) >= 0) throw std::invalid_argument("eskf::State: duplicate block name '" + name + "'");
  if (!(sigma >= 0.0)) throw std::invalid_argument("eskf::State: block '" + name + "' needs sigma >= 0");
  BlockInfo info;
  info.name = std::move(name);
  info.role = role;
  info.is_so3 = is_so3;
  info.err_dim = err_dim;
  info.nom_dim = nom_dim;
  info.err_offset = error_dim();
  info.nom_offset = static_cast<int>(nominal_.size());

  nominal_.conservativeResize(info.nom_offset + nom_dim);
  nominal_.tail(nom_dim).setZero();
  const int n = info.err_offset + err_dim;
  Eigen::MatrixXd P = Eigen::MatrixXd::Zero(n, n);
  P.topLeftCorner(info.err_offset, info.err_offset) = P_;
  P.bottomRightCorner(err_dim, err_dim).diagonal().setConstant(sigma * sigma);
  P_.swap(P);
  blocks_.push_back(std::move(info));
  return blocks_.back();
}

BlockRef<So3> State::add_so3(std::string name, const math::Quat& q0, double sigma_rad) {
  const BlockInfo& info = append(std::move(name), BlockRole::kOrientation, true, 3, 4, sigma_rad);
  BlockRef<So3> ref{block_count() - 1, info.err_offset, info.nom_offset};
  set_quat(ref, q0);
  return ref;
}

BlockRef<Scalar> State::add_scalar(std::string name, double x0, double sigma) {
  return add_vector<1>(std::move(name), Eigen::Matrix<double, 1, 1>(x0), sigma, BlockRole::kScalar);
}

int State::find(const std::string& name) const {
  for (size_t i = 0; i < blocks_.size(); ++i)
    if (blocks_[i].name == name) return static_cast<int>(i);
  return -1;
}

void State::set_quat(BlockRef<So3> b, const math::Quat& q) {
  const math::Quat n = q.normalized();
  nominal_[b.nom_offset] = n.w();
  nominal_[b.nom_offset + 1] = n.x();
  nominal_[b.nom_offset + 2] = n.y();
  nominal_[b.nom_offset + 3] = n.z();
}

void State::plus(const Eigen::VectorXd& dx) {
  for (const BlockInfo& b : blocks_) {
    if (b.is_so3) {
      double* q = nominal_.data() + b.nom_offset;
      // boxplus, normalised once (set_quat would normalise its already unit result again).
      const math::Quat qn =
          math::boxplus(math::Quat(q[0], q[1], q[2], q[3]), dx.segment<3>(b.err_offset));
      q[0] = qn.w();
      q[1] = qn.x();
      q[2] = qn.y();
      q[3] = qn.z();
    } else {
      nominal_.segment(b.nom_offset, b.nom_dim) += dx.segment(b.err_offset, b.err_dim);
    }
  }
}

Eigen::VectorXd State::minus(const State& other) const {
  if (other.blocks_.size() != blocks_.size() || other.error_dim() != error_dim())
    throw std::invalid_argument("eskf::State::minus: states have different layouts");
  Eigen::VectorXd dx(error_dim());
  for (size_t i = 0; i < blocks_.size(); ++i) {
    const BlockInfo& b = blocks_[i];
    if (b.is_so3) {
      const double* qa = other.nominal_.data() + b.nom_offset;
      const double* qb = nominal_.data() + b.nom_offset;
      dx.segment<3>(b.err_offset) =
          math::boxminus(math::Quat(qb[0], qb[1], qb[2], qb[3]), math::Quat(qa[0], qa[1], qa[2], qa[3]));
    } else {
      dx.segment(b.err_offset, b.err_dim) =
          nominal_.segment(b.nom_offset, b.nom_dim) - other.nominal_.segment(b.nom_offset, b.nom_dim);
    }
  }
  return dx;
}

}  // namespace kt::eskf
