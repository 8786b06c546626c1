#include "sim/suit/yaml_read.h"

#include <fmt/format.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <utility>

namespace kt::sim::suit_yaml {
namespace {

std::string describe(const YAML::Node& v) {
  if (!v.IsDefined()) return "nothing";
  if (v.IsNull()) return "no value";
  if (v.IsSequence()) return fmt::format("a sequence of {}", v.size());
  if (v.IsMap()) return "a map";
  std::string s = v.Scalar();
  if (s.size() > 40) s = s.substr(0, 37) + "...";
  return fmt::format("'{}'", s);
}

bool is_quoted(const YAML::Node& v) { return v.Tag() == "!"; }

}  // namespace

void fail(const std::string& file, const YAML::Node& at, const std::string& key, const std::string& message) {
  const YAML::Mark m = at.IsDefined() ? at.Mark() : YAML::Mark::null_mark();
  if (m.is_null()) throw config::ConfigError(file, 0, 0, key, message);
  throw config::ConfigError(file, m.line + 1, m.column + 1, key, message);
}

void check_map(const std::string& file, const YAML::Node& node, const std::string& prefix,
               const std::vector<std::string>& known) {
  if (!node.IsMap()) fail(file, node, prefix, fmt::format("expected a map of key: value, got {}", describe(node)));
  std::vector<std::pair<std::string, int>> seen;
  for (const auto& kv : node) {
    const YAML::Node& k = kv.first;
    if (!k.IsScalar()) fail(file, k, prefix, fmt::format("a key must be a plain name, got {}", describe(k)));
    const std::string& name = k.Scalar();
    const std::string key = prefix.empty() ? name : prefix + "." + name;
    const auto dup = std::find_if(seen.begin(), seen.end(), [&](const auto& s) { return s.first == name; });
    if (dup != seen.end()) fail(file, k, key, fmt::format("duplicate key (first given on line {})", dup->second));
    seen.emplace_back(name, k.Mark().line + 1);
    if (std::find(known.begin(), known.end(), name) == known.end()) {
      const std::string where = prefix.empty() ? "" : fmt::format(" in '{}'", prefix);
      fail(file, k, key,
           fmt::format("unknown key{} (known keys{}: {})", config::did_you_mean(name, known), where, config::join_names(known)));
    }
    if (kv.second.IsNull()) fail(file, k, key, "no value given (remove the key to keep the default)");
  }
}

YAML::Node key_node(const YAML::Node& node, const std::string& name) {
  for (const auto& kv : node) {
    if (kv.first.IsScalar() && kv.first.Scalar() == name) return kv.first;
  }
  return YAML::Node(YAML::NodeType::Undefined);
}

double read_double(const std::string& file, const YAML::Node& v, const std::string& key, const std::string& unit,
                   double min, double max) {
  if (!v.IsScalar()) fail(file, v, key, fmt::format("expected a number, got {}", describe(v)));
  if (is_quoted(v)) fail(file, v, key, fmt::format("expected a number, got {} (remove the quotes)", describe(v)));
  const std::string& text = v.Scalar();
  errno = 0;
  char* end = nullptr;
  const double d = std::strtod(text.c_str(), &end);
  if (text.empty() || end != text.c_str() + text.size() || errno == ERANGE) {
    fail(file, v, key, fmt::format("expected a number, got {}", describe(v)));
  }
  if (!std::isfinite(d)) fail(file, v, key, fmt::format("value {} is not a finite number", text));
  const std::string u = unit.empty() ? "" : fmt::format(" (unit {})", unit);
  if (d < min) fail(file, v, key, fmt::format("value {} is below the minimum {}{}", text, min, u));
  if (d > max) fail(file, v, key, fmt::format("value {} is above the maximum {}{}", text, max, u));
  return d;
}

std::string read_string(const std::string& file, const YAML::Node& v, const std::string& key) {
  if (!v.IsScalar()) fail(file, v, key, fmt::format("expected a name, got {}", describe(v)));
  return v.Scalar();
}

Eigen::Vector3d read_vector3(const std::string& file, const YAML::Node& v, const std::string& key,
                             const std::string& unit) {
  if (!v.IsSequence() || v.size() != 3) {
    fail(file, v, key, fmt::format("expected a sequence [x, y, z], got {}", describe(v)));
  }
  Eigen::Vector3d out;
  for (std::size_t i = 0; i < 3; ++i) {
    out[static_cast<Eigen::Index>(i)] = read_double(file, v[i], fmt::format("{}[{}]", key, i), unit, -1e300, 1e300);
  }
  return out;
}

Eigen::Vector2d read_vector2(const std::string& file, const YAML::Node& v, const std::string& key,
                             const std::string& unit) {
  if (!v.IsSequence() || v.size() != 2) {
    fail(file, v, key, fmt::format("expected a sequence [x, y], got {}", describe(v)));
  }
  Eigen::Vector2d out;
  for (std::size_t i = 0; i < 2; ++i) {
    out[static_cast<Eigen::Index>(i)] = read_double(file, v[i], fmt::format("{}[{}]", key, i), unit, -1e300, 1e300);
  }
  return out;
}

}  // namespace kt::sim::suit_yaml
