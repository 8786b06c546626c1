#pragma once
// YAML configuration: typed parameter schemas with defaults, units, ranges, and errors that name the file and line.
//
// A parameter struct is a plain struct whose in-class initialisers are its defaults. One Schema<T> next to it
// lists each field once, with its YAML key, unit, doc line and valid range. That single list drives all three uses:
//   - load():     YAML map -> struct. Keys present override; absent keys keep their current value.
//   - dump():     struct -> YAML, one "# unit; default; range; doc" comment per key. The output loads back unchanged.
//   - validate(): checks a struct built in code against the same ranges and enums.
//
//   struct AhrsParams { double gyr_noise_density = 0.005; int init_samples = 100; };
//   const kt::config::Schema<AhrsParams>& ahrs_schema() {
//     static const auto s = kt::config::Schema<AhrsParams>("AHRS parameters")
//         .add("gyr_noise_density", &AhrsParams::gyr_noise_density, "rad/s/sqrt(Hz)", "gyro white noise", {0.0})
//         .add("init_samples", &AhrsParams::init_samples, "samples", "samples averaged at start", {1, 10000});
//     return s;
//   }
//   AhrsParams p;  // defaults
//   ahrs_schema().load(kt::config::load_file(path), p, path);
//
// YAML rules (docs/configuration_format.md): double accepts an integer or decimal literal and rejects .nan/.inf and
// quoted numbers; int rejects 1.5; bool accepts only true/false; `key:` with no value is an error, not a default;
// duplicate keys are an error. Bad user input throws ConfigError. A bad schema (a programming error) throws
// std::invalid_argument when the schema is built.
#include <Eigen/Core>
#include <yaml-cpp/yaml.h>

#include <functional>
#include <limits>
#include <memory>
#include <ostream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace kt::config {

// Bad user input in a configuration file. what() reads
//   "config.yaml:12:5: ahrs.gyr_noise_density: value -1 is below the minimum 0 (unit rad/s/sqrt(Hz))"
// and omits the parts that are unknown (line 0, empty key).
class ConfigError : public std::runtime_error {
 public:
  ConfigError(std::string file, int line, int column, std::string key, std::string message);
  const std::string& file() const { return file_; }
  int line() const { return line_; }      // 1-based; 0 if unknown
  int column() const { return column_; }  // 1-based; 0 if unknown
  const std::string& key() const { return key_; }  // dotted path, e.g. "ahrs.gyr_noise_density"; may be empty
  const std::string& message() const { return message_; }  // what() without the "file:line:col: key: " prefix

 private:
  std::string file_;
  int line_ = 0;
  int column_ = 0;
  std::string key_;
  std::string message_;
};

// Inclusive bounds of a numeric parameter (each component of a vector). Bounds are finite or +-inf, never NaN.
struct Range {
  double min = -std::numeric_limits<double>::infinity();
  double max = std::numeric_limits<double>::infinity();
};

// The candidate closest to `name` by edit distance, or "" when none is close (at most max(2, |name|/3) edits):
// the "did you mean" of every error message about a misspelt key or name.
std::string closest_match(std::string_view name, const std::vector<std::string>& candidates);
// The same as a message tail: "; did you mean 'x'?", or "" when nothing is close.
std::string did_you_mean(std::string_view name, const std::vector<std::string>& candidates);
// Names joined by ", " (for "valid names: a, b, c" in messages).
std::string join_names(const std::vector<std::string>& names);

// Parses a whole YAML text with one document (syntax error -> ConfigError with the file, line and column). The
// document must be a map; an empty file or one with only comments is an error (write `{}` for "all defaults").
YAML::Node load_file(const std::string& path);
// The same for text in memory; `name` stands in for the file name in errors.
YAML::Node load_string(const std::string& text, const std::string& name);

namespace detail {

enum class Kind { kDouble, kInt, kBool, kString, kVector3, kSection };

class SchemaCore;

// One parameter, type-erased: `locate` maps the address of the struct to the address of this member.
struct Field {
  Kind kind = Kind::kDouble;
  std::string key;
  std::string unit;
  std::string doc;
  Range range;
  std::vector<std::string> allowed;        // kString: allowed values, empty = any
  std::function<void*(void*)> locate;
  std::shared_ptr<const SchemaCore> sub;  // kSection: the nested schema (a snapshot taken by add_section)
};

// The untyped work behind Schema<T> (config.cpp). Struct pointers are the T* that the fields' `locate` expects.
class SchemaCore {
 public:
  explicit SchemaCore(std::string name) : name_(std::move(name)) {}
  void add(Field f);
  const std::string& name() const { return name_; }
  const std::vector<Field>& fields() const { return fields_; }
  void load(const YAML::Node& node, void* out, const std::string& file, const std::string& prefix) const;
  void dump(const void* value, const void* defaults, std::ostream& os, int indent) const;
  std::string validate(const void* value, const std::string& prefix) const;

 private:
  std::string name_;
  std::vector<Field> fields_;
};

}  // namespace detail

// Describes a default-constructible parameter struct T. T{} supplies the defaults shown by dump(). Keys are
// snake_case and unique within a schema. Copyable; add_section() copies the sub-schema as it is at that moment.
template <class T>
class Schema {
 public:
  // `name_for_docs` heads the dump ("# AHRS parameters").
  explicit Schema(std::string name_for_docs) : core_(std::move(name_for_docs)) {}

  // A finite double in `r`. YAML: 0.5, 1e-3 or an integer.
  Schema& add(std::string key, double T::*m, std::string unit, std::string doc, Range r = {}) {
    return add_field(detail::Kind::kDouble, std::move(key), m, std::move(unit), std::move(doc), r);
  }
  // An int in `r`. YAML: an integer literal; 1.5 or 1e3 is an error.
  Schema& add(std::string key, int T::*m, std::string unit, std::string doc, Range r = {}) {
    return add_field(detail::Kind::kInt, std::move(key), m, std::move(unit), std::move(doc), r);
  }
  // YAML: exactly true or false.
  Schema& add(std::string key, bool T::*m, std::string doc) {
    return add_field(detail::Kind::kBool, std::move(key), m, "", std::move(doc), {});
  }
  // Any scalar text, or one of `allowed` (an enum) when it is not empty.
  Schema& add(std::string key, std::string T::*m, std::string doc, std::vector<std::string> allowed = {}) {
    return add_field(detail::Kind::kString, std::move(key), m, "", std::move(doc), {}, std::move(allowed));
  }
  // Three finite components, each in `r`. YAML: [x, y, z].
  Schema& add(std::string key, Eigen::Vector3d T::*m, std::string unit, std::string doc, Range r = {}) {
    return add_field(detail::Kind::kVector3, std::move(key), m, std::move(unit), std::move(doc), r);
  }
  // A nested map `key:` read by `sub`, reported with dotted keys ("key.sub_key").
  template <class Sub>
  Schema& add_section(std::string key, Sub T::*m, const Schema<Sub>& sub, std::string doc) {
    detail::Field f = make_field(detail::Kind::kSection, std::move(key), m, "", std::move(doc), {}, {});
    f.sub = std::make_shared<const detail::SchemaCore>(sub.core_);
    core_.add(std::move(f));
    return *this;
  }

  // Reads the YAML map `node` into `out`: present keys override, absent keys keep out's values. An undefined node
  // (node["absent"] of a const node) changes nothing; a null or non-map node is an error. `prefix` ("ahrs") is
  // prepended to keys in errors. Throws ConfigError on an unknown or duplicate key, a wrong type, a non-finite
  // number, an out-of-range value or a value outside an enum. On error, `out` may be partly updated.
  void load(const YAML::Node& node, T& out, const std::string& file, const std::string& prefix = "") const {
    core_.load(node, &out, file, prefix);
  }
  // Writes `value` as YAML, each key with "# <unit>; default <T{} value>; <range>; <doc>", sections indented by 2
  // more spaces. `indent` > 0 emits only the indented keys (to nest under a key the caller writes); 0 adds a
  // "# <name>" heading.
  void dump(const T& value, std::ostream& os, int indent = 0) const {
    const T defaults{};
    core_.dump(&value, &defaults, os, indent);
  }
  // Checks a struct built in code: the first problem as "key: message" (dotted key), or "" when valid.
  std::string validate(const T& value) const { return core_.validate(&value, ""); }

  const std::string& name() const { return core_.name(); }

 private:
  template <class U>
  friend class Schema;

  template <class M>
  static detail::Field make_field(detail::Kind kind, std::string key, M T::*m, std::string unit, std::string doc,
                                  Range r, std::vector<std::string> allowed) {
    detail::Field f;
    f.kind = kind;
    f.key = std::move(key);
    f.unit = std::move(unit);
    f.doc = std::move(doc);
    f.range = r;
    f.allowed = std::move(allowed);
    f.locate = [m](void* obj) -> void* { return &(static_cast<T*>(obj)->*m); };
    return f;
  }
  template <class M>
  Schema& add_field(detail::Kind kind, std::string key, M T::*m, std::string unit, std::string doc, Range r,
                    std::vector<std::string> allowed = {}) {
    core_.add(make_field(kind, std::move(key), m, std::move(unit), std::move(doc), r, std::move(allowed)));
    return *this;
  }

  detail::SchemaCore core_;
};

}  // namespace kt::config
