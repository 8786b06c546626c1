#pragma once
// Contact detection (issue 4, "Contact detection"; MVN paper section II-E): per frame, from the current estimate of
// every segment, the probability that each contact site touches the environment, and a hysteretic decision with
// the contact point that the fusion filter pins the site to (zero velocity, and its height or 3-D position).
// docs/contact_detection.md gives the method, the defaults and why.
//
// Sites. Every contact candidate of the model (SkeletonModel::contact_candidates(): heels, toe tips, knees, finger
// tips, palms), every other landmark named in `landmarks`, and in the pelvis_fixed scenario the fixed segment's
// origin (or the fixed landmark). Only the sites that take part (`landmarks`, default all candidates) can be in
// contact; the others are reported with probability 0.
//
// Point kinematics of a site r_B on segment B (G = NWU, gravity excluded from a_G; io/body_kinematics.h):
//   r_G = R_GB r_B,  p = p_G + r_G,  v = v_G + w_G x r_G,  a = a_G + dw_G x r_G + w_G x (w_G x r_G).
// Likelihoods, each a smooth "x is small" L(x; s) = 1 / (1 + (x / s)^4) (1 at 0, 1/2 at the scale s, ~ (s/x)^4
// beyond it), multiplied:
//   P = L(|v|; speed_scale) * L(|a|; acc_scale) * L_surface,
// |a| is the deviation of the specific force from gravity (a = f + g): at rest 0, in free flight g = 9.81 m/s^2.
// L_surface by scenario, with z_low the lowest valid site that takes part (absolute heights drift in an inertial
// system, so flat_floor never uses z = 0):
//   flat_floor    L(z - z_low; height_scale) * L(max(z_low - floor, 0); floor_tolerance), and 0 when
//                 z - z_low > band (at most the sites within `band` of the lowest). The floor term applies once a
//                 floor is known: the z of the first contact, then dz_floor/dt = (mean z of the sites in contact -
//                 floor) / floor_tau while any site is in contact (kept, slowly following the residual drift).
//   height        L(|z - surface_height|; surface_tolerance): a surface at a given height (a table).
//   point         L(min_k |p - p_k|; surface_tolerance): fixed 3-D points (a high bar); the nearest is the contact.
//   uneven        1: no surface model (stairs, steps, uneven ground, a slope); the kinematics alone decide, and the
//                 contact point is the touch-down point in 3-D (its height too), so heights follow the terrain and
//                 vertical drift is not corrected.
//   pelvis_fixed  the fixed site has P = 1 and is always in contact at its first valid position; the other sites
//                 that take part are detected as on a flat floor (`landmarks: []` for a cyclist).
//   sliding       skating on ice, a ski or sledge on flat snow: detected as on a flat floor, but a site in contact
//                 slides: the filter constrains its height (the floor estimate) and its vertical velocity only, its
//                 horizontal velocity is free, so no slip ends the contact and its contact point follows it.
//   none          contacts off: no site takes part (a skier on a slope, whose height changes along the run and whose
//                 feet slide; flight). Absolute position then comes from aiding only (GNSS, barometer, ...).
// Decision (hysteresis): a contact starts when P >= p_on; it ends when P < p_off and it has lasted min_duration,
// or at once when the site is more than max_slip from its contact point (horizontally for surfaces, in 3-D for
// points) or its input is not finite (a sensor dropping out). Contact point, kept while in contact: flat_floor
// (x, y at touch-down, the floor), height (x, y, surface_height), point (the configured point).
// Force evidence (optional, ContactEvidence: a pressure insole through aiding::Host::report_contact,
// BodyAidingHost): per reporting segment F (the insole's foot) the latest report, used while it is fresh
// (0 <= t - t_report <= force_timeout_s). Its sites are the sites that take part on F and on F's descendants (human23:
// the heel on the foot, the toe tip on the toe). A stance report sets P = 1 for the site nearest the centre of
// pressure c_B (distance in F's frame, the site's position there from the current kinematics, r_F = R_GF^T (p - p_F))
// and for every site within cop_radius_m of it, the others keep their kinematic P; without a finite CoP, the lowest
// site. A swing report (the load below the insole's stance_off) sets P = 0 for all of F's sites and ends a contact
// in progress at once. An undecided report (a load between the thresholds), a stale one or none: the kinematics
// alone decide, as without evidence.
// Bad input (NaN, inf, a zero quaternion) on a segment makes its sites invalid for that frame: probability 0, a
// contact in progress ends, the frame is counted; never an exception. A time that does not increase is counted and
// treated as dt = 0.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <yaml-cpp/yaml.h>

#include <cstdint>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "config/config.h"
#include "engine/time/timestamp.h"
#include "io/body_kinematics.h"
#include "models/skeleton_model.h"

namespace kt::body {

enum class ContactScenario { kFlatFloor, kHeight, kPoint, kPelvisFixed, kUneven, kSliding, kNone };

// The scalar keys of the `contacts:` section (config::Schema below: units, defaults, ranges).
struct ContactDetectorParams {
  std::string scenario = "flat_floor";  // flat_floor | uneven | height | point | pelvis_fixed | sliding | none
  double p_on = 0.6;                    // a contact starts at P >= p_on
  double p_off = 0.3;                   // ... and ends below p_off (< p_on)
  double min_duration_s = 0.1;          // s, a contact lasts at least this long (unless it slips or drops out)
  // m/s, L = 1/2 at this site speed; 0 = speed not used. The speed of an inertial estimate drifts with its
  // velocity error, which is what contacts are there to remove: a drifting body would never look still, and its
  // drift would never be corrected. Off by default: the drift-free angular rate and acceleration decide.
  double speed_scale_mps = 0.0;
  double rate_scale_radps = 2.0;        // rad/s, L = 1/2 at this segment angular rate; 0 = not used
  double acc_scale_mps2 = 5.0;          // m/s^2, L = 1/2 at this site acceleration (free fall: 9.81 gives 0.06)
  double height_scale_m = 0.04;         // m, flat_floor: L = 1/2 this far above the lowest site
  double band_m = 0.06;                 // m, flat_floor: only sites within this of the lowest can be in contact
  double floor_tolerance_m = 0.10;      // m, flat_floor: L = 1/2 when the lowest site is this far above the floor
  // flat_floor, pelvis_fixed: a site that comes to rest higher than floor_tolerance_m above the floor (a step, a
  // platform, raised ground) is a contact pinned where it touched down, its height included (as `uneven`), instead
  // of no contact at all (the floor term then does not veto it). false: such a site is never in contact.
  bool raised_contacts = true;
  // s, flat_floor: 0 (the default) keeps the floor at the first contact's height (a flat, level floor: the
  // filter's height updates then hold the body's absolute height); > 0 lets the floor follow the mean height of the
  // sites in contact with this time constant (a floor that is not quite level), at the price of vertical drift.
  double floor_tau_s = 0.0;
  double max_slip_m = 0.10;             // m, a contact ends when the site is this far from its contact point
  double surface_height_m = 0.0;        // m, height scenario: z of the surface in G (required there)
  double surface_tolerance_m = 0.05;    // m, height and point scenarios: L = 1/2 this far from the surface/point
  std::string fixed = "Pelvis";         // pelvis_fixed: a segment (its origin) or a landmark of the model
  // s, force evidence older than this is stale (the kinematics decide): a few insole periods (50-100 Hz), so a
  // dropout or a stopped stream falls back within a tenth of a second.
  double force_timeout_s = 0.1;
  // m, force stance: the sites within this of the centre of pressure are in contact with the nearest one (0: the
  // nearest only).
  double cop_radius_m = 0.05;
};
const config::Schema<ContactDetectorParams>& contact_detector_schema();

// The whole `contacts:` section: the scalars plus the two lists.
struct ContactDetectorConfig {
  ContactDetectorParams params;
  // Landmarks that may take part; nullopt = every contact candidate of the model. Names are resolved against the
  // model by ContactDetector (an unknown name is a ConfigError at the place it was written).
  std::optional<std::vector<std::string>> landmarks;
  std::vector<Eigen::Vector3d> points;  // m, G: the point scenario's contact points (at least one there)
  // Where names were written ("contacts.landmarks[2]", "contacts.fixed"), for errors; empty when built in code.
  std::string file;
  std::vector<std::pair<std::string, model::SourceLocation>> locations;

  ContactScenario scenario() const;  // from params.scenario (validated)
};

// Reads the `contacts:` map (`node`; an undefined node gives the defaults). `file` names the file in errors and
// `prefix` is prepended to keys. ConfigError naming file:line:key for an unknown key (with did-you-mean), a wrong
// type or range, p_off >= p_on, a point scenario without points, a height scenario without surface_height_m, or a
// malformed list.
ContactDetectorConfig load_contact_config(const YAML::Node& node, const std::string& file,
                                          const std::string& prefix = "contacts");
// Checks a config built in code: the first problem as "key: message", or "" when valid.
std::string validate(const ContactDetectorConfig& config);

// A place on the body that can touch the environment.
struct ContactSite {
  std::string name;                  // the landmark name, or the segment name for a fixed segment origin
  model::SegmentIndex segment;
  Eigen::Vector3d r_B = Eigen::Vector3d::Zero();  // m, in the segment frame
  model::LandmarkIndex landmark;     // invalid for a segment origin
  bool takes_part = false;           // may be in contact (`landmarks`, or the fixed site)
  bool fixed = false;                // pelvis_fixed: the fixed site
};

// Force evidence of one segment at its latest report (aiding::ContactReport, held by BodyAidingHost).
enum class ForceState : std::uint8_t { kUndecided, kStance, kSwing };
struct ContactEvidence {
  model::SegmentIndex segment;           // the loaded (or unloaded) segment: the insole's foot
  Timestamp t = Timestamp::invalid();    // time of validity of the report
  ForceState state = ForceState::kUndecided;
  double force_N = std::numeric_limits<double>::quiet_NaN();  // N, vertical load (NaN: not measured)
  Eigen::Vector3d cop_B = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());  // m, CoP in B (NaN: none)
};

// One site at one frame.
struct SiteContact {
  double probability = 0.0;  // P in [0, 1]
  bool in_contact = false;
  bool just_started = false;  // the contact started at this frame
  bool just_ended = false;    // a contact ended at this frame (in_contact is false)
  bool valid = false;         // the segment's input was finite
  Eigen::Vector3d p_G = Eigen::Vector3d::Zero();          // m, the site now
  Eigen::Vector3d v_G = Eigen::Vector3d::Zero();          // m/s
  Eigen::Vector3d a_G = Eigen::Vector3d::Zero();          // m/s^2, gravity excluded
  double height_m = 0.0;  // m, above the surface reference: flat_floor z - z_low, height z - surface, point distance
  Eigen::Vector3d p_contact_G = Eigen::Vector3d::Zero();  // m, where the filter pins the site (in_contact only)
  double surface_height_m = 0.0;  // m, z of the surface at the contact (flat_floor: the floor estimate)
  bool raised = false;  // flat_floor: touched down above the floor (raised_contacts): pinned at its own height
  Timestamp since = Timestamp::invalid();  // start of the current contact
  ForceState force = ForceState::kUndecided;  // the fresh force evidence that decided P this frame, if any
};

struct ContactFrame {
  Timestamp t = Timestamp::invalid();
  std::vector<SiteContact> sites;  // ContactDetector::sites() order
  int in_contact = 0;              // sites in contact
  std::optional<double> floor_m;   // flat_floor: the floor estimate (m, z in G) once known
};

struct ContactPhase {
  int site = -1;
  Timestamp start = Timestamp::invalid();
  Timestamp end = Timestamp::invalid();  // invalid while the contact lasts
};

// Counters and phases for the summary report.
struct ContactSummary {
  std::int64_t frames = 0;
  std::int64_t invalid_site_frames = 0;  // site-frames with non-finite input
  std::int64_t time_errors = 0;          // frames whose time did not increase
  std::vector<std::int64_t> contacts_started;  // per site
  std::vector<double> time_in_contact_s;       // per site, s
  std::vector<ContactPhase> phases;            // closed and open, in start order
  // Force evidence, per reporting segment and frame: fresh stance / swing / undecided reports, stale ones (older
  // than force_timeout_s or ahead of the frame: the kinematics decided).
  std::int64_t force_stance_frames = 0, force_swing_frames = 0, force_undecided_frames = 0, force_stale_frames = 0;
  std::string brief(const std::vector<ContactSite>& sites) const;  // one line per site that takes part
};

class ContactDetector {
 public:
  // Resolves the config against the model. Errors: ConfigError (file:line:key when read from a file) for an
  // unknown landmark or fixed name and for an invalid config; std::invalid_argument for a model without any
  // contact site that takes part (outside pelvis_fixed).
  ContactDetector(const model::SkeletonModel& model, ContactDetectorConfig config);

  // One frame: every segment of the model in model order, and the force evidence (at most one entry per segment;
  // empty: the kinematics alone). std::invalid_argument when the count is wrong or an evidence segment is not the
  // model's (programming errors); bad values are counted, never thrown. The reference stays valid until the next
  // call.
  const ContactFrame& update(Timestamp t, std::span<const io::SegmentKinematics> segments,
                             std::span<const ContactEvidence> evidence = {});

  const std::vector<ContactSite>& sites() const { return sites_; }
  int find_site(std::string_view name) const;  // -1 when absent
  const ContactFrame& frame() const { return frame_; }
  const ContactSummary& summary() const { return summary_; }
  const ContactDetectorConfig& config() const { return config_; }
  ContactScenario scenario() const { return scenario_; }
  // Forgets every contact, the floor and the counters.
  void reset();

 private:
  // Applies one fresh evidence entry to the probabilities of its segment's sites (see the header comment).
  void apply_evidence(const ContactEvidence& e, std::span<const io::SegmentKinematics> segments);
  void start_contact(std::size_t i, Timestamp t);
  void end_contact(std::size_t i, Timestamp t);

  const model::SkeletonModel* model_;
  ContactDetectorConfig config_;
  ContactScenario scenario_;
  std::vector<ContactSite> sites_;
  ContactFrame frame_;
  ContactSummary summary_;
  std::vector<std::size_t> open_phase_;  // per site: index into summary_.phases of the open phase
  // Per segment: its sites that take part on it and on its descendants (force evidence), flattened: the sites of
  // segment k are subtree_sites_[subtree_begin_[k] .. subtree_begin_[k + 1]).
  std::vector<int> subtree_sites_;
  std::vector<std::size_t> subtree_begin_;
  std::optional<double> floor_m_;
  std::optional<Eigen::Vector3d> fixed_point_G_;
  Timestamp last_t_ = Timestamp::invalid();
};

}  // namespace kt::body
