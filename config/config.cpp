#include "config/config.h"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string_view>
#include <system_error>

namespace kt::config {
namespace {

using detail::Field;
using detail::Kind;

std::string compose_what(const std::string& file, int line, int column, const std::string& key,
                         const std::string& message) {
  std::string s = file;
  if (line > 0) {
    s += fmt::format(":{}", line);
    if (column > 0) s += fmt::format(":{}", column);
  }
  s += ": ";
  if (!key.empty()) s += key + ": ";
  return s + message;
}

// ---- describing and formatting --------------------------------------------------------------------------------------

std::string truncated(const std::string& s) {
  constexpr std::size_t kMaxShown = 40;
  return s.size() <= kMaxShown ? s : s.substr(0, kMaxShown) + "...";
}

bool is_quoted(const YAML::Node& n) { return n.Tag() == "!"; }

// "a map", "null", "'abc'", "the quoted string \"1.5\"": what the user wrote, for "expected X, got Y".
std::string describe(const YAML::Node& n) {
  switch (n.Type()) {
    case YAML::NodeType::Null:
      return "null";
    case YAML::NodeType::Scalar:
      return is_quoted(n) ? fmt::format("the quoted string \"{}\"", truncated(n.Scalar()))
                          : fmt::format("'{}'", truncated(n.Scalar()));
    case YAML::NodeType::Sequence:
      return fmt::format("a sequence of {} element{}", n.size(), n.size() == 1 ? "" : "s");
    case YAML::NodeType::Map:
      return "a map";
    case YAML::NodeType::Undefined:
      break;
  }
  return "nothing";
}

// Shortest text that parses back to the same double, always with a '.' or an exponent so it reads as a float.
std::string yaml_double(double v) {
  if (std::isnan(v)) return ".nan";
  if (std::isinf(v)) return v > 0 ? ".inf" : "-.inf";
  std::string s = fmt::format("{}", v);
  if (s.find_first_of(".eE") == std::string::npos) s += ".0";
  return s;
}

// Plain when that is unambiguous, otherwise double-quoted with escapes.
std::string yaml_string(const std::string& s) {
  const auto plain_char = [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) != 0 || c == '_' || c == '-' || c == '.' || c == '/' ||
           c == '+';
  };
  const bool plain = !s.empty() &&
                     (std::isalnum(static_cast<unsigned char>(s.front())) != 0 || s.front() == '_' ||
                      s.front() == '/' || s.front() == '.') &&
                     std::all_of(s.begin(), s.end(), plain_char) && s != "null" && s != "Null" && s != "NULL";
  if (plain) return s;
  std::string out = "\"";
  for (const char c : s) {
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\t': out += "\\t"; break;
      case '\r': out += "\\r"; break;
      default:
        if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) {
          out += fmt::format("\\x{:02x}", static_cast<unsigned>(static_cast<unsigned char>(c)));
        } else {
          out += c;
        }
    }
  }
  return out + "\"";
}

std::string yaml_vector3(const Eigen::Vector3d& v) {
  return fmt::format("[{}, {}, {}]", yaml_double(v.x()), yaml_double(v.y()), yaml_double(v.z()));
}

std::string join(const std::vector<std::string>& items, std::string_view sep) {
  std::string s;
  for (std::size_t i = 0; i < items.size(); ++i) s += (i ? std::string(sep) : "") + items[i];
  return s;
}

// The member of struct `obj` that `f` describes (dump and validate only read it).
const void* member(const Field& f, const void* obj) { return f.locate(const_cast<void*>(obj)); }

// The value of a non-section field as YAML text.
std::string yaml_value(const Field& f, const void* m) {
  switch (f.kind) {
    case Kind::kDouble: return yaml_double(*static_cast<const double*>(m));
    case Kind::kInt: return fmt::format("{}", *static_cast<const int*>(m));
    case Kind::kBool: return *static_cast<const bool*>(m) ? "true" : "false";
    case Kind::kString: return yaml_string(*static_cast<const std::string*>(m));
    case Kind::kVector3: return yaml_vector3(*static_cast<const Eigen::Vector3d*>(m));
    case Kind::kSection: break;
  }
  return "";
}

std::string range_text(const Range& r) {
  const bool has_min = std::isfinite(r.min);
  const bool has_max = std::isfinite(r.max);
  if (has_min && has_max) return fmt::format("range [{}, {}]", r.min, r.max);
  if (has_min) return fmt::format("range >= {}", r.min);
  if (has_max) return fmt::format("range <= {}", r.max);
  return "";
}

// "# <unit>; default <d>; <range or enum>; <doc>" without the "# ".
std::string comment(const Field& f, const void* default_member) {
  std::vector<std::string> parts;
  if (!f.unit.empty()) parts.push_back(f.unit);
  parts.push_back("default " + yaml_value(f, default_member));
  if (!f.allowed.empty()) parts.push_back("one of " + join(f.allowed, "|"));
  if (f.kind != Kind::kBool && f.kind != Kind::kString) {
    std::string r = range_text(f.range);
    if (!r.empty()) parts.push_back(std::move(r));
  }
  parts.push_back(f.doc);
  return join(parts, "; ");
}

// ---- checks shared by load() and validate() -------------------------------------------------------------------------

std::string unit_suffix(const Field& f) { return f.unit.empty() ? "" : fmt::format(" (unit {})", f.unit); }

// "" when `v` is finite and inside f.range; otherwise the problem.
std::string check_number(const Field& f, double v) {
  if (!std::isfinite(v)) return fmt::format("value {} is not a finite number", yaml_double(v));
  if (v < f.range.min) return fmt::format("value {} is below the minimum {}{}", v, f.range.min, unit_suffix(f));
  if (v > f.range.max) return fmt::format("value {} is above the maximum {}{}", v, f.range.max, unit_suffix(f));
  return "";
}

std::string check_allowed(const Field& f, const std::string& v) {
  if (f.allowed.empty() || std::find(f.allowed.begin(), f.allowed.end(), v) != f.allowed.end()) return "";
  return fmt::format("value '{}' is not one of: {}", v, join(f.allowed, ", "));
}

// ---- parsing scalars ------------------------------------------------------------------------------------------------

enum class Parse { kOk, kInvalid, kOutOfRange };

// Strips one leading '+' (YAML allows it, from_chars does not); rejects "+-1".
bool strip_plus(std::string_view& s) {
  if (!s.empty() && s.front() == '+') {
    s.remove_prefix(1);
    if (s.empty() || s.front() == '-' || s.front() == '+') return false;
  }
  return !s.empty();
}

Parse parse_double(std::string_view s, double& out) {
  if (!strip_plus(s)) return Parse::kInvalid;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), out, std::chars_format::general);
  if (ec == std::errc::result_out_of_range) return Parse::kOutOfRange;
  return ec == std::errc() && end == s.data() + s.size() ? Parse::kOk : Parse::kInvalid;
}

Parse parse_int(std::string_view s, int& out) {
  if (!strip_plus(s)) return Parse::kInvalid;
  long long v = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v, 10);
  if (ec == std::errc::result_out_of_range) return Parse::kOutOfRange;
  if (ec != std::errc() || end != s.data() + s.size()) return Parse::kInvalid;
  if (v < std::numeric_limits<int>::min() || v > std::numeric_limits<int>::max()) return Parse::kOutOfRange;
  out = static_cast<int>(v);
  return Parse::kOk;
}

bool is_yaml_non_finite(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s == ".inf" || s == "+.inf" || s == "-.inf" || s == ".nan";
}

// ---- loading --------------------------------------------------------------------------------------------------------

class Loader {
 public:
  explicit Loader(const std::string& file) : file_(file) {}

  [[noreturn]] void fail(const YAML::Node& at, const std::string& key, const std::string& message) const {
    const YAML::Mark m = at.Mark();
    if (m.is_null()) throw ConfigError(file_, 0, 0, key, message);
    throw ConfigError(file_, m.line + 1, m.column + 1, key, message);
  }

  // A scalar the user may give for a number or a bool: plain, or with a YAML core tag (!!float 3).
  void require_unquoted(const YAML::Node& v, const std::string& key, const char* expected) const {
    const std::string& tag = v.Tag();
    if (tag == "?" || tag == "tag:yaml.org,2002:int" || tag == "tag:yaml.org,2002:float" ||
        tag == "tag:yaml.org,2002:bool") {
      return;
    }
    if (is_quoted(v)) fail(v, key, fmt::format("expected {}, got {} (remove the quotes)", expected, describe(v)));
    fail(v, key, fmt::format("expected {}, got '{}' with the tag {}", expected, truncated(v.Scalar()), tag));
  }

  double read_double(const Field& f, const YAML::Node& v, const std::string& key) const {
    constexpr const char* kExpected = "a number";
    if (!v.IsScalar()) fail(v, key, fmt::format("expected {}, got {}", kExpected, describe(v)));
    require_unquoted(v, key, kExpected);
    const std::string& text = v.Scalar();
    if (is_yaml_non_finite(text)) fail(v, key, fmt::format("value {} is not a finite number", text));
    double d = 0.0;
    switch (parse_double(text, d)) {
      case Parse::kOk: break;
      case Parse::kOutOfRange: fail(v, key, fmt::format("value {} is out of the range of a double", truncated(text)));
      case Parse::kInvalid: fail(v, key, fmt::format("expected {}, got {}", kExpected, describe(v)));
    }
    if (std::string problem = check_number(f, d); !problem.empty()) fail(v, key, problem);
    return d;
  }

  int read_int(const Field& f, const YAML::Node& v, const std::string& key) const {
    constexpr const char* kExpected = "an integer";
    require_unquoted(v, key, kExpected);
    int i = 0;
    switch (parse_int(v.Scalar(), i)) {
      case Parse::kOk: break;
      case Parse::kOutOfRange: fail(v, key, fmt::format("value {} does not fit in an int", truncated(v.Scalar())));
      case Parse::kInvalid: fail(v, key, fmt::format("expected {}, got {}", kExpected, describe(v)));
    }
    if (std::string problem = check_number(f, i); !problem.empty()) fail(v, key, problem);
    return i;
  }

  bool read_bool(const YAML::Node& v, const std::string& key) const {
    constexpr const char* kExpected = "true or false";
    require_unquoted(v, key, kExpected);
    if (v.Scalar() == "true") return true;
    if (v.Scalar() == "false") return false;
    fail(v, key, fmt::format("expected {}, got {} (only lower-case true and false are accepted)", kExpected,
                             describe(v)));
  }

  // `k` is the key node: the line of errors about the value as a whole (a null value has no useful mark).
  void read_field(const Field& f, const YAML::Node& k, const YAML::Node& v, void* m, const std::string& key) const {
    if (v.IsNull()) fail(k, key, "no value given (remove the key to keep the default)");
    switch (f.kind) {
      case Kind::kSection:
        if (!v.IsMap()) fail(k, key, fmt::format("expected a section (a map of key: value), got {}", describe(v)));
        load(*f.sub, v, m, key + ".");
        return;
      case Kind::kVector3: {
        if (!v.IsSequence()) fail(k, key, fmt::format("expected a sequence [x, y, z], got {}", describe(v)));
        if (v.size() != 3) fail(k, key, fmt::format("expected 3 numbers [x, y, z], got {}", describe(v)));
        Eigen::Vector3d xyz;
        for (std::size_t i = 0; i < 3; ++i) {
          xyz[static_cast<Eigen::Index>(i)] = read_double(f, v[i], fmt::format("{}[{}]", key, i));
        }
        *static_cast<Eigen::Vector3d*>(m) = xyz;
        return;
      }
      default:
        break;
    }
    if (!v.IsScalar()) {
      const char* expected =
          f.kind == Kind::kString ? "a string" : f.kind == Kind::kBool ? "true or false" : "a number";
      fail(k, key, fmt::format("expected {}, got {}", expected, describe(v)));
    }
    switch (f.kind) {
      case Kind::kDouble: *static_cast<double*>(m) = read_double(f, v, key); return;
      case Kind::kInt: *static_cast<int*>(m) = read_int(f, v, key); return;
      case Kind::kBool: *static_cast<bool*>(m) = read_bool(v, key); return;
      case Kind::kString: {
        if (std::string problem = check_allowed(f, v.Scalar()); !problem.empty()) fail(v, key, problem);
        *static_cast<std::string*>(m) = v.Scalar();
        return;
      }
      default: return;
    }
  }

  void load(const detail::SchemaCore& schema, const YAML::Node& node, void* out, const std::string& prefix) const {
    if (!node.IsDefined()) return;
    if (!node.IsMap()) {
      const std::string section = prefix.empty() ? "" : prefix.substr(0, prefix.size() - 1);
      fail(node, section, fmt::format("expected a map of key: value, got {}", describe(node)));
    }
    std::vector<std::pair<std::string, YAML::Mark>> seen;
    for (const auto& pair : node) {  // by value: it->first would point into a temporary proxy
      const YAML::Node& k = pair.first;
      const YAML::Node& v = pair.second;
      if (!k.IsScalar()) fail(k, prefix, fmt::format("a key must be a plain name, got {}", describe(k)));
      const std::string& name = k.Scalar();
      const std::string key = prefix + name;
      const auto dup = std::find_if(seen.begin(), seen.end(), [&](const auto& s) { return s.first == name; });
      if (dup != seen.end()) {
        fail(k, key, fmt::format("duplicate key (first given on line {})", dup->second.line + 1));
      }
      seen.emplace_back(name, k.Mark());
      const auto& fields = schema.fields();
      const auto f = std::find_if(fields.begin(), fields.end(), [&](const Field& x) { return x.key == name; });
      if (f == fields.end()) fail(k, key, unknown_key_message(schema, name, prefix));
      read_field(*f, k, v, f->locate(out), key);
    }
  }

 private:
  static std::string unknown_key_message(const detail::SchemaCore& schema, const std::string& name,
                                         const std::string& prefix) {
    std::vector<std::string> keys;
    for (const Field& f : schema.fields()) keys.push_back(f.key);
    const std::string best = closest_match(name, keys);
    std::string s = "unknown key";
    if (!best.empty()) s += fmt::format("; did you mean '{}'?", best);
    const std::string where = prefix.empty() ? "" : fmt::format(" in '{}'", prefix.substr(0, prefix.size() - 1));
    if (keys.empty()) return s + fmt::format(" (no keys are accepted{})", where);
    return s + fmt::format(" (known keys{}: {})", where, join(keys, ", "));
  }

  const std::string& file_;
};

bool is_snake_case(const std::string& key) {
  if (key.empty() || key.front() < 'a' || key.front() > 'z') return false;
  return std::all_of(key.begin(), key.end(),
                     [](char c) { return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_'; });
}

}  // namespace

ConfigError::ConfigError(std::string file, int line, int column, std::string key, std::string message)
    : std::runtime_error(compose_what(file, line, column, key, message)),
      file_(std::move(file)),
      line_(line),
      column_(column),
      key_(std::move(key)),
      message_(std::move(message)) {}

YAML::Node load_string(const std::string& text, const std::string& name) {
  std::vector<YAML::Node> docs;
  try {
    docs = YAML::LoadAll(text);
  } catch (const YAML::Exception& e) {
    const bool known = !e.mark.is_null();
    throw ConfigError(name, known ? e.mark.line + 1 : 0, known ? e.mark.column + 1 : 0, "",
                      "YAML syntax error: " + e.msg);
  }
  if (docs.empty() || (docs.size() == 1 && docs.front().IsNull())) {
    throw ConfigError(name, 0, 0, "",
                      "the file is empty; expected a map of key: value (write {} to keep every default)");
  }
  if (docs.size() > 1) {
    const YAML::Mark m = docs[1].Mark();
    throw ConfigError(name, m.is_null() ? 0 : m.line + 1, 0, "",
                      fmt::format("found {} YAML documents (separated by ---); expected one", docs.size()));
  }
  const YAML::Node& root = docs.front();
  if (!root.IsMap()) {
    const YAML::Mark m = root.Mark();
    throw ConfigError(name, m.is_null() ? 0 : m.line + 1, m.is_null() ? 0 : m.column + 1, "",
                      fmt::format("the top level must be a map of key: value, got {}", describe(root)));
  }
  return root;
}

YAML::Node load_file(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw ConfigError(path, 0, 0, "", "file not found");
  if (std::filesystem::is_directory(path, ec)) throw ConfigError(path, 0, 0, "", "is a directory, not a file");
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  if (in) text << in.rdbuf();
  if (!in || in.bad()) throw ConfigError(path, 0, 0, "", "cannot read the file");
  return load_string(text.str(), path);
}

namespace detail {

void SchemaCore::add(Field f) {
  const auto bad = [&](const std::string& why) {
    return std::invalid_argument(fmt::format("config schema '{}': key '{}': {}", name_, f.key, why));
  };
  if (!is_snake_case(f.key)) throw bad("a key must be snake_case ([a-z][a-z0-9_]*)");
  for (const Field& g : fields_) {
    if (g.key == f.key) throw bad("added twice");
  }
  if (!f.locate) throw bad("no member");
  if (f.kind == Kind::kSection && !f.sub) throw bad("a section needs a schema");
  if (f.kind != Kind::kSection && f.doc.empty()) throw bad("every parameter needs a doc line");
  const bool numeric = f.kind == Kind::kDouble || f.kind == Kind::kInt || f.kind == Kind::kVector3;
  if (numeric && f.unit.empty()) throw bad("a numeric parameter needs a unit (\"1\" if dimensionless)");
  if (std::isnan(f.range.min) || std::isnan(f.range.max) || f.range.min > f.range.max) {
    throw bad("the range needs min <= max and no NaN");
  }
  if ((f.doc + f.unit).find('\n') != std::string::npos) throw bad("doc and unit must be one line");
  for (std::size_t i = 0; i < f.allowed.size(); ++i) {
    if (f.allowed[i].empty()) throw bad("an allowed value is empty");
    if (std::find(f.allowed.begin(), f.allowed.begin() + static_cast<std::ptrdiff_t>(i), f.allowed[i]) !=
        f.allowed.begin() + static_cast<std::ptrdiff_t>(i)) {
      throw bad("allowed value '" + f.allowed[i] + "' is listed twice");
    }
  }
  fields_.push_back(std::move(f));
}

void SchemaCore::load(const YAML::Node& node, void* out, const std::string& file, const std::string& prefix) const {
  std::string p = prefix;
  if (!p.empty() && p.back() != '.') p += '.';
  Loader(file).load(*this, node, out, p);
}

void SchemaCore::dump(const void* value, const void* defaults, std::ostream& os, int indent) const {
  const std::string pad(static_cast<std::size_t>(std::max(indent, 0)), ' ');
  if (indent <= 0) os << "# " << name_ << "\n";
  if (fields_.empty()) {
    if (indent <= 0) os << "{}\n";
    return;
  }
  // Align the comments of one level, but let a long value push only its own comment.
  constexpr std::size_t kMaxAlign = 48;
  std::size_t width = 0;
  for (const Field& f : fields_) {
    if (f.kind == Kind::kSection) continue;
    const std::size_t n = f.key.size() + 2 + yaml_value(f, member(f, value)).size();
    if (n <= kMaxAlign) width = std::max(width, n);
  }
  for (const Field& f : fields_) {
    if (f.kind == Kind::kSection) {
      os << pad << f.key << ":";
      if (f.sub->fields().empty()) os << " {}";
      os << "  # " << (f.doc.empty() ? f.sub->name() : f.doc) << "\n";
      f.sub->dump(member(f, value), member(f, defaults), os, std::max(indent, 0) + 2);
      continue;
    }
    const std::string line = f.key + ": " + yaml_value(f, member(f, value));
    os << pad << line << std::string(line.size() < width ? width - line.size() + 2 : 2, ' ') << "# "
       << comment(f, member(f, defaults)) << "\n";
  }
}

std::string SchemaCore::validate(const void* value, const std::string& prefix) const {
  for (const Field& f : fields_) {
    const std::string key = prefix + f.key;
    const void* m = member(f, value);
    std::string problem;
    switch (f.kind) {
      case Kind::kDouble: problem = check_number(f, *static_cast<const double*>(m)); break;
      case Kind::kInt: problem = check_number(f, *static_cast<const int*>(m)); break;
      case Kind::kBool: break;
      case Kind::kString: problem = check_allowed(f, *static_cast<const std::string*>(m)); break;
      case Kind::kVector3: {
        const auto& v = *static_cast<const Eigen::Vector3d*>(m);
        for (Eigen::Index i = 0; i < 3; ++i) {
          problem = check_number(f, v[i]);
          if (!problem.empty()) return fmt::format("{}[{}]: {}", key, i, problem);
        }
        break;
      }
      case Kind::kSection: {
        std::string sub = f.sub->validate(m, key + ".");
        if (!sub.empty()) return sub;
        break;
      }
    }
    if (!problem.empty()) return key + ": " + problem;
  }
  return "";
}

}  // namespace detail
std::string closest_match(std::string_view name, const std::vector<std::string>& candidates) {
  // Levenshtein distance, one row at a time; "close" is at most max(2, |name| / 3) edits.
  std::string best;
  std::size_t best_distance = std::max<std::size_t>(2, name.size() / 3) + 1;
  std::vector<std::size_t> row;
  for (const std::string& c : candidates) {
    row.resize(c.size() + 1);
    for (std::size_t j = 0; j <= c.size(); ++j) row[j] = j;
    for (std::size_t i = 1; i <= name.size(); ++i) {
      std::size_t diag = row[0];
      row[0] = i;
      for (std::size_t j = 1; j <= c.size(); ++j) {
        const std::size_t up = row[j];
        row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (name[i - 1] == c[j - 1] ? 0 : 1)});
        diag = up;
      }
    }
    if (row[c.size()] < best_distance) {
      best_distance = row[c.size()];
      best = c;
    }
  }
  return best;
}


std::string did_you_mean(std::string_view name, const std::vector<std::string>& candidates) {
  const std::string best = closest_match(name, candidates);
  return best.empty() ? std::string() : "; did you mean '" + best + "'?";
}

std::string join_names(const std::vector<std::string>& names) {
  std::string s;
  for (std::size_t i = 0; i < names.size(); ++i) s += (i ? ", " : "") + names[i];
  return s;
}

}  // namespace kt::config
