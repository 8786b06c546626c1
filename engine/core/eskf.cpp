#include "engine/core/eskf.h"

#include <algorithm>
#include <cmath>
#include <span>
#include <type_traits>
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
  group_blocks_.assign(groups_.size(), {});
  for (int i = 0; i < state_.block_count(); ++i) {
    const BlockInfo& b = state_.block(i);
    group_blocks_[static_cast<std::size_t>(group_of_[static_cast<std::size_t>(b.err_offset)])].push_back(i);
  }
}

void Filter::predict_grouped(const Transition& F) {
  Eigen::MatrixXd& P = state_.covariance();
  const auto group_at = [&](int offset) { return group_of_[static_cast<std::size_t>(offset)]; };
  // Bucket the entries by group (one pass; the buckets keep their storage across calls).
  if (ws_.group_entries.size() != groups_.size()) ws_.group_entries.resize(groups_.size());
  ws_.touched_groups.clear();
  const auto& entries = F.entries();
  for (std::size_t k = 0; k < entries.size(); ++k) {
    const auto& e = entries[k];
    if (group_at(e.row) != group_at(e.col)) {
      throw std::invalid_argument("Filter::predict: a transition couples two covariance groups");
    }
    const int g = group_at(e.row);
    if (std::find(ws_.touched_groups.begin(), ws_.touched_groups.end(), g) == ws_.touched_groups.end()) {
      ws_.touched_groups.push_back(g);
      ws_.group_entries[static_cast<std::size_t>(g)].clear();
    }
    ws_.group_entries[static_cast<std::size_t>(g)].push_back(static_cast<int>(k));
  }
  // Per touched group, P_gg <- F_g P_gg F_g^T with F_g = I except its entries: the dense algorithm of predict()
  // (rows M = F P, then columns P' = M F^T, each with the entries' fixed-size kernels) on a copy of the group's
  // block, so that the cost is that of the entries set, not of a dense dim x dim product.
  for (int g : ws_.touched_groups) {
    const CovarianceGroup& G = groups_[static_cast<std::size_t>(g)];
    const std::vector<int>& mine = ws_.group_entries[static_cast<std::size_t>(g)];
    ws_.touched.clear();
    for (int k : mine) {
      const auto& e = entries[static_cast<std::size_t>(k)];
      auto it = std::find_if(ws_.touched.begin(), ws_.touched.end(),
                             [&](const Touched& t) { return t.offset == e.row; });
      if (it == ws_.touched.end()) {
        ws_.touched.push_back(Touched{e.row, e.rows, false, 0});
        it = ws_.touched.end() - 1;
      }
      it->has_diag |= (e.col == e.row);
    }
    ws_.group_P = P.block(G.offset, G.offset, G.dim, G.dim);
    ws_.group_M = ws_.group_P;
    for (const Touched& t : ws_.touched) {  // rows: M = F P
      const int at = t.offset - G.offset;
      ws_.group_M.middleRows(at, t.dim).setZero();
      for (int k : mine) {
        const auto& e = entries[static_cast<std::size_t>(k)];
        if (e.row == t.offset) e.rows_kernel(ws_.group_M, at, F.data(e), ws_.group_P, e.col - G.offset);
      }
      if (!t.has_diag) ws_.group_M.middleRows(at, t.dim) += ws_.group_P.middleRows(at, t.dim);
    }
    ws_.group_P = ws_.group_M;
    for (const Touched& t : ws_.touched) {  // columns: P' = M F^T
      const int at = t.offset - G.offset;
      ws_.group_P.middleCols(at, t.dim).setZero();
      for (int k : mine) {
        const auto& e = entries[static_cast<std::size_t>(k)];
        if (e.row == t.offset) e.cols_kernel(ws_.group_P, at, F.data(e), ws_.group_M, e.col - G.offset);
      }
      if (!t.has_diag) ws_.group_P.middleCols(at, t.dim) += ws_.group_M.middleCols(at, t.dim);
    }
    P.block(G.offset, G.offset, G.dim, G.dim) = ws_.group_P;
  }
  for (const auto& q : F.noise()) {
    if (group_at(q.row) != group_at(q.col)) {
      throw std::invalid_argument("Filter::predict: process noise couples two covariance groups");
    }
    P.block(q.row, q.col, q.rows, q.cols) += F.matrix(q);
    if (q.row != q.col) P.block(q.col, q.row, q.cols, q.rows) += F.matrix(q).transpose();
  }
  // Symmetrise every group in place: (a_ij + a_ji) / 2 on both sides (the diagonal is unchanged).
  for (const CovarianceGroup& G : groups_) {
    for (int j = G.offset; j < G.offset + G.dim; ++j) {
      for (int i = j + 1; i < G.offset + G.dim; ++i) {
        const double a = 0.5 * (P(i, j) + P(j, i));
        P(i, j) = a;
        P(j, i) = a;
      }
    }
  }
  check_diagonal();
}

void Filter::apply_pending_resets() {
  if (pending_resets_.empty()) return;
  Eigen::MatrixXd& P = state_.covariance();
  const Eigen::Index n = P.rows();
  // P0 <- G P0 G^T for the block-diagonal G, by contiguous column accesses only (rows of the column-major P are
  // strided: a first version that rewrote each reset block's 3 rows cost as much as the resets it saved): G on the
  // reset blocks' 3-element segments of every column, then G^T on the reset blocks' columns. P is then symmetric up
  // to rounding; the caller mirrors the lower triangle (flush_deferred), which makes it exactly symmetric.
  for (Eigen::Index j = 0; j < n; ++j) {
    double* col = P.col(j).data();
    for (const PendingReset& r : pending_resets_) {
      Eigen::Map<Eigen::Vector3d> x(col + r.offset);
      x = (r.G * x).eval();
    }
  }
  for (const PendingReset& r : pending_resets_) {
    ws_.reset_rows.resize(n, 3);
    ws_.reset_rows.noalias() = P.middleCols<3>(r.offset).lazyProduct(r.G.transpose());
    P.middleCols<3>(r.offset) = ws_.reset_rows;
  }
  for (Eigen::Index j = 0; j < def_.cols; ++j) {  // U <- G U
    double* col = def_.U.col(j).data();
    for (const PendingReset& r : pending_resets_) {
      Eigen::Map<Eigen::Vector3d> x(col + r.offset);
      x = (r.G * x).eval();
    }
  }
  for (const PendingReset& r : pending_resets_) reset_slot_[static_cast<std::size_t>(r.offset)] = -1;
  pending_resets_.clear();
}

void Filter::flush_deferred() {
  if (def_.cols == 0 && pending_resets_.empty()) return;
  apply_pending_resets();
  Eigen::MatrixXd& P = state_.covariance();
  // The lower triangle by the rank-k symmetric product, then mirrored: P stays exactly symmetric.
  if (def_.cols > 0) P.selfadjointView<Eigen::Lower>().rankUpdate(def_.U.leftCols(def_.cols), -1.0);
  const Eigen::Index n = P.rows();
  for (Eigen::Index j = 1; j < n; ++j) P.col(j).head(j) = P.row(j).head(j).transpose();
  def_.cols = 0;
  check_diagonal();
}

namespace {

// dst = Fa * (dst * Fb^T) for a w_a x w_b block of P (either F may be null: the identity).
//
// The body's 12-wide sensor spans take a tiled path: F on 3 x 3 tiles, each zero, the identity or general (a
// sensor's transition has 6 general tiles of 16, 4 identities), so each pair costs the general tiles' 3 x 3 x 12
// products and the identities' copies: 2.7x fewer multiply-adds than the dense 12 x 12 x 12 products.
enum TileKind : unsigned char { kZero = 0, kIdentity = 1, kGeneral = 2 };

void tile_kinds(const double* F, unsigned char* kinds) {  // 12 x 12, column-major; kinds[4 * I + K] for tile (I, K)
  const Eigen::Map<const Eigen::Matrix<double, 12, 12>> Fm(F);
  for (int I = 0; I < 4; ++I) {
    for (int K = 0; K < 4; ++K) {
      const Eigen::Matrix3d t = Fm.block<3, 3>(3 * I, 3 * K);
      kinds[4 * I + K] = t.isZero(0.0) ? kZero : (t == Eigen::Matrix3d::Identity() ? kIdentity : kGeneral);
    }
  }
}

void span_pair_tiled(Eigen::Block<Eigen::MatrixXd> dst, const double* Fa, const unsigned char* ka, const double* Fb,
                     const unsigned char* kb) {
  using Mat12 = Eigen::Matrix<double, 12, 12>;
  Mat12 M = dst;
  if (Fb) {  // M = P Fb^T: column tile J = sum over K of P's column tile K times Fb(J, K)^T
    const Eigen::Map<const Mat12> Fbm(Fb);
    const Mat12 X = M;
    for (int J = 0; J < 4; ++J) {
      auto out = M.middleCols<3>(3 * J);
      out.setZero();
      for (int K = 0; K < 4; ++K) {
        const unsigned char k = kb[4 * J + K];
        if (k == kIdentity) out += X.middleCols<3>(3 * K);
        else if (k == kGeneral) out += X.middleCols<3>(3 * K).lazyProduct(Fbm.block<3, 3>(3 * J, 3 * K).transpose());
      }
    }
  }
  if (Fa) {  // dst = Fa M: row tile I = sum over K of Fa(I, K) times M's row tile K
    const Eigen::Map<const Mat12> Fam(Fa);
    for (int I = 0; I < 4; ++I) {
      Eigen::Matrix<double, 3, 12> out = Eigen::Matrix<double, 3, 12>::Zero();
      for (int K = 0; K < 4; ++K) {
        const unsigned char k = ka[4 * I + K];
        if (k == kIdentity) out += M.middleRows<3>(3 * K);
        else if (k == kGeneral) out += Fam.block<3, 3>(3 * I, 3 * K).lazyProduct(M.middleRows<3>(3 * K));
      }
      dst.middleRows<3>(3 * I) = out;
    }
  } else {
    dst = M;
  }
}

void span_pair(Eigen::Block<Eigen::MatrixXd> dst, const double* Fa, const unsigned char* ka, const double* Fb,
               const unsigned char* kb, Eigen::MatrixXd& tmp) {
  const Eigen::Index wa = dst.rows(), wb = dst.cols();
  if (wa == 12 && wb == 12) return span_pair_tiled(dst, Fa, ka, Fb, kb);
  if (Fb) {
    tmp.resize(wa, wb);
    tmp.noalias() = dst * Eigen::Map<const Eigen::MatrixXd>(Fb, wb, wb).transpose();
    dst = tmp;
  }
  if (Fa) {
    tmp.resize(wa, wb);
    tmp.noalias() = Eigen::Map<const Eigen::MatrixXd>(Fa, wa, wa) * dst;
    dst = tmp;
  }
}

}  // namespace

void Filter::predict(const Transition& F) {
  flush_deferred();
  if (grouped()) {
    predict_grouped(F);
    return;
  }
  if (!predict_spans(F)) predict_sparse(F);
  for (const auto& q : F.noise()) {
    Eigen::MatrixXd& P = state_.covariance();
    P.block(q.row, q.col, q.rows, q.cols) += F.matrix(q);
    if (q.row != q.col) P.block(q.col, q.row, q.cols, q.rows) += F.matrix(q).transpose();
  }
  check_diagonal();
}

bool Filter::predict_spans(const Transition& F) {
  Eigen::MatrixXd& P = state_.covariance();
  const int n = static_cast<int>(P.rows());
  const auto& entries = F.entries();
  // Spans: each entry couples its row and column blocks, so both lie in one span of F's block-diagonal form; the
  // ranges [min, max) of the entries, merged where they overlap, are the spans (F is dense inside a span and the
  // identity between spans). A body's sensors are 12-wide spans.
  ws_.spans.clear();
  for (const auto& e : entries) {
    ws_.spans.push_back(Span{std::min(e.row, e.col), std::max(e.row + e.rows, e.col + e.cols), 0});
  }
  std::sort(ws_.spans.begin(), ws_.spans.end(), [](const Span& a, const Span& b) { return a.lo < b.lo; });
  std::size_t merged = 0;
  for (std::size_t i = 0; i < ws_.spans.size(); ++i) {
    if (merged > 0 && ws_.spans[i].lo < ws_.spans[merged - 1].hi) {
      ws_.spans[merged - 1].hi = std::max(ws_.spans[merged - 1].hi, ws_.spans[i].hi);
    } else {
      ws_.spans[merged++] = ws_.spans[i];
    }
  }
  ws_.spans.resize(merged);
  for (const Span& sp : ws_.spans) {
    if (sp.hi - sp.lo > kMaxDenseSpan) return false;  // a wide coupling: the sparse algorithm
  }
  // Each span's dense F (column-major w x w, the identity where no entry is set; an entry on the diagonal replaces
  // the identity, a second one adds, as the Transition's definition).
  std::size_t size = 0;
  for (Span& sp : ws_.spans) {
    sp.data = size;
    size += static_cast<std::size_t>(sp.hi - sp.lo) * static_cast<std::size_t>(sp.hi - sp.lo);
  }
  ws_.span_F.assign(size, 0.0);
  ws_.diag_set.assign(static_cast<std::size_t>(n), 0);
  const auto span_of = [&](int index) {
    const auto it = std::upper_bound(ws_.spans.begin(), ws_.spans.end(), index,
                                     [](int i, const Span& sp) { return i < sp.lo; });
    return static_cast<std::size_t>(it - ws_.spans.begin()) - 1;
  };
  for (const Span& sp : ws_.spans) {
    const int w = sp.hi - sp.lo;
    for (int i = 0; i < w; ++i) ws_.span_F[sp.data + static_cast<std::size_t>(i * w + i)] = 1.0;
  }
  for (const auto& e : entries) {
    const Span& sp = ws_.spans[span_of(e.row)];
    const int w = sp.hi - sp.lo;
    Eigen::Map<Eigen::MatrixXd> Fs(ws_.span_F.data() + sp.data, w, w);
    auto blk = Fs.block(e.row - sp.lo, e.col - sp.lo, e.rows, e.cols);
    if (e.row == e.col && !ws_.diag_set[static_cast<std::size_t>(e.row)]) {
      blk = F.matrix(e);
      ws_.diag_set[static_cast<std::size_t>(e.row)] = 1;
    } else {
      blk += F.matrix(e);
    }
  }
  // Segments: the spans and the gaps between them (F = I on a gap), in order over [0, n).
  ws_.segments.clear();
  int at = 0;
  for (std::size_t k = 0; k < ws_.spans.size(); ++k) {
    if (ws_.spans[k].lo > at) ws_.segments.push_back(Segment{at, ws_.spans[k].lo - at, -1});
    ws_.segments.push_back(Segment{ws_.spans[k].lo, ws_.spans[k].hi - ws_.spans[k].lo, static_cast<int>(k)});
    at = ws_.spans[k].hi;
  }
  if (at < n) ws_.segments.push_back(Segment{at, n - at, -1});
  ws_.span_tiles.assign(16 * ws_.spans.size(), kGeneral);
  for (std::size_t k = 0; k < ws_.spans.size(); ++k) {
    const Span& sp = ws_.spans[k];
    if (sp.hi - sp.lo == 12) tile_kinds(ws_.span_F.data() + sp.data, ws_.span_tiles.data() + 16 * k);
  }
  const auto F_of = [&](const Segment& sg) -> const double* {
    return sg.span < 0 ? nullptr : ws_.span_F.data() + ws_.spans[static_cast<std::size_t>(sg.span)].data;
  };
  const auto tiles_of = [&](const Segment& sg) -> const unsigned char* {
    return sg.span < 0 ? nullptr : ws_.span_tiles.data() + 16 * static_cast<std::size_t>(sg.span);
  };
  // P' = F P F^T on the lower triangle of segment pairs: P'_ab = F_a P_ab F_b^T (F_a = I on a gap; gap-gap pairs
  // are unchanged), then the upper triangle as its mirror, so P' is exactly symmetric. Half the products of the
  // whole matrix, each a small dense one (12 x 12 tiled for a body) instead of one strided 3 x 3 kernel per entry.
  for (std::size_t b = 0; b < ws_.segments.size(); ++b) {
    const Segment& sb = ws_.segments[b];
    for (std::size_t a = b; a < ws_.segments.size(); ++a) {
      const Segment& sa = ws_.segments[a];
      if (sa.span < 0 && sb.span < 0) continue;
      span_pair(P.block(sa.offset, sb.offset, sa.dim, sb.dim), F_of(sa), tiles_of(sa), F_of(sb), tiles_of(sb),
                ws_.span_tmp);
    }
  }
  for (std::size_t b = 0; b < ws_.segments.size(); ++b) {
    const Segment& sb = ws_.segments[b];
    for (std::size_t a = b + 1; a < ws_.segments.size(); ++a) {
      const Segment& sa = ws_.segments[a];
      if (sa.span < 0 && sb.span < 0) continue;
      P.block(sb.offset, sa.offset, sb.dim, sa.dim) = P.block(sa.offset, sb.offset, sa.dim, sb.dim).transpose();
    }
    if (sb.span >= 0) {  // the diagonal block: its upper triangle from its lower
      for (int j = 1; j < sb.dim; ++j) {
        for (int i = 0; i < j; ++i) P(sb.offset + i, sb.offset + j) = P(sb.offset + j, sb.offset + i);
      }
    }
  }
  return true;
}

void Filter::predict_sparse(const Transition& F) {
  Eigen::MatrixXd& P = state_.covariance();
  const int n = static_cast<int>(P.rows());
  const auto& entries = F.entries();
  // The distinct touched row blocks: F is the identity outside them.
  ws_.touched.clear();
  ws_.touched_at.assign(static_cast<std::size_t>(n), -1);
  const auto touched_index = [&](int offset) { return ws_.touched_at[static_cast<std::size_t>(offset)]; };
  for (const auto& e : entries) {
    if (touched_index(e.row) < 0) {
      ws_.touched_at[static_cast<std::size_t>(e.row)] = static_cast<int>(ws_.touched.size());
      ws_.touched.push_back(Touched{e.row, e.rows, false, static_cast<int>(ws_.touched.size())});
    }
  }
  // Each touched block's entries (CSR), so that the passes below are O(entries), not O(touched x entries).
  ws_.entry_start.assign(ws_.touched.size() + 1, 0);
  for (const auto& e : entries) ++ws_.entry_start[static_cast<std::size_t>(touched_index(e.row)) + 1];
  for (std::size_t i = 0; i < ws_.touched.size(); ++i) ws_.entry_start[i + 1] += ws_.entry_start[i];
  ws_.entry_list.resize(entries.size());
  {
    std::vector<int>& fill = ws_.component_width;  // scratch: the next free slot per touched block
    fill.assign(ws_.entry_start.begin(), ws_.entry_start.end() - 1);
    for (std::size_t k = 0; k < entries.size(); ++k) {
      ws_.entry_list[static_cast<std::size_t>(fill[static_cast<std::size_t>(touched_index(entries[k].row))]++)] =
          static_cast<int>(k);
    }
  }
  const auto entries_of = [&](int ti) {
    return std::span<const int>(ws_.entry_list.data() + ws_.entry_start[static_cast<std::size_t>(ti)],
                                ws_.entry_list.data() + ws_.entry_start[static_cast<std::size_t>(ti) + 1]);
  };
  // Components: a block's new rows (columns) read the old rows (columns) of its entries' column blocks, so a touched
  // column block must be computed together with the row block that reads it (union-find on the component labels).
  // A body's sensors are independent: 17 components of 12, each done in a scratch that stays in the L1 cache,
  // instead of one touched x n scratch zeroed, filled and copied back (a third of the dense body's time before).
  const auto root = [&](int i) {
    while (ws_.touched[static_cast<std::size_t>(i)].component != i) {
      i = ws_.touched[static_cast<std::size_t>(i)].component;
    }
    return i;
  };
  for (const auto& e : entries) {
    const int r = touched_index(e.row);
    if (e.row == e.col) ws_.touched[static_cast<std::size_t>(r)].has_diag = true;
    const int c = touched_index(e.col);
    if (c < 0) continue;  // an untouched column block: its rows are never written
    const int a = root(r), b = root(c);
    if (a != b) ws_.touched[static_cast<std::size_t>(std::max(a, b))].component = std::min(a, b);
  }
  for (std::size_t i = 0; i < ws_.touched.size(); ++i) ws_.touched[i].component = root(static_cast<int>(i));
  ws_.component_order.resize(ws_.touched.size());
  for (std::size_t i = 0; i < ws_.touched.size(); ++i) ws_.component_order[i] = static_cast<int>(i);
  std::stable_sort(ws_.component_order.begin(), ws_.component_order.end(), [&](int a, int b) {
    return ws_.touched[static_cast<std::size_t>(a)].component < ws_.touched[static_cast<std::size_t>(b)].component;
  });
  // P' = F P F^T, a component's column blocks at a time: X = P F^T on its columns (contiguous reads of the old P;
  // F^T couples only the component's own blocks and untouched ones), then F X (F applied to the rows of the small
  // N x w scratch X), written to those columns. Later components read only their own, still old, columns. The
  // touched rows are then the transpose of the touched columns: that covers the untouched columns (P'[t, u] =
  // P'[u, t]^T, and P'[u, t] = (P F^T)[u, t] since F is the identity on u's rows) and makes P' exactly symmetric.
  // Every access but the last is column-wise, on the column-major P.
  if (!ws_.touched.empty()) {
    std::vector<int>& width = ws_.component_width;
    width.assign(ws_.touched.size(), 0);
    int widest = 0, touched_dim = 0;
    for (const Touched& t : ws_.touched) {
      width[static_cast<std::size_t>(t.component)] += t.dim;
      widest = std::max(widest, width[static_cast<std::size_t>(t.component)]);
      touched_dim += t.dim;
    }
    Eigen::MatrixXd& X = ws_.scratch_cols;  // N x widest: P F^T on one component's columns
    Eigen::MatrixXd& Z = ws_.scratch_rows;  // touched_dim x widest: F X on the touched rows
    if (X.rows() != n || X.cols() != widest) X.resize(n, widest);
    if (Z.rows() != touched_dim || Z.cols() != widest) Z.resize(touched_dim, widest);
    for (std::size_t first = 0; first < ws_.component_order.size();) {
      const int comp = ws_.touched[static_cast<std::size_t>(ws_.component_order[first])].component;
      std::size_t last = first;
      while (last < ws_.component_order.size() &&
             ws_.touched[static_cast<std::size_t>(ws_.component_order[last])].component == comp) {
        ++last;
      }
      X.setZero();
      int at = 0;
      for (std::size_t k = first; k < last; ++k) {
        const Touched& t = ws_.touched[static_cast<std::size_t>(ws_.component_order[k])];
        for (const int ei : entries_of(ws_.component_order[k])) {
          const auto& e = entries[static_cast<std::size_t>(ei)];
          e.cols_kernel(X, at, F.data(e), P, e.col);
        }
        if (!t.has_diag) X.middleCols(at, t.dim) += P.middleCols(t.offset, t.dim);
        at += t.dim;
      }
      Z.setZero();
      int zat = 0;
      for (std::size_t ri = 0; ri < ws_.touched.size(); ++ri) {
        const Touched& r = ws_.touched[ri];
        for (const int ei : entries_of(static_cast<int>(ri))) {
          const auto& e = entries[static_cast<std::size_t>(ei)];
          e.rows_kernel(Z, zat, F.data(e), X, e.col);
        }
        if (!r.has_diag) Z.middleRows(zat, r.dim) += X.middleRows(r.offset, r.dim);
        zat += r.dim;
      }
      at = 0;
      for (std::size_t k = first; k < last; ++k) {
        const Touched& t = ws_.touched[static_cast<std::size_t>(ws_.component_order[k])];
        P.middleCols(t.offset, t.dim) = X.middleCols(at, t.dim);
        zat = 0;
        for (const Touched& r : ws_.touched) {
          P.block(r.offset, t.offset, r.dim, t.dim) = Z.block(zat, at, r.dim, t.dim);
          zat += r.dim;
        }
        at += t.dim;
      }
      first = last;
    }
    for (const Touched& t : ws_.touched) P.middleRows(t.offset, t.dim) = P.middleCols(t.offset, t.dim).transpose();
  }
}

void Filter::inject_and_reset(const Eigen::VectorXd& dx, const int* measured, int n_measured, bool defer_resets) {
  state_.plus(dx);
  const double min2 = reset_min_angle_ * reset_min_angle_;
  // Reset: the error after injection is dtheta' ~= (I - 0.5 [dtheta]x) (dtheta - dtheta_hat) for each SO(3) block
  // (Sola 2017, "Quaternion kinematics for the error-state Kalman filter", sec. 7.2, for a local error).
  Eigen::MatrixXd& P = state_.covariance();
  for (const BlockInfo& b : state_.blocks()) {
    if (!b.is_so3) continue;
    const Eigen::Vector3d d = dx.segment<3>(b.err_offset);
    if (d.squaredNorm() < 1e-16) continue;
    if (min2 > 0.0 && d.squaredNorm() <= min2 &&
        std::find(measured, measured + n_measured, b.err_offset) == measured + n_measured) {
      continue;
    }
    const Eigen::Matrix3d G = Eigen::Matrix3d::Identity() - 0.5 * math::skew(d);
    const int o = b.err_offset;
    if (defer_resets) {  // P = G (P0 - U U^T) G^T: the reset joins G's block (applied at the flush)
      if (reset_slot_.size() != static_cast<std::size_t>(P.rows())) {
        reset_slot_.assign(static_cast<std::size_t>(P.rows()), -1);
      }
      int& slot = reset_slot_[static_cast<std::size_t>(o)];
      if (slot < 0) {
        slot = static_cast<int>(pending_resets_.size());
        pending_resets_.push_back(PendingReset{o, G});
      } else {
        Eigen::Matrix3d& acc = pending_resets_[static_cast<std::size_t>(slot)].G;
        acc = (G * acc).eval();
      }
      continue;
    }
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
    ws_.reset_rows.resize(3, n);
    ws_.reset_rows.noalias() = G.lazyProduct(P.middleRows<3>(o));
    const Eigen::Matrix3d P_bb = ws_.reset_rows.middleCols<3>(o) * G.transpose();
    ws_.reset_rows.middleCols<3>(o) = 0.5 * (P_bb + P_bb.transpose());
    P.middleRows<3>(o) = ws_.reset_rows;
    P.middleCols<3>(o) = ws_.reset_rows.transpose();
  }
}

void Filter::inject_and_reset_groups() {
  // The nominal state of the touched groups' blocks, as State::plus does it block by block (the other groups' error
  // is zero: their vectors would not change and their quaternions would only be renormalised).
  for (int g : ws_.touched_groups) {
    for (int index : group_blocks_[static_cast<std::size_t>(g)]) {
      const BlockInfo& b = state_.block(index);
      if (b.is_so3) {
        const BlockRef<So3> ref{index, b.err_offset, b.nom_offset};
        state_.set_quat(ref, math::boxplus(state_.quat(ref), ws_.dx.segment<3>(b.err_offset)));
      } else {
        add_to_vector(index, b);
      }
    }
  }
  // The SO(3) reset of the touched groups' orientation blocks (inject_and_reset's grouped branch).
  Eigen::MatrixXd& P = state_.covariance();
  for (int gi : ws_.touched_groups) {
    const CovarianceGroup& g = groups_[static_cast<std::size_t>(gi)];
    for (int index : group_blocks_[static_cast<std::size_t>(gi)]) {
      const BlockInfo& b = state_.block(index);
      if (!b.is_so3) continue;
      const Eigen::Vector3d d = ws_.dx.segment<3>(b.err_offset);
      if (d.squaredNorm() < 1e-16) continue;
      const Eigen::Matrix3d Gm = Eigen::Matrix3d::Identity() - 0.5 * math::skew(d);
      const int o = b.err_offset;
      ws_.reset_rows.resize(3, g.dim);
      ws_.reset_rows.noalias() = Gm.lazyProduct(P.block(o, g.offset, 3, g.dim));
      const Eigen::Matrix3d P_bb = ws_.reset_rows.middleCols<3>(o - g.offset) * Gm.transpose();
      ws_.reset_rows.middleCols<3>(o - g.offset) = 0.5 * (P_bb + P_bb.transpose());
      P.block(o, g.offset, 3, g.dim) = ws_.reset_rows;
      P.block(g.offset, o, g.dim, 3) = ws_.reset_rows.transpose();
    }
  }
}

void Filter::add_to_vector(int index, const BlockInfo& b) {
  const auto add = [&]<int N>(std::integral_constant<int, N>) {
    state_.vec(BlockRef<Rn<N>>{index, b.err_offset, b.nom_offset}) += ws_.dx.segment<N>(b.err_offset);
  };
  switch (b.err_dim) {
    case 1: add(std::integral_constant<int, 1>{}); break;
    case 2: add(std::integral_constant<int, 2>{}); break;
    case 3: add(std::integral_constant<int, 3>{}); break;
    case 4: add(std::integral_constant<int, 4>{}); break;
    case 5: add(std::integral_constant<int, 5>{}); break;
    case 6: add(std::integral_constant<int, 6>{}); break;
    default: {
      // Wider vectors: State::plus on an error that is zero outside this block.
      Eigen::VectorXd dx = Eigen::VectorXd::Zero(state_.error_dim());
      dx.segment(b.err_offset, b.err_dim) = ws_.dx.segment(b.err_offset, b.err_dim);
      state_.plus(dx);
    }
  }
}

void Filter::check_diagonal_groups() {
  Eigen::MatrixXd& P = state_.covariance();
  for (int gi : ws_.touched_groups) {
    const CovarianceGroup& g = groups_[static_cast<std::size_t>(gi)];
    for (int i = g.offset; i < g.offset + g.dim; ++i) {
      const double v = P(i, i);
      if (!std::isfinite(v) || v < 0.0) {  // as check_diagonal()
        P.row(i).setZero();
        P.col(i).setZero();
        P(i, i) = std::isfinite(v) ? 1e-12 : 1.0;
        ++repairs_;
      }
    }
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
