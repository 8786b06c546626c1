#include "sim/skeleton_mapping.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <numbers>
#include <stdexcept>
#include <utility>

#include "config/config.h"
#include "sim/trajectory.h"

#ifndef KINETRACK_SOURCE_DIR
#error "KINETRACK_SOURCE_DIR must be defined (sim/CMakeLists.txt)"
#endif

namespace kt::sim {

using config::ConfigError;

namespace {

constexpr int kFormatVersion = 1;
constexpr double kDegToRad = std::numbers::pi / 180.0;

// The scalar settings of `source:`, read by the config schema (unknown keys, types and ranges named by line).
struct SourceSection {
  double length_unit_m = 1.0;
  std::string up_axis = "y";
  int calibration_frame = 0;
  int motion_start_frame = 0;
  std::string height_from = "head_top";
  std::string floor_from = "calibration_frame";
};

const config::Schema<SourceSection>& source_schema() {
  static const auto s =
      config::Schema<SourceSection>("mapping source")
          .add("length_unit_m", &SourceSection::length_unit_m, "m", "metres per source length unit", {1e-9, 1e9})
          .add("up_axis", &SourceSection::up_axis, "the source world's up axis (BVH: y)", {"y", "z"})
          .add("calibration_frame", &SourceSection::calibration_frame, "frames",
               "0-based frame in the calibration pose", {0, 1e9})
          .add("motion_start_frame", &SourceSection::motion_start_frame, "frames",
               "0-based first frame of the motion (truth t = 0)", {0, 1e9})
          .add("height_from", &SourceSection::height_from, "how the calibration frame measures the body height",
               {"head_top", "hip_height"})
          .add("floor_from", &SourceSection::floor_from, "what puts the floor at z = 0",
               {"calibration_frame", "lowest_in_motion", "stance_plane"});
  return s;
}

class MappingReader {
 public:
  explicit MappingReader(std::string file) : file_(std::move(file)) {}

  SkeletonMapping read() {
    const YAML::Node root = config::load_file(file_);
    check_keys(root, "", {"format_version", "name", "model", "segments", "landmarks", "model_landmarks"},
               {"description", "source", "calibration_pose"});
    const std::string version = scalar(root["format_version"], "format_version");
    if (version != std::to_string(kFormatVersion)) {
      model::throw_config_error(at(root["format_version"], "format_version"),
           fmt::format("unsupported format version '{}' (this build reads {})", version, kFormatVersion));
    }
    m_.file = file_;
    m_.name = scalar(root["name"], "name");
    if (root["description"]) m_.description = scalar(root["description"], "description");
    m_.model = name_ref(root["model"], "model");
    read_source(root["source"]);
    read_pose(root["calibration_pose"]);
    read_landmarks(root["landmarks"]);
    read_model_landmarks(root["model_landmarks"]);
    read_segments(root["segments"]);
    return std::move(m_);
  }

 private:
  model::SourceLocation at(const YAML::Node& node, const std::string& key) const {
    return model::source_location(file_, node, key);
  }
  static std::string sub(const std::string& prefix, const std::string& name) {
    return prefix.empty() ? name : prefix + "." + name;
  }

  void check_keys(const YAML::Node& node, const std::string& prefix, std::initializer_list<const char*> required,
                  std::initializer_list<const char*> optional) const {
    if (!node.IsMap()) model::throw_config_error(at(node, prefix), "expected a map of key: value");
    std::vector<std::string> known(required.begin(), required.end());
    known.insert(known.end(), optional.begin(), optional.end());
    std::vector<std::pair<std::string, int>> seen;
    for (const auto& kv : node) {
      const std::string name = scalar(kv.first, prefix);
      const std::string key = sub(prefix, name);
      const auto dup = std::find_if(seen.begin(), seen.end(), [&](const auto& s) { return s.first == name; });
      if (dup != seen.end())
        model::throw_config_error(at(kv.first, key),
                                  fmt::format("duplicate key (first given on line {})", dup->second));
      seen.emplace_back(name, kv.first.Mark().line + 1);
      if (std::find(known.begin(), known.end(), name) == known.end()) {
        model::throw_config_error(at(kv.first, key), "unknown key" + config::did_you_mean(name, known) +
                                                         " (known keys: " + config::join_names(known) + ")");
      }
      if (kv.second.IsNull()) model::throw_config_error(at(kv.first, key), "no value given");
    }
    for (const char* r : required) {
      if (!node[r]) model::throw_config_error(at(node, sub(prefix, r)), "missing key (required)");
    }
  }

  std::string scalar(const YAML::Node& node, const std::string& key) const {
    if (!node.IsScalar()) model::throw_config_error(at(node, key), "expected a single value (a scalar)");
    return node.Scalar();
  }

  NameRef name_ref(const YAML::Node& node, const std::string& key) const {
    return {scalar(node, key), {}, at(node, key)};
  }
  // A name, or a list of alternatives [first, second, ...].
  NameRef name_or_alternatives(const YAML::Node& node, const std::string& key) const {
    if (!node.IsSequence()) return name_ref(node, key);
    if (node.size() == 0) model::throw_config_error(at(node, key), "expected a name or a list of alternative names");
    NameRef r = name_ref(node[0], key + "[0]");
    r.where = at(node, key);
    for (std::size_t i = 1; i < node.size(); ++i)
      r.alternatives.push_back(scalar(node[i], fmt::format("{}[{}]", key, i)));
    return r;
  }

  double number(const YAML::Node& node, const std::string& key) const {
    const std::string s = scalar(node, key);
    try {
      std::size_t end = 0;
      const double v = std::stod(s, &end);
      if (end == s.size() && std::isfinite(v) && node.Tag() != "!") return v;
    } catch (const std::exception&) {
    }
    model::throw_config_error(at(node, key), fmt::format("expected a finite number, got '{}'", s));
  }

  std::vector<NameRef> name_list(const YAML::Node& node, const std::string& key, std::size_t min_size,
                                 std::size_t max_size) const {
    if (!node.IsSequence()) model::throw_config_error(at(node, key), "expected a list [a, b, ...]");
    if (node.size() < min_size || node.size() > max_size) {
      model::throw_config_error(at(node, key),
                                min_size == max_size
                                    ? fmt::format("expected {} names, got {}", min_size, node.size())
                                    : fmt::format("expected {} to {} names, got {}", min_size, max_size, node.size()));
    }
    std::vector<NameRef> out;
    for (std::size_t i = 0; i < node.size(); ++i) {
      out.push_back(name_or_alternatives(node[i], fmt::format("{}[{}]", key, i)));
    }
    return out;
  }

  void read_source(const YAML::Node& node) {
    SourceSection s;
    m_.source_where = at(node, "source");
    if (node) {
      check_choice(node, "up_axis", {"y", "z"});
      check_choice(node, "height_from", {"head_top", "hip_height"});
      check_choice(node, "floor_from", {"calibration_frame", "lowest_in_motion", "stance_plane"});
      source_schema().load(node, s, file_, "source");
    }
    m_.length_unit_m = s.length_unit_m;
    m_.up_axis = s.up_axis == "z" ? UpAxis::kZ : UpAxis::kY;
    m_.calibration_frame = s.calibration_frame;
    m_.motion_start_frame = s.motion_start_frame;
    m_.height_from = s.height_from == "hip_height" ? HeightFrom::kHipHeight : HeightFrom::kHeadTop;
    m_.floor_from = s.floor_from == "lowest_in_motion" ? FloorFrom::kLowestInMotion
                    : s.floor_from == "stance_plane"   ? FloorFrom::kStancePlane
                                                       : FloorFrom::kCalibrationFrame;
  }

  // A value of `source.<key>` outside `choices`: the error names the closest choice (the schema, which checks the
  // same list, does not suggest one).
  void check_choice(const YAML::Node& node, const char* key, const std::vector<std::string>& choices) const {
    if (!node.IsMap()) return;  // the schema reports it
    const YAML::Node v = node[key];
    if (!v || !v.IsScalar()) return;
    if (std::find(choices.begin(), choices.end(), v.Scalar()) != choices.end()) return;
    model::throw_config_error(at(v, sub("source", key)),
                              fmt::format("value '{}' is not one of: {}{}", v.Scalar(), config::join_names(choices),
                                          config::did_you_mean(v.Scalar(), choices)));
  }

  void read_pose(const YAML::Node& node) {
    if (!node) {
      m_.calibration_pose_name = "n_pose";
      return;
    }
    check_keys(node, "calibration_pose", {"name"}, {"rotations"});
    m_.calibration_pose_name = scalar(node["name"], "calibration_pose.name");
    const YAML::Node& rot = node["rotations"];
    if (!rot) return;
    if (!rot.IsMap())
      model::throw_config_error(at(rot, "calibration_pose.rotations"), "expected a map of segment: {axis, angle_deg}");
    for (const auto& kv : rot) {
      const std::string seg = scalar(kv.first, "calibration_pose.rotations");
      const std::string key = "calibration_pose.rotations." + seg;
      check_keys(kv.second, key, {"axis", "angle_deg"}, {});
      const YAML::Node& ax = kv.second["axis"];
      if (!ax.IsSequence() || ax.size() != 3)
        model::throw_config_error(at(ax, key + ".axis"), "expected 3 values [x, y, z]");
      Eigen::Vector3d axis;
      for (std::size_t i = 0; i < 3; ++i) {
        axis[static_cast<Eigen::Index>(i)] = number(ax[i], fmt::format("{}.axis[{}]", key, i));
      }
      if (!(axis.norm() > 1e-9)) model::throw_config_error(at(ax, key + ".axis"), "the axis must not be zero");
      const double deg = number(kv.second["angle_deg"], key + ".angle_deg");
      if (std::abs(deg) > 360.0)
        model::throw_config_error(at(kv.second["angle_deg"], key + ".angle_deg"), "angle outside +-360 deg");
      m_.calibration_pose.push_back({{seg, {}, at(kv.first, key)}, axis.normalized(), deg * kDegToRad});
    }
  }

  void read_landmarks(const YAML::Node& node) {
    check_keys(node, "landmarks", {"floor", "hip_centres", "left", "right"}, {"head_top", "finger_tips"});
    if (node["head_top"]) m_.head_top = name_or_alternatives(node["head_top"], "landmarks.head_top");
    if (m_.height_from == HeightFrom::kHeadTop && m_.head_top.name.empty()) {
      model::throw_config_error(at(node, "landmarks.head_top"),
                                "missing key (required when source.height_from is head_top)");
    }
    m_.floor = name_list(node["floor"], "landmarks.floor", 1, 16);
    if (node["finger_tips"]) m_.finger_tips = name_list(node["finger_tips"], "landmarks.finger_tips", 2, 2);
    m_.hip_centres = name_list(node["hip_centres"], "landmarks.hip_centres", 1, 16);
    m_.left = name_list(node["left"], "landmarks.left", 1, 16);
    m_.right = name_list(node["right"], "landmarks.right", 1, 16);
  }

  void read_model_landmarks(const YAML::Node& node) {
    check_keys(node, "model_landmarks", {"floor"}, {"finger_tips"});
    m_.model_floor = name_list(node["floor"], "model_landmarks.floor", 1, 16);
    if (node["finger_tips"]) {
      m_.model_finger_tips = name_list(node["finger_tips"], "model_landmarks.finger_tips", 2, 2);
    }
    if (m_.model_finger_tips.size() != m_.finger_tips.size()) {
      model::throw_config_error(at(node, "model_landmarks.finger_tips"),
           "landmarks.finger_tips and model_landmarks.finger_tips must be given together");
    }
  }

  void read_segments(const YAML::Node& node) {
    m_.segments_where = at(node, "segments");
    if (!node.IsMap()) model::throw_config_error(m_.segments_where, "expected a map of model segment: source joint");
    for (const auto& kv : node) {
      SegmentSource s;
      s.segment = scalar(kv.first, "segments");
      const std::string key = "segments." + s.segment;
      s.where = at(kv.first, key);
      const auto dup = std::find_if(m_.segments.begin(), m_.segments.end(),
                                    [&](const SegmentSource& o) { return o.segment == s.segment; });
      if (dup != m_.segments.end())
        model::throw_config_error(s.where, fmt::format("duplicate key (first given on line {})", dup->where.line));
      const YAML::Node& v = kv.second;
      if (v.IsNull()) model::throw_config_error(s.where, "no value given");
      if (v.IsScalar()) {
        s.joint = name_ref(v, key);
      } else {
        check_keys(v, key, {"slerp", "fraction"}, {});
        const std::vector<NameRef> pair = name_list(v["slerp"], key + ".slerp", 2, 2);
        s.joint = pair[0];
        s.joint_b = pair[1];
        s.fraction = number(v["fraction"], key + ".fraction");
        if (s.fraction < 0.0 || s.fraction > 1.0) {
          model::throw_config_error(at(v["fraction"], key + ".fraction"),
                                    fmt::format("fraction {} outside [0, 1]", s.fraction));
        }
      }
      m_.segments.push_back(std::move(s));
    }
  }

  std::string file_;
  SkeletonMapping m_;
};

}  // namespace

io::BvhOptions SkeletonMapping::bvh_options() const {
  io::BvhOptions o;
  o.length_unit_m = length_unit_m;
  return o;
}

SkeletonMapping load_skeleton_mapping(const std::string& path) { return MappingReader(path).read(); }

std::string default_mapping_path(std::string_view name) {
  return std::string(KINETRACK_SOURCE_DIR) + "/models/mappings/" + std::string(name) + ".yaml";
}

Eigen::Matrix3d rotation_G_from_source(UpAxis up_axis) {
  Eigen::Matrix3d r = Eigen::Matrix3d::Identity();
  if (up_axis == UpAxis::kY) {
    r << 0, 0, 1,  // G.x = W.z
        1, 0, 0,   // G.y = W.x
        0, 1, 0;   // G.z = W.y
  }
  return r;
}

BoundMapping bind_mapping(const SkeletonMapping& mapping, const io::BvhClip& clip, const model::SkeletonModel& model) {
  std::vector<std::string> joint_names;
  for (const io::BvhJoint& j : clip.joints) joint_names.push_back(j.name);
  std::vector<std::string> segment_names;
  for (const model::Segment& s : model.segments()) segment_names.push_back(s.name);
  std::vector<std::string> landmark_names;
  for (const model::Landmark& l : model.landmarks()) landmark_names.push_back(l.name);

  const auto joint = [&](const NameRef& r) {
    int j = clip.find(r.name);
    for (std::size_t a = 0; j < 0 && a < r.alternatives.size(); ++a) j = clip.find(r.alternatives[a]);
    if (j < 0) {
      std::string names = "'" + r.name + "'";
      for (const std::string& a : r.alternatives) names += " or '" + a + "'";
      model::throw_config_error(r.where, fmt::format("joint {} is not in the BVH '{}'{}", names, clip.source,
                                config::did_you_mean(r.name, joint_names)));
    }
    return j;
  };
  const auto joints = [&](const std::vector<NameRef>& refs) {
    std::vector<int> out;
    for (const NameRef& r : refs) out.push_back(joint(r));
    return out;
  };
  const auto segment = [&](const NameRef& r) {
    const auto s = model.find_segment(r.name);
    if (!s) {
      model::throw_config_error(r.where, fmt::format("segment '{}' is not in the model '{}'{}", r.name, model.name(),
                                config::did_you_mean(r.name, segment_names)));
    }
    return *s;
  };
  const auto landmarks = [&](const std::vector<NameRef>& refs) {
    std::vector<model::LandmarkIndex> out;
    for (const NameRef& r : refs) {
      const auto l = model.find_landmark(r.name);
      if (!l) {
        model::throw_config_error(r.where, fmt::format("landmark '{}' is not in the model '{}'{}", r.name, model.name(),
                                  config::did_you_mean(r.name, landmark_names)));
      }
      out.push_back(*l);
    }
    return out;
  };

  BoundMapping b;
  b.segments.assign(static_cast<std::size_t>(model.segment_count()), {});
  std::vector<bool> mapped(static_cast<std::size_t>(model.segment_count()), false);
  for (const SegmentSource& s : mapping.segments) {
    const model::SegmentIndex i = segment({s.segment, {}, s.where});
    BoundSegmentSource& out = b.segments[i.slot()];
    out.joint = joint(s.joint);
    if (!s.joint_b.name.empty()) out.joint_b = joint(s.joint_b);
    out.fraction = s.fraction;
    mapped[i.slot()] = true;
  }
  std::vector<std::string> missing;
  for (std::size_t i = 0; i < mapped.size(); ++i) {
    if (!mapped[i]) missing.push_back(segment_names[i]);
  }
  if (!missing.empty()) {
    model::throw_config_error(mapping.segments_where,
                              fmt::format("no source for the model segment(s) {} (every segment of '{}' needs one)",
                                          config::join_names(missing), model.name()));
  }
  const BoundSegmentSource& root = b.segments.front();
  if (root.joint_b >= 0) {
    const auto it = std::find_if(mapping.segments.begin(), mapping.segments.end(),
                                 [&](const SegmentSource& s) { return s.segment == segment_names.front(); });
    model::throw_config_error(it->where,
                              fmt::format("the root segment '{}' must map to one joint (its position places the model)",
                                          segment_names.front()));
  }
  b.root_joint = root.joint;
  if (!mapping.head_top.name.empty()) b.head_top = joint(mapping.head_top);
  b.floor = joints(mapping.floor);
  b.finger_tips = joints(mapping.finger_tips);
  b.hip_centres = joints(mapping.hip_centres);
  b.left = joints(mapping.left);
  b.right = joints(mapping.right);
  b.model_floor = landmarks(mapping.model_floor);
  b.model_finger_tips = landmarks(mapping.model_finger_tips);
  for (const PoseRotation& r : mapping.calibration_pose) {
    const model::SegmentIndex i = segment(r.segment);
    b.calibration_pose.emplace_back(i, Eigen::Quaterniond(Eigen::AngleAxisd(r.angle_rad, r.axis_B)));
  }

  const int frames = clip.frame_count();
  if (mapping.calibration_frame >= frames) {
    model::throw_config_error(
        {mapping.source_where.file, mapping.source_where.line, mapping.source_where.column, "source.calibration_frame"},
        fmt::format("calibration frame {} is past the end of '{}' ({} frames)", mapping.calibration_frame, clip.source,
                    frames));
  }
  const int motion = frames - mapping.motion_start_frame;
  if (motion < kMinSplineSamples) {
    throw std::invalid_argument(fmt::format(
        "{}: {} frames from the motion start frame {} ({} in all); the truth needs at least {}", clip.source,
        std::max(motion, 0), mapping.motion_start_frame, frames, kMinSplineSamples));
  }
  return b;
}

}  // namespace kt::sim
