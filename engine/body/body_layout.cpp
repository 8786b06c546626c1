#include "engine/body/body_layout.h"

#include <fmt/format.h>

#include <algorithm>
#include <deque>
#include <limits>
#include <stdexcept>

#include "engine/math/so3.h"

namespace kt::body {

using Eigen::Quaterniond;
using Eigen::Vector3d;
using model::SegmentIndex;

std::vector<SensorAlignment> nominal_alignments(const model::SkeletonModel& model,
                                                const std::vector<std::string>& sites) {
  std::vector<SensorAlignment> out;
  for (const std::string& name : sites) {
    const std::optional<model::SensorSiteIndex> site = model.find_sensor_site(name);
    if (!site) {
      throw std::invalid_argument(fmt::format("model {} has no sensor site '{}'", model.name(), name));
    }
    const model::SensorSite& s = model.sensor_site(*site);
    out.push_back({"imu_" + name, name, s.segment, s.q_BS_nominal, s.p_B});
  }
  return out;
}

namespace {

// The segments from `from` (exclusive) down to `to` (inclusive), when `to` is a descendant of `from`.
std::vector<SegmentIndex> path_down(const model::SkeletonModel& m, SegmentIndex from, SegmentIndex to) {
  std::vector<SegmentIndex> path;
  for (SegmentIndex s = to; s != from; s = m.segment(s).parent) {
    if (!s.valid()) return {};
    path.push_back(s);
  }
  std::reverse(path.begin(), path.end());
  return path;
}

int depth(const model::SkeletonModel& m, SegmentIndex s) {
  int d = 0;
  for (SegmentIndex p = m.segment(s).parent; p.valid(); p = m.segment(p).parent) ++d;
  return d;
}

double offset_length(const model::SkeletonModel& m, const std::vector<SegmentIndex>& path) {
  double l = 0.0;
  for (SegmentIndex c : path) l += m.segment(c).joint_offset_parent.norm();
  return l;
}

}  // namespace

BodyLayout::BodyLayout(const model::SkeletonModel& model, std::vector<SensorAlignment> sensors)
    : model_(&model), sensors_(std::move(sensors)) {
  const int n_seg = model.segment_count();
  if (sensors_.empty()) throw std::invalid_argument("BodyLayout: a suit needs at least one sensor");
  sensor_of_segment_.assign(static_cast<std::size_t>(n_seg), -1);
  for (std::size_t i = 0; i < sensors_.size(); ++i) {
    const SensorAlignment& s = sensors_[i];
    if (!s.segment.valid() || s.segment.value >= n_seg) {
      throw std::invalid_argument(
          fmt::format("BodyLayout: sensor {} is on no segment of model {}", s.name, model.name()));
    }
    int& slot = sensor_of_segment_[s.segment.slot()];
    if (slot >= 0) {
      throw std::invalid_argument(fmt::format("BodyLayout: sensors {} and {} are both on segment {}; one sensor per "
                                              "segment", sensors_[static_cast<std::size_t>(slot)].name, s.name,
                                              model.segment(s.segment).name));
    }
    slot = static_cast<int>(i);
  }

  // ---- orientation rules ----
  rules_.assign(static_cast<std::size_t>(n_seg), SegmentRule{});
  for (int k = 0; k < n_seg; ++k) {
    const SegmentIndex seg(k);
    SegmentRule& r = rules_[static_cast<std::size_t>(k)];
    if (const int s = sensor_on(seg); s >= 0) {
      r = {OrientationRule::kSensored, s, -1, seg, seg, 0.0};
      continue;
    }
    SegmentIndex ancestor;  // nearest sensored ancestor
    for (SegmentIndex p = model.segment(seg).parent; p.valid(); p = model.segment(p).parent) {
      if (sensor_on(p) >= 0) {
        ancestor = p;
        break;
      }
    }
    SegmentIndex descendant;  // nearest sensored descendant (breadth first; ties: the lower index)
    std::deque<SegmentIndex> queue(model.children(seg).begin(), model.children(seg).end());
    while (!queue.empty() && !descendant.valid()) {
      std::vector<SegmentIndex> level(queue.begin(), queue.end());
      queue.clear();
      std::sort(level.begin(), level.end());
      for (SegmentIndex c : level) {
        if (sensor_on(c) >= 0) {
          descendant = c;
          break;
        }
        for (SegmentIndex cc : model.children(c)) queue.push_back(cc);
      }
    }
    if (ancestor.valid() && descendant.valid()) {
      const double to_here = offset_length(model, path_down(model, ancestor, seg));
      const double total = offset_length(model, path_down(model, ancestor, descendant));
      r = {OrientationRule::kInterpolated, sensor_on(ancestor), sensor_on(descendant), ancestor, descendant,
           total > 0.0 ? to_here / total : 0.5};
    } else if (ancestor.valid() || descendant.valid()) {
      const SegmentIndex ref = ancestor.valid() ? ancestor : descendant;
      r = {OrientationRule::kRigid, sensor_on(ref), -1, ref, ref, 0.0};
    } else {
      // Neither above nor below (the neck when only the arms carry sensors): rigid to the nearest sensored segment
      // through the tree, breadth first over parents and children (ties: the lower index).
      std::vector<int> seen(static_cast<std::size_t>(n_seg), 0);
      std::vector<SegmentIndex> level = {seg};
      seen[seg.slot()] = 1;
      SegmentIndex nearest;
      while (!level.empty() && !nearest.valid()) {
        std::vector<SegmentIndex> next;
        for (SegmentIndex x : level) {
          std::vector<SegmentIndex> around(model.children(x).begin(), model.children(x).end());
          if (model.segment(x).parent.valid()) around.push_back(model.segment(x).parent);
          for (SegmentIndex y : around) {
            if (seen[y.slot()]++ == 0) next.push_back(y);
          }
        }
        std::sort(next.begin(), next.end());
        for (SegmentIndex y : next) {
          if (sensor_on(y) >= 0) {
            nearest = y;
            break;
          }
        }
        level = std::move(next);
      }
      r = {OrientationRule::kRigid, sensor_on(nearest), -1, nearest, nearest, 0.0};
    }
  }

  // ---- links ----
  const auto add_rule_sensors = [&](SensorLink& link, SegmentIndex s) {
    const SegmentRule& r = rules_[s.slot()];
    for (int x : {r.sensor, r.sensor_b}) {
      if (x >= 0 && std::find(link.sensors.begin(), link.sensors.end(), x) == link.sensors.end()) {
        link.sensors.push_back(x);
      }
    }
  };
  std::vector<SegmentIndex> tops;
  for (int k = 0; k < n_seg; ++k) {
    const SegmentIndex seg(k);
    if (sensor_on(seg) < 0) continue;
    SegmentIndex ancestor;
    for (SegmentIndex p = model.segment(seg).parent; p.valid(); p = model.segment(p).parent) {
      if (sensor_on(p) >= 0) {
        ancestor = p;
        break;
      }
    }
    if (!ancestor.valid()) {
      tops.push_back(seg);
      continue;
    }
    SensorLink link;
    link.sensor_a = sensor_on(ancestor);
    link.sensor_b = sensor_on(seg);
    link.segment_a = ancestor;
    link.segment_b = seg;
    for (SegmentIndex c : path_down(model, ancestor, seg)) {
      const SegmentIndex parent = model.segment(c).parent;
      link.steps.push_back({parent, model.segment(c).joint_offset_parent, 1.0});
      link.joints.push_back(*model.proximal_joint(c));
      add_rule_sensors(link, parent);
    }
    add_rule_sensors(link, seg);
    links_.push_back(std::move(link));
  }
  // Several top sensors (no sensored ancestor): each joins the nearest one already joined, through their lowest
  // common ancestor.
  std::sort(tops.begin(), tops.end(), [&](SegmentIndex a, SegmentIndex b) {
    return std::pair(depth(model, a), a.value) < std::pair(depth(model, b), b.value);
  });
  anchor_ = sensor_on(tops.front());
  for (std::size_t j = 1; j < tops.size(); ++j) {
    SensorLink best;
    std::size_t best_steps = std::numeric_limits<std::size_t>::max();
    for (std::size_t i = 0; i < j; ++i) {
      // Up from tops[i] to the lowest common ancestor, then down to tops[j].
      std::vector<SegmentIndex> up_i;
      for (SegmentIndex s = tops[i]; s.valid(); s = model.segment(s).parent) up_i.push_back(s);
      SegmentIndex lca;
      for (SegmentIndex s = tops[j]; s.valid() && !lca.valid(); s = model.segment(s).parent) {
        if (std::find(up_i.begin(), up_i.end(), s) != up_i.end()) lca = s;
      }
      if (!lca.valid()) continue;
      SensorLink link;
      link.sensor_a = sensor_on(tops[i]);
      link.sensor_b = sensor_on(tops[j]);
      link.segment_a = tops[i];
      link.segment_b = tops[j];
      for (SegmentIndex s = tops[i]; s != lca; s = model.segment(s).parent) {
        const SegmentIndex parent = model.segment(s).parent;
        link.steps.push_back({parent, model.segment(s).joint_offset_parent, -1.0});
        link.joints.push_back(*model.proximal_joint(s));
        add_rule_sensors(link, s);
        add_rule_sensors(link, parent);
      }
      for (SegmentIndex c : path_down(model, lca, tops[j])) {
        const SegmentIndex parent = model.segment(c).parent;
        link.steps.push_back({parent, model.segment(c).joint_offset_parent, 1.0});
        link.joints.push_back(*model.proximal_joint(c));
        add_rule_sensors(link, parent);
      }
      add_rule_sensors(link, tops[i]);
      add_rule_sensors(link, tops[j]);
      if (link.steps.size() < best_steps) {
        best_steps = link.steps.size();
        best = std::move(link);
      }
    }
    links_.push_back(std::move(best));
  }
}

void BodyLayout::set_alignment(int i, const Quaterniond& q_BS, const Vector3d& r_B) {
  SensorAlignment& s = sensors_.at(static_cast<std::size_t>(i));
  s.q_BS = q_BS.normalized();
  s.r_B = r_B;
}

void BodyLayout::segment_orientations(std::span<const Quaterniond> q_GS, std::vector<Quaterniond>& q_GB) const {
  if (q_GS.size() != sensors_.size()) {
    throw std::invalid_argument(fmt::format("BodyLayout: {} sensor orientations for {} sensors", q_GS.size(),
                                            sensors_.size()));
  }
  const std::size_t n = rules_.size();
  if (q_GB.size() != n) q_GB.resize(n);
  for (std::size_t k = 0; k < n; ++k) {  // sensored first: the other rules read them
    const SegmentRule& r = rules_[k];
    if (r.rule == OrientationRule::kSensored) {
      q_GB[k] =
          (q_GS[static_cast<std::size_t>(r.sensor)] * sensors_[static_cast<std::size_t>(r.sensor)].q_BS.conjugate())
              .normalized();
    }
  }
  for (std::size_t k = 0; k < n; ++k) {
    const SegmentRule& r = rules_[k];
    if (r.rule == OrientationRule::kRigid) {
      q_GB[k] = q_GB[r.from.slot()];
    } else if (r.rule == OrientationRule::kInterpolated) {
      const Quaterniond& a = q_GB[r.from.slot()];
      const Quaterniond& d = q_GB[r.to.slot()];
      q_GB[k] = (a * math::exp_quat(r.alpha * math::log_quat(a.conjugate() * d))).normalized();
    }
  }
}

std::string BodyLayout::describe() const {
  const model::SkeletonModel& m = *model_;
  std::string out;
  for (std::size_t k = 0; k < rules_.size(); ++k) {
    const SegmentRule& r = rules_[k];
    const std::string& name = m.segments()[k].name;
    switch (r.rule) {
      case OrientationRule::kSensored:
        out += fmt::format("{}: sensor {}\n", name, sensors_[static_cast<std::size_t>(r.sensor)].name);
        break;
      case OrientationRule::kInterpolated:
        out += fmt::format("{}: between {} and {}, alpha {:.3f}\n", name, m.segment(r.from).name, m.segment(r.to).name,
                           r.alpha);
        break;
      case OrientationRule::kRigid:
        out += fmt::format("{}: rigid to {}\n", name, m.segment(r.from).name);
        break;
    }
  }
  for (const SensorLink& l : links_) {
    out += fmt::format("link {} - {}: {} steps, {} joints\n", m.segment(l.segment_a).name, m.segment(l.segment_b).name,
                       l.steps.size(), l.joints.size());
  }
  return out;
}

}  // namespace kt::body
