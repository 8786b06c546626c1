#include "engine/body/contact_detector.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace kt::body {
namespace {

using config::ConfigError;
using config::Range;

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr Range kPositive{1e-9, kInf};
constexpr Range kNonNegative{0.0, kInf};

const std::vector<std::string>& scenario_names() {
  static const std::vector<std::string> names = {"flat_floor", "uneven", "height", "point", "pelvis_fixed",
                                                  "sliding", "none"};
  return names;
}

std::string dotted(const std::string& prefix, const std::string& key) {
  return prefix.empty() ? key : prefix + "." + key;
}

// The top-level keys of a schema: its dump read back (dump() promises that it loads back unchanged).
std::vector<std::string> schema_keys() {
  std::ostringstream os;
  contact_detector_schema().dump(ContactDetectorParams{}, os);
  std::vector<std::string> keys;
  for (const auto& kv : YAML::Load(os.str())) keys.push_back(kv.first.Scalar());
  return keys;
}

// L(x; s) = 1 / (1 + (x/s)^4): 1 at x = 0, 1/2 at x = s. x >= 0.
double small(double x, double s) {
  const double r = x / s;
  const double r2 = r * r;
  return 1.0 / (1.0 + r2 * r2);
}

bool finite(const Eigen::Vector3d& v) { return v.allFinite(); }

bool finite(const io::SegmentKinematics& s) {
  const double n = s.q_GB.coeffs().norm();
  return std::isfinite(n) && n > 0.5 && finite(s.p_G) && finite(s.v_G) && finite(s.a_G) && finite(s.w_G) &&
         finite(s.dw_G);
}

}  // namespace

const config::Schema<ContactDetectorParams>& contact_detector_schema() {
  using P = ContactDetectorParams;
  static const auto s =
      config::Schema<P>("Contact detection (docs/contact_detection.md)")
          .add("scenario", &P::scenario, "flat_floor, uneven, height, point, pelvis_fixed, sliding or none",
               scenario_names())
          .add("p_on", &P::p_on, "1", "a contact starts when the probability reaches this", {0.0, 1.0})
          .add("p_off", &P::p_off, "1", "a contact ends when the probability falls below this (< p_on)", {0.0, 1.0})
          .add("min_duration_s", &P::min_duration_s, "s", "shortest contact (unless it slips or drops out)",
               {0.0, 10.0})
          .add("speed_scale_mps", &P::speed_scale_mps, "m/s", "site speed with likelihood 1/2 (0: speed not used)",
               {0.0, 100.0})
          .add("rate_scale_radps", &P::rate_scale_radps, "rad/s",
               "angular rate of the site's segment with likelihood 1/2 (0: not used)", {0.0, 100.0})
          .add("acc_scale_mps2", &P::acc_scale_mps2, "m/s^2",
               "site acceleration (gravity excluded) with likelihood 1/2", kPositive)
          .add("height_scale_m", &P::height_scale_m, "m",
               "flat_floor: height above the lowest site with likelihood 1/2", kPositive)
          .add("band_m", &P::band_m, "m", "flat_floor: only sites within this of the lowest site can be in contact",
               kNonNegative)
          .add("floor_tolerance_m", &P::floor_tolerance_m, "m",
               "flat_floor: height of the lowest site above the floor with likelihood 1/2", kPositive)
          .add("raised_contacts", &P::raised_contacts,
               "flat_floor: a site at rest above floor_tolerance_m over the floor is a contact at its own height "
               "(a step, raised ground); false: never in contact there")
          .add("floor_tau_s", &P::floor_tau_s, "s",
               "flat_floor: 0 keeps the floor at the first contact's height; > 0 lets it follow the sites in contact "
               "with this time constant",
               kNonNegative)
          .add("max_slip_m", &P::max_slip_m, "m", "a contact ends when its site is this far from the contact point",
               kPositive)
          .add("surface_height_m", &P::surface_height_m, "m", "height: z of the surface in G (required there)")
          .add("surface_tolerance_m", &P::surface_tolerance_m, "m",
               "height, point: distance from the surface or point with likelihood 1/2", kPositive)
          .add("fixed", &P::fixed, "pelvis_fixed: the fixed segment (its origin) or landmark")
          .add("force_timeout_s", &P::force_timeout_s, "s",
               "force evidence (insoles) older than this is stale: the kinematics decide", {0.0, 10.0})
          .add("cop_radius_m", &P::cop_radius_m, "m",
               "force stance: sites within this of the centre of pressure are in contact with the nearest", {0.0, 1.0});
  return s;
}

ContactScenario ContactDetectorConfig::scenario() const {
  if (params.scenario == "height") return ContactScenario::kHeight;
  if (params.scenario == "point") return ContactScenario::kPoint;
  if (params.scenario == "pelvis_fixed") return ContactScenario::kPelvisFixed;
  if (params.scenario == "uneven") return ContactScenario::kUneven;
  if (params.scenario == "sliding") return ContactScenario::kSliding;
  if (params.scenario == "none") return ContactScenario::kNone;
  return ContactScenario::kFlatFloor;
}

std::string validate(const ContactDetectorConfig& c) {
  if (std::string p = contact_detector_schema().validate(c.params); !p.empty()) return p;
  if (!(c.params.p_off < c.params.p_on)) {
    return fmt::format("p_off: {} must be below p_on {} (the hysteresis)", c.params.p_off, c.params.p_on);
  }
  const ContactScenario s = c.scenario();
  if (s == ContactScenario::kPoint && c.points.empty()) return "points: the point scenario needs at least one point";
  for (std::size_t i = 0; i < c.points.size(); ++i) {
    if (!c.points[i].allFinite()) return fmt::format("points[{}]: not finite", i);
  }
  if (s == ContactScenario::kPelvisFixed && c.params.fixed.empty()) return "fixed: no segment or landmark named";
  if (c.landmarks && c.landmarks->empty() && s != ContactScenario::kPelvisFixed) {
    return "landmarks: an empty list (no site could ever be in contact; remove the key for all candidates)";
  }
  return "";
}

ContactDetectorConfig load_contact_config(const YAML::Node& node, const std::string& file,
                                          const std::string& prefix) {
  ContactDetectorConfig out;
  out.file = file;
  if (!node.IsDefined()) return out;
  if (!node.IsMap())
    model::throw_config_error(model::source_location(file, node, prefix), "expected a section (a map of key: value)");
  std::vector<std::string> known = schema_keys();
  known.push_back("landmarks");
  known.push_back("points");
  YAML::Node scalars(YAML::NodeType::Map);
  bool surface_height_given = false;
  for (const auto& kv : node) {
    const std::string key = kv.first.Scalar();
    const std::string full = dotted(prefix, key);
    if (std::find(known.begin(), known.end(), key) == known.end()) {
      model::throw_config_error(model::source_location(file, kv.first, full),
                                "unknown key" + config::did_you_mean(key, known) +
                                    fmt::format(" (known keys: {})", config::join_names(known)));
    }
    if (key == "landmarks" || key == "points") {
      const YAML::Node& v = kv.second;
      if (v.IsNull()) model::throw_config_error(model::source_location(file, kv.first, full), "no value given");
      if (!v.IsSequence()) model::throw_config_error(model::source_location(file, v, full), "expected a list [ ... ]");
      if (key == "landmarks") {
        std::vector<std::string> names;
        for (std::size_t i = 0; i < v.size(); ++i) {
          const std::string k = fmt::format("{}[{}]", full, i);
          if (!v[i].IsScalar())
            model::throw_config_error(model::source_location(file, v[i], k), "expected a landmark name");
          if (std::find(names.begin(), names.end(), v[i].Scalar()) != names.end()) {
            model::throw_config_error(model::source_location(file, v[i], k),
                                      fmt::format("duplicate landmark '{}'", v[i].Scalar()));
          }
          names.push_back(v[i].Scalar());
          out.locations.emplace_back(fmt::format("landmarks[{}]", i), model::source_location(file, v[i], k));
        }
        out.landmarks = std::move(names);
      } else {
        for (std::size_t i = 0; i < v.size(); ++i) {
          const std::string k = fmt::format("{}[{}]", full, i);
          // One point through a one-key schema: the same number rules (finite, no quoted numbers) as every key.
          struct Point {
            Eigen::Vector3d p = Eigen::Vector3d::Zero();
          };
          static const auto point_schema = config::Schema<Point>("contact point").add("p", &Point::p, "m", "G");
          YAML::Node m(YAML::NodeType::Map);
          m["p"] = v[i];
          Point p;
          try {
            point_schema.load(m, p, file, "");
          } catch (const ConfigError& e) {
            model::throw_config_error(model::source_location(file, v[i], k), "expected [x, y, z] in m: " + e.message());
          }
          out.points.push_back(p.p);
        }
      }
      continue;
    }
    if (key == "surface_height_m") surface_height_given = true;
    if (key == "fixed") out.locations.emplace_back("fixed", model::source_location(file, kv.second, full));
    scalars[kv.first] = kv.second;  // the key node itself: its mark stays for the schema's errors
  }
  contact_detector_schema().load(scalars, out.params, file, prefix);
  if (out.scenario() == ContactScenario::kHeight && !surface_height_given) {
    model::throw_config_error(model::source_location(file, node["scenario"], dotted(prefix, "surface_height_m")),
         "the height scenario needs surface_height_m (m, z of the surface in G)");
  }
  if (std::string problem = validate(out); !problem.empty()) {
    const std::string key = problem.substr(0, problem.find(':'));
    const std::string top = key.substr(0, key.find('['));
    // The key itself, else (a required key that is missing) the scenario that requires it, else the section.
    const YAML::Node at = node[top].IsDefined() ? node[top] : node["scenario"].IsDefined() ? node["scenario"] : node;
    model::throw_config_error(model::source_location(file, at, dotted(prefix, key)),
                              problem.substr(problem.find(':') + 2));
  }
  return out;
}

// ---- the detector ---------------------------------------------------------------------------------------------------

namespace {

model::SourceLocation where(const ContactDetectorConfig& c, const std::string& key) {
  for (const auto& [k, loc] : c.locations) {
    if (k == key) return loc;
  }
  return {c.file, 0, 0, key};
}

}  // namespace

ContactDetector::ContactDetector(const model::SkeletonModel& model, ContactDetectorConfig config)
    : model_(&model), config_(std::move(config)) {
  if (std::string problem = validate(config_); !problem.empty()) {
    const std::string key = problem.substr(0, problem.find(':'));
    model::throw_config_error(where(config_, key), problem.substr(problem.find(':') + 2));
  }
  scenario_ = config_.scenario();
  // Sites: the candidates and the named landmarks, in model landmark order.
  std::vector<bool> listed(static_cast<std::size_t>(model.landmark_count()), false);
  if (config_.landmarks) {
    std::vector<std::string> all;
    for (const model::Landmark& l : model.landmarks()) all.push_back(l.name);
    for (std::size_t i = 0; i < config_.landmarks->size(); ++i) {
      const std::string& name = (*config_.landmarks)[i];
      const auto li = model.find_landmark(name);
      if (!li) {
        model::throw_config_error(where(config_, fmt::format("landmarks[{}]", i)),
             fmt::format("unknown landmark '{}' in model '{}'{}", name, model.name(), config::did_you_mean(name, all)));
      }
      listed[li->slot()] = true;
    }
  }
  int fixed_landmark = -1;
  std::optional<model::SegmentIndex> fixed_segment;
  if (scenario_ == ContactScenario::kPelvisFixed) {
    if (const auto li = model.find_landmark(config_.params.fixed)) {
      fixed_landmark = li->value;
    } else if (const auto si = model.find_segment(config_.params.fixed)) {
      fixed_segment = *si;
    } else {
      std::vector<std::string> names;
      for (const model::Segment& s : model.segments()) names.push_back(s.name);
      for (const model::Landmark& l : model.landmarks()) names.push_back(l.name);
      model::throw_config_error(
          where(config_, "fixed"),
          fmt::format("'{}' is neither a segment nor a landmark of model '{}'{}", config_.params.fixed, model.name(),
                      config::did_you_mean(config_.params.fixed, names)));
    }
  }
  if (fixed_segment) {
    ContactSite s;
    s.name = model.segment(*fixed_segment).name;
    s.segment = *fixed_segment;
    s.takes_part = true;
    s.fixed = true;
    sites_.push_back(s);
  }
  for (int i = 0; i < model.landmark_count(); ++i) {
    const model::Landmark& l = model.landmark(model::LandmarkIndex(i));
    const bool is_fixed = i == fixed_landmark;
    const bool part = config_.landmarks ? listed[static_cast<std::size_t>(i)] : l.contact_candidate;
    if (!l.contact_candidate && !part && !is_fixed) continue;
    ContactSite s;
    s.name = l.name;
    s.segment = l.segment;
    s.r_B = l.p_B;
    s.landmark = model::LandmarkIndex(i);
    s.takes_part = (part || is_fixed) && scenario_ != ContactScenario::kNone;
    s.fixed = is_fixed;
    sites_.push_back(s);
  }
  if (scenario_ != ContactScenario::kPelvisFixed && scenario_ != ContactScenario::kNone &&
      std::none_of(sites_.begin(), sites_.end(), [](const ContactSite& s) { return s.takes_part; })) {
    throw std::invalid_argument(
        fmt::format("contact detection: model '{}' has no contact site that takes part", model.name()));
  }
  // The sites of every segment's subtree (the segments are in topological order: a parent before its children).
  const std::size_t n_seg = static_cast<std::size_t>(model.segment_count());
  subtree_begin_.assign(n_seg + 1, 0);
  for (std::size_t k = 0; k < n_seg; ++k) {
    subtree_begin_[k] = subtree_sites_.size();
    for (std::size_t i = 0; i < sites_.size(); ++i) {
      if (!sites_[i].takes_part || sites_[i].fixed) continue;
      for (model::SegmentIndex s = sites_[i].segment; s.valid(); s = model.segments()[s.slot()].parent) {
        if (s.slot() == k) {
          subtree_sites_.push_back(static_cast<int>(i));
          break;
        }
      }
    }
  }
  subtree_begin_[n_seg] = subtree_sites_.size();
  frame_.sites.resize(sites_.size());
  summary_.contacts_started.assign(sites_.size(), 0);
  summary_.time_in_contact_s.assign(sites_.size(), 0.0);
  summary_.phases.reserve(256);
  open_phase_.assign(sites_.size(), 0);
}

int ContactDetector::find_site(std::string_view name) const {
  for (std::size_t i = 0; i < sites_.size(); ++i) {
    if (sites_[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

void ContactDetector::reset() {
  for (SiteContact& c : frame_.sites) c = SiteContact{};
  frame_.t = Timestamp::invalid();
  frame_.in_contact = 0;
  frame_.floor_m.reset();
  summary_.frames = summary_.invalid_site_frames = summary_.time_errors = 0;
  summary_.force_stance_frames = summary_.force_swing_frames = summary_.force_undecided_frames =
      summary_.force_stale_frames = 0;
  std::fill(summary_.contacts_started.begin(), summary_.contacts_started.end(), 0);
  std::fill(summary_.time_in_contact_s.begin(), summary_.time_in_contact_s.end(), 0.0);
  summary_.phases.clear();
  floor_m_.reset();
  fixed_point_G_.reset();
  last_t_ = Timestamp::invalid();
}

void ContactDetector::start_contact(std::size_t i, Timestamp t) {
  SiteContact& c = frame_.sites[i];
  c.in_contact = true;
  c.just_started = true;
  c.since = t;
  const ContactSite& site = sites_[i];
  if (site.fixed) {
    if (!fixed_point_G_) fixed_point_G_ = c.p_G;
    c.p_contact_G = *fixed_point_G_;
    c.surface_height_m = fixed_point_G_->z();
  } else if (scenario_ == ContactScenario::kPoint) {
    std::size_t best = 0;
    for (std::size_t k = 1; k < config_.points.size(); ++k) {
      if ((c.p_G - config_.points[k]).norm() < (c.p_G - config_.points[best]).norm()) best = k;
    }
    c.p_contact_G = config_.points[best];
    c.surface_height_m = c.p_contact_G.z();
  } else if (scenario_ == ContactScenario::kUneven) {
    c.p_contact_G = c.p_G;  // the touch-down point, height included: the terrain is where the foot landed
    c.surface_height_m = c.p_G.z();
  } else {
    double h = config_.params.surface_height_m;
    c.raised = false;
    if (scenario_ != ContactScenario::kHeight) {
      if (!floor_m_) floor_m_ = c.p_G.z();  // the first contact defines the floor
      h = *floor_m_;
      if (scenario_ != ContactScenario::kSliding && config_.params.raised_contacts &&
          c.p_G.z() - h > config_.params.floor_tolerance_m) {
        c.raised = true;  // a step or raised ground: the touch-down point, its height included
        h = c.p_G.z();
      }
    }
    c.p_contact_G = Eigen::Vector3d(c.p_G.x(), c.p_G.y(), h);
    c.surface_height_m = h;
  }
  ++summary_.contacts_started[i];
  open_phase_[i] = summary_.phases.size();
  summary_.phases.push_back({static_cast<int>(i), t, Timestamp::invalid()});
}

void ContactDetector::end_contact(std::size_t i, Timestamp t) {
  SiteContact& c = frame_.sites[i];
  c.in_contact = false;
  c.just_ended = true;
  summary_.phases[open_phase_[i]].end = t;
}

void ContactDetector::apply_evidence(const ContactEvidence& e, std::span<const io::SegmentKinematics> segments) {
  const std::size_t k = e.segment.slot();
  const std::size_t begin = subtree_begin_[k], end = subtree_begin_[k + 1];
  if (begin == end) return;  // no site takes part below this segment
  if (e.state == ForceState::kSwing) {
    for (std::size_t j = begin; j < end; ++j) {
      SiteContact& c = frame_.sites[static_cast<std::size_t>(subtree_sites_[j])];
      if (!c.valid) continue;
      c.probability = 0.0;
      c.force = ForceState::kSwing;
    }
    return;
  }
  // Stance: the site nearest the centre of pressure (in F's frame), and those within cop_radius_m of it; without a
  // CoP (or without F's kinematics to place it), the lowest site.
  const io::SegmentKinematics& f = segments[k];
  const bool cop = e.cop_B.allFinite() && finite(f);
  const Eigen::Quaterniond q_FG = cop ? f.q_GB.normalized().conjugate() : Eigen::Quaterniond::Identity();
  int best = -1;
  double best_d = kInf;
  for (std::size_t j = begin; j < end; ++j) {
    const SiteContact& c = frame_.sites[static_cast<std::size_t>(subtree_sites_[j])];
    if (!c.valid) continue;
    const double d = cop ? (q_FG * (c.p_G - f.p_G) - e.cop_B).norm() : c.p_G.z();
    if (d < best_d) {
      best_d = d;
      best = subtree_sites_[j];
    }
  }
  if (best < 0) return;  // no valid site: nothing to decide
  for (std::size_t j = begin; j < end; ++j) {
    SiteContact& c = frame_.sites[static_cast<std::size_t>(subtree_sites_[j])];
    if (!c.valid) continue;
    const bool near = subtree_sites_[j] == best ||
                      (cop && (q_FG * (c.p_G - f.p_G) - e.cop_B).norm() <= config_.params.cop_radius_m);
    if (!near) continue;
    c.probability = 1.0;
    c.force = ForceState::kStance;
  }
}

const ContactFrame& ContactDetector::update(Timestamp t, std::span<const io::SegmentKinematics> segments,
                                            std::span<const ContactEvidence> evidence) {
  if (segments.size() != static_cast<std::size_t>(model_->segment_count())) {
    throw std::invalid_argument(fmt::format("ContactDetector::update: {} segments given, model '{}' has {}",
                                            segments.size(), model_->name(), model_->segment_count()));
  }
  for (const ContactEvidence& e : evidence) {
    if (!e.segment.valid() || e.segment.value >= model_->segment_count()) {
      throw std::invalid_argument(fmt::format("ContactDetector::update: evidence for segment {} of model '{}' ({})",
                                              e.segment.value, model_->name(), model_->segment_count()));
    }
  }
  const ContactDetectorParams& p = config_.params;
  double dt = 0.0;
  if (!t.is_valid() || (last_t_.is_valid() && !(t > last_t_))) {
    ++summary_.time_errors;
    if (!t.is_valid()) t = last_t_.is_valid() ? last_t_ : Timestamp{0};
  } else if (last_t_.is_valid()) {
    dt = to_seconds(t - last_t_);
  }
  last_t_ = t;
  ++summary_.frames;
  frame_.t = t;

  // Point kinematics of every site, and the lowest valid surface site that takes part.
  double z_low = kInf;
  for (std::size_t i = 0; i < sites_.size(); ++i) {
    const ContactSite& site = sites_[i];
    SiteContact& c = frame_.sites[i];
    c.just_started = c.just_ended = false;
    c.force = ForceState::kUndecided;
    const io::SegmentKinematics& s = segments[site.segment.slot()];
    c.valid = finite(s);
    if (!c.valid) {
      ++summary_.invalid_site_frames;
      continue;
    }
    const Eigen::Vector3d r_G = s.q_GB.normalized() * site.r_B;
    c.p_G = s.p_G + r_G;
    c.v_G = s.v_G + s.w_G.cross(r_G);
    c.a_G = s.a_G + s.dw_G.cross(r_G) + s.w_G.cross(s.w_G.cross(r_G));
    if (site.takes_part && !site.fixed) z_low = std::min(z_low, c.p_G.z());
  }

  // Probabilities.
  for (std::size_t i = 0; i < sites_.size(); ++i) {
    const ContactSite& site = sites_[i];
    SiteContact& c = frame_.sites[i];
    if (!c.valid || !site.takes_part) {
      c.probability = 0.0;
      continue;
    }
    if (site.fixed) {
      c.probability = 1.0;
      c.height_m = 0.0;
      continue;
    }
    double l_surface = 0.0;
    switch (scenario_) {
      case ContactScenario::kHeight:
        c.height_m = c.p_G.z() - p.surface_height_m;
        l_surface = small(std::abs(c.height_m), p.surface_tolerance_m);
        break;
      case ContactScenario::kPoint: {
        double d = kInf;
        for (const Eigen::Vector3d& q : config_.points) d = std::min(d, (c.p_G - q).norm());
        c.height_m = d;
        l_surface = small(d, p.surface_tolerance_m);
        break;
      }
      case ContactScenario::kUneven:
        c.height_m = c.p_G.z() - z_low;
        l_surface = 1.0;
        break;
      case ContactScenario::kNone:
        break;
      case ContactScenario::kFlatFloor:
      case ContactScenario::kPelvisFixed:
      case ContactScenario::kSliding:
        c.height_m = c.p_G.z() - z_low;
        if (c.height_m <= p.band_m) {
          l_surface = small(c.height_m, p.height_scale_m);
          // Off the floor: within its tolerance the floor term weighs the contact; above it, raised contacts
          // (a step) are judged by the other cues alone.
          const bool raised = p.raised_contacts && scenario_ != ContactScenario::kSliding && floor_m_ &&
                              z_low - *floor_m_ > p.floor_tolerance_m;
          if (floor_m_ && !raised) {
            l_surface *= small(std::max(z_low - *floor_m_, 0.0), p.floor_tolerance_m);
          }
        }
        break;
    }
    const io::SegmentKinematics& seg = segments[site.segment.slot()];
    const double l_speed = p.speed_scale_mps > 0.0 ? small(c.v_G.norm(), p.speed_scale_mps) : 1.0;
    const double l_rate = p.rate_scale_radps > 0.0 ? small(seg.w_G.norm(), p.rate_scale_radps) : 1.0;
    c.probability = l_speed * l_rate * small(c.a_G.norm(), p.acc_scale_mps2) * l_surface;
  }

  // Force evidence: fresh reports override the kinematic probability of their segment's sites.
  for (const ContactEvidence& e : evidence) {
    const bool fresh = e.t.is_valid() && e.t <= t && to_seconds(t - e.t) <= p.force_timeout_s;
    if (!fresh) {
      ++summary_.force_stale_frames;
      continue;
    }
    switch (e.state) {
      case ForceState::kStance:
        ++summary_.force_stance_frames;
        apply_evidence(e, segments);
        break;
      case ForceState::kSwing:
        ++summary_.force_swing_frames;
        apply_evidence(e, segments);
        break;
      case ForceState::kUndecided:
        ++summary_.force_undecided_frames;
        break;
    }
  }

  // Decisions (hysteresis, minimum duration, slip, drop-out).
  frame_.in_contact = 0;
  double z_sum = 0.0;
  int z_count = 0;
  for (std::size_t i = 0; i < sites_.size(); ++i) {
    const ContactSite& site = sites_[i];
    SiteContact& c = frame_.sites[i];
    if (c.in_contact) summary_.time_in_contact_s[i] += dt;
    if (site.fixed) {
      if (!c.in_contact && c.valid) start_contact(i, t);  // always in contact once its position is known
    } else if (c.in_contact) {
      const bool lasted = to_seconds(t - c.since) >= p.min_duration_s;
      const Eigen::Vector3d d = c.p_G - c.p_contact_G;
      const double slip = scenario_ == ContactScenario::kPoint     ? d.norm()
                          : scenario_ == ContactScenario::kSliding ? 0.0  // sliding is what it does
                                                                   : d.head<2>().norm();
      if (scenario_ == ContactScenario::kSliding) c.p_contact_G.head<2>() = c.p_G.head<2>();
      // Force swing: the foot is unloaded, whatever the kinematics say (no minimum duration).
      const bool unloaded = c.force == ForceState::kSwing;
      if (!c.valid || unloaded || slip > p.max_slip_m || (c.probability < p.p_off && lasted)) end_contact(i, t);
    } else if (c.valid && c.probability >= p.p_on) {
      start_contact(i, t);
    }
    if (c.in_contact) {
      ++frame_.in_contact;
      if (!site.fixed && !c.raised && (scenario_ == ContactScenario::kFlatFloor ||
                                       scenario_ == ContactScenario::kPelvisFixed ||
                                       scenario_ == ContactScenario::kSliding)) {
        z_sum += c.p_G.z();
        ++z_count;
      }
    }
  }
  // floor_tau_s > 0: the floor follows the sites in contact slowly (first-order). Not by default: the sites'
  // heights are the filter's estimate, so a floor that follows them lets the whole body sink with it (measured on a
  // 76 s looped walk: -11 cm per minute with 10 s, -0.1 with a fixed floor).
  if (floor_m_ && z_count > 0 && p.floor_tau_s > 0.0) {
    const double alpha = std::min(1.0, dt / p.floor_tau_s);
    *floor_m_ += alpha * (z_sum / z_count - *floor_m_);
  }
  frame_.floor_m = floor_m_;
  if (floor_m_ && (scenario_ == ContactScenario::kFlatFloor || scenario_ == ContactScenario::kPelvisFixed ||
                   scenario_ == ContactScenario::kSliding)) {
    for (std::size_t i = 0; i < sites_.size(); ++i) {
      SiteContact& c = frame_.sites[i];
      if (!c.in_contact || sites_[i].fixed || c.raised) continue;
      c.p_contact_G.z() = *floor_m_;  // the filter gets height = floor
      c.surface_height_m = *floor_m_;
    }
  }
  return frame_;
}

std::string ContactSummary::brief(const std::vector<ContactSite>& sites) const {
  std::string s;
  for (std::size_t i = 0; i < sites.size() && i < contacts_started.size(); ++i) {
    if (!sites[i].takes_part) continue;
    s += fmt::format("{}: {} contacts, {:.2f} s in contact\n", sites[i].name, contacts_started[i],
                     time_in_contact_s[i]);
  }
  if (force_stance_frames + force_swing_frames + force_undecided_frames + force_stale_frames > 0) {
    s += fmt::format("force evidence (segment-frames): {} stance, {} swing, {} undecided, {} stale\n",
                     force_stance_frames, force_swing_frames, force_undecided_frames, force_stale_frames);
  }
  return s;
}

}  // namespace kt::body
