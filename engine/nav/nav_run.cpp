#include "engine/nav/nav_run.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>
#include <tuple>

#include "aiding/aiding_csv.h"
#include "aiding/geodetic.h"
#include "aiding/gnss.h"
#include "config/config.h"
#include "engine/math/so3.h"
#include "engine/nav/nav_output.h"
#include "io/imu_csv.h"
#include "io/recording.h"
#ifdef KINETRACK_HAS_ZUPT
#include "engine/nav/zupt_aiding.h"
#endif

namespace kt::nav {

namespace {

constexpr double kRadToDeg = 180.0 / std::numbers::pi;
const double kNaN = std::nan("");

struct OriginConfig {
  double latitude_deg = 0.0;
  double longitude_deg = 0.0;
  double height_m = 0.0;
};
const config::Schema<OriginConfig>& origin_schema() {
  static const auto s = config::Schema<OriginConfig>("geodetic origin of G")
                            .add("latitude_deg", &OriginConfig::latitude_deg, "deg", "WGS-84 latitude", {-90.0, 90.0})
                            .add("longitude_deg", &OriginConfig::longitude_deg, "deg", "WGS-84 longitude, east",
                                 {-180.0, 360.0})
                            .add("height_m", &OriginConfig::height_m, "m", "ellipsoidal height", {-1e4, 1e5});
  return s;
}

double parse_number(const std::string& text, const std::string& whole) {
  std::size_t used = 0;
  double v = 0.0;
  try {
    v = std::stod(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != text.size() || text.empty() || !std::isfinite(v))
    throw std::invalid_argument(fmt::format("'{}': '{}' is not a number", whole, text));
  return v;
}

std::vector<std::string> split(const std::string& s, char c) {
  std::vector<std::string> out;
  std::size_t from = 0;
  while (true) {
    const std::size_t at = s.find(c, from);
    out.push_back(s.substr(from, at == std::string::npos ? std::string::npos : at - from));
    if (at == std::string::npos) break;
    from = at + 1;
  }
  return out;
}

aiding::StreamDescription describe(const io::StreamInfo& s) { return aiding::describe_stream(s); }

// A truth time series of one point: t, p, v, q.
struct TruthTrack {
  std::vector<Timestamp> t;
  std::vector<Eigen::Vector3d> p, v;
  std::vector<Eigen::Quaterniond> q;
  std::vector<Eigen::Vector3d> w_S;  // the ideal rate, rad/s (sensor truth streams; empty where absent)
  bool empty() const { return t.empty(); }
  // Linear interpolation (slerp for q); false outside the track.
  bool at(Timestamp ts, Eigen::Vector3d* p_out, Eigen::Vector3d* v_out, Eigen::Quaterniond* q_out) const {
    if (t.empty() || ts < t.front() || ts > t.back()) return false;
    const auto it = std::lower_bound(t.begin(), t.end(), ts);
    const std::size_t k = static_cast<std::size_t>(it - t.begin());
    if (*it == ts || k == 0) {
      if (p_out) *p_out = p[k];
      if (v_out && !v.empty()) *v_out = v[k];
      if (q_out && !q.empty()) *q_out = q[k];
      return true;
    }
    const double u = to_seconds(ts - t[k - 1]) / to_seconds(t[k] - t[k - 1]);
    if (p_out) *p_out = p[k - 1] + u * (p[k] - p[k - 1]);
    if (v_out && !v.empty()) *v_out = v[k - 1] + u * (v[k] - v[k - 1]);
    if (q_out && !q.empty()) *q_out = q[k - 1].slerp(u, q[k]);
    return true;
  }
};

// The stance reference of NavMetrics (nav_run.h): S(t) accumulates v_true dt (dt = the gap to the next truth sample,
// at most 0.1 s) over the truth samples nearest to each stance decision; p_ref = p_true - S.
void stance_reference(const TruthTrack& truth, const std::vector<Timestamp>& stance,
                      const std::vector<NavSolution>& solutions, NavMetrics& m) {
  const std::size_t n = truth.t.size();
  if (n < 2) return;
  std::vector<std::uint8_t> in_stance(n, 0);
  for (const Timestamp& t : stance) {
    if (t < truth.t.front() || t > truth.t.back()) continue;
    const auto it = std::lower_bound(truth.t.begin(), truth.t.end(), t);
    std::size_t k = static_cast<std::size_t>(it - truth.t.begin());
    if (k > 0 && (k == n || (t - truth.t[k - 1]) < (truth.t[k] - t))) --k;
    in_stance[k] = 1;
  }
  std::vector<Eigen::Vector3d> S(n, Eigen::Vector3d::Zero());
  std::vector<double> speeds;
  for (std::size_t k = 0; k + 1 < n; ++k) {
    S[k + 1] = S[k];
    if (!in_stance[k]) continue;
    const double dt = std::min(0.1, to_seconds(truth.t[k + 1] - truth.t[k]));
    S[k + 1] += truth.v[k] * dt;
    speeds.push_back(truth.v[k].head<2>().norm());
    m.stance_slide_path_m += truth.v[k].head<2>().norm() * dt;
  }
  m.has_stance_reference = true;
  m.stance_samples = speeds.size();
  if (!speeds.empty()) {
    double sum = 0.0;
    for (double v : speeds) sum += v;
    m.stance_speed_mean_mps = sum / static_cast<double>(speeds.size());
    std::sort(speeds.begin(), speeds.end());
    m.stance_speed_p95_mps = speeds[std::min(speeds.size() - 1, static_cast<std::size_t>(0.95 * speeds.size()))];
  }
  const auto ref_at = [&](Timestamp ts, Eigen::Vector3d* p) {
    if (ts < truth.t.front() || ts > truth.t.back()) return false;
    const auto it = std::lower_bound(truth.t.begin(), truth.t.end(), ts);
    std::size_t k = static_cast<std::size_t>(it - truth.t.begin());
    if (k == n) k = n - 1;
    Eigen::Vector3d pt;
    if (!truth.at(ts, &pt, nullptr, nullptr)) return false;
    *p = pt - S[k];
    return true;
  };
  double se = 0.0;
  std::size_t count = 0;
  bool have_prev = false;
  Eigen::Vector3d prev = Eigen::Vector3d::Zero();
  for (const NavSolution& s : solutions) {
    Eigen::Vector3d p;
    if (!ref_at(s.t, &p)) continue;
    const double t = s.t.seconds();
    if (std::isfinite(m.t_motion_s) && t > m.t_motion_s && t <= m.final_t_s) {
      if (have_prev) m.distance_ref_m += (p - prev).head<2>().norm();
      prev = p;
      have_prev = true;
    }
    if (t >= m.eval_from_s && t <= m.final_t_s) {
      se += (s.p_G - p).head<2>().squaredNorm();
      ++count;
    }
    m.final_err_ref_h = (s.p_G - p).head<2>().norm();  // the last solution inside the truth, as final_err_h
  }
  if (count > 0) m.rmse_ref_h = std::sqrt(se / static_cast<double>(count));
  m.stance_slide_h_m = S.back().head<2>().norm();
}

// StrideAnalysis (nav_run.h): the stance phases are the runs of the ZUPT decisions whose spacing stays below 2.5
// times the median spacing (one sample period); the truth is taken at the nearest truth sample.
StrideAnalysis stride_analysis(const TruthTrack& truth, const std::vector<Timestamp>& stance,
                               const std::vector<NavSolution>& solutions) {
  StrideAnalysis a;
  const std::size_t n = truth.t.size();
  if (n < 2 || stance.size() < 2 || solutions.empty()) return a;
  std::vector<std::int64_t> gaps;
  for (std::size_t i = 1; i < stance.size(); ++i) gaps.push_back((stance[i] - stance[i - 1]).count());
  std::nth_element(gaps.begin(), gaps.begin() + static_cast<std::ptrdiff_t>(gaps.size() / 2), gaps.end());
  const std::int64_t split = static_cast<std::int64_t>(2.5 * static_cast<double>(gaps[gaps.size() / 2]));
  const auto nearest = [&](Timestamp t) {
    const auto it = std::lower_bound(truth.t.begin(), truth.t.end(), t);
    std::size_t k = static_cast<std::size_t>(it - truth.t.begin());
    if (k == n) return n - 1;
    if (k > 0 && (t - truth.t[k - 1]) < (truth.t[k] - t)) --k;
    return k;
  };
  const auto solution_at = [&](Timestamp t, Eigen::Vector3d* p) {
    auto it = std::upper_bound(solutions.begin(), solutions.end(), t,
                               [](Timestamp x, const NavSolution& s) { return x < s.t; });
    if (it == solutions.begin()) return false;
    *p = std::prev(it)->p_G;
    return true;
  };
  struct Phase {
    Timestamp start, end;
  };
  std::vector<Phase> phases;
  for (std::size_t i = 0; i < stance.size(); ++i) {
    if (stance[i] < truth.t.front() || stance[i] > truth.t.back()) continue;
    if (phases.empty() || (stance[i] - phases.back().end).count() > split)
      phases.push_back({stance[i], stance[i]});
    else
      phases.back().end = stance[i];
  }
  a.phases = phases.size();
  // The roll-over fit over every stance sample (truth samples inside a phase).
  const bool with_w = truth.w_S.size() == n && truth.q.size() == n;
  const auto roll_dir = [&](std::size_t k) -> Eigen::Vector2d {  // (w_G x e_z)_h
    const Eigen::Vector3d w_G = truth.q[k] * truth.w_S[k];
    return Eigen::Vector2d(w_G.y(), -w_G.x());
  };
  std::vector<std::pair<std::size_t, std::size_t>> ranges;  // truth index ranges [a, b] of the phases
  for (const Phase& p : phases) ranges.emplace_back(nearest(p.start), nearest(p.end));
  double h = kNaN;
  if (with_w) {
    double num = 0.0, den = 0.0;
    for (const auto& [k0, k1] : ranges)
      for (std::size_t k = k0; k < k1; ++k) {
        const Eigen::Vector2d v1 = roll_dir(k);
        num += truth.v[k].head<2>().dot(v1);
        den += v1.squaredNorm();
      }
    if (den > 0.0) h = num / den;
    double res = 0.0, tot = 0.0;
    for (const auto& [k0, k1] : ranges)
      for (std::size_t k = k0; k < k1; ++k) {
        res += (truth.v[k].head<2>() - h * roll_dir(k)).squaredNorm();
        tot += truth.v[k].head<2>().squaredNorm();
      }
    a.roll_height_m = h;
    a.roll_explained = tot > 0.0 ? 1.0 - res / tot : kNaN;
    a.roll_along_sum_m = a.slide_along_sum_m = 0.0;
  }
  std::vector<double> disp;
  double dur = 0.0, se_along = 0.0, se_cross = 0.0;
  // A stride ends at the first phase end at least kMinStrideM from the previous stride's end; the phases (and the
  // gaps between them) in between are its stance and swing parts (a stance can be split in several detected phases).
  Eigen::Vector2d D_acc = Eigen::Vector2d::Zero(), R_acc = Eigen::Vector2d::Zero(), W_acc = Eigen::Vector2d::Zero();
  std::size_t anchor = 0;
  for (std::size_t j = 0; j < phases.size(); ++j) {
    const auto [k0, k1] = ranges[j];
    const Eigen::Vector2d D = (truth.p[k1] - truth.p[k0]).head<2>();
    disp.push_back(D.norm());
    dur += to_seconds(phases[j].end - phases[j].start);
    if (j == 0) continue;
    const std::size_t kq = ranges[j - 1].second;  // the previous phase's end: the gap before this phase is swing
    D_acc += D;
    W_acc += truth.v[kq].head<2>() * to_seconds(truth.t[k0] - truth.t[kq]);
    if (with_w && std::isfinite(h))
      for (std::size_t k = k0; k < k1; ++k) R_acc += h * roll_dir(k) * to_seconds(truth.t[k + 1] - truth.t[k]);
    const std::size_t kp = ranges[anchor].second;
    const Eigen::Vector2d dT = (truth.p[k1] - truth.p[kp]).head<2>();
    if (dT.norm() < StrideAnalysis::kMinStrideM) continue;
    Eigen::Vector3d e0, e1;
    const bool have = solution_at(truth.t[kp], &e0) && solution_at(truth.t[k1], &e1);
    if (have) {
      const Eigen::Vector2d u = dT.normalized(), c(-u.y(), u.x());
      const Eigen::Vector2d E = (e1 - e0).head<2>() - dT;
      ++a.strides;
      a.stride_length_m += dT.norm();
      a.stance_along_sum_m += D_acc.dot(u);
      a.stance_cross_sum_m += D_acc.dot(c);
      a.swing_offset_along_sum_m += W_acc.dot(u);
      a.nav_along_sum_m += E.dot(u);
      se_along += E.dot(u) * E.dot(u);
      se_cross += E.dot(c) * E.dot(c);
      if (with_w && std::isfinite(h)) {
        a.roll_along_sum_m += R_acc.dot(u);
        a.slide_along_sum_m += (D_acc - R_acc).dot(u);
      }
    }
    anchor = j;
    D_acc.setZero(), R_acc.setZero(), W_acc.setZero();
  }
  if (!phases.empty()) a.stance_duration_mean_s = dur / static_cast<double>(phases.size());
  if (!disp.empty()) {
    double sum = 0.0;
    for (double d : disp) sum += d;
    a.stance_disp_mean_m = sum / static_cast<double>(disp.size());
    std::sort(disp.begin(), disp.end());
    a.stance_disp_p95_m = disp[std::min(disp.size() - 1, static_cast<std::size_t>(0.95 * static_cast<double>(disp.size())))];
    a.stance_disp_max_m = disp.back();
  }
  if (a.strides > 0) {
    a.nav_along_rms_m = std::sqrt(se_along / static_cast<double>(a.strides));
    a.nav_cross_rms_m = std::sqrt(se_cross / static_cast<double>(a.strides));
  }
  return a;
}

TruthTrack read_truth_track(const std::string& path, const std::string& stream, bool with_q) {
  io::RecordingReader r(path);
  const io::StreamInfo* info = r.header().find_stream(stream);
  if (info == nullptr) {
    std::vector<std::string> names;
    for (const auto& s : r.header().streams) names.push_back(s.name);
    throw std::invalid_argument(fmt::format("{}: no stream '{}'{}", path, stream, config::did_you_mean(stream, names)));
  }
  const auto ch = [&](const std::string& n) {
    for (std::size_t i = 0; i < info->channel_names.size(); ++i)
      if (info->channel_names[i] == n) return static_cast<int>(i);
    throw std::invalid_argument(fmt::format("{}: stream '{}' has no channel {}", path, stream, n));
  };
  const int px = ch("p_G_x"), vx = ch("v_G_x");
  const int qw = with_q ? ch("q_GS_w") : -1;
  int wx = -1;
  for (std::size_t i = 0; i < info->channel_names.size(); ++i)
    if (info->channel_names[i] == "w_S_x" && i + 2 < info->channel_names.size()) wx = static_cast<int>(i);
  TruthTrack tr;
  r.for_each_sample(info->id, [&](const io::SampleRecord& s) {
    if (!tr.t.empty() && s.t <= tr.t.back()) return;
    tr.t.push_back(s.t);
    const auto v3 = [&](int c) {
      return Eigen::Vector3d(s.values[static_cast<std::size_t>(c)], s.values[static_cast<std::size_t>(c + 1)],
                             s.values[static_cast<std::size_t>(c + 2)]);
    };
    tr.p.push_back(v3(px));
    tr.v.push_back(v3(vx));
    if (wx >= 0) tr.w_S.push_back(v3(wx));
    if (with_q)
      tr.q.push_back(Eigen::Quaterniond(s.values[static_cast<std::size_t>(qw)], s.values[static_cast<std::size_t>(qw + 1)],
                                        s.values[static_cast<std::size_t>(qw + 2)], s.values[static_cast<std::size_t>(qw + 3)]));
  });
  return tr;
}

bool is_uwb_type(const std::string& type) { return type == "uwb_range" || type == "uwb_tdoa"; }
std::string device_string(const nlohmann::json& d, const char* key) {
  return d.is_object() && d.contains(key) && d[key].is_string() ? d[key].get<std::string>() : std::string();
}

struct Event {
  Timestamp arrival;
  int kind = 0;  // 0 aiding, 1 IMU: an aiding sample arriving with an IMU sample is applied inside that step
  int instance = 0;
  std::size_t index = 0;
};

}  // namespace

StrideAnalysis analyse_strides(const std::vector<Timestamp>& t, const std::vector<Eigen::Vector3d>& p_G,
                               const std::vector<Eigen::Vector3d>& v_G, const std::vector<Eigen::Quaterniond>& q_GS,
                               const std::vector<Eigen::Vector3d>& w_S, const std::vector<Timestamp>& stance,
                               const std::vector<NavSolution>& solutions) {
  if (p_G.size() != t.size() || v_G.size() != t.size() || q_GS.size() != t.size() ||
      (!w_S.empty() && w_S.size() != t.size()))
    throw std::invalid_argument("analyse_strides: the truth's t, p_G, v_G, q_GS (and w_S) differ in length");
  TruthTrack tr;
  tr.t = t;
  tr.p = p_G;
  tr.v = v_G;
  tr.q = q_GS;
  tr.w_S = w_S;
  return stride_analysis(tr, stance, solutions);
}

Window parse_window(const std::string& text) {
  const auto parts = split(text, ':');
  if (parts.size() != 2) throw std::invalid_argument(fmt::format("'{}': expected START:DURATION (s)", text));
  Window w{parse_number(parts[0], text), parse_number(parts[1], text)};
  if (w.duration_s <= 0.0) throw std::invalid_argument(fmt::format("'{}': the duration must be positive", text));
  return w;
}

Glitch parse_glitch(const std::string& text) {
  const auto parts = split(text, ':');
  if (parts.size() != 3) throw std::invalid_argument(fmt::format("'{}': expected START:DURATION:METRES", text));
  Glitch g{Window{parse_number(parts[0], text), parse_number(parts[1], text)}, parse_number(parts[2], text)};
  if (g.window.duration_s <= 0.0) throw std::invalid_argument(fmt::format("'{}': the duration must be positive", text));
  return g;
}

NavRunResult run_navigation(const NavRunOptions& o) {
  const auto log = [&](const std::string& s) {
    if (o.log) o.log(s);
  };
  if (o.imu_csv.empty() == o.recording.empty())
    throw std::invalid_argument("give exactly one IMU input: --imu FILE.csv or --recording FILE.ktr");

  // ---- configuration ----
  NavParams params;
  aiding::Registry registry = aiding::Registry::with_builtins();
  aiding::AidingSet aiding(registry);
  std::optional<OriginConfig> origin;
  bool aiding_configured = false;
#ifdef KINETRACK_HAS_ZUPT
  zupt::ZuptParams zupt_params;
#endif
  if (!o.config_path.empty()) {
    const YAML::Node root = config::load_file(o.config_path);
    const std::vector<std::string> sections = {"nav", "origin", "aiding", "zupt", "scenario"};
    for (const auto& kv : root) {
      const std::string key = kv.first.Scalar();
      if (key == "nav") {
        nav_schema().load(kv.second, params, o.config_path, "nav");
      } else if (key == "origin") {
        OriginConfig oc;
        origin_schema().load(kv.second, oc, o.config_path, "origin");
        origin = oc;
      } else if (key == "aiding") {
        aiding.load(kv.second, o.config_path, "aiding");
        aiding_configured = true;
      } else if (key == "scenario") {
        // How `kinetrack evaluate nav` simulates the input (apps/cmd_evaluate.cpp); navigate itself ignores it.
      } else if (key == "zupt") {
#ifdef KINETRACK_HAS_ZUPT
        zupt_params = zupt::load_zupt_params(kv.second, o.config_path, "zupt");
#else
        throw config::ConfigError(o.config_path, kv.first.Mark().line + 1, kv.first.Mark().column + 1, key,
                                  "this build has no engine/zupt");
#endif
      } else {
        throw config::ConfigError(o.config_path, kv.first.Mark().line + 1, kv.first.Mark().column + 1, key,
                                  fmt::format("unknown section{} (sections: {})", config::did_you_mean(key, sections),
                                              config::join_names(sections)));
      }
    }
  }

  // ---- inputs ----
  std::vector<ImuSample> imu;
  std::vector<aiding::AidingStream> streams;
  std::vector<aiding::PhaseWindow> phases;
  Mounting mounting;
  std::string site;
  if (!o.imu_csv.empty()) {
    io::ImuRecording rec = io::read_imu_csv(o.imu_csv);
    for (const std::string& w : rec.report.warnings()) log("warning: " + w);
    imu = std::move(rec.samples);
  } else {
    io::RecordingReader r(o.recording);
    const io::RecordingHeader& h = r.header();
    std::vector<std::string> imu_names;
    for (const auto& s : h.streams)
      if (s.type == "imu") imu_names.push_back(s.name);
    std::string name = o.imu_stream;
    if (name.empty()) {
      if (imu_names.size() != 1)
        throw std::invalid_argument(fmt::format("{}: {} IMU streams: choose one with --imu-stream ({})", o.recording,
                                                imu_names.size(), config::join_names(imu_names)));
      name = imu_names.front();
    }
    const io::StreamInfo* imu_info = h.find_stream(name);
    if (imu_info == nullptr || imu_info->type != "imu")
      throw std::invalid_argument(fmt::format("{}: no IMU stream '{}'{} (IMU streams: {})", o.recording, name,
                                              config::did_you_mean(name, imu_names), config::join_names(imu_names)));
    site = imu_info->site;
    if (!site.empty()) mounting.segment = site;
    // The nominal mounting of that sensor from the suit layout.
    if (h.suit.is_object() && h.suit.contains("sensors") && h.suit["sensors"].is_array()) {
      for (const auto& s : h.suit["sensors"]) {
        const std::string sname = s.value("name", std::string());
        if (sname != site && ("imu_" + sname) != name) continue;
        if (s.contains("q_BS_site") && s["q_BS_site"].is_array() && s["q_BS_site"].size() == 4)
          mounting.q_BS = Eigen::Quaterniond(s["q_BS_site"][0].get<double>(), s["q_BS_site"][1].get<double>(),
                                             s["q_BS_site"][2].get<double>(), s["q_BS_site"][3].get<double>())
                              .normalized();
        if (s.contains("p_B_site") && s["p_B_site"].is_array() && s["p_B_site"].size() == 3)
          mounting.r_S_B = Eigen::Vector3d(s["p_B_site"][0].get<double>(), s["p_B_site"][1].get<double>(),
                                           s["p_B_site"][2].get<double>());
        if (s.contains("segment") && s["segment"].is_string()) mounting.segment = s["segment"].get<std::string>();
      }
    }
    // Which streams the aiding modules consume: those named by the configuration, else every gnss / pressure one.
    std::map<std::uint16_t, std::size_t> wanted;  // stream id -> index in `streams`
    for (const auto& s : h.streams) {
      // A per-reader UWB stream feeds the merged stream uwb_<tag> (below).
      const bool named = aiding_configured &&
                         (aiding.find_stream(s.name) >= 0 ||
                          (is_uwb_type(s.type) && aiding.find_stream("uwb_" + device_string(s.device, "tag")) >= 0));
      const bool by_type = !aiding_configured && (s.type == "gnss" || s.type == "pressure" || is_uwb_type(s.type) ||
                                                  s.type == "position" || s.type == "insole");
      if (!named && !by_type) continue;
      aiding::AidingStream as;
      as.info = describe(s);
      wanted[s.id.value] = streams.size();
      streams.push_back(std::move(as));
    }
    std::map<std::string, Timestamp> open_phases;
    while (const io::Chunk* c = r.next_chunk()) {
      if (c->type == io::ChunkType::kEvent) {
        const io::RecordingEvent& e = c->event;
        if (e.kind == io::EventKind::kPhaseStart) {
          phases.push_back(aiding::PhaseWindow{e.label, e.t, Timestamp::invalid()});
        } else if (e.kind == io::EventKind::kPhaseEnd) {
          for (auto it = phases.rbegin(); it != phases.rend(); ++it)
            if (it->label == e.label && !it->end.is_valid()) {
              it->end = e.t;
              break;
            }
        }
        continue;
      }
      if (c->type != io::ChunkType::kSamples) continue;
      const io::SamplesView& sv = c->samples;
      if (sv.stream() == imu_info->id) {
        for (std::size_t i = 0; i < sv.size(); ++i) imu.push_back(sv.imu(i));
        continue;
      }
      const auto it = wanted.find(sv.stream().value);
      if (it == wanted.end()) continue;
      aiding::AidingStream& as = streams[it->second];
      for (std::size_t i = 0; i < sv.size(); ++i) {
        as.t.push_back(sv.time(i));
        for (std::size_t k = 0; k < sv.channels(); ++k) as.values.push_back(sv.value(i, k));
        as.flags.push_back(sv.flags(i));
      }
    }
    for (const std::string& w : r.report().warnings()) log("warning: " + w);
    // UWB: the per-reader streams uwb_<tag>_<reader> of one tag become one stream uwb_<tag>, a channel per reader
    // (range_<reader> or tdoa_<reader>), the readers' positions in its device JSON (aiding/uwb.h).
    for (aiding::AidingStream& merged : aiding::merge_uwb_reader_streams(streams)) {
      log(fmt::format("{}: {} readers merged, {} epochs", merged.info.name, merged.channels(), merged.size()));
      streams.push_back(std::move(merged));
    }
  }
  const auto add_csv_stream = [&](aiding::AidingStream s) {
    for (auto& existing : streams)
      if (existing.info.name == s.info.name) {
        log(fmt::format("the CSV input replaces the recording's stream '{}'", s.info.name));
        existing = std::move(s);
        return;
      }
    streams.push_back(std::move(s));
  };
  if (!o.gnss_csv.empty()) add_csv_stream(aiding::read_gnss_csv(o.gnss_csv));
  if (!o.baro_csv.empty()) add_csv_stream(aiding::read_baro_csv(o.baro_csv));
  if (imu.empty()) throw std::invalid_argument("the IMU input has no samples");

  if (!aiding_configured) {
    for (const auto& s : streams) {
      aiding::InstanceConfig c;
      c.type = s.info.type == "gnss" ? "gnss" : s.info.type == "pressure" ? "baro" : "";
      // UWB: the merged per-tag streams (a device `readers` list); LPM: position streams of a tag.
      if (is_uwb_type(s.info.type) && s.info.device.is_object() && s.info.device.contains("readers")) c.type = "uwb";
      if (s.info.type == "position") c.type = "lpm";
      if (s.info.type == "insole") c.type = "insoles";  // a ZUPT when the navigated IMU is on that foot
      if (c.type == "uwb" || c.type == "lpm" || c.type == "insoles") {
        const std::string seg = c.type == "insoles" ? s.info.site : device_string(s.info.device, "tag_segment");
        if (!seg.empty() && seg != mounting.segment) {
          log(fmt::format("stream '{}': its device is on '{}', not on the navigated '{}': not used (configure it "
                          "with a lever arm from '{}' to use it)",
                          s.info.name, seg, mounting.segment, mounting.segment));
          continue;
        }
      }
      if (c.type.empty()) continue;
      c.name = s.info.name;
      c.stream = s.info.name;
      c.prefix = fmt::format("aiding[{}]", aiding.size());
      c.file = "(default for stream " + s.info.name + ")";
      aiding.add(c);
    }
  }
  std::vector<Timestamp> stance_times;  // --zupt: the stance decisions (for the stance reference)
  if (o.zupt) {
#ifdef KINETRACK_HAS_ZUPT
    double latency_s = 0.0;
    zupt::ZuptSummary summary;
    aiding::AidingStream zs = zupt_stream(imu, zupt_params, &latency_s, &summary);
    stance_times = zs.t;
    log(fmt::format("zupt: {}; {} stance decisions, latency {:.3f} s", summary.brief(), zs.size(), latency_s));
    aiding::InstanceConfig c;
    c.type = ZuptModule::kType;
    c.name = "zupt";
    c.stream = "zupt";
    c.has_mount = true;
    c.mount.segment = mounting.segment;
    c.mount.lever_arm_B = mounting.r_S_B;  // the IMU point
    c.latency_s = latency_s;
    c.gate_probability = 0.0;  // a stance is a constraint, not an outlier candidate
    c.prefix = "zupt";
    c.file = o.config_path.empty() ? std::string("(--zupt)") : o.config_path;
    // The magnetometer reference's direction: that of a magnetometer alignment (-declination in NWU), if any.
    zupt_params.mag_direction_known = params.use_magnetometer;
    zupt_params.mag_direction_rad = -params.declination_deg * std::numbers::pi / 180.0;
    aiding.add(c, std::make_unique<ZuptModule>(zupt_params));
    streams.push_back(std::move(zs));
#else
    throw std::invalid_argument("--zupt: this build has no engine/zupt (kinetrack_zupt)");
#endif
  }
  std::vector<int> stream_of(static_cast<std::size_t>(aiding.size()), -1);
  for (int i = 0; i < aiding.size(); ++i) {
    for (std::size_t k = 0; k < streams.size(); ++k)
      if (streams[k].info.name == aiding.config(i).stream) {
        aiding.bind(i, streams[k].info);
        stream_of[static_cast<std::size_t>(i)] = static_cast<int>(k);
      }
  }
  aiding.set_phases(phases);
  if (origin) aiding.frame().set_origin(origin->latitude_deg, origin->longitude_deg, origin->height_m);

  Navigator nav(params, aiding, mounting);

  // ---- events in arrival order ----
  std::vector<Event> events;
  events.reserve(imu.size());
  for (std::size_t k = 0; k < imu.size(); ++k) events.push_back(Event{imu[k].t, 1, 0, k});
  std::uint64_t dropped_outage = 0;
  for (int i = 0; i < aiding.size(); ++i) {
    const int k = stream_of[static_cast<std::size_t>(i)];
    if (k < 0 || !aiding.config(i).enabled) continue;
    const aiding::AidingStream& s = streams[static_cast<std::size_t>(k)];
    const bool is_gnss = aiding.config(i).type == aiding::GnssModule::kType;
    for (std::size_t j = 0; j < s.size(); ++j) {
      const Timestamp tv = aiding.validity(i, s.t[j]);
      if (is_gnss && std::any_of(o.outages.begin(), o.outages.end(),
                                 [&](const Window& w) { return w.contains(tv.seconds()); })) {
        ++dropped_outage;
        continue;
      }
      events.push_back(Event{aiding.arrival(i, tv), 0, i, j});
    }
  }
  std::sort(events.begin(), events.end(), [](const Event& a, const Event& b) {
    return std::tie(a.arrival, a.kind, a.instance, a.index) < std::tie(b.arrival, b.kind, b.instance, b.index);
  });
  if (dropped_outage) log(fmt::format("{} GNSS fixes dropped inside the --outage windows", dropped_outage));

  std::optional<NavCsvWriter> writer;
  if (!o.output.empty()) writer.emplace(o.output, o.frame);
  NavRunResult result;
  const auto drain = [&] {
    for (NavSolution& s : nav.take_solutions()) {
      if (writer) writer->write(s, aiding.frame());
      result.solutions.push_back(std::move(s));
    }
  };
  // Glitch bookkeeping: the position channel's accepted count around the glitched fixes.
  std::vector<GlitchReport> glitch_reports;
  for (const Glitch& g : o.glitches) glitch_reports.push_back(GlitchReport{g});
  std::vector<std::uint64_t> glitch_count_at_start(o.glitches.size(), 0);
  std::vector<int> glitch_state(o.glitches.size(), 0);  // 0 before, 1 inside, 2 done
  const auto position_accepted = [&](int instance) -> std::uint64_t {
    const std::string ch = aiding.config(instance).name + ".position";
    for (const auto& c : nav.filter().channels())
      if (c.name == ch) return c.accepted;
    return 0;
  };
  std::vector<double> values;
  for (const Event& e : events) {
    if (e.kind == 1) {
      nav.push_imu(imu[e.index]);
    } else {
      const aiding::AidingStream& s = streams[static_cast<std::size_t>(stream_of[static_cast<std::size_t>(e.instance)])];
      aiding::Sample smp = s.sample(e.index);
      const bool is_gnss = aiding.config(e.instance).type == aiding::GnssModule::kType;
      if (is_gnss && !o.glitches.empty()) {
        const double tv = aiding.validity(e.instance, smp.t).seconds();
        for (std::size_t g = 0; g < o.glitches.size(); ++g) {
          const bool inside = o.glitches[g].window.contains(tv);
          if (inside && glitch_state[g] == 0) {
            glitch_state[g] = 1;
            glitch_count_at_start[g] = position_accepted(e.instance);
          } else if (!inside && glitch_state[g] == 1 && tv >= o.glitches[g].window.start_s) {
            glitch_state[g] = 2;
            glitch_reports[g].accepted = position_accepted(e.instance) - glitch_count_at_start[g];
          }
          if (!inside) continue;
          // Move the fix north by offset_m, exactly on the ellipsoid (a local frame about the fix itself).
          const int lat = s.info.channel("latitude"), lon = s.info.channel("longitude"), h = s.info.channel("height");
          values.assign(smp.values.begin(), smp.values.end());
          const bool deg = static_cast<std::size_t>(lat) < s.info.channel_units.size() &&
                           s.info.channel_units[static_cast<std::size_t>(lat)] == "deg";
          const double scale = deg ? 1.0 : kRadToDeg;
          aiding::GeodeticFrame local;
          local.set_origin(values[static_cast<std::size_t>(lat)] * scale, values[static_cast<std::size_t>(lon)] * scale,
                           values[static_cast<std::size_t>(h)]);
          const Eigen::Vector3d moved = local.to_lla_deg(Eigen::Vector3d(o.glitches[g].offset_m, 0.0, 0.0));
          values[static_cast<std::size_t>(lat)] = moved.x() / scale;
          values[static_cast<std::size_t>(lon)] = moved.y() / scale;
          values[static_cast<std::size_t>(h)] = moved.z();
          smp.values = std::span<const double>(values);
          ++glitch_reports[g].fixes;
        }
      }
      nav.push_aiding(e.instance, smp);
    }
    drain();
  }
  nav.finish();
  drain();
  for (std::size_t g = 0; g < o.glitches.size(); ++g)
    if (glitch_state[g] == 1) glitch_reports[g].accepted = 0;  // no later fix: unknown, reported as 0
  if (writer) writer->close();
  if (!nav.aligned())
    throw std::invalid_argument("alignment failed: the IMU input has no static period of nav.align_min_s at the start "
                                "(|w| < nav.static_gyr_threshold and ||f| - g| < nav.static_acc_threshold)");

  result.rows = result.solutions.size();
  if (!result.solutions.empty()) {
    result.first_t_s = result.solutions.front().t.seconds();
    result.last_t_s = result.solutions.back().t.seconds();
  }
  result.counters = nav.counters();
  result.aiding_summary = aiding.summary();
  result.aiding = aiding.report();
  if (aiding.frame().has_origin()) result.origin_lla_deg = aiding.frame().origin_lla_deg();

  // ---- evaluation against the truth ----
  NavMetrics& m = result.metrics;
  m.glitches = glitch_reports;
  for (const Window& w : o.outages) m.outages.push_back(OutageReport{w, kNaN, kNaN, kNaN, kNaN, kNaN});
  if (o.truth.empty()) return result;
  const std::string ts = !o.truth_stream.empty() ? o.truth_stream : "sensor_" + (site.empty() ? "body" : site);
  const TruthTrack truth = read_truth_track(o.truth, ts, true);
  m.has_truth = true;
  // Start of motion.
  m.t_motion_s = kNaN;
  for (std::size_t k = 0; k < truth.t.size(); ++k) {
    if (truth.t[k].seconds() < result.first_t_s) continue;
    if (truth.v[k].head<2>().norm() > o.motion_speed_mps) {
      m.t_motion_s = truth.t[k].seconds();
      break;
    }
  }
  m.eval_from_s = std::isfinite(m.t_motion_s) ? m.t_motion_s + 10.0 : result.first_t_s;
  const auto excluded = [&](double t) {
    for (const Window& w : o.outages)
      if (t >= w.start_s && t < w.start_s + w.duration_s + 5.0) return true;
    for (const Glitch& g : o.glitches)
      if (t >= g.window.start_s && t < g.window.start_s + g.window.duration_s + 2.0) return true;
    return false;
  };
  double se_h = 0.0, se_v = 0.0, se_vel = 0.0, se_head = 0.0;
  std::size_t n_head = 0;
  bool heading_at_10 = false;
  m.heading_err_at_10s_deg = kNaN;
  for (const NavSolution& s : result.solutions) {
    Eigen::Vector3d p, v;
    Eigen::Quaterniond q;
    if (!truth.at(s.t, &p, &v, &q)) continue;
    const double t = s.t.seconds();
    const Eigen::Vector3d e = s.p_G - p;
    const double head =
        std::abs(math::split_heading_inclination((s.q_GS * q.conjugate()).normalized()).heading) * kRadToDeg;
    if (t >= m.eval_from_s) {
      if (!heading_at_10) {
        m.heading_err_at_10s_deg = head;
        heading_at_10 = true;
      }
      se_head += head * head;
      ++n_head;
      m.heading_max_after_10s_deg = std::max(m.heading_max_after_10s_deg, head);
      if (!excluded(t)) {
        se_h += e.head<2>().squaredNorm();
        se_v += e.z() * e.z();
        se_vel += (s.v_G - v).squaredNorm();
        ++m.n;
      }
    }
  }
  if (m.n > 0) {
    const double n = static_cast<double>(m.n);
    m.rmse_h = std::sqrt(se_h / n);
    m.rmse_v = std::sqrt(se_v / n);
    m.rmse_3d = std::sqrt((se_h + se_v) / n);
    m.vel_rmse = std::sqrt(se_vel / n);
  }
  m.heading_rms_after_10s_deg = n_head ? std::sqrt(se_head / static_cast<double>(n_head)) : kNaN;
  // The last solution inside the truth's time span.
  for (auto it = result.solutions.rbegin(); it != result.solutions.rend(); ++it) {
    Eigen::Vector3d p;
    if (!truth.at(it->t, &p, nullptr, nullptr)) continue;
    m.final_err_h = (it->p_G - p).head<2>().norm();
    m.final_t_s = it->t.seconds();
    break;
  }
  if (std::isfinite(m.t_motion_s)) {
    for (std::size_t k = 1; k < truth.t.size(); ++k)
      if (truth.t[k].seconds() > m.t_motion_s && truth.t[k].seconds() <= m.final_t_s)
        m.distance_m += (truth.p[k] - truth.p[k - 1]).head<2>().norm();
  }
  if (o.zupt && !stance_times.empty()) {
    stance_reference(truth, stance_times, result.solutions, m);
    m.strides = stride_analysis(truth, stance_times, result.solutions);
    const StrideAnalysis& a = *m.strides;
    const double L = a.stride_length_m > 0.0 ? 100.0 / a.stride_length_m : kNaN;
    log(fmt::format("strides: {} stance phases ({:.2f} s mean), {} strides over {:.1f} m; truth IMU point during "
                    "stance: |D| mean {:.1f} cm, p95 {:.1f} cm, max {:.1f} cm, along-track {:+.2f} % of the strides, "
                    "cross {:+.2f} %; roll-over fit h {:.3f} m explains {:.0f} % of the stance velocity: roll "
                    "{:+.2f} %, slide {:+.2f} %; stance-end velocity carried through the swing {:+.2f} %; navigator stride error along {:+.2f} % (RMS {:.1f} cm), cross RMS "
                    "{:.1f} cm",
                    a.phases, a.stance_duration_mean_s, a.strides, a.stride_length_m, 100.0 * a.stance_disp_mean_m,
                    100.0 * a.stance_disp_p95_m, 100.0 * a.stance_disp_max_m, a.stance_along_sum_m * L,
                    a.stance_cross_sum_m * L, a.roll_height_m, 100.0 * a.roll_explained, a.roll_along_sum_m * L,
                    a.slide_along_sum_m * L, a.swing_offset_along_sum_m * L, a.nav_along_sum_m * L, 100.0 * a.nav_along_rms_m,
                    100.0 * a.nav_cross_rms_m));
  }
  const auto error_at = [&](double t_s, Eigen::Vector3d* e) {
    // The latest solution at or before t_s.
    const Timestamp at = Timestamp::from_seconds(t_s);
    auto it = std::upper_bound(result.solutions.begin(), result.solutions.end(), at,
                               [](Timestamp a, const NavSolution& b) { return a < b.t; });
    if (it == result.solutions.begin()) return false;
    --it;
    Eigen::Vector3d p;
    if (!truth.at(it->t, &p, nullptr, nullptr)) return false;
    *e = it->p_G - p;
    return true;
  };
  for (OutageReport& r : m.outages) {
    Eigen::Vector3d e0, e1;
    if (error_at(r.window.start_s, &e0) && error_at(r.window.start_s + r.window.duration_s, &e1)) {
      r.err_start_h = e0.head<2>().norm();
      r.err_end_h = e1.head<2>().norm();
      r.err_end_v = std::abs(e1.z());
      r.drift_h = (e1 - e0).head<2>().norm();
    }
  }
  for (GlitchReport& g : m.glitches) {
    Eigen::Vector3d e;
    if (error_at(g.glitch.window.start_s, &e)) g.err_before_h = e.head<2>().norm();
    for (const NavSolution& s : result.solutions) {
      const double t = s.t.seconds();
      if (t < g.glitch.window.start_s || t > g.glitch.window.start_s + g.glitch.window.duration_s + 2.0) continue;
      Eigen::Vector3d p;
      if (truth.at(s.t, &p, nullptr, nullptr)) g.max_err_h = std::max(g.max_err_h, (s.p_G - p).head<2>().norm());
    }
  }
  // GNSS per-fix error against the antenna truth (simulated truth files carry gnss_truth).
  m.gnss_rmse_h = m.gnss_rmse_v = m.gnss_rmse_3d = m.gnss_white_h = kNaN;
  for (int i = 0; i < aiding.size(); ++i) {
    if (aiding.config(i).type != aiding::GnssModule::kType || stream_of[static_cast<std::size_t>(i)] < 0) continue;
    const aiding::AidingStream& s = streams[static_cast<std::size_t>(stream_of[static_cast<std::size_t>(i)])];
    TruthTrack gt;
    try {
      gt = read_truth_track(o.truth, s.info.name + "_truth", false);
    } catch (const std::exception&) {
      break;
    }
    if (!aiding.frame().has_origin()) break;
    const int lat = s.info.channel("latitude"), lon = s.info.channel("longitude"), h = s.info.channel("height");
    const bool deg = static_cast<std::size_t>(lat) < s.info.channel_units.size() &&
                     s.info.channel_units[static_cast<std::size_t>(lat)] == "deg";
    const double scale = deg ? 1.0 : kRadToDeg;
    double sh = 0.0, sv = 0.0, sd = 0.0;
    std::size_t n = 0, nd = 0;
    Eigen::Vector3d prev = Eigen::Vector3d::Zero();
    bool have_prev = false;
    for (std::size_t j = 0; j < s.size(); ++j) {
      const aiding::Sample smp = s.sample(j);
      const double t = smp.t.seconds();
      if (t < m.eval_from_s || excluded(t)) {
        have_prev = false;
        continue;
      }
      Eigen::Vector3d p;
      if (!gt.at(smp.t, &p, nullptr, nullptr)) continue;
      const Eigen::Vector3d lla(smp.values[static_cast<std::size_t>(lat)] * scale,
                                smp.values[static_cast<std::size_t>(lon)] * scale, smp.values[static_cast<std::size_t>(h)]);
      if (!lla.allFinite()) continue;
      const Eigen::Vector3d e = aiding.frame().to_G(lla) - p;
      sh += e.head<2>().squaredNorm();
      sv += e.z() * e.z();
      ++n;
      if (have_prev) {
        sd += (e - prev).head<2>().squaredNorm();
        ++nd;
      }
      prev = e;
      have_prev = true;
    }
    if (n > 0) {
      m.gnss_rmse_h = std::sqrt(sh / static_cast<double>(n));
      m.gnss_rmse_v = std::sqrt(sv / static_cast<double>(n));
      m.gnss_rmse_3d = std::sqrt((sh + sv) / static_cast<double>(n));
    }
    // Per axis: var(diff) = 2 var(white) for white noise; two horizontal axes.
    if (nd > 0) m.gnss_white_h = std::sqrt(sd / static_cast<double>(nd) / 4.0);
    break;
  }
  return result;
}

}  // namespace kt::nav
