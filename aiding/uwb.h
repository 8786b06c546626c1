#pragma once
// UWB aiding module (type `uwb`): tightly coupled two-way ranges, or time differences of arrival (TDoA), between a
// tag on a host segment and surveyed readers (anchors), robust to non-line-of-sight (NLOS) ranges.
//
// Input stream: one per tag. Either
//   - type uwb_range, channels `range_<reader>` (m, one per reader, NaN where a reader gave nothing at that epoch;
//     engine/nav merges the recording's per-reader streams `uwb_<tag>_<reader>` into `uwb_<tag>`), or a single
//     channel `range` (the stream of one reader, the reader named by the device JSON `reader`);
//   - type uwb_tdoa, channels `tdoa_<reader>` / `range_difference`: range(reader) - range(reference), m.
// Reader positions (m, G = NWU): the YAML `readers: [{name: R1, position: [x, y, z]}, ...]`, else the stream's
// device JSON (`readers: [{name, p_G}]`, or `reader` + `reader_p_G` for one reader; `reference_reader` +
// `reference_p_G` for TDoA). A reader of the stream found in neither is a bind error naming it.
//
// Measurement models, p = p_G(mount) (the tag), u_i = (p_R_i - p) / |p_R_i - p| (unit vector tag -> reader):
//   range:  h = |p_R_i - p| + b,                 H = -u_i^T J_p (host),  dh/db = 1 (when range_bias: true)
//   tdoa:   h = |p_R_i - p| - |p_R_ref - p|,     H = -(u_i - u_ref)^T J_p   (a common bias cancels)
//   R = sigma_m^2 (tdoa: the configured sigma is that of the difference).
// The optional bias b (m) is one scalar state per instance (antenna delay / clock calibration), a random walk.
//
// NLOS: a blocked path is always longer (positive excess delay). Two models (nlos_model):
//
// `mixture` (default): each range is LOS (z = h + n) or NLOS (z = h + B + n, B ~ Exp(mu), mu = nlos_bias_mean_m:
// the body's and walls' excess delay is one-sided and roughly exponential, Dardari et al. Proc. IEEE 2009, Otim et
// al. Electronics 2019). With the prior NLOS probability pi0 of the reader and the innovation r = z - h, S = H P H^T
// + R, the likelihoods are
//     L_los  = N(r; 0, S),
//     L_nlos = (1/mu) exp(S / (2 mu^2) - r / mu) Phi((r - S/mu) / sqrt(S))      (exponentially modified Gaussian),
// the posterior pi = pi0 L_nlos / (pi0 L_nlos + (1 - pi0) L_los), and the excess B given z and NLOS is a normal of
// mean m = r - S/mu, variance S truncated to B >= 0 (mean E_b, variance V_b). The posterior of the state is a
// two-component mixture; its exact mean and covariance are x + K (r - E[B|z]) and P - K K^T (S - Var[B|z]) with
// K = P H^T / S, E[B|z] = pi E_b, Var[B|z] = pi V_b + pi (1 - pi) E_b^2 (a Gaussian-sum update collapsed by moment
// matching, as the "NLOS mixture" Kalman filters of the UWB literature; Guvenc & Chong, IEEE Comm. Surveys 2009,
// section on statistics-based mitigation). One scalar update with the same H reproduces both moments:
//     R' = S^2 / (S - V) - H P H^T,   r' = (r - E[B|z]) S / (S - V),   V = Var[B|z] (clamped to 0.95 S),
// so a range that is NLOS for sure (its excess wholly explained by B) has R' -> infinity: it is down-weighted to
// nothing, a LOS one (pi -> 0) is applied as is. The prior pi0 of reader i is its per-reader NLOS state:
//   - geometry: nlos_prior for a reader in line of sight, nlos_prior_shadowed when the body is predicted between the
//     tag and the reader (body shadow below, from the host's orientation of the tag's segment);
//   - a sliding window of the reader's normalised innovations e = r / sqrt(S) over nlos_window_s (at most the last
//     24): its mean minus the median of the epoch's readers' means above nlos_window_z / sqrt(n) (a one-sided
//     z-test, n >= 5) marks a persistent positive bias (a wall, a person between) that one epoch's likelihood ratio
//     cannot see: the reader gets the shadowed class's prior. Relative to the median, because a state error common
//     to every reader (the height under a flat grid) is no NLOS: without it a wrong height made every reader
//     "NLOS" and the filter diverged;
//   - online estimates of the two classes' priors and of mu (nlos_adapt_s > 0): an online EM, the prior of a class
//     the forgetting average (time constant nlos_adapt_s) of its ranges' posteriors, mu that of E[B|z, NLOS]
//     weighted by the posterior, each started from the configured value as 20 ranges' worth of evidence; the LOS
//     class stays at or below max(0.3, nlos_prior) and the shadowed one within [0.05, 0.95] (a diverged state that
//     makes every range long must not teach the model that everything is NLOS), mu within [mu0 / 4, 4 mu0];
//   - memory (nlos_correlation_s > 0; off by default): a two-state Markov chain relaxes the reader's last posterior
//     towards that prior, pi0 = pi_class + (pi_prev - pi_class) exp(-dt / tau). On the simulated hall (NLOS drawn
//     independently per epoch) it locks in: a high posterior discounts the next range, the state drifts away from
//     the reader and its next residual looks NLOS again (0.3 s about doubled the error of the body-shadow test).
// Readers are applied in order of increasing pi0 (the likely-LOS ones first pin the state). A range shorter than
// predicted beyond los_threshold sigmas is still down-weighted by Huber (a plain outlier: multipath cannot shorten
// a path). Counters: per reader `nlos_<reader>` (ranges with pi > 0.5) and `window_nlos_<reader>` (epochs flagged by
// the window test).
//
// `weighting` (the former model): with e = r / sqrt(S), a Huber weight w = c / |e| for |e| > c, with
// c = nlos_threshold (r > 0, the NLOS side) or los_threshold (r < 0, plain outliers), inflates the innovation
// covariance to S / w (R' = R + S (1/w - 1)); with nlos_weighting: square the NLOS side uses w = (c / e)^2
// (redescending). Either way the framework's chi^2 gate (channel "<name>.range") then refuses what is still
// implausible.
//
// Device flags: per-reader bits 8 + i (the live DWM1001 feed sets bit 8 + i when anchor i's quality factor is at or
// below its nlos_quality, engine/pipeline; merge_uwb_reader_streams sets bit 8 + i from reader stream i's own NLOS
// flag) apply to reader i; without any such bit, bit 0 applies to every reader of the epoch. With `nlos_flag: reject` a flagged range is skipped, with `inflate` its sigma becomes nlos_sigma_m;
// `ignore` (default) trusts no flag (a simulator's flag is its truth). A channel-quality input beyond that flag is
// not modelled: the DW1000's first-path vs total received power (a difference above ~6 dB suggests NLOS, Decawave
// APS006) is neither in the DWM1001 TLV API (a 0-100 quality factor per range only) nor in the simulator.
//
// TDoA (uwb_tdoa): the differences d_i = rho_i - rho_ref to the stream's reference reader carry the reference's
// NLOS excess with a negative sign in every one of them. Each epoch the module re-references: the reader of lowest
// prior pi0 (the stream's reference unless another is more than 0.05 likelier LOS) becomes the epoch's reference j,
// and the differences D_i = d_i - d_j (d_ref = 0, so the old reference contributes -d_j) are applied with their
// correct correlated noise C = diag(q_i) + q_j 1 1^T, q_i the variance of reader i's own timing noise: every reader
// timestamps the blink with variance sigma_m^2 / 2 (sigma_m being the std of one difference), so two differences
// to one reference correlate by 1/2 (the stream's differences too: the module no longer treats them as
// independent). Each D_i goes through the mixture above (its q_i is inflated by the
// R' - R of its scalar posterior, its residual reduced by E[B|z]); the vector is whitened (C = L L^T) and applied
// as sequential scalar updates of L^-1 r, each at the current state. The stream's reference has no channel of its
// own: while it is the epoch's reference, minus the median of the differences' normalised innovations is its
// innovation (its excess enters every difference with a minus sign), tested on its own (not against the median)
// by the window test; once re-referenced, -d_j is its difference. Counters: `rereferenced` (epochs with j != the
// stream's reference), `reference_shadowed` (the stream's reference predicted behind the body), `nlos_<reference>`
// (the reference's name, `ref` when the device names none).
//
// Initialisation: the host's position starts unknown (nav: 100 m). At the first epoch with at least min_readers
// ranges the tag position is trilaterated (Gauss-Newton from the readers' centroid, init_below_readers_m below them,
// since a planar grid leaves an up/down ambiguity) and applied as one ungated position fix ("<name>.init") with the
// least-squares covariance scaled by init_sigma_scale; later ranges refine it.
//
// Body shadow (body_shadow: true, the default; docs/aiding_plugins.md 7): a tag worn on the body surface is seen
// through the body by every reader behind the tangent plane of its skin; such a range is NLOS with a high
// probability and a positive bias of tens of cm (Otim et al. 2019), which no innovation test separates from a
// correct range when it is small. Once the host's heading is known, a reader i is predicted shadowed when
//     u_i . n_G < sin(shadow_margin_deg),   n_G = R_GB n_B / |n_B|,
// n_B the tag's outward normal in the segment frame: `shadow_normal_B`, else the device's tag_r_B with its long-axis
// (Y) component removed (the radial direction from the segment's axis to the tag); no normal known: no prediction.
// A shadowed range gets the prior nlos_prior_shadowed (shadow_action: prior, the default, with nlos_model:
// mixture), is skipped (reject, counted as shadowed) or applied with nlos_sigma_m (inflate). TDoA: a shadowed
// stream reference is counted (reference_shadowed) and re-referenced away from; with shadow_action: reject the
// epoch is skipped instead.
//
// Lever arm (lever_arm_estimate: true; off by default: at walking speed it trades against the heading): the tag's
// position on the segment relative to the navigated IMU is
// known to a few cm only (the IMU's mounting offset and misalignment, the tag's placement). A 3-state correction
// dl_B (m, segment frame B, a random constant with sigma lever_arm_sigma_m) is added to the mount point:
//     p_tag = p_G(mount) + R_GB dl_B,   dh/d(dl_B) = -u^T R_GB,   dh/d(dtheta_GB) = u^T R_GB [dl_B]x  (via J_theta)
// It is observable as soon as the body turns (a body-fixed offset rotates in G).
//
// Tag height (tag_height_sigma_m > 0): readers in one plane above the tag observe its height poorly (d range /
// d z = dz / range, ~0.1 at 10 m), and when the body hides the readers ahead, the remaining ones all lie behind
// the tag, where a height error and an along-track error change every range alike: the two trade against each
// other. A worn tag's height stays nearly constant through walking and running (the trunk's vertical excursion is
// +-2-5 cm), while its value depends on the subject. With tag_height_sigma_m > 0 the module adds a scalar state h
// (m, G z of the tag; prior tag_height_m +- tag_height_sigma_m, random walk tag_height_random_walk) and each epoch
// the pseudo-measurement  r = 0 - (p_tag,z - h),  H = [e_z^T J_p, -1],  R = tag_height_bounce_m^2  (channel
// "<name>.height"): the height is held constant within the bounce, its value estimated from the ranges.
// Off by default (a squat or a jump violates it).
//
// Heading: while the host's heading is unknown (no magnetometer), each epoch's ranges are also multilaterated into a
// tag position and fed to the chord heading initialiser of aiding/lpm.h: ranges are applied at rest, held back
// while moving, and the heading is set from the INS chord against the measured chord once it is long enough.
//
// Accuracy, statistically: a LOS range of a DW1000-class radio has sigma ~0.1 m (datasheet +-10 cm); NLOS through
// a body adds an Exp-distributed bias of a few tens of cm (Otim et al., Electronics 2019).
#include <Eigen/Cholesky>

#include <array>
#include <string>
#include <vector>

#include "aiding/lpm.h"
#include "aiding/module.h"
#include "config/config.h"

namespace kt::aiding {

// The device flag bits the module reads (see "Device flags" above): bit 0, the whole epoch's NLOS flag, and bit
// kUwbReaderFlagBase + i, reader (channel) i's own, for i < kUwbReaderFlagCount.
inline constexpr std::uint32_t kUwbFlagNlos = 1u << 0;
inline constexpr int kUwbReaderFlagBase = 8;
inline constexpr int kUwbReaderFlagCount = 24;
inline constexpr std::uint32_t kUwbReaderFlagMask = 0xFFFFFF00u;  // every per-reader bit
// Whether channel c of a sample with these flags is flagged NLOS by its device.
inline bool uwb_channel_flagged(std::uint32_t flags, int c) {
  if ((flags & kUwbReaderFlagMask) != 0)
    return c >= 0 && c < kUwbReaderFlagCount && (flags & (1u << (kUwbReaderFlagBase + c))) != 0;
  return (flags & kUwbFlagNlos) != 0;
}

struct UwbReader {
  std::string name;
  Vec3 p_G = Vec3::Zero();  // m, G
};

struct UwbParams {
  double sigma_m = 0.10;               // m, range (or range difference) noise
  std::string nlos_model = "mixture";  // mixture (per-reader LOS/NLOS posterior) | weighting (Huber / square)
  double nlos_prior = 0.05;            // 1, prior NLOS probability of a reader in line of sight
  double nlos_prior_shadowed = 0.8;    // 1, the same for a reader behind the body or flagged by the window test
  double nlos_bias_mean_m = 0.3;       // m, mean of the exponential NLOS excess range (per site: walls, bodies)
  double nlos_correlation_s = 0.0;     // s, correlation time of a reader's LOS/NLOS state; 0 = independent epochs
  double nlos_adapt_s = 20.0;          // s, memory of the online estimates of the two priors and the mean excess
                                       // (0: the configured values stay fixed)
  double nlos_window_s = 1.0;          // s, sliding window of the per-reader innovation test
  double nlos_window_z = 3.0;          // 1, its one-sided threshold on mean(e) sqrt(n)
  double nlos_threshold = 1.5;         // weighting: normalised innovation above which a longer range is down-weighted
  double los_threshold = 3.0;          // the same for a shorter range (both models)
  std::string nlos_weighting = "square";  // weighting: huber (w = c/e) | square (w = (c/e)^2, redescending)
  std::string nlos_flag = "ignore";    // ignore | inflate | reject: the device's NLOS flag (bit 8 + i, else bit 0)
  double nlos_sigma_m = 0.5;           // m, sigma of a flagged range with nlos_flag: inflate
  bool range_bias = false;             // estimate a common range bias state
  double bias_sigma_m = 0.2;           // m, its initial sigma
  double bias_random_walk = 1e-3;      // m/sqrt(s)
  int min_readers = 4;                 // ranges needed for the trilateration at start
  double init_below_readers_m = 1.0;   // m, start of the trilateration below the readers' mean height
  double init_sigma_scale = 3.0;       // multiplies the trilateration's sigma
  double max_range_m = 200.0;          // m, a range outside (0, max] is counted as invalid and skipped
  // Heading from motion while the host's heading is unknown (aiding/lpm.h, ChordHeading), on the epoch's
  // multilaterated tag position.
  double heading_static_speed_mps = 0.4;  // m/s
  double heading_init_speed_mps = 1.0;    // m/s
  double heading_window_s = 1.0;          // s
  double heading_min_chord_m = 1.0;       // m
  double heading_sigma_add_deg = 1.0;     // deg
  bool body_shadow = true;             // predict the readers behind the body (see above; needs the tag's normal)
  double shadow_margin_deg = 5.0;      // deg, readers within this of the skin's tangent plane count as shadowed
  std::string shadow_action = "prior";  // prior (nlos_prior_shadowed) | reject | inflate (sigma nlos_sigma_m)
  bool lever_arm_estimate = false;     // estimate a correction of the tag's lever arm (3 states, B)
  double lever_arm_sigma_m = 0.03;     // m, its initial sigma per axis
  double lever_arm_random_walk = 0.0;  // m/sqrt(s)
  double tag_height_m = 1.3;           // m, prior of the tag's height (G z) with tag_height_sigma_m > 0
  double tag_height_sigma_m = 0.0;     // m, its prior sigma; 0 = no height state and no pseudo-measurement
  double tag_height_bounce_m = 0.05;   // m, sigma of the tag's height about the state (the trunk's bounce)
  double tag_height_random_walk = 0.01;  // m/sqrt(s), the state's random walk
  std::vector<UwbReader> readers;      // from the YAML `readers` list (not a schema key)
  bool has_shadow_normal = false;      // `shadow_normal_B: [x, y, z]` given (not a schema key)
  Vec3 shadow_normal_B = Vec3::Zero(); // the tag's outward normal in B
};
const config::Schema<UwbParams>& uwb_schema();

// The lever-arm correction state of an instance: its block (invalid: none) and value dl_B (m, B).
struct UwbLeverArm {
  eskf::BlockRef<eskf::Rn<3>> block{-1, -1, -1};
  Vec3 dl_B = Vec3::Zero();
  bool valid() const { return block.valid(); }
};
// The tag position p_G(mount) + R_GB dl_B.
Vec3 uwb_tag_position(const PointState& point, const UwbLeverArm& lever);

// The measurement models (exposed for the Jacobian tests). `bias` may be an invalid block (index < 0): no bias term.
eskf::Measurement<1> uwb_range_measurement(const PointState& point, const Vec3& p_reader_G, double range_m,
                                           eskf::BlockRef<eskf::Scalar> bias, double bias_value, double sigma_m,
                                           const UwbLeverArm& lever = {});
eskf::Measurement<1> uwb_tdoa_measurement(const PointState& point, const Vec3& p_reader_G, const Vec3& p_ref_G,
                                          double range_difference_m, double sigma_m, const UwbLeverArm& lever = {});
// Whether a reader is behind the body (see "Body shadow"): u . n_G < sin(margin), u the unit vector tag -> reader.
bool uwb_shadowed(const Vec3& p_tag_G, const Eigen::Quaterniond& q_GB, const Vec3& normal_B, const Vec3& p_reader_G,
                  double margin_rad);

// The NLOS mixture of one scalar innovation r (m) with innovation variance S = H P H^T + R (m^2), prior NLOS
// probability prior and mean exponential excess mu (m): the posterior NLOS probability, E[B|z] and Var[B|z] of the
// excess B (0 when LOS) (see "NLOS").
struct UwbNlosPosterior {
  double p_nlos = 0.0;     // 1
  double nlos_excess = 0.0;  // m, E[B | z, NLOS]
  double excess_mean = 0.0;  // m, E[B | z]
  double excess_var = 0.0;   // m^2, Var[B | z]
};
UwbNlosPosterior uwb_nlos_posterior(double r, double S, double prior, double mu);
// The single measurement equivalent to the collapsed mixture: residual r' and noise R' (m^2) for the same H, given
// H P H^T = S - R. Returns false (and leaves them) when S is not positive.
bool uwb_nlos_equivalent(double r, double S, double R, const UwbNlosPosterior& post, double& r_out, double& R_out);

// Least-squares multilateration of a point from ranges (ref == nullptr) or range differences to *ref (Gauss-Newton
// from `start`, 20 iterations at most). Returns false when it does not converge or the geometry is singular;
// cov = (J^T J)^-1 sigma^2.
bool uwb_multilaterate(const std::vector<Vec3>& readers, const std::vector<double>& values, double sigma_m,
                       const Vec3& start, Vec3& p_out, Mat3& cov_out, const Vec3* ref = nullptr);

// Reads the `readers:` list of a YAML node (ConfigError at file:line for a bad item). An absent key: empty.
std::vector<UwbReader> parse_uwb_readers(const YAML::Node& node, const std::string& file, const std::string& prefix);

class UwbModule final : public Module {
 public:
  static constexpr const char* kType = "uwb";
  std::string type() const override { return kType; }
  void configure(const YAML::Node& node, const std::string& file, const std::string& prefix) override;
  void bind(const StreamDescription& stream) override;
  MountSpec default_mount(const StreamDescription& stream) const override;
  void setup(Setup& s) override;
  void propagate(double dt_s, eskf::State& state, eskf::Transition& F) override;
  void process(const Sample& sample, Context& ctx) override;
  std::vector<Counter> counters() const override;
  void save(std::vector<double>& memory) const override;
  void restore(const std::vector<double>& memory) override;

  const UwbParams& params() const { return params_; }
  UwbParams& params() { return params_; }
  bool tdoa() const { return tdoa_; }
  const std::vector<UwbReader>& bound_readers() const { return readers_; }
  // TDoA: the position of the reference reader the recorded differences are taken against (set by bind: the device's
  // reference_reader among the YAML / device readers, else its reference_p_G).
  const Vec3& reference_p_G() const { return ref_p_G_; }
  eskf::BlockRef<eskf::Scalar> bias_block() const { return bias_; }
  eskf::BlockRef<eskf::Rn<3>> lever_block() const { return lever_; }
  // The outward normal used for the body shadow (B), zero when none is known (shadowing off).
  const Vec3& shadow_normal_B() const { return normal_B_; }
  // The last posterior NLOS probability of a bound reader (index as bound_readers(); tdoa: the reference is
  // bound_readers().size()), < 0 before its first range.
  double reader_nlos_probability(std::size_t reader) const {
    return reader < rs_.size() ? rs_[reader].p_nlos : -1.0;
  }

 private:
  // The prior NLOS probability of reader k at time t_s from the geometry (`shadowed`), the window test (`window`)
  // and the memory of its last posterior.
  double nlos_prior(std::size_t k, double t_s, bool shadowed, bool window) const;
  // Reader k's mean normalised innovation over the window and its count; false when the window is off or short.
  bool window_mean(std::size_t k, double t_s, double& mean, int& n) const;
  // The window test of the epoch's readers (relative to their median, `absolute` on its own; see "NLOS"), into
  // win_ (one entry per reader).
  void window_test(const std::vector<std::size_t>& readers, double t_s, std::size_t absolute);
  void record_innovation(std::size_t k, double t_s, double e);
  UwbLeverArm lever_state(const eskf::State& st) const;
  // The mixture posterior of reader k's innovation, with the online estimates, the reader's state and the counters.
  UwbNlosPosterior mixture_posterior(std::size_t k, double r, double S, double prior, bool shadowed_class, double t_s);
  // nlos_model: weighting: the variance to add to R (0 inside the thresholds), counted.
  double weighting_extra_variance(double r, double S);
  void process_ranges(const Sample& sample, const std::vector<int>& valid, std::uint32_t flags, Context& ctx);
  void process_tdoa(const Sample& sample, const std::vector<int>& valid, std::uint32_t flags, Context& ctx);
  // Per-epoch scratch (no state: never saved; sized by the first epochs, so an epoch allocates nothing while the
  // number of readers stays within what was seen; the TDoA matrices are resized when the epoch's count changes).
  struct RangeItem {
    int c;
    double prior, sigma;
    bool shadowed, window;
  };
  struct TdoaItem {
    std::size_t k;   // reader index (readers_.size(): the stream's reference)
    Vec3 p_G;
    double rho;      // d_k (m), 0 for the reference
    double q;        // m^2, variance of the reader's own timing noise
    double prior;
    bool shadowed, window;
  };
  std::vector<int> valid_;
  std::vector<Vec3> rp_;
  std::vector<double> z_;
  std::vector<RangeItem> range_items_;
  std::vector<TdoaItem> tdoa_items_, diff_;
  std::vector<std::size_t> ks_;
  std::vector<char> win_, win_ok_;           // window_test: flagged, tested
  std::vector<double> win_mean_, win_means_, e_all_;
  std::vector<int> win_n_;
  Eigen::VectorXd q_, beta_, rv_, y_;
  Eigen::MatrixXd C_, G_, Gw_;
  Eigen::LLT<Eigen::MatrixXd> llt_;
  UwbParams params_;
  std::string file_, prefix_;
  bool tdoa_ = false;
  std::vector<UwbReader> readers_;  // one per channel, in channel order
  Vec3 ref_p_G_ = Vec3::Zero();     // tdoa reference
  eskf::BlockRef<eskf::Scalar> bias_{-1, -1, -1};
  eskf::BlockRef<eskf::Rn<3>> lever_{-1, -1, -1};
  eskf::BlockRef<eskf::Scalar> height_{-1, -1, -1};
  Vec3 normal_B_ = Vec3::Zero();
  Channel range_ch_, init_ch_, height_ch_;
  std::string ref_name_;            // tdoa: the stream's reference reader
  // The per-reader NLOS state (range: one per channel; tdoa: one per channel plus the reference, last).
  static constexpr int kWindow = 24;  // innovations kept per reader (the window's capacity: 1.2 s at 20 Hz)
  struct ReaderState {
    double p_nlos = -1.0;           // the last posterior NLOS probability (< 0: none yet)
    double t_last_s = 0.0;          // s, its time
    std::array<double, kWindow> t_s{}, e{};  // the window: time (s), normalised innovation
    int head = 0, size = 0;
    std::uint64_t nlos = 0, window_nlos = 0;
  };
  std::vector<ReaderState> rs_;
  // Online EM of the mixture's parameters (exponential forgetting over nlos_adapt_s): per class (0: line of sight,
  // 1: shadowed or window-flagged) the summed posteriors and counts, and the posterior-weighted excess.
  struct Adapt {
    double t_s = 0.0;
    std::array<double, 2> sum_p{}, count{};
    double sum_excess = 0.0, sum_p_all = 0.0;
  } adapt_;
  double adapted_prior(int cls) const;
  double adapted_excess_mean() const;
  void adapt(int cls, double t_s, const UwbNlosPosterior& post);
  struct Memory {
    bool initialised = false;
    ChordHeading heading;
    std::uint64_t epochs = 0, ranges = 0, invalid = 0, nlos_downweighted = 0, los_downweighted = 0,
                  flagged_nlos = 0, flagged_skipped = 0, init_waiting = 0, init_fixes = 0,
                  heading_inits = 0, waiting_heading = 0, shadowed = 0, reference_shadowed = 0, nlos_detected = 0,
                  window_nlos = 0, rereferenced = 0;
  } mem_;
};

}  // namespace kt::aiding
