#pragma once
// The full-body engine as a host of aiding modules (aiding/module.h; docs/aiding_scenarios.md): GNSS on the helmet,
// a barometer, LPM tags, ... update the body filter (body_filter.h) through mount points on the body's segments.
//
// Mount resolution (resolve_mount): a point fixed on a segment X (X's origin or a landmark of X, plus lever_arm_B in
// X's frame) is carried by one sensor s:
//   X sensored                 s = X's sensor, the point u_X in X's frame as given;
//   X unsensored, rigid        s = the sensor of the segment X follows (BodyLayout rule: nearest sensored ancestor,
//                              else descendant, else segment through the tree);
//   X unsensored, interpolated s = the sensor of the nearer end of the bending chain (alpha <= 0.5: A, else D);
// and the point is moved into that sensor's segment Y through the model's reference pose, where every segment frame
// is aligned (BodyLayout's rigid rule: the relative rotation of a rigid segment is the reference pose's, identity):
//   u_Y = (p_ref(X origin) + u_X) - p_ref(Y origin),  l_S = R_BS^T (u_Y - r_B)   (r_B, q_BS: the sensor alignment).
// For an interpolated segment this ignores the chain's bend (the head top on an unsensored head would be carried
// rigidly by the sternum sensor); a point on a sensored segment is exact.
//
// The point (point()), with the sensor's state q_GS (right error dtheta), p_s, v_s, b_g and its raw rate w_m (the last
// sample's), w = w_m - b_g:
//   p_G = p_s + R_GS l_S                          J: p I,  q -R [l_S]x
//   v_G = v_s + R_GS (w x l_S)                    J: v I,  q -R [w x l_S]x,  b_g  R [l_S]x   (d(w x l)/db = [l]x)
//   q_GB = q_GS q_BS^-1 = q_hat_GB Exp(R_BS dtheta) J_theta: q R_BS
// At a validity time tau before the filter's time t (a sample inside the frame interval, dt = t - tau < one frame):
//   p(tau) = p_G - dt v_G  (J_p - dt J_v),  v(tau) = v_G - dt a_s (the sensor's acceleration, no Jacobian),
// first order: the neglected terms are dt^2 a / 2 (0.5 mm for 20 m/s^2 over 1/120 s... 1/60 s: 3 mm).
//
// Heading: known when the calibration used the magnetometers, or once a module set it. rotate_heading turns every
// sensor of the body about the vertical through the pivot (q_GS <- Rz q_GS, p <- pivot + Rz (p - pivot), v <- Rz v,
// their covariance rows and columns with them) and sets each sensor's heading variance, about G z (local axis
// u = R_GS^T e_z), to sigma^2 with its correlations dropped. Each sensor gets the same sigma independently (the
// per-sensor covariance keeps no cross-sensor terms): the joint links then pull their relative headings together.
// With the body's common heading (BodyFilter::common_heading) its yaw variance is set to sigma^2 as well (the
// uncertainty that is the whole body's), its cross-covariances dropped.
// The body filter's gravity low-pass keeps its own (quasi-inertial) frame and is not rotated: its velocity low-pass
// in G takes gravity_lp_tau_s to follow the turn.
//
// Contact evidence (report_contact; aiding::ContactReport, docs/contact_detection.md "Force evidence"): per segment
// named by a reporting module's mount (an insole's foot) the latest report, as ContactEvidence (stance, swing or
// undecided, the force, the CoP in that segment's frame B); the tracker hands contact_evidence() to the contact
// detector every frame, which uses an entry while it is fresh. A report older than the one held (out of order) is
// counted and ignored. The evidence is part of the tracker's checkpoints (a replay re-reports in order).
#include "engine/body/contact_detector.h"
#include <Eigen/Core>
#include <Eigen/Geometry>

#include <span>
#include <string>
#include <vector>

#include "aiding/aiding_set.h"
#include "aiding/module.h"
#include "engine/body/body_filter.h"

namespace kt::body {

class BodyTracker;

// A resolved mount point: the sensor that carries it and its lever arm in that sensor's frame.
struct BodyMount {
  std::string segment;  // the segment named by the mount (for messages)
  model::SegmentIndex segment_index;  // ... and its index in the model
  int sensor = -1;
  Eigen::Vector3d l_S = Eigen::Vector3d::Zero();                 // m, sensor frame
  Eigen::Quaterniond q_BS = Eigen::Quaterniond::Identity();      // of the mount's segment (X): q_GB(X) = q_GS q_BS^-1
};

// Resolves a mount on a layout (see the header comment). false and `error` set ("unknown segment 'Haed'; did you
// mean 'Head'?") when there is no such segment or landmark, or the landmark is not on that segment.
bool resolve_body_mount(const BodyLayout& layout, const aiding::MountSpec& spec, BodyMount& out, std::string& error);

// The point's state and Jacobians on sensor blocks b, the sensor's raw rate w_meas_S (rad/s) and kinematic
// acceleration a_G (m/s^2); back_s >= 0: the validity time lies back_s before the state's time.
aiding::PointState body_point(const eskf::State& state, const SensorBlocks& b, const BodyMount& mount,
                              const Eigen::Vector3d& w_meas_S, const Eigen::Vector3d& a_G, double back_s);
// The same with the body's common translation (BodyFilter::common_blocks; null: none): p_G and v_G include its
// nominal offset and J_p, J_v its blocks (I). Within the four-term HostJacobian, the read-back to tau keeps the
// exact -back_s terms on v_s and q_GS and leaves out the two of second order: -back_s R [l_S]x db_g (a 0.01 rad/s
// bias error, 0.3 m and 1/60 s: 0.05 mm) and -back_s dv_c (1.7 % of the common velocity error).
aiding::PointState body_point(const eskf::State& state, const SensorBlocks& b, const CommonBlocks* common,
                              const BodyMount& mount, const Eigen::Vector3d& w_meas_S, const Eigen::Vector3d& a_G,
                              double back_s);
// The same with the body's common heading as well (BodyFilter::common_heading; null: none): the sensor's point (at
// tau) turned by the heading's nominal Rh about the pivot c, then moved by the common translation:
//   p_G = c + Rh (p0 - c) + p_c,  v_G = Rh v0 + v_c,  q_GB = Rh q_GB0,
// with the heading's Jacobians J_p = -[Rh (p0 - c)]x, J_v = -[Rh v0]x, J_theta = R_GB^T (a turn dtheta of the whole
// body: dp = dtheta x (p - c), dv = dtheta x v, the orientation on the left). The HostJacobian holds
// aiding::HostJacobian::kMaxTerms terms; they are filled in order of importance (the sensor's q and p or v, the
// common translation, the common heading, the read-back's v term, the b_g terms), so with both common states and
// four terms the read-back's -back_s dv_s (back_s < one frame) and the b_g terms (|l_S| x a bias error: mm/s) are
// left out. aiding/module.h has kMaxTerms = 6, which keeps every term.
aiding::PointState body_point(const eskf::State& state, const SensorBlocks& b, const CommonBlocks* common,
                              const CommonHeading* heading, const BodyMount& mount, const Eigen::Vector3d& w_meas_S,
                              const Eigen::Vector3d& a_G, double back_s);

class BodyAidingHost final : public aiding::Host {
 public:
  // `filter` must outlive the host. heading_known: the calibration set the heading (magnetometers).
  BodyAidingHost(BodyFilter& filter, bool heading_known);

  std::string host_name() const override { return "the full-body engine"; }
  aiding::MountHandle resolve_mount(const aiding::MountSpec& mount, std::string& error) override;
  aiding::PointState point(aiding::MountHandle mount) const override;
  Eigen::Vector3d gravity_G() const override;
  eskf::Filter& filter() override { return filter_->mutable_filter(); }
  const eskf::Filter& filter() const override { return filter_->filter(); }
  bool heading_known() const override { return heading_known_; }
  void rotate_heading(double dpsi_rad, double sigma_rad, const Eigen::Vector3d& pivot_G) override;
  bool gyro_bias(aiding::MountHandle mount, aiding::Block3& block, Eigen::Vector3d& value) const override;
  // Holds the report as the evidence of the mount's segment (see the header comment); an invalid mount is ignored.
  void report_contact(aiding::MountHandle mount, const aiding::ContactReport& report) override;

  // The latest report per reporting segment, in the order the segments first reported.
  const std::vector<ContactEvidence>& contact_evidence() const { return evidence_; }
  void set_contact_evidence(const std::vector<ContactEvidence>& evidence) { evidence_ = evidence; }
  std::uint64_t contact_reports() const { return contact_reports_; }
  std::uint64_t contact_reports_out_of_order() const { return contact_out_of_order_; }

  // The validity time of the sample being applied lies back_s (>= 0) before the filter's time.
  void set_back_s(double back_s) { back_s_ = back_s; }
  void set_heading_known(bool known) { heading_known_ = known; }
  std::uint64_t heading_inits() const { return heading_inits_; }
  const std::vector<BodyMount>& mounts() const { return mounts_; }
  // Moves the whole body by d_G (m): every sensor position (the covariance is unchanged).
  void translate(const Eigen::Vector3d& d_G);

 private:
  BodyFilter* filter_;
  std::vector<BodyMount> mounts_;
  double back_s_ = 0.0;
  bool heading_known_ = false;
  std::uint64_t heading_inits_ = 0;
  std::vector<ContactEvidence> evidence_;
  std::uint64_t contact_reports_ = 0, contact_out_of_order_ = 0;
};

// ---------------------------------------------------------------------------------------------------------------
// The anchor: where the body starts in G (one function for `kinetrack process` and `kinetrack live`)
// ---------------------------------------------------------------------------------------------------------------
//
// The body filter starts at the calibration pose about G's origin; absolute aiding measures the subject where it
// really is. Before the first frame at t0 (after BodyTracker::set_aiding) anchor_body moves the whole body
// (BodyAidingHost::translate: every sensor position; the covariance unchanged, the first fixes then refine it) so
// that the mount point of one instance sits on the position its samples give in the still calibration pose:
// samples valid in [t0 - window_s, t0]; none there: the first valid in (t0, t0 + after_s]. The sources, in this
// order of preference (the first instance of the first kind that gives a position wins):
//   1. GNSS (channels latitude, longitude in rad, height in m): the mean of the fixes, in G through the aiding's
//      local frame (its origin set from that mean when none is configured);
//   2. local position fixes (LPM, KTPI, an optical system: channels p_G_x, p_G_y, p_G_z, m, already in G): their mean;
//   3. UWB ranges or range differences (a `uwb` instance, aiding/uwb.h): per channel (reader) the mean of its valid
//      values in the window (a range in (0, max_range_m], a difference within +-max_range_m), then one least-squares
//      multilateration (uwb_multilaterate, Gauss-Newton from the readers' centroid init_below_readers_m below them)
//      of the readers' means, with a residual check: while the largest |residual| exceeds
//      uwb_residual_sigmas x sigma_m (the module's per-range sigma: a mean of n ranges is sqrt(n) better, so this
//      passes noise and catches a body-shadowed reader's tens of cm of NLOS bias) the reader with the largest one
//      is dropped and the fit repeated while more than max(3, min_readers) remain; a residual still too large
//      with that many left, or fewer readers with values, and that instance gives no anchor. Reader positions are the module's bound readers (YAML, else the device JSON), TDoA's reference the
//      device's reference_p_G or the YAML reader named reference_reader.
// The result says what was used and why a candidate was not (its `text()` is one line for the log).
struct AnchorStream {
  int instance = -1;
  const aiding::StreamDescription* description = nullptr;  // what the instance is bound to
  std::vector<aiding::Sample> samples;  // raw samples (t: the device's stamp), views into the caller's storage
};

enum class AnchorSource { kNone, kGnss, kLocalPosition, kUwb };

struct AnchorOptions {
  double window_s = 2.0;             // s, the still window before t0
  double after_s = 2.0;              // s, else the first sample within this after t0
  double uwb_residual_sigmas = 3.0;  // a reader whose mean residual exceeds this x sigma_m is dropped
};

struct AnchorResult {
  AnchorSource source = AnchorSource::kNone;
  int instance = -1;
  std::string name;                                     // the instance's name
  Eigen::Vector3d fix_G = Eigen::Vector3d::Zero();      // m, G: where the mount point was put
  Eigen::Vector3d shift_G = Eigen::Vector3d::Zero();    // m, G: how far the body moved
  int samples = 0;                                      // fixes (UWB: epochs) used
  bool after_t0 = false;                                // the first sample after t0 (no still window)
  int readers = 0, readers_dropped = 0;                 // UWB: readers in the fit, dropped by the residual check
  double residual_rms_m = 0.0;                          // UWB: of the readers' mean values after the fit
  double sigma_h_m = 0.0;                               // UWB: the fit's horizontal sigma (per-range sigma_m)
  std::vector<std::string> notes;                       // candidates not used, and why
  bool anchored() const { return source != AnchorSource::kNone; }
  std::string text() const;
};

// The anchor on `streams` (one entry per bound instance that has samples; other instances are ignored). Without a
// host (no aiding set) or without any source: nothing moves, the result says why.
AnchorResult anchor_body(BodyTracker& tracker, aiding::AidingSet& aiding, std::span<const AnchorStream> streams,
                         Timestamp t0, const AnchorOptions& options = {});

// ---------------------------------------------------------------------------------------------------------------
// Aiding from a recording (the hook of `kinetrack process --aiding FILE.yaml`)
// ---------------------------------------------------------------------------------------------------------------

// Reads the `aiding:` list of a YAML file into `aiding` (other top-level keys are an error naming the file:line).
void load_aiding_file(const std::string& path, aiding::AidingSet& aiding);

// The aiding streams of a .ktr recording: every stream an instance of `aiding` consumes is read (values, flags),
// bound to its instance, and the recording's phase events become the aiding's phase windows. An instance whose
// stream `uwb_<tag>` the recording does not hold reads the tag's per-reader UWB streams `uwb_<tag>_<reader>`
// merged into one (aiding::merge_uwb_reader_streams, as `kinetrack navigate` merges them). ConfigError (at the
// instance's line) for an instance whose stream the recording lacks; io errors for an unreadable file.
class RecordingAidingFeed {
 public:
  RecordingAidingFeed(const std::string& recording_path, aiding::AidingSet& aiding);

  // Before the first frame at t0, after tracker.set_aiding: anchor_body on every stream read (the still window of
  // the whole recording). Its text() is added to the tracker's warnings (what `process` reports) when it anchored
  // or when a candidate was not used (a note: no fix, a UWB reader dropped, no fit); a set without any position
  // source (a barometer alone) adds nothing.
  AnchorResult anchor(BodyTracker& tracker, Timestamp t0);
  // Pushes every sample that has arrived by t (arrival = validity + latency), in arrival order.
  void push_until(Timestamp t, BodyTracker& tracker);
  std::size_t stream_count() const { return streams_.size(); }
  std::size_t sample_count() const;

 private:
  struct Stream {
    int instance = -1;
    std::vector<Timestamp> t;
    std::vector<double> values;
    std::vector<std::uint32_t> flags;
    std::size_t channels = 0;
    aiding::StreamDescription description;
  };
  struct Event {
    Timestamp arrival;
    int stream = 0;
    std::size_t k = 0;
  };
  aiding::AidingSet* aiding_;
  std::vector<Stream> streams_;
  std::vector<Event> events_;  // in arrival order
  std::size_t next_ = 0;
};

}  // namespace kt::body
