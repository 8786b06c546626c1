#pragma once
// Internal helpers of sim/suit/ for the parts of the suit and scene files that a config::Schema cannot describe
// (maps keyed by site names, typed lists, a key that is either a name or a list). Every error is a
// config::ConfigError naming file:line:column and the dotted key, with a did-you-mean from config::closest_match,
// in the same words as the schema loader (config/config.h).
#include <Eigen/Core>
#include <yaml-cpp/yaml.h>

#include <string>
#include <vector>

#include "config/config.h"

namespace kt::sim::suit_yaml {

// Throws ConfigError at the node's mark (line 0 when the node has none).
[[noreturn]] void fail(const std::string& file, const YAML::Node& at, const std::string& key,
                       const std::string& message);

// `node` must be a map whose keys are all in `known`: an unknown key (with did-you-mean and the known keys), a
// duplicate key, a non-scalar key or a key without a value is an error. `prefix` is the dotted path of the map
// ("mounting"; "" for the top level). `section` names the map in messages when it is not a map.
void check_map(const std::string& file, const YAML::Node& node, const std::string& prefix,
               const std::vector<std::string>& known);

// The key node of `name` in the map `node` (for errors about a whole value); an undefined node when absent.
YAML::Node key_node(const YAML::Node& node, const std::string& name);

// Scalars. A double is an unquoted finite number in [min, max]; `unit` appears in range errors.
double read_double(const std::string& file, const YAML::Node& v, const std::string& key, const std::string& unit,
                   double min, double max);
std::string read_string(const std::string& file, const YAML::Node& v, const std::string& key);
// [x, y, z], three finite numbers.
Eigen::Vector3d read_vector3(const std::string& file, const YAML::Node& v, const std::string& key,
                             const std::string& unit);
// [x, y], two finite numbers.
Eigen::Vector2d read_vector2(const std::string& file, const YAML::Node& v, const std::string& key,
                             const std::string& unit);
// "; did you mean 'x'?" or "".
using config::did_you_mean;  // config/config.h

}  // namespace kt::sim::suit_yaml
