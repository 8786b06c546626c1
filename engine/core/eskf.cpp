#include "engine/core/eskf.h"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>

#include "engine/core/chi2.h"

namespace kt::eskf {

const char* to_string(Decision d) {
  switch (d) {
    case Decision::kAccepted: return "accepted";
    case Decision::kRejectedGate: return "rejected_gate";
    case Decision::kRejectedNonFinite: return "rejected_nonfinite";
    case Decision::kRejectedNumerical: return "rejected_numerical";
  }
  return "?";
}

ChannelId Filter::add_channel(std::string name, int dof, double gate_probability) {
  if (dof < 1) throw std::invalid_argument("eskf::Filter::add_channel: dof must be >= 1 for '" + name + "'");
  if (!(gate_probability == 0.0 || (gate_probability > 0.0 && gate_probability < 1.0)))
    throw std::invalid_argument("eskf::Filter::add_channel: gate_probability must be 0 or in (0,1) for '" + name +
                                "'");
  ChannelStats s;
  s.name = std::move(name);
  s.dof = dof;
  s.gate_probability = gate_probability;
  s.threshold = gate_probability > 0.0 ? chi2_quantile(dof, gate_probability)
                                       : std::numeric_limits<double>::infinity();
  channels_.push_back(std::move(s));
  return ChannelId{static_cast<int>(channels_.size()) - 1};
}

std::string Filter::summary() const {
  std::string out;
  for (const ChannelStats& c : channels_) {
    out += fmt::format("{}: {} accepted, {} gated, {} non-finite, {} numerical, mean NIS {:.2f} (dof {})\n", c.name,
                       c.accepted, c.rejected_gate, c.rejected_nonfinite, c.rejected_numerical, c.mean_nis(), c.dof);
  }
  if (repairs_ > 0) out += fmt::format("covariance repairs: {}\n", repairs_);
  return out;
}

UpdateResult Filter::count(ChannelId c, UpdateResult r, double chi2_for_stats) {
  ChannelStats& s = channels_[c.index];
  switch (r.decision) {
    case Decision::kAccepted:
      ++s.accepted;
      s.nis_sum += chi2_for_stats;
      break;
    case Decision::kRejectedGate: ++s.rejected_gate; break;
    case Decision::kRejectedNonFinite: ++s.rejected_nonfinite; break;
    case Decision::kRejectedNumerical: ++s.rejected_numerical; break;
  }
  return r;
}

void Filter::set_covariance_groups(std::vector<CovarianceGroup> groups) {
  const int n = state_.error_dim();
  std::vector<int> owner(static_cast<std::size_t>(n), -1);
  for (std::size_t g = 0; g < groups.size(); ++g) {
    const CovarianceGroup& G = groups[g];
    if (G.dim <= 0 || G.offset < 0 || G.offset + G.dim > n) {
      throw std::invalid_argument("Filter::set_covariance_groups: a group outside the error state");
    }
    for (int i = G.offset; i < G.offset + G.dim; ++i) {
      if (owner[static_cast<std::size_t>(i)] >= 0) {
        throw std::invalid_argument("Filter::set_covariance_groups: groups overlap");
      }
      owner[static_cast<std::size_t>(i)] = static_cast<int>(g);
    }
  }
  if (std::find(owner.begin(), owner.end(), -1) != owner.end()) {
    throw std::invalid_argument("Filter::set_covariance_groups: the groups do not cover the error state");
  }
  for (const BlockInfo& b : state_.blocks()) {  // a block may not straddle groups
    for (int i = b.err_offset; i < b.err_offset + b.err_dim; ++i) {
      if (owner[static_cast<std::size_t>(i)] != owner[static_cast<std::size_t>(b.err_offset)]) {
        throw std::invalid_argument("Filter::set_covariance_groups: block " + b.name + " straddles two groups");
      }
    }
  }
  Eigen::MatrixXd& P = state_.covariance();
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      if (owner[static_cast<std::size_t>(i)] != owner[static_cast<std::size_t>(j)]) P(i, j) = 0.0;
    }
  }
  groups_ = std::move(groups);
  group_of_ = std::move(owner);
}

void Filter::predict_grouped(const Transition& F) {
  Eigen::MatrixXd& P = state_.covariance();
  const auto group_at = [&](int offset) { return group_of_[static_cast<std::size_t>(offset)]; };
  touched_groups_.clear();
  for (const auto& e : F.entries()) {
    if (group_at(e.row) != group_at(e.col)) {
      throw std::invalid_argument("Filter::predict: a transition couples two covariance groups");
    }
    if (std::find(touched_groups_.begin(), touched_groups_.end(), group_at(e.row)) == touched_groups_.end()) {
      touched_groups_.push_back(group_at(e.row));
    }
  }
  for (int g : touched_groups_) {
    const CovarianceGroup& G = groups_[static_cast<std::size_t>(g)];
    Eigen::MatrixXd Fg = Eigen::MatrixXd::Identity(G.dim, G.dim);
    for (const auto& e : F.entries()) {
      if (group_at(e.row) != g) continue;
      Fg.block(e.row - G.offset, e.col - G.offset, e.rows, e.cols) = F.matrix(e);
    }
    auto Pgg = P.block(G.offset, G.offset, G.dim, G.dim);
    const Eigen::MatrixXd FP = Fg * Pgg;
    Pgg.noalias() = FP * Fg.transpose();
  }
  for (const auto& q : F.noise()) {
    if (group_at(q.row) != group_at(q.col)) {
      throw std::invalid_argument("Filter::predict: process noise couples two covariance groups");
    }
    P.block(q.row, q.col, q.rows, q.cols) += F.matrix(q);
    if (q.row != q.col) P.block(q.col, q.row, q.cols, q.rows) += F.matrix(q).transpose();
  }
  for (const CovarianceGroup& G : groups_) {
    auto Pgg = P.block(G.offset, G.offset, G.dim, G.dim);
    const Eigen::MatrixXd sym = 0.5 * (Pgg + Pgg.transpose());
    Pgg = sym;
  }
  check_diagonal();
}

void Filter::predict(const Transition& F) {
  if (grouped()) {
    predict_grouped(F);
    return;
  }
  Eigen::MatrixXd& P = state_.covariance();
  const int n = static_cast<int>(P.rows());
  const auto& entries = F.entries();
  // The distinct touched row blocks: F is the identity outside them.
  touched_.clear();
  for (const auto& e : entries) {
    bool seen = false;
    for (const Touched& t : touched_) seen |= (t.offset == e.row);
    if (!seen) touched_.push_back(Touched{e.row, e.rows, false});
  }
  int touched_dim = 0;
  for (Touched& t : touched_) {
    for (const auto& e : entries) t.has_diag |= (e.row == t.offset && e.col == t.offset);
    touched_dim += t.dim;
  }
  // One pass over the touched blocks: rows (M = F P, from the old P) or columns (P' = M F^T, from M). Each pass
  // computes all its blocks into scratch before writing any back, since F may couple touched blocks.
  auto pass = [&](Eigen::MatrixXd& scratch, bool rows) {
    if (rows) scratch.setZero(touched_dim, n);
    else scratch.setZero(n, touched_dim);
    int at = 0;
    for (const Touched& t : touched_) {
      for (const auto& e : entries)
        if (e.row == t.offset) (rows ? e.rows_kernel : e.cols_kernel)(scratch, at, F.data(e), P, e.col);
      if (!t.has_diag) {
        if (rows) scratch.middleRows(at, t.dim) += P.middleRows(t.offset, t.dim);
        else scratch.middleCols(at, t.dim) += P.middleCols(t.offset, t.dim);
      }
      at += t.dim;
    }
    at = 0;
    for (const Touched& t : touched_) {
      if (rows) P.middleRows(t.offset, t.dim) = scratch.middleRows(at, t.dim);
      else P.middleCols(t.offset, t.dim) = scratch.middleCols(at, t.dim);
      at += t.dim;
    }
  };
  if (touched_dim > 0) {
    pass(scratch_rows_, true);
    pass(scratch_cols_, false);
  }
  for (const auto& q : F.noise()) {
    P.block(q.row, q.col, q.rows, q.cols) += F.matrix(q);
    if (q.row != q.col) P.block(q.col, q.row, q.cols, q.rows) += F.matrix(q).transpose();
  }
  // Re-symmetrise the touched rows/columns (the two passes round differently by a few ulp): average the rows with
  // the transposed columns, then mirror (column access, so it vectorises on the column-major P).
  for (const Touched& t : touched_) {
    auto sym = scratch_cols_.leftCols(t.dim);  // step 2 is done with it; it has n rows and >= t.dim columns
    sym = 0.5 * (P.middleCols(t.offset, t.dim) + P.middleRows(t.offset, t.dim).transpose());
    P.middleCols(t.offset, t.dim) = sym;
    P.middleRows(t.offset, t.dim) = sym.transpose();
  }
  check_diagonal();
}

void Filter::inject_and_reset(const Eigen::VectorXd& dx) {
  state_.plus(dx);
  // Reset: the error after injection is dtheta' ~= (I - 0.5 [dtheta]x) (dtheta - dtheta_hat) for each SO(3) block
  // (Sola 2017, "Quaternion kinematics for the error-state Kalman filter", sec. 7.2, for a local error).
  Eigen::MatrixXd& P = state_.covariance();
  for (const BlockInfo& b : state_.blocks()) {
    if (!b.is_so3) continue;
    const Eigen::Vector3d d = dx.segment<3>(b.err_offset);
    if (d.squaredNorm() < 1e-16) continue;
    const Eigen::Matrix3d G = Eigen::Matrix3d::Identity() - 0.5 * math::skew(d);
    const int o = b.err_offset;
    if (grouped()) {  // the block's rows and columns are zero outside its group
      const CovarianceGroup& g = groups_[static_cast<std::size_t>(group_of_[static_cast<std::size_t>(o)])];
      Eigen::Matrix<double, 3, Eigen::Dynamic> rows = G * P.block(o, g.offset, 3, g.dim);
      const Eigen::Matrix3d P_bb = rows.middleCols<3>(o - g.offset) * G.transpose();
      rows.middleCols<3>(o - g.offset) = 0.5 * (P_bb + P_bb.transpose());
      P.block(o, g.offset, 3, g.dim) = rows;
      P.block(g.offset, o, g.dim, 3) = rows.transpose();
      continue;
    }
    const int n = static_cast<int>(P.rows());
    // P <- G P G^T with G = I outside this block: the block's rows become G P_b., its diagonal block G P_bb G^T,
    // and its columns the transpose of its rows. Writing the columns as that transpose (rather than a second
    // product P_.b G^T, which rounds differently) keeps P exactly symmetric.
    reset_rows_.resize(3, n);
    reset_rows_.noalias() = G.lazyProduct(P.middleRows<3>(o));
    const Eigen::Matrix3d P_bb = reset_rows_.middleCols<3>(o) * G.transpose();
    reset_rows_.middleCols<3>(o) = 0.5 * (P_bb + P_bb.transpose());
    P.middleRows<3>(o) = reset_rows_;
    P.middleCols<3>(o) = reset_rows_.transpose();
  }
}

void Filter::check_diagonal() {
  Eigen::MatrixXd& P = state_.covariance();
  for (int i = 0; i < P.rows(); ++i) {
    const double v = P(i, i);
    if (!std::isfinite(v) || v < 0.0) {
      // Floor the variance and drop the row's correlations: the only safe repair of a corrupted row.
      P.row(i).setZero();
      P.col(i).setZero();
      P(i, i) = std::isfinite(v) ? 1e-12 : 1.0;
      ++repairs_;
    }
  }
}

}  // namespace kt::eskf
