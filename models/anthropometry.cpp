#include "models/anthropometry.h"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <system_error>

#include "config/config.h"

namespace kt::model {
namespace {

// ---- the expression language ----------------------------------------------------------------------------------------

class Parser {
 public:
  Parser(std::string_view text, const Scope& scope) : text_(text), scope_(scope) {}

  double parse() {
    const double v = expr();
    skip_space();
    if (pos_ != text_.size()) fail(fmt::format("unexpected '{}' at character {}", text_[pos_], pos_ + 1));
    if (!std::isfinite(v)) fail("the result is not a finite number");
    return v;
  }

 private:
  static constexpr int kMaxDepth = 64;

  [[noreturn]] void fail(const std::string& why) const {
    throw ExpressionError(fmt::format("in expression '{}': {}", text_, why));
  }

  void skip_space() {
    while (pos_ < text_.size() && (text_[pos_] == ' ' || text_[pos_] == '\t')) ++pos_;
  }
  bool accept(char c) {
    skip_space();
    if (pos_ < text_.size() && text_[pos_] == c) {
      ++pos_;
      return true;
    }
    return false;
  }

  double expr() {
    if (++depth_ > kMaxDepth) fail("nested too deeply");
    double v = term();
    for (;;) {
      if (accept('+')) {
        v += term();
      } else if (accept('-')) {
        v -= term();
      } else {
        break;
      }
    }
    --depth_;
    return v;
  }

  double term() {
    double v = unary();
    for (;;) {
      if (accept('*')) {
        v *= unary();
      } else if (accept('/')) {
        const double d = unary();
        if (d == 0.0) fail("division by zero");
        v /= d;
      } else {
        return v;
      }
    }
  }

  double unary() {
    if (++depth_ > kMaxDepth) fail("nested too deeply");
    double v = 0.0;
    if (accept('-')) {
      v = -unary();
    } else if (accept('+')) {
      v = unary();
    } else {
      v = primary();
    }
    --depth_;
    return v;
  }

  static bool is_name_start(char c) { return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_'; }
  static bool is_name_char(char c) { return is_name_start(c) || (c >= '0' && c <= '9'); }

  double primary() {
    skip_space();
    if (pos_ >= text_.size()) fail(text_.empty() ? "empty expression" : "unexpected end");
    const char c = text_[pos_];
    if (accept('(')) {
      const double v = expr();
      if (!accept(')')) fail("missing ')'");
      return v;
    }
    if ((c >= '0' && c <= '9') || c == '.') {
      double v = 0.0;
      const auto [end, ec] = std::from_chars(text_.data() + pos_, text_.data() + text_.size(), v);
      if (ec != std::errc()) fail(fmt::format("bad number at character {}", pos_ + 1));
      pos_ = static_cast<std::size_t>(end - text_.data());
      return v;
    }
    if (is_name_start(c)) {
      const std::size_t start = pos_;
      while (pos_ < text_.size() && is_name_char(text_[pos_])) ++pos_;
      const std::string_view name = text_.substr(start, pos_ - start);
      if (accept('(')) {
        if (name != "sqrt") fail(fmt::format("unknown function '{}' (only sqrt)", name));
        const double arg = expr();
        if (!accept(')')) fail("missing ')'");
        if (arg < 0.0) fail(fmt::format("sqrt of the negative number {}", arg));
        return std::sqrt(arg);
      }
      const auto it = scope_.find(name);
      if (it == scope_.end()) fail(unknown_name(name));
      return it->second;
    }
    fail(fmt::format("unexpected '{}' at character {}", c, pos_ + 1));
  }

  std::string unknown_name(std::string_view name) const {
    std::vector<std::string> names;
    for (const auto& [n, v] : scope_) names.push_back(n);
    std::string s = fmt::format("unknown name '{}'", name);
    if (const std::string best = config::closest_match(name, names); !best.empty()) {
      s += fmt::format("; did you mean '{}'?", best);
    }
    return s + " (a name must be height or a dimension defined earlier in regression:)";
  }

  std::string_view text_;
  const Scope& scope_;
  std::size_t pos_ = 0;
  int depth_ = 0;
};

[[noreturn]] void fail_at(const SourceLocation& w, const std::string& message) {
  throw config::ConfigError(w.file, w.line, w.column, w.key, message);
}

double evaluate_at(const std::string& expression, const Scope& scope, const SourceLocation& where) {
  try {
    return evaluate_expression(expression, scope);
  } catch (const ExpressionError& e) {
    fail_at(where, e.what());
  }
}

std::string join(const std::vector<std::string>& items) {
  std::string s;
  for (std::size_t i = 0; i < items.size(); ++i) s += (i ? ", " : "") + items[i];
  return s;
}

std::string check_length(const char* field, double v, double lo, double hi, bool zero_allowed) {
  if (zero_allowed && v == 0.0) return "";
  if (!std::isfinite(v) || v <= lo || v > hi) {
    return fmt::format("{}: {} m is outside ({}, {}]{}", field, v, lo, hi, zero_allowed ? " (0: from height)" : "");
  }
  return "";
}

}  // namespace

std::string BodyDimensions::validate() const {
  if (std::string p = check_length("height", height, 0.3, 3.0, false); !p.empty()) return p;
  if (std::string p = check_length("arm_span", arm_span, 0.3, 3.5, true); !p.empty()) return p;
  if (std::string p = check_length("foot_length", foot_length, 0.05, 0.5, true); !p.empty()) return p;
  if (!std::isfinite(mass) || mass <= 0.0 || mass > 500.0) return fmt::format("mass: {} kg is outside (0, 500]", mass);
  for (const auto& [name, v] : landmarks_measured) {
    if (name.empty()) return "landmarks_measured: an empty name";
    if (!std::isfinite(v) || v <= 0.0 || v > 3.0) {
      return fmt::format("landmarks_measured.{}: {} m is outside (0, 3]", name, v);
    }
  }
  return "";
}

double evaluate_expression(std::string_view text, const Scope& scope) { return Parser(text, scope).parse(); }

std::vector<std::string> accepted_measurements(const std::vector<DimensionRule>& rules) {
  std::vector<std::string> names;
  for (const DimensionRule& r : rules) {
    for (const MeasuredOverride& m : r.measured) {
      if (std::find(names.begin(), names.end(), m.measurement) == names.end()) names.push_back(m.measurement);
    }
  }
  return names;
}

std::vector<DimensionValue> resolve_dimensions(const std::vector<DimensionRule>& rules, const BodyDimensions& body) {
  // The measurements of this subject, by name.
  std::map<std::string, double, std::less<>> measured(body.landmarks_measured.begin(), body.landmarks_measured.end());
  const std::vector<std::string> accepted = accepted_measurements(rules);
  for (const auto& [name, v] : measured) {
    if (std::find(accepted.begin(), accepted.end(), name) == accepted.end()) {
      std::string s =
          fmt::format("body dimensions: landmarks_measured.{}: the model does not use this measurement", name);
      if (const std::string best = config::closest_match(name, accepted); !best.empty()) {
        s += fmt::format("; did you mean '{}'?", best);
      }
      throw std::invalid_argument(s + fmt::format(" (it accepts: {})", accepted.empty() ? "none" : join(accepted)));
    }
  }
  const auto add_input = [&](const char* name, double v) {
    if (v <= 0.0) return;
    if (measured.count(name) != 0) {
      throw std::invalid_argument(
          fmt::format("body dimensions: {} is given twice (as a field and in landmarks_measured)", name));
    }
    measured.emplace(name, v);
  };
  add_input("arm_span", body.arm_span);
  add_input("foot_length", body.foot_length);

  Scope scope{{"height", body.height}};
  std::vector<DimensionValue> out;
  out.reserve(rules.size());
  for (const DimensionRule& r : rules) {
    if (r.name == "height") fail_at(r.where, "'height' is the body height input and cannot be redefined");
    if (scope.count(r.name) != 0) fail_at(r.where, fmt::format("dimension '{}' is defined twice", r.name));
    DimensionValue d;
    d.name = r.name;
    const MeasuredOverride* used = nullptr;
    for (const MeasuredOverride& m : r.measured) {
      if (scope.count(m.measurement) != 0) {
        fail_at(m.where, fmt::format("measurement '{}' has the name of height or of an earlier dimension; a "
                                     "measurement may share only the name of the dimension it sets",
                                     m.measurement));
      }
      if (used == nullptr && measured.count(m.measurement) != 0) used = &m;
    }
    if (used != nullptr) {
      Scope with_measurement = scope;
      with_measurement.emplace(used->measurement, measured.find(used->measurement)->second);
      d.value = evaluate_at(used->expression, with_measurement, used->where);
      d.measured_by = used->measurement;
    } else {
      d.value = evaluate_at(r.expression, scope, r.where);
    }
    scope.emplace(d.name, d.value);
    out.push_back(std::move(d));
  }
  return out;
}

SourceLocation source_location(const std::string& file, const YAML::Node& at, const std::string& key) {
  const YAML::Mark m = at.IsDefined() ? at.Mark() : YAML::Mark::null_mark();
  if (m.is_null()) return {file, 0, 0, key};
  return {file, m.line + 1, m.column + 1, key};
}

void throw_config_error(const SourceLocation& w, const std::string& message) {
  throw config::ConfigError(w.file, w.line, w.column, w.key, message);
}

}  // namespace kt::model
