#include "eval/body_metrics.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <stdexcept>

#include "eval/orientation_metrics.h"
#include "models/joint_angles.h"

namespace kt::eval {

namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

constexpr double kRadToDeg = 180.0 / std::numbers::pi;
constexpr double kMinPathM = 1e-3;  // below this the drift percentages are undefined
// s: a slope over less than this is dominated by the step-to-step height error (a stride's heave), not drift
constexpr double kMinVerticalDriftWindowS = 5.0;

// Sum of squares, maximum and count of one error series.
struct Accumulator {
  double sum = 0.0;
  double sum_sq = 0.0;
  double max = 0.0;
  std::size_t n = 0;
  void add(double e) {
    if (!std::isfinite(e)) return;
    sum += e;
    sum_sq += e * e;
    max = std::max(max, std::abs(e));
    ++n;
  }
  double rmse() const { return n > 0 ? std::sqrt(sum_sq / static_cast<double>(n)) : kNaN; }
  double mean() const { return n > 0 ? sum / static_cast<double>(n) : kNaN; }
  double maximum() const { return n > 0 ? max : kNaN; }
};

// Where an estimate time falls in the truth: samples j0, j1 and the fraction f in [0, 1] from j0 to j1.
struct Bracket {
  std::size_t j0 = 0, j1 = 0;
  double f = 0.0;
};

bool bracket(const std::vector<Timestamp>& t, Timestamp x, std::int64_t max_gap_ns, Bracket& out) {
  if (t.empty() || x < t.front() || x > t.back()) return false;
  const auto it = std::upper_bound(t.begin(), t.end(), x);  // first > x; x >= front so it > begin
  out.j0 = static_cast<std::size_t>(it - t.begin()) - 1;
  if (t[out.j0] == x || it == t.end()) {
    out.j1 = out.j0;
    out.f = 0.0;
    return t[out.j0] == x;
  }
  out.j1 = out.j0 + 1;
  const std::int64_t gap = t[out.j1].ns - t[out.j0].ns;
  if (gap > max_gap_ns) return false;
  out.f = static_cast<double>(x.ns - t[out.j0].ns) / static_cast<double>(gap);
  return true;
}

Vector3d lerp(const Vector3d& a, const Vector3d& b, double f) { return a + f * (b - a); }

}  // namespace

BodyMetrics evaluate_body(const io::BodyKinematics& truth, const io::BodyKinematics& est,
                          const model::SkeletonModel& model, const BodyMetricsOptions& options) {
  if (const std::string p = truth.check(); !p.empty()) throw std::invalid_argument("evaluate_body: truth: " + p);
  if (const std::string p = est.check(); !p.empty()) throw std::invalid_argument("evaluate_body: estimate: " + p);
  BodyMetrics out;
  out.phase = options.phase;
  out.estimate_samples = static_cast<std::size_t>(est.sample_count());

  // Segments present in both (truth order).
  std::vector<int> t_idx, e_idx;
  for (int i = 0; i < truth.segment_count(); ++i) {
    const int j = est.find_segment(truth.segment_names[static_cast<std::size_t>(i)]);
    if (j < 0) {
      out.unscored_segments.push_back(truth.segment_names[static_cast<std::size_t>(i)]);
      continue;
    }
    t_idx.push_back(i);
    e_idx.push_back(j);
    out.segments.push_back({});
    out.segments.back().name = truth.segment_names[static_cast<std::size_t>(i)];
  }
  if (t_idx.empty()) {
    throw std::invalid_argument(fmt::format("evaluate_body: no segment of the estimate ({}) is in the truth ({})",
                                            est.segment_names.empty() ? "none" : est.segment_names.front() + ", ...",
                                            truth.segment_names.front() + ", ..."));
  }
  if (!out.unscored_segments.empty()) {
    out.notes.push_back(fmt::format("{} truth segment(s) not in the estimate, not scored (first: {})",
                                    out.unscored_segments.size(), out.unscored_segments.front()));
  }

  // The root, for relative positions and drift.
  out.root_segment = model.segments().front().name;
  const int t_root = truth.find_segment(out.root_segment), e_root = est.find_segment(out.root_segment);
  const bool have_root = t_root >= 0 && e_root >= 0;
  if (!have_root) out.notes.push_back(fmt::format("root segment {} not in both: no drift, no relative positions",
                                                  out.root_segment));

  // Joints whose two segments are in both.
  struct JointUse {
    model::JointIndex joint;
    int tu, tl, eu, el;
  };
  std::vector<JointUse> joints;
  for (int j = 0; j < model.joint_count(); ++j) {
    const model::Joint& J = model.joints()[static_cast<std::size_t>(j)];
    const std::string& u = model.segment(J.parent).name;
    const std::string& l = model.segment(J.child).name;
    const JointUse use{model::JointIndex(j), truth.find_segment(u), truth.find_segment(l), est.find_segment(u),
                       est.find_segment(l)};
    if (use.tu < 0 || use.tl < 0 || use.eu < 0 || use.el < 0) continue;
    joints.push_back(use);
    JointMetrics jm;
    jm.name = J.name;
    const model::EulerSequence s = model::default_sequence(J);
    jm.sequence = std::string(model::to_string(s));
    const std::array<int, 3> ax = math::euler_axes(model::to_math(s));
    for (std::size_t d = 0; d < 3; ++d) {
      jm.axis[d] = static_cast<char>('x' + ax[d]);
      jm.dof_names[d] = J.dofs[static_cast<std::size_t>(ax[d])].name;
    }
    out.joints.push_back(std::move(jm));
  }

  // Centre of mass: from the files, or from the model's segments in both.
  std::vector<int> model_t(static_cast<std::size_t>(model.segment_count())),
      model_e(static_cast<std::size_t>(model.segment_count()));
  bool com_model = true;
  for (int i = 0; i < model.segment_count(); ++i) {
    const std::string& name = model.segments()[static_cast<std::size_t>(i)].name;
    model_t[static_cast<std::size_t>(i)] = truth.find_segment(name);
    model_e[static_cast<std::size_t>(i)] = est.find_segment(name);
    com_model = com_model && model_t[static_cast<std::size_t>(i)] >= 0 && model_e[static_cast<std::size_t>(i)] >= 0;
  }
  out.com_source = truth.has_com() && est.has_com() ? "files" : com_model ? "model" : "";
  if (out.com_source.empty()) out.notes.push_back("centre of mass not scored: not in both files, and not every "
                                                  "model segment is in both");

  // Contacts by name.
  std::vector<std::pair<std::size_t, std::size_t>> contact_pairs;  // (truth channel, estimate channel)
  if (truth.has_contacts() && est.has_contacts()) {
    for (std::size_t c = 0; c < truth.contact_names.size(); ++c) {
      const auto it = std::find(est.contact_names.begin(), est.contact_names.end(), truth.contact_names[c]);
      if (it == est.contact_names.end()) continue;
      contact_pairs.emplace_back(c, static_cast<std::size_t>(it - est.contact_names.begin()));
      out.contacts.push_back({truth.contact_names[c]});
    }
  } else {
    out.notes.push_back("contacts not scored: not in both files");
  }

  // The window.
  std::vector<io::Phase> window;
  if (options.phase != "all") {
    for (const io::Phase& p : io::pair_phases(truth.events))
      if (p.label == options.phase) window.push_back(p);
    if (window.empty()) {
      out.notes.push_back(fmt::format("the truth has no '{}' phase: every matched sample is scored", options.phase));
      out.phase = "all";
    }
  }
  const auto in_window = [&](Timestamp t) {
    if (window.empty()) return true;
    for (const io::Phase& p : window)
      if (t >= p.start && (!p.end.is_valid() || t <= p.end)) return true;
    return false;
  };

  const auto max_gap_ns = static_cast<std::int64_t>(std::llround(options.max_gap_s * 1e9));
  const std::size_t ns = t_idx.size();
  std::vector<Accumulator> acc_total(ns), acc_heading(ns), acc_incl(ns), acc_pos(ns), acc_rel(ns), acc_head0(ns);
  Accumulator pool_head0;
  double heading0 = 0.0;  // rad, the root's signed heading error at the first scored sample
  std::vector<std::array<Accumulator, 3>> acc_joint(joints.size());
  Accumulator pool_total, pool_heading, pool_incl, pool_pos, pool_rel, pool_joint, acc_com, acc_drift;
  double path = 0.0, last_drift = kNaN;
  // Height error against time, for the vertical drift's least-squares line (times relative to the first sample).
  double vz_n = 0.0, vz_st = 0.0, vz_se = 0.0, vz_stt = 0.0, vz_ste = 0.0, vz_t0 = kNaN, vz_t1 = kNaN;
  bool have_prev_root = false;
  Vector3d prev_root = Vector3d::Zero();
  model::PoseData pose_t(model), pose_e(model);
  Bracket b;
  const auto truth_q = [&](int i, const Bracket& br) {
    const Quaterniond& q0 = truth.q_GB[truth.index(static_cast<int>(br.j0), i)];
    if (br.j1 == br.j0) return Quaterniond(q0.normalized());
    return Quaterniond(q0.normalized().slerp(br.f, truth.q_GB[truth.index(static_cast<int>(br.j1), i)].normalized()));
  };
  const auto truth_p = [&](int i, const Bracket& br) {
    return lerp(truth.p_G[truth.index(static_cast<int>(br.j0), i)], truth.p_G[truth.index(static_cast<int>(br.j1), i)],
                br.f);
  };

  for (int k = 0; k < est.sample_count(); ++k) {
    const Timestamp t = est.t[static_cast<std::size_t>(k)];
    if (!bracket(truth.t, t, max_gap_ns, b)) {
      ++out.outside_truth;
      continue;
    }
    if (!in_window(t)) {
      ++out.outside_window;
      continue;
    }
    if (out.scored_samples == 0) out.window_start_s = t.seconds();
    out.window_end_s = t.seconds();
    ++out.scored_samples;

    Vector3d root_t = Vector3d::Zero(), root_e = Vector3d::Zero();
    if (have_root) {
      root_t = truth_p(t_root, b);
      root_e = est.p_G[est.index(k, e_root)];
      if (out.scored_samples == 1 && options.align_start_horizontal) {
        out.start_offset_G = Vector3d(root_e.x() - root_t.x(), root_e.y() - root_t.y(), 0.0);
      }
      root_e -= out.start_offset_G;
      if (out.scored_samples == 1) {
        const Quaterniond q_err = est.q_GB[est.index(k, e_root)].normalized() * truth_q(t_root, b).conjugate();
        heading0 = q_err.coeffs().allFinite() ? math::split_heading_inclination(q_err).heading : 0.0;
        out.start_heading_offset_deg = heading0 * kRadToDeg;
      }
    }
    if (options.keep_series) {
      out.series.t_s.push_back(t.seconds());
      out.series.root_position_error_G.push_back(have_root ? Vector3d(root_e - root_t) : Vector3d::Constant(kNaN));
      Vector3d dv = Vector3d::Constant(kNaN);
      if (have_root) {
        const Vector3d v_t = lerp(truth.v_G[truth.index(static_cast<int>(b.j0), t_root)],
                                  truth.v_G[truth.index(static_cast<int>(b.j1), t_root)], b.f);
        dv = est.v_G[est.index(k, e_root)] - v_t;
      }
      out.series.root_velocity_error_G.push_back(dv);
    }
    for (std::size_t s = 0; s < ns; ++s) {
      const Quaterniond q_t = truth_q(t_idx[s], b);
      const Vector3d p_t = truth_p(t_idx[s], b);
      const std::size_t ae = est.index(k, e_idx[s]);
      const OrientationErrorAngles o = orientation_error(est.q_GB[ae], q_t);
      if (options.keep_series) out.series.orientation_error_deg.push_back(o.total_rad * kRadToDeg);
      acc_total[s].add(o.total_rad * kRadToDeg);
      acc_heading[s].add(o.heading_rad * kRadToDeg);
      acc_incl[s].add(o.inclination_rad * kRadToDeg);
      {  // the heading error less the body's common offset at the start (Rz(-h0) q_err: its heading is h - h0)
        const Quaterniond q_err = est.q_GB[ae].normalized() * q_t.conjugate();
        const double h = q_err.coeffs().allFinite() ? math::split_heading_inclination(q_err).heading : kNaN;
        const double d = std::abs(std::remainder(h - heading0, 2.0 * std::numbers::pi)) * kRadToDeg;
        acc_head0[s].add(d);
        pool_head0.add(d);
      }
      pool_total.add(o.total_rad * kRadToDeg);
      pool_heading.add(o.heading_rad * kRadToDeg);
      pool_incl.add(o.inclination_rad * kRadToDeg);
      const double e_pos = (est.p_G[ae] - out.start_offset_G - p_t).norm();
      acc_pos[s].add(e_pos);
      pool_pos.add(e_pos);
      if (have_root) {
        const double e_rel = ((est.p_G[ae] - out.start_offset_G - root_e) - (p_t - root_t)).norm();
        acc_rel[s].add(e_rel);
        pool_rel.add(e_rel);
      }
    }
    for (std::size_t j = 0; j < joints.size(); ++j) {
      const JointUse& u = joints[j];
      const model::JointAngles a_t = model::joint_angles(model, u.joint, truth_q(u.tu, b), truth_q(u.tl, b));
      const model::JointAngles a_e =
          model::joint_angles(model, u.joint, est.q_GB[est.index(k, u.eu)], est.q_GB[est.index(k, u.el)]);
      for (std::size_t d = 0; d < 3; ++d) {
        const double e = std::remainder(a_e.rad[d] - a_t.rad[d], 2.0 * std::numbers::pi) * kRadToDeg;
        acc_joint[j][d].add(e);
        pool_joint.add(e);
      }
    }
    if (have_root) {
      const double d = (root_e - root_t).head<2>().norm();
      acc_drift.add(d);
      last_drift = d;
      if (have_prev_root) path += (root_t - prev_root).head<2>().norm();
      const double ez = root_e.z() - root_t.z();
      if (std::isfinite(ez)) {
        if (!std::isfinite(vz_t0)) vz_t0 = t.seconds();
        const double tr = t.seconds() - vz_t0;
        vz_t1 = tr;
        vz_n += 1.0;
        vz_st += tr;
        vz_se += ez;
        vz_stt += tr * tr;
        vz_ste += tr * ez;
      }
      prev_root = root_t;
      have_prev_root = true;
    }
    if (out.com_source == "files") {
      const Vector3d c_t = lerp(truth.com_p_G[b.j0], truth.com_p_G[b.j1], b.f);
      acc_com.add((est.com_p_G[static_cast<std::size_t>(k)] - out.start_offset_G - c_t).norm());
    } else if (out.com_source == "model") {
      for (std::size_t i = 0; i < model_t.size(); ++i) {
        pose_t.q_GB[i] = truth_q(model_t[i], b);
        pose_t.p_G[i] = truth_p(model_t[i], b);
        const std::size_t ae = est.index(k, model_e[i]);
        pose_e.q_GB[i] = est.q_GB[ae].normalized();
        pose_e.p_G[i] = est.p_G[ae] - out.start_offset_G;
      }
      acc_com.add((model::centre_of_mass(model, pose_e) - model::centre_of_mass(model, pose_t)).norm());
    }
    if (!contact_pairs.empty()) {
      const std::size_t jt = b.f < 0.5 ? b.j0 : b.j1;
      for (std::size_t c = 0; c < contact_pairs.size(); ++c) {
        const bool truth_on = truth.contacts[jt * truth.contact_names.size() + contact_pairs[c].first] != 0;
        const bool est_on =
            est.contacts[static_cast<std::size_t>(k) * est.contact_names.size() + contact_pairs[c].second] != 0;
        ContactCounts& cc = out.contacts[c];
        std::size_t& slot = truth_on ? (est_on ? cc.tp : cc.fn) : (est_on ? cc.fp : cc.tn);
        ++slot;
      }
    }
  }
  if (out.scored_samples == 0) {
    throw std::invalid_argument(fmt::format(
        "evaluate_body: no estimate sample to score: estimate {:.3f}..{:.3f} s ({} samples), truth {:.3f}..{:.3f} s, "
        "window '{}' ({} outside the truth, {} outside the window)",
        est.t.empty() ? kNaN : est.t.front().seconds(), est.t.empty() ? kNaN : est.t.back().seconds(),
        est.sample_count(), truth.t.empty() ? kNaN : truth.t.front().seconds(),
        truth.t.empty() ? kNaN : truth.t.back().seconds(), out.phase, out.outside_truth, out.outside_window));
  }

  for (std::size_t s = 0; s < ns; ++s) {
    SegmentMetrics& m = out.segments[s];
    m.samples = acc_total[s].n;
    m.orientation_total_rmse_deg = acc_total[s].rmse();
    m.orientation_heading_rmse_deg = acc_heading[s].rmse();
    m.orientation_heading_from_start_rmse_deg = acc_head0[s].rmse();
    m.orientation_inclination_rmse_deg = acc_incl[s].rmse();
    m.position_rmse_m = acc_pos[s].rmse();
    m.position_max_m = acc_pos[s].maximum();
    m.relative_position_rmse_m = acc_rel[s].rmse();
    m.relative_position_max_m = acc_rel[s].maximum();
  }
  for (std::size_t j = 0; j < joints.size(); ++j) {
    out.joints[j].samples = acc_joint[j][0].n;
    for (std::size_t d = 0; d < 3; ++d) out.joints[j].rmse_deg[d] = acc_joint[j][d].rmse();
  }
  out.orientation_total_rmse_deg = pool_total.rmse();
  out.orientation_heading_rmse_deg = pool_heading.rmse();
  out.orientation_heading_from_start_rmse_deg = pool_head0.rmse();
  out.orientation_inclination_rmse_deg = pool_incl.rmse();
  out.position_rmse_m = pool_pos.rmse();
  out.relative_position_rmse_m = pool_rel.rmse();
  out.joint_angle_rmse_deg = pool_joint.rmse();
  if (have_root) {
    out.root_path_length_m = path;
    out.root_end_error_m = last_drift;
    out.root_mean_error_m = acc_drift.mean();
    if (path >= kMinPathM) {
      out.drift_end_percent = 100.0 * out.root_end_error_m / path;
      out.drift_mean_percent = 100.0 * out.root_mean_error_m / path;
    } else {
      out.notes.push_back(fmt::format("the truth root travels {:.4f} m horizontally: no drift percentage", path));
    }
    const double den = vz_n * vz_stt - vz_st * vz_st;
    if (vz_n >= 2.0 && vz_t1 >= kMinVerticalDriftWindowS && den > 0.0) {
      const double slope = (vz_n * vz_ste - vz_st * vz_se) / den;  // m/s
      out.vertical_drift_cm_per_min = 100.0 * 60.0 * slope;
      out.vertical_drift_change_m = slope * vz_t1;
    } else {
      out.notes.push_back(fmt::format("{:.1f} s of scored root heights (< {:.0f} s): no vertical drift",
                                      std::isfinite(vz_t1) ? vz_t1 : 0.0, kMinVerticalDriftWindowS));
    }
  }
  out.com_rmse_m = acc_com.rmse();
  out.com_max_m = acc_com.maximum();
  for (const ContactCounts& c : out.contacts) {
    out.contacts_overall.tp += c.tp;
    out.contacts_overall.fp += c.fp;
    out.contacts_overall.fn += c.fn;
    out.contacts_overall.tn += c.tn;
  }
  return out;
}

namespace {
// NaN -> null (JSON has no NaN).
nlohmann::json num(double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr); }
}  // namespace

nlohmann::json to_json(const BodyMetrics& m) {
  nlohmann::json j;
  j["window"] = {{"phase", m.phase},
                 {"start_s", num(m.window_start_s)},
                 {"end_s", num(m.window_end_s)},
                 {"estimate_samples", m.estimate_samples},
                 {"scored_samples", m.scored_samples},
                 {"outside_truth", m.outside_truth},
                 {"outside_window", m.outside_window}};
  nlohmann::json segs = nlohmann::json::array();
  for (const SegmentMetrics& s : m.segments) {
    segs.push_back({{"name", s.name},
                    {"samples", s.samples},
                    {"orientation_total_rmse_deg", num(s.orientation_total_rmse_deg)},
                    {"orientation_heading_rmse_deg", num(s.orientation_heading_rmse_deg)},
                    {"orientation_heading_from_start_rmse_deg", num(s.orientation_heading_from_start_rmse_deg)},
                    {"orientation_inclination_rmse_deg", num(s.orientation_inclination_rmse_deg)},
                    {"position_rmse_m", num(s.position_rmse_m)},
                    {"position_max_m", num(s.position_max_m)},
                    {"relative_position_rmse_m", num(s.relative_position_rmse_m)},
                    {"relative_position_max_m", num(s.relative_position_max_m)}});
  }
  j["segments"] = std::move(segs);
  j["unscored_segments"] = m.unscored_segments;
  nlohmann::json joints = nlohmann::json::array();
  for (const JointMetrics& jm : m.joints) {
    nlohmann::json dofs = nlohmann::json::array();
    for (std::size_t d = 0; d < 3; ++d) {
      dofs.push_back(
          {{"axis", std::string(1, jm.axis[d])}, {"name", jm.dof_names[d]}, {"rmse_deg", num(jm.rmse_deg[d])}});
    }
    joints.push_back(
        {{"name", jm.name}, {"sequence", jm.sequence}, {"samples", jm.samples}, {"dofs", std::move(dofs)}});
  }
  j["joints"] = std::move(joints);
  const auto counts = [](const ContactCounts& c) {
    return nlohmann::json{{"name", c.name},         {"tp", c.tp}, {"fp", c.fp}, {"fn", c.fn}, {"tn", c.tn},
                          {"precision", num(c.precision())}, {"recall", num(c.recall())}};
  };
  nlohmann::json contacts = nlohmann::json::array();
  for (const ContactCounts& c : m.contacts) contacts.push_back(counts(c));
  j["contacts"] = std::move(contacts);
  j["summary"] = {
      {"orientation_total_rmse_deg", num(m.orientation_total_rmse_deg)},
      {"orientation_heading_rmse_deg", num(m.orientation_heading_rmse_deg)},
      {"orientation_heading_from_start_rmse_deg", num(m.orientation_heading_from_start_rmse_deg)},
      {"start_heading_offset_deg", num(m.start_heading_offset_deg)},
      {"orientation_inclination_rmse_deg", num(m.orientation_inclination_rmse_deg)},
      {"position_rmse_m", num(m.position_rmse_m)},
      {"relative_position_rmse_m", num(m.relative_position_rmse_m)},
      {"joint_angle_rmse_deg", num(m.joint_angle_rmse_deg)},
      {"start_offset_m", {m.start_offset_G.x(), m.start_offset_G.y()}},
      {"drift",
       {{"root_segment", m.root_segment},
        {"path_length_m", num(m.root_path_length_m)},
        {"end_error_m", num(m.root_end_error_m)},
        {"mean_error_m", num(m.root_mean_error_m)},
        {"end_percent", num(m.drift_end_percent)},
        {"mean_percent", num(m.drift_mean_percent)},
        {"vertical_cm_per_min", num(m.vertical_drift_cm_per_min)},
        {"vertical_change_m", num(m.vertical_drift_change_m)}}},
      {"centre_of_mass", {{"source", m.com_source}, {"rmse_m", num(m.com_rmse_m)}, {"max_m", num(m.com_max_m)}}},
      {"contacts", m.contacts.empty() ? nlohmann::json(nullptr) : counts(m.contacts_overall)}};
  j["notes"] = m.notes;
  return j;
}

void write_series_csv(const std::string& path, const BodyMetrics& m) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (f == nullptr) throw std::runtime_error(fmt::format("{}: cannot write", path));
  std::string line = "t,root_ex,root_ey,root_ez,root_evx,root_evy,root_evz";
  for (const SegmentMetrics& s : m.segments) line += "," + s.name + "_deg";
  std::fprintf(f, "%s\n", line.c_str());
  const std::size_t ns = m.segments.size();
  for (std::size_t k = 0; k < m.series.t_s.size(); ++k) {
    const Vector3d& e = m.series.root_position_error_G[k];
    const Vector3d& v = m.series.root_velocity_error_G[k];
    line = fmt::format("{:.6f},{:.5f},{:.5f},{:.5f},{:.5f},{:.5f},{:.5f}", m.series.t_s[k], e.x(), e.y(), e.z(), v.x(),
                       v.y(), v.z());
    for (std::size_t s = 0; s < ns; ++s) line += fmt::format(",{:.4f}", m.series.orientation_error_deg[k * ns + s]);
    std::fprintf(f, "%s\n", line.c_str());
  }
  if (std::fclose(f) != 0) throw std::runtime_error(fmt::format("{}: write failed", path));
}

}  // namespace kt::eval
