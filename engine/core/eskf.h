#pragma once
// The generic error-state Kalman filter (ESKF) core.
//
// One filter serves every model: a single IMU's orientation (12-15 error states), a 23-segment body (~300) and any
// aiding plugin that adds blocks of its own. Models never touch the covariance. They hand the core
//   - a Transition: the sparse error-state transition F (identity except the blocks set) and the process noise Q,
//     over one prediction interval: P <- F P F^T + Q;
//   - a Measurement<M>: the residual r = z - h(x_hat), the Jacobian blocks H_b = dh/d(dx_b) of the few blocks it
//     touches, and the noise covariance R.
// The core gates each measurement by its Mahalanobis distance (chi^2 test, per channel), updates, injects the error
// into the nominal state (State::plus) and resets the error (SO(3) reset Jacobian), counting every decision.
//
// Cost: a measurement touching blocks of total width w costs O(N w M) for P H^T and O(N^2 M) for the covariance
// update, never O(N^3): a joint constraint between two segments of a 300-state body touches 2 x 3 columns. An
// update with UpdateScope::kLocal downdates only the measured blocks' rows and columns, O(N w M) (conservative; see
// UpdateScope), and set_reset_min_angle skips the O(N) SO(3) resets of the tiny corrections an update makes to the
// orientations it does not measure.
//
// Numerical safety (the covariance stays symmetric positive semi-definite):
//   1. Prediction: F P F^T + Q with Q >= 0, computed on the lower triangle of F's block-diagonal spans (the ranges
//      its entries couple; a body's sensor is one 12-wide span) and mirrored, so P' is exactly symmetric; a
//      coupling wider than kMaxDenseSpan falls back to the entry-by-entry product (touched rows re-symmetrised).
//   2. Update, default (UpdateForm::kSymmetricDowndate): P <- P - W W^T with W = P H^T L^-T and S = L L^T
//      (Cholesky). This is algebraically the Kalman posterior (I - K H) P, computed as an exactly symmetric rank-M
//      downdate. A non-positive-definite S (Cholesky fails) rejects the measurement instead of corrupting P.
//   3. Optional UpdateForm::kJoseph: (I - K H) P (I - K H)^T + K R K^T, PSD even with a sub-optimal gain, also
//      O(N^2 M) thanks to the sparse H; used by tests to cross-check, and selectable where robustness matters more.
//   4. The SO(3) reset P <- G P G^T writes a block's columns as the transpose of its rows, so it never makes P
//      asymmetric (two separate products, G P then P G^T, round differently by an ulp).
//   5. After every step the diagonal is checked: a non-finite or negative variance is floored and counted in
//      `covariance_repairs()`, which a healthy run keeps at zero (tests assert it).
//   6. Non-finite residuals or Jacobians are rejected before they reach the state (counted as kNonFinite).
//
// Deferred downdates (begin_deferred / end_deferred, dense filters): between the two, full-scope symmetric updates
// keep the covariance as P = P0 - U U^T, appending each update's W (N x M) to U instead of downdating P0. The next
// update's P H^T is P0 H^T - U (U^T H^T), exact (O(N k M) for the k columns of U so far). The SO(3) resets are
// deferred as well: P = G (P0 - U U^T) G^T with G block-diagonal (one 3 x 3 block per reset orientation, the
// product of its resets so far), so a reset costs one 3 x 3 product instead of 3 strided rows and columns of P0 and
// 3 rows of U. An update then works in G's frame: H~ = H G on the measured blocks, P~ H~^T from P0 and U, and
// P H^T = G (P~ H~^T) (3 rows per reset block); U gains W~ = (P~ H~^T) L^-T. end_deferred (or flush_deferred)
// applies G to P0 and to U's rows and downdates P0 once, by the rank-k symmetric product of U (half the flops, and
// at matrix-product speed: a rank-3 downdate of a 200 x 200 P streams the whole matrix for 3 multiply-adds per
// entry). Gain, gate, state correction and the covariance are those of the
// sequential updates, up to rounding. A local-scope or Joseph update flushes first; predict() flushes; code that
// reads or writes the covariance itself must flush (or end) first.
//
// Grouped covariance (set_covariance_groups): the error state is cut into groups (a body's sensors) whose mutual
// covariances are kept at zero. Prediction must not couple groups (it is applied per group: P_gg <- F_g P_gg F_g^T
// + Q_g); an update of the groups it touches uses their exact joint covariance (block-diagonal across them), so
// gain, gate and the touched groups' posterior marginals are exactly the dense filter's for that prior, and then
// drops the cross-group covariance the update creates. Cost: O(w^2 M) for the touched groups' width w instead of
// O(N^2 M): a body of 17 sensors costs per constraint what two sensors cost. The price is the discarded
// correlation: information that reached a group through a neighbour can be counted again later, so the noise of
// repeated constraints (joint laxities) must be honest. Tested against the dense filter (eskf_test).
#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "engine/core/state.h"

namespace kt::eskf {

// ---------------------------------------------------------------------------------------------------------------
// Prediction
// ---------------------------------------------------------------------------------------------------------------

// F = I except the blocks set here; Q is a sum of per-block (or cross-block) covariances. Reuse one Transition
// object across steps: clear() keeps its storage, so the per-step path does not allocate.
class Transition {
 public:
  void clear() {
    entries_.clear();
    noise_.clear();
    data_.clear();
  }
  // F(row, col) = value. For row == col this replaces the identity block; otherwise it adds a coupling.
  template <class RK, class CK>
  void set(BlockRef<RK> row, BlockRef<CK> col, const Eigen::Matrix<double, RK::kErr, CK::kErr>& value) {
    Entry e = push(row.err_offset, RK::kErr, col.err_offset, CK::kErr, value.data());
    e.rows_kernel = &rows_kernel<RK::kErr, CK::kErr>;
    e.cols_kernel = &cols_kernel<RK::kErr, CK::kErr>;
    entries_.push_back(e);
  }
  // Q(row, col) += value (and, for row != col, Q(col, row) += value^T).
  template <class RK, class CK>
  void add_noise(BlockRef<RK> row, BlockRef<CK> col, const Eigen::Matrix<double, RK::kErr, CK::kErr>& value) {
    noise_.push_back(push(row.err_offset, RK::kErr, col.err_offset, CK::kErr, value.data()));
  }
  template <class K>
  void add_noise(BlockRef<K> b, double variance) {
    add_noise(b, b,
              Eigen::Matrix<double, K::kErr, K::kErr>(variance * Eigen::Matrix<double, K::kErr, K::kErr>::Identity()));
  }

  // Fixed-size kernels, chosen at set() where the block sizes are compile-time constants:
  //   rows: dst.middleRows(at, R) += F * P.middleRows(col, C);  cols: dst.middleCols(at, R) += P.middleCols(col, C)
  //   F^T.
  using Kernel = void (*)(Eigen::MatrixXd& dst, int at, const double* F, const Eigen::MatrixXd& P, int col);
  struct Entry {
    int row, rows, col, cols;
    size_t data;  // offset into data_, column-major rows x cols
    Kernel rows_kernel = nullptr;
    Kernel cols_kernel = nullptr;
  };
  const double* data(const Entry& e) const { return data_.data() + e.data; }
  const std::vector<Entry>& entries() const { return entries_; }
  const std::vector<Entry>& noise() const { return noise_; }
  Eigen::Map<const Eigen::MatrixXd> matrix(const Entry& e) const {
    return Eigen::Map<const Eigen::MatrixXd>(data_.data() + e.data, e.rows, e.cols);
  }

 private:
  template <int R, int C>
  static void rows_kernel(Eigen::MatrixXd& dst, int at, const double* F, const Eigen::MatrixXd& P, int col) {
    // Coefficient-based: the inner dimension C is a small constant, so this beats the blocked GEMM at any n.
    dst.middleRows<R>(at).noalias() +=
        Eigen::Map<const Eigen::Matrix<double, R, C>>(F).lazyProduct(P.middleRows<C>(col));
  }
  template <int R, int C>
  static void cols_kernel(Eigen::MatrixXd& dst, int at, const double* F, const Eigen::MatrixXd& P, int col) {
    dst.middleCols<R>(at).noalias() +=
        P.middleCols<C>(col).lazyProduct(Eigen::Map<const Eigen::Matrix<double, R, C>>(F).transpose());
  }
  Entry push(int row, int rows, int col, int cols, const double* values) {
    Entry e{row, rows, col, cols, data_.size(), nullptr, nullptr};
    data_.insert(data_.end(), values, values + rows * cols);
    return e;
  }
  std::vector<Entry> entries_;
  std::vector<Entry> noise_;
  std::vector<double> data_;
};

// ---------------------------------------------------------------------------------------------------------------
// Correction
// ---------------------------------------------------------------------------------------------------------------

// A measurement of dimension M: residual r = z - h(x_hat), Jacobian blocks H_b = dh/d(dx_b) for the blocks it
// touches (at most kMaxBlocks blocks of total width kMaxWidth), noise covariance R. Fixed-size M and block widths
// keep the hot loops on the stack.
template <int M>
class Measurement {
 public:
  static constexpr int kMaxBlocks = 8;
  static constexpr int kMaxWidth = 48;
  using Vec = Eigen::Matrix<double, M, 1>;
  using Cov = Eigen::Matrix<double, M, M>;

  Vec residual = Vec::Zero();
  Cov noise = Cov::Identity();

  template <class K>
  void add_jacobian(BlockRef<K> b, const Eigen::Matrix<double, M, K::kErr>& J) {
    static_assert(K::kErr <= kMaxWidth);
    // An invalid handle or a model that exceeds the fixed capacity is a programming error; without this check it
    // wrote past cols_ (and past H_'s fixed maximum storage), or indexed column -1 of P, in release builds.
    if (!b.valid()) throw std::invalid_argument("eskf::Measurement::add_jacobian: invalid BlockRef");
    if (n_blocks_ >= kMaxBlocks || width_ + K::kErr > kMaxWidth)
      throw std::length_error("eskf::Measurement::add_jacobian: more than kMaxBlocks blocks or kMaxWidth columns");
    const int col = width_;
    width_ += K::kErr;
    H_.conservativeResize(M, width_);
    H_.template middleCols<K::kErr>(col) = J;
    cols_[n_blocks_++] = Column{b.err_offset, K::kErr, col, &pht_kernel<K::kErr>, &s_kernel<K::kErr>};
  }
  void clear_jacobians() {
    n_blocks_ = 0;
    width_ = 0;
    H_.resize(M, 0);
  }

  using Jacobian = Eigen::Matrix<double, M, Eigen::Dynamic, (M == 1 ? Eigen::RowMajor : Eigen::ColMajor), M, kMaxWidth>;
  using NxM = Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, M>>;
  // Fixed-size kernels for one block of width D (chosen in add_jacobian):
  //   PHt += P.middleCols(off, D) H_b^T ;  S += H_b PHt.middleRows(off, D).
  using PhtKernel = void (*)(NxM& PHt, const Eigen::MatrixXd& P, const Jacobian& H, int off, int col);
  using SKernel = void (*)(Eigen::Matrix<double, M, M>& S, const NxM& PHt, const Jacobian& H, int off, int col);
  struct Column {
    int err_offset, dim, col;
    PhtKernel pht;
    SKernel s;
  };
  int block_count() const { return n_blocks_; }
  const Column& column(int i) const { return cols_[i]; }
  // Stacked Jacobian blocks, M x (total width), on the stack (Eigen needs row-major storage for a single row).
  const Jacobian& H() const { return H_; }

 private:
  template <int D>
  static void pht_kernel(NxM& PHt, const Eigen::MatrixXd& P, const Jacobian& H, int off, int col) {
    PHt.noalias() += P.middleCols<D>(off).lazyProduct(H.template middleCols<D>(col).transpose());
  }
  template <int D>
  static void s_kernel(Eigen::Matrix<double, M, M>& S, const NxM& PHt, const Jacobian& H, int off, int col) {
    S.noalias() += H.template middleCols<D>(col) * PHt.template middleRows<D>(off);
  }

  Jacobian H_{M, 0};
  Column cols_[kMaxBlocks];
  int n_blocks_ = 0;
  int width_ = 0;
};

enum class Decision : uint8_t {
  kAccepted,
  kRejectedGate,       // chi^2 above the channel's threshold
  kRejectedNonFinite,  // NaN/inf in residual, Jacobian or noise
  kRejectedNumerical,  // innovation covariance not positive definite
};
const char* to_string(Decision d);

struct UpdateResult {
  Decision decision = Decision::kAccepted;
  double chi2 = 0.0;       // r^T S^-1 r (0 when not computed)
  double threshold = 0.0;  // the gate used (+inf when the channel does not gate)
  bool accepted() const { return decision == Decision::kAccepted; }
};

// A measurement channel: one kind of measurement with its own gate and statistics.
struct ChannelId {
  int index = -1;
};
struct ChannelStats {
  std::string name;
  int dof = 0;
  double gate_probability = 0.0;  // 0 = no gating
  double threshold = 0.0;         // chi^2 quantile for dof and gate_probability
  uint64_t accepted = 0;
  uint64_t rejected_gate = 0;
  uint64_t rejected_nonfinite = 0;
  uint64_t rejected_numerical = 0;
  double nis_sum = 0.0;  // sum of chi^2 over accepted updates; mean NIS ~ dof for a consistent filter
  uint64_t total() const { return accepted + rejected_gate + rejected_nonfinite + rejected_numerical; }
  double mean_nis() const { return accepted ? nis_sum / static_cast<double>(accepted) : 0.0; }
};

enum class UpdateForm { kSymmetricDowndate, kJoseph };

// How far a dense update reaches into the covariance.
//   kFull: P <- P - W W^T over the whole matrix (the Kalman posterior, O(N^2 M)).
//   kLocal: the gain, the gate and the state correction are the full update's (every correlated block is corrected),
//     but the covariance is downdated on the rows and columns of the measured blocks only, O(N w M). The part left
//     out is W_o W_o^T (W restricted to the other rows), which is PSD: the covariance stays an upper bound of the full
//     update's (conservative, never over-confident), and exact for every entry that involves a measured block.
//     Meant for measurements local to one sensor (a magnetometer heading) in a large dense state; always the
//     symmetric downdate's rows (not the Joseph form). Grouped filters ignore it (their updates are local already).
enum class UpdateScope { kFull, kLocal };

namespace detail {
// dst += sign * a * b. Small dynamic products go coefficient-wise (Eigen's blocked GEMM costs ~0.5 us of setup,
// more than a 12 x 12 product itself); large ones (the 300-state body) take the blocked path.
template <class Dst, class A, class B>
inline void add_product(Dst&& dst, const A& a, const B& b, double sign = 1.0) {
  if (a.rows() + a.cols() + b.cols() < 64) {
    if (sign > 0) dst += a.lazyProduct(b);
    else dst -= a.lazyProduct(b);
  } else {
    if (sign > 0) dst.noalias() += a * b;
    else dst.noalias() -= a * b;
  }
}
}  // namespace detail

class Filter {
 public:
  explicit Filter(State state) : state_(std::move(state)) {}

  State& state() { return state_; }
  const State& state() const { return state_; }

  // Registers a channel; gate_probability in (0, 1), or 0 to disable gating for this channel.
  ChannelId add_channel(std::string name, int dof, double gate_probability);
  const ChannelStats& stats(ChannelId c) const { return channels_[c.index]; }
  const std::vector<ChannelStats>& channels() const { return channels_; }
  // One line per channel: accepted/rejected counts and mean NIS.
  std::string summary() const;

  void set_update_form(UpdateForm f) { form_ = f; }
  // SO(3) reset of the blocks a dense update does not measure: only when their injected correction exceeds this
  // angle (rad). The reset G = I - [dtheta]x / 2 changes a block's covariance by O(|dtheta|) relatively; in a dense
  // body every update corrects all 17 orientations through their correlations, by 1e-4 rad typically, and their
  // resets (3 strided rows and columns each) cost as much as the update itself. 0 (the default): every block whose
  // correction is not zero, as before. The measured blocks are always reset.
  void set_reset_min_angle(double rad) { reset_min_angle_ = rad; }

  // Keeps the covariance block-diagonal by groups (see the header comment). Groups are [offset, offset + dim) of
  // the error state: disjoint and together covering it (std::invalid_argument otherwise). The cross-group
  // covariance present now is dropped. Grouped updates always use the symmetric downdate.
  struct CovarianceGroup {
    int offset = 0;
    int dim = 0;
  };
  void set_covariance_groups(std::vector<CovarianceGroup> groups);
  bool grouped() const { return !groups_.empty(); }
  const std::vector<CovarianceGroup>& covariance_groups() const { return groups_; }

  // P <- F P F^T + Q. The nominal state is propagated by the model itself (it owns the strapdown).
  void predict(const Transition& F);

  // Deferred downdates (see the header comment). begin_deferred is a no-op for a grouped covariance.
  void begin_deferred() { deferred_ = !grouped(); }
  void flush_deferred();
  void end_deferred() {
    flush_deferred();
    deferred_ = false;
  }
  bool deferred() const { return deferred_; }
  int deferred_rank() const { return def_.cols; }  // columns of U not yet applied
  int deferred_resets() const { return static_cast<int>(pending_resets_.size()); }  // orientation blocks of G != I

  // Gate, update, inject, reset. `gate` = false bypasses the gate for this call (counted as usual).
  template <int M>
  UpdateResult update(ChannelId channel, const Measurement<M>& m, bool gate = true,
                      UpdateScope scope = UpdateScope::kFull);

  // Chi^2 of a measurement against the current state without applying it (for detectors).
  template <int M>
  double mahalanobis2(const Measurement<M>& m) const;

  uint64_t covariance_repairs() const { return repairs_; }

 private:
  template <int M>
  using NxM = Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, M>>;
  // P H^T and S = H P H^T + R. With deferred resets pending (G != I), also P~ H~^T (in G's frame, see the header
  // comment) into PHt_frame when it is not null; without, PHt_frame is not written (it equals PHt).
  template <int M>
  void innovation(const Measurement<M>& m, NxM<M> PHt, Eigen::Matrix<double, M, M>& S,
                  NxM<M>* PHt_frame = nullptr) const;
  // Scratch of at least `size` doubles, kept across calls so steady-state updates do not allocate.
  double* scratch(std::vector<double>& buf, size_t size) const {
    if (buf.size() < size) buf.resize(size);
    return buf.data();
  }
  // Injects dx and resets the SO(3) blocks: those starting at one of the `measured` offsets always, the others when
  // their correction exceeds reset_min_angle_.
  // defer_resets: the update was a deferred one (its resets join G; see the header comment). Otherwise nothing is
  // pending (a local or Joseph update flushed first) and the resets are applied to P.
  void inject_and_reset(const Eigen::VectorXd& dx, const int* measured = nullptr, int n_measured = 0,
                        bool defer_resets = false);
  void predict_grouped(const Transition& F);
  // The dense prediction: by F's block-diagonal spans (false, nothing done, when a span is wider than
  // kMaxDenseSpan), else by the transition's entries (predict_sparse). Neither adds Q.
  bool predict_spans(const Transition& F);
  void predict_sparse(const Transition& F);
  static constexpr int kMaxDenseSpan = 48;
  struct Span {
    int lo, hi;        // error indices [lo, hi)
    std::size_t data;  // offset of its dense F in ws_.span_F
  };
  struct Segment {
    int offset, dim;
    int span;  // index into ws_.spans, or -1 for a gap (F = I)
  };
  template <int M>
  UpdateResult update_grouped(ChannelId channel, const Measurement<M>& m, bool gate, UpdateResult result);
  // The innovation covariance's Cholesky succeeded and chi^2 = r^T S^-1 r is within the threshold: true; else the
  // decision (numerical or gate) is set in `result`.
  template <int M>
  static bool passes_gate(const Measurement<M>& m, const Eigen::LLT<Eigen::Matrix<double, M, M>>& llt,
                          UpdateResult& result) {
    if (llt.info() != Eigen::Success) {
      result.decision = Decision::kRejectedNumerical;
      return false;
    }
    result.chi2 = m.residual.dot(llt.solve(m.residual));
    if (!(result.chi2 <= result.threshold)) {
      result.decision = Decision::kRejectedGate;
      return false;
    }
    return true;
  }
  void check_diagonal();
  UpdateResult count(ChannelId c, UpdateResult r, double chi2_for_stats);

  State state_;
  std::vector<ChannelStats> channels_;
  UpdateForm form_ = UpdateForm::kSymmetricDowndate;
  double reset_min_angle_ = 0.0;
  uint64_t repairs_ = 0;
  bool deferred_ = false;
  // Deferred SO(3) resets: G's blocks that are not the identity (error offset and the product of the block's resets
  // since the last flush), and per error index the slot in pending_resets_ (or -1).
  struct PendingReset {
    int offset;
    Eigen::Matrix3d G;
  };
  std::vector<PendingReset> pending_resets_;
  std::vector<int> reset_slot_;
  void apply_pending_resets();  // P0 <- G P0 G^T, U <- G U, G <- I
  struct Touched {
    int offset, dim;
    bool has_diag;
    int component;  // predict: touched blocks whose new rows read each other's old rows share a component
  };
  // Working storage, sized on first use so that steady-state steps do not allocate. It is not part of the
  // filter's value: copying a filter (a checkpoint, taken every frame by the body tracker for the replay of delayed
  // aiding) copies none of it (Workspace's copy is empty, its copy assignment keeps the destination's storage).
  // Every user fills what it reads.
  struct Workspace {
    Workspace() = default;
    Workspace(const Workspace&) {}
    Workspace(Workspace&&) noexcept = default;
    Workspace& operator=(const Workspace&) { return *this; }
    Workspace& operator=(Workspace&&) noexcept = default;
    ~Workspace() = default;
    // predict_spans
    std::vector<Span> spans;
    std::vector<Segment> segments;
    std::vector<double> span_F;
    std::vector<unsigned char> span_tiles;  // per 12-wide span, its 4 x 4 tiles' kinds (zero, identity, general)
    std::vector<char> diag_set;
    Eigen::MatrixXd span_tmp;
    // predict_sparse
    Eigen::MatrixXd scratch_rows, scratch_cols;  // one component's rows x n, n x its columns
    std::vector<Touched> touched;
    std::vector<int> component_order;  // touched indices grouped by component
    std::vector<int> component_width;  // per component label, its rows
    std::vector<int> touched_at;       // per error index, the touched index of its block (or -1)
    std::vector<int> entry_start, entry_list;  // the Transition entries of each touched block (CSR)
    // predict_grouped and the grouped updates
    std::vector<int> touched_groups;
    std::vector<std::vector<int>> group_entries;  // per group, its Transition entries
    Eigen::MatrixXd group_P, group_M;             // one group's P and F P
    // updates and resets
    Eigen::MatrixXd reset_rows;                       // SO(3) reset: 3 x n
    std::vector<double> buf_t, buf_reset_u;           // U^T H^T (u_cols x M); a reset's G U_b (3 x u_cols)
    std::vector<double> buf_pht_frame, buf_pht, buf_k, buf_w;
    Eigen::VectorXd dx;
  };
  mutable Workspace ws_;
  // Deferred downdates: P = P0 - U.leftCols(cols) U.leftCols(cols)^T. Part of the value while cols > 0 (inside
  // begin_deferred / end_deferred); a copy copies those columns only and an assignment keeps the destination's
  // capacity, so a checkpoint between frames (cols = 0) copies nothing.
  struct DeferredFactor {
    Eigen::MatrixXd U;
    int cols = 0;
    DeferredFactor() = default;
    DeferredFactor(const DeferredFactor& o) : U(o.U.leftCols(o.cols)), cols(o.cols) {}
    DeferredFactor(DeferredFactor&&) noexcept = default;
    DeferredFactor& operator=(const DeferredFactor& o) {
      if (this == &o) return *this;
      if (U.rows() != o.U.rows() || U.cols() < o.cols) U.resize(o.U.rows(), std::max(o.U.cols(), U.cols()));
      U.leftCols(o.cols) = o.U.leftCols(o.cols);
      cols = o.cols;
      return *this;
    }
    DeferredFactor& operator=(DeferredFactor&&) noexcept = default;
    ~DeferredFactor() = default;
  };
  DeferredFactor def_;
  // Grouped covariance.
  std::vector<CovarianceGroup> groups_;
  std::vector<int> group_of_;       // per error index
  std::vector<std::vector<int>> group_blocks_;   // per group: its state blocks, in state order
  // A grouped update's injection and checks, restricted to the touched groups (ws_.touched_groups): the same
  // arithmetic as State::plus, inject_and_reset and check_diagonal on the blocks whose error is not zero.
  void inject_and_reset_groups();
  void add_to_vector(int index, const BlockInfo& b);
  void check_diagonal_groups();
};

// ---------------------------------------------------------------------------------------------------------------
// Template implementation
// ---------------------------------------------------------------------------------------------------------------

template <int M>
void Filter::innovation(const Measurement<M>& m, NxM<M> PHt, Eigen::Matrix<double, M, M>& S,
                        NxM<M>* PHt_frame) const {
  const Eigen::MatrixXd& P = state_.covariance();
  const auto& H = m.H();
  const bool framed = !pending_resets_.empty();
  // Pending resets: the products below use H~ = H G (G's blocks on the measured orientations) and give P~ H~^T,
  // computed into the frame buffer; P H^T is then G (P~ H~^T).
  typename Measurement<M>::Jacobian Hf;
  if (framed) {
    Hf = H;
    for (int i = 0; i < m.block_count(); ++i) {
      const auto& c = m.column(i);
      const int slot = reset_slot_[static_cast<std::size_t>(c.err_offset)];
      if (slot >= 0) {
        Hf.template middleCols<3>(c.col) =
            H.template middleCols<3>(c.col) * pending_resets_[static_cast<std::size_t>(slot)].G;
      }
    }
  }
  const auto& Hu = framed ? Hf : H;
  const Eigen::Index n = PHt.rows();
  NxM<M> F(framed ? (PHt_frame ? PHt_frame->data() : scratch(ws_.buf_pht_frame, static_cast<size_t>(n) * M))
                  : PHt.data(),
           n, M);
  F.setZero();
  for (int i = 0; i < m.block_count(); ++i) {
    const auto& c = m.column(i);
    c.pht(F, P, Hu, c.err_offset, c.col);
  }
  if (def_.cols > 0) {  // deferred downdates: P H^T = P0 H^T - U (U^T H^T), U^T H^T from the measured blocks' rows
    const int k = def_.cols;
    Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, M>> T(scratch(ws_.buf_t, static_cast<size_t>(k) * M), k, M);
    T.setZero();
    for (int i = 0; i < m.block_count(); ++i) {
      const auto& c = m.column(i);
      T.noalias() += def_.U.block(c.err_offset, 0, c.dim, k).transpose() * Hu.middleCols(c.col, c.dim).transpose();
    }
    // One matrix-vector product per row of the measurement: Eigen's GEMM would pack all of U (N x k) for an
    // N x k x M product with M <= 3, at every update.
    for (int j = 0; j < M; ++j) F.col(j).noalias() -= def_.U.leftCols(def_.cols) * T.col(j);
  }
  if (framed) {
    PHt = F;
    for (const PendingReset& r : pending_resets_) {
      PHt.template middleRows<3>(r.offset) = r.G * F.template middleRows<3>(r.offset);
    }
  }
  S = m.noise;
  for (int i = 0; i < m.block_count(); ++i) {
    const auto& c = m.column(i);
    c.s(S, PHt, H, c.err_offset, c.col);
  }
  S = 0.5 * (S + S.transpose()).eval();
}

template <int M>
double Filter::mahalanobis2(const Measurement<M>& m) const {
  const Eigen::Index n = state_.error_dim();
  NxM<M> PHt(scratch(ws_.buf_pht, n * M), n, M);
  Eigen::Matrix<double, M, M> S;
  innovation(m, PHt, S);
  Eigen::LLT<Eigen::Matrix<double, M, M>> llt(S);
  if (llt.info() != Eigen::Success) return std::numeric_limits<double>::infinity();
  return m.residual.dot(llt.solve(m.residual));
}

template <int M>
UpdateResult Filter::update(ChannelId channel, const Measurement<M>& m, bool gate, UpdateScope scope) {
  const ChannelStats& ch = channels_[channel.index];
  UpdateResult result;
  result.threshold = (gate && ch.gate_probability > 0.0) ? ch.threshold : std::numeric_limits<double>::infinity();
  if (!m.residual.allFinite() || !m.H().allFinite() || !m.noise.allFinite()) {
    result.decision = Decision::kRejectedNonFinite;
    return count(channel, result, 0.0);
  }
  if (grouped()) return update_grouped(channel, m, gate, result);
  if ((def_.cols > 0 || !pending_resets_.empty()) &&
      (scope == UpdateScope::kLocal || form_ != UpdateForm::kSymmetricDowndate)) {
    flush_deferred();  // these write P itself
  }
  const Eigen::Index n = state_.error_dim();
  NxM<M> PHt(scratch(ws_.buf_pht, n * M), n, M);
  NxM<M> PHt_frame(scratch(ws_.buf_pht_frame, n * M), n, M);  // P~ H~^T (deferred resets pending)
  Eigen::Matrix<double, M, M> S;
  innovation(m, PHt, S, &PHt_frame);
  Eigen::LLT<Eigen::Matrix<double, M, M>> llt(S);
  if (!passes_gate(m, llt, result)) return count(channel, result, 0.0);
  Eigen::MatrixXd& P = state_.covariance();
  // K = P H^T S^-1 ; dx = K r
  // S^-1 and L^-1 are M x M and fixed-size: applying them is cheaper than a triangular solve on N x M.
  const Eigen::Matrix<double, M, M> I = Eigen::Matrix<double, M, M>::Identity();
  const Eigen::Matrix<double, M, M> S_inv = llt.solve(I);
  NxM<M> K(scratch(ws_.buf_k, n * M), n, M);
  K.noalias() = PHt.lazyProduct(S_inv);
  ws_.dx.resize(n);
  ws_.dx.noalias() = K.lazyProduct(m.residual);
  int measured[Measurement<M>::kMaxBlocks];
  for (int i = 0; i < m.block_count(); ++i) measured[i] = m.column(i).err_offset;
  if (scope == UpdateScope::kLocal) {
    // W = P H^T L^-T; the measured blocks' rows P_b. -= W_b W^T, then their columns as the rows' transpose (the
    // measured-measured entries are in the rows already; P stays exactly symmetric).
    const Eigen::Matrix<double, M, M> L_inv = llt.matrixL().solve(I);
    NxM<M> W(scratch(ws_.buf_w, n * M), n, M);
    W.noalias() = PHt.lazyProduct(L_inv.transpose());
    const auto first = [&](int i) {  // a block can carry two Jacobian columns: its rows are downdated once
      for (int k = 0; k < i; ++k)
        if (measured[k] == measured[i]) return false;
      return true;
    };
    for (int i = 0; i < m.block_count(); ++i) {
      const auto& c = m.column(i);
      if (!first(i)) continue;
      P.middleRows(c.err_offset, c.dim).noalias() -= W.middleRows(c.err_offset, c.dim).lazyProduct(W.transpose());
    }
    for (int i = 0; i < m.block_count(); ++i) {
      const auto& c = m.column(i);
      if (first(i)) P.middleCols(c.err_offset, c.dim) = P.middleRows(c.err_offset, c.dim).transpose();
    }
  } else if (form_ == UpdateForm::kSymmetricDowndate && deferred_) {
    // W = P H^T L^-T, appended to U (flush_deferred downdates P0 by U U^T).
    const Eigen::Matrix<double, M, M> L_inv = llt.matrixL().solve(I);
    if (def_.U.rows() != n) {
      def_.U.resize(n, std::max<Eigen::Index>(64, 2 * M));
      def_.cols = 0;
    } else if (def_.U.cols() < def_.cols + M) {
      def_.U.conservativeResize(Eigen::NoChange, std::max<Eigen::Index>(2 * def_.U.cols(), def_.cols + M));
    }
    // In G's frame (deferred resets): P~ <- P~ - W~ W~^T with W~ = P~ H~^T L^-T.
    const NxM<M>& PHt_u = pending_resets_.empty() ? PHt : PHt_frame;
    def_.U.middleCols(def_.cols, M).noalias() = PHt_u.lazyProduct(L_inv.transpose());
    def_.cols += M;
  } else if (form_ == UpdateForm::kSymmetricDowndate) {
    // W = P H^T L^-T  ->  P - W W^T == P - K S K^T == (I - K H) P.
    const Eigen::Matrix<double, M, M> L_inv = llt.matrixL().solve(I);
    NxM<M> W(scratch(ws_.buf_w, n * M), n, M);
    W.noalias() = PHt.lazyProduct(L_inv.transpose());
    detail::add_product(P, W, W.transpose(), -1.0);
  } else {
    // Joseph: A = (I - K H) P = P - K (P H^T)^T ; P = A (I - K H)^T + K R K^T = A - (A H^T) K^T + K R K^T.
    P.noalias() -= K * PHt.transpose();
    Eigen::Matrix<double, Eigen::Dynamic, M> AHt = Eigen::Matrix<double, Eigen::Dynamic, M>::Zero(P.rows(), M);
    for (int i = 0; i < m.block_count(); ++i) {
      const auto& c = m.column(i);
      AHt.noalias() += P.middleCols(c.err_offset, c.dim) * m.H().middleCols(c.col, c.dim).transpose();
    }
    P.noalias() -= AHt * K.transpose();
    P.noalias() += K * m.noise * K.transpose();
    P = 0.5 * (P + P.transpose()).eval();
  }
  inject_and_reset(ws_.dx, measured, m.block_count(),
                   deferred_ && scope == UpdateScope::kFull && form_ == UpdateForm::kSymmetricDowndate);
  if (def_.cols == 0 && pending_resets_.empty()) check_diagonal();  // with downdates or resets pending, at the flush
  return count(channel, result, result.chi2);
}

template <int M>
UpdateResult Filter::update_grouped(ChannelId channel, const Measurement<M>& m, bool gate, UpdateResult result) {
  (void)gate;
  const Eigen::MatrixXd& Pc = state_.covariance();
  const auto& H = m.H();
  // The touched groups, each once, and the stacked rows [at, at + dim) of their error dims.
  ws_.touched_groups.clear();
  for (int i = 0; i < m.block_count(); ++i) {
    const int g = group_of_[static_cast<std::size_t>(m.column(i).err_offset)];
    if (std::find(ws_.touched_groups.begin(), ws_.touched_groups.end(), g) == ws_.touched_groups.end()) {
      ws_.touched_groups.push_back(g);
    }
  }
  int width = 0;
  for (int g : ws_.touched_groups) width += groups_[static_cast<std::size_t>(g)].dim;
  // Every product below is small (a group is ~12 wide, M <= 6): coefficient-based (lazyProduct), since Eigen's
  // blocked GEMM, which it picks from 20 summed dimensions on, costs more in packing than the product itself.
  NxM<M> PHt(scratch(ws_.buf_pht, static_cast<size_t>(width) * M), width, M);
  PHt.setZero();
  // PHt rows of group g: P_gg H_g^T (the other groups' covariance with g is zero).
  int at = 0;
  for (int g : ws_.touched_groups) {
    const CovarianceGroup& G = groups_[static_cast<std::size_t>(g)];
    for (int i = 0; i < m.block_count(); ++i) {
      const auto& c = m.column(i);
      if (group_of_[static_cast<std::size_t>(c.err_offset)] != g) continue;
      PHt.middleRows(at, G.dim).noalias() +=
          Pc.block(G.offset, c.err_offset, G.dim, c.dim).lazyProduct(H.middleCols(c.col, c.dim).transpose());
    }
    at += G.dim;
  }
  Eigen::Matrix<double, M, M> S = m.noise;
  at = 0;
  for (int g : ws_.touched_groups) {
    const CovarianceGroup& G = groups_[static_cast<std::size_t>(g)];
    for (int i = 0; i < m.block_count(); ++i) {
      const auto& c = m.column(i);
      if (group_of_[static_cast<std::size_t>(c.err_offset)] != g) continue;
      S.noalias() += H.middleCols(c.col, c.dim).lazyProduct(PHt.middleRows(at + c.err_offset - G.offset, c.dim));
    }
    at += G.dim;
  }
  S = 0.5 * (S + S.transpose()).eval();
  Eigen::LLT<Eigen::Matrix<double, M, M>> llt(S);
  if (!passes_gate(m, llt, result)) return count(channel, result, 0.0);
  const Eigen::Matrix<double, M, M> I = Eigen::Matrix<double, M, M>::Identity();
  const Eigen::Matrix<double, M, M> S_inv = llt.solve(I);
  const Eigen::Matrix<double, M, M> L_inv = llt.matrixL().solve(I);
  Eigen::MatrixXd& P = state_.covariance();
  if (ws_.dx.size() != state_.error_dim()) ws_.dx.resize(state_.error_dim());
  NxM<M> W(scratch(ws_.buf_w, static_cast<size_t>(width) * M), width, M);
  W.noalias() = PHt.lazyProduct(L_inv.transpose());
  const Eigen::Matrix<double, M, 1> Sr = S_inv * m.residual;
  at = 0;
  for (int g : ws_.touched_groups) {
    const CovarianceGroup& G = groups_[static_cast<std::size_t>(g)];
    ws_.dx.segment(G.offset, G.dim).noalias() = PHt.middleRows(at, G.dim).lazyProduct(Sr);
    P.block(G.offset, G.offset, G.dim, G.dim).noalias() -=
        W.middleRows(at, G.dim).lazyProduct(W.middleRows(at, G.dim).transpose());
    at += G.dim;
  }
  inject_and_reset_groups();  // reads ws_.dx in the touched groups only (written above)
  check_diagonal_groups();
  return count(channel, result, result.chi2);
}

}  // namespace kt::eskf
