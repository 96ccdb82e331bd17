// A configuration struct's keys declared once, with default (the struct's own), range and meaning: the
// TOML loader, `--set key=value`, `--print-config` and the documented default files all come from one
// table, so an unknown key or an out-of-range value is rejected at load, naming the key and the line.
// Keys are "section.name"; a schema owns its sections and ignores other top-level tables, so one file
// can configure several programs.
//
// Header-only (toml++ is header-only too). A Schema is immutable once built and thread-safe to use.
#pragma once

#include <toml++/toml.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <functional>
#include <sstream>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "core/base/error.h"

namespace speechmesh {

struct ConfigKey {
  std::string key;   // "mfcc.hop_ms"
  std::string type;  // "int", "float", "string", "bool"
  std::string doc;
  double min = 0.0;
  double max = 0.0;
  std::vector<std::string> choices;  // for strings; empty: any string
};

template <class C>
class ConfigSchema {
 public:
  using Validator = std::function<void(const C&)>;
  ConfigSchema(std::vector<std::string> sections, Validator validate)
      : sections_(std::move(sections)), validate_(std::move(validate)) {}

  // `ref` maps a config to the field: [](C& c) -> auto& { return c.mfcc.hop_ms; }.
  template <class Ref>
  ConfigSchema& Number(std::string key, std::string doc, double min, double max, Ref ref) {
    using V = std::remove_reference_t<decltype(ref(std::declval<C&>()))>;
    Binding b;
    b.spec = {std::move(key), std::is_integral_v<V> ? "int" : "float", std::move(doc), min, max, {}};
    b.get = [ref](const C& c) {
      return Format(static_cast<double>(ref(const_cast<C&>(c))), std::is_integral_v<V>);
    };
    b.set_number = [ref](C& c, double v) { ref(c) = static_cast<V>(v); };
    bindings_.push_back(std::move(b));
    return *this;
  }
  template <class Ref>
  ConfigSchema& String(std::string key, std::string doc, std::vector<std::string> choices, Ref ref) {
    Binding b;
    b.spec = {std::move(key), "string", std::move(doc), 0, 0, std::move(choices)};
    b.get = [ref](const C& c) { return Quote(ref(const_cast<C&>(c))); };
    b.set_string = [ref](C& c, const std::string& v) { ref(c) = v; };
    bindings_.push_back(std::move(b));
    return *this;
  }
  // A string key whose value is parsed into something else (an enum, say).
  ConfigSchema& Custom(std::string key, std::string doc, std::vector<std::string> choices,
                       std::function<std::string(const C&)> get,
                       std::function<void(C&, const std::string&)> set) {
    Binding b;
    b.spec = {std::move(key), "string", std::move(doc), 0, 0, std::move(choices)};
    b.get = [get](const C& c) { return Quote(get(c)); };
    b.set_string = std::move(set);
    bindings_.push_back(std::move(b));
    return *this;
  }
  template <class Ref>
  ConfigSchema& Bool(std::string key, std::string doc, Ref ref) {
    Binding b;
    b.spec = {std::move(key), "bool", std::move(doc), 0, 1, {}};
    b.get = [ref](const C& c) { return std::string(ref(const_cast<C&>(c)) ? "true" : "false"); };
    b.set_number = [ref](C& c, double v) { ref(c) = v != 0.0; };
    bindings_.push_back(std::move(b));
    return *this;
  }

  std::vector<ConfigKey> keys() const {
    std::vector<ConfigKey> k;
    for (const auto& b : bindings_) k.push_back(b.spec);
    return k;
  }

  // All or nothing: `config` changes only when the whole document is valid.
  void ApplyToml(std::string_view text, const std::string& source, C* config) const {
    if (const int line = FirstNonAscii(text); line > 0) {
      // toml++ 3.3 misbehaves (undefined behaviour, found by fuzzing) on non-ASCII characters where it
      // looks for whitespace, and a scan for strings and comments did not close every way there: config
      // files are ASCII (a non-ASCII path can still be given with --set or --model).
      throw Error("config '" + source + "', line " + std::to_string(line) +
                  ": a non-ASCII character (configuration files are ASCII; use --set for a non-ASCII path)");
    }
    toml::table t;
    try {
      t = toml::parse(text, source);
    } catch (const toml::parse_error& e) {
      std::ostringstream msg;
      msg << "config '" << source << "', line " << e.source().begin.line << ": " << e.description();
      throw Error(msg.str());
    }
    ApplyTable(t, source, config);
  }

  void ApplyTable(const toml::table& t, const std::string& source, C* out) const {
    C staged = *out;
    const std::string where = "config '" + source + "': ";
    for (const std::string& section : sections_) {
      const toml::node* node = t.get(section);
      if (node == nullptr) continue;
      const toml::table* tab = node->as_table();
      if (tab == nullptr) throw Error(where + "'" + section + "' must be a table");
      for (const auto& [k, v] : *tab) {
        const std::string key = section + "." + std::string(k.str());
        const Binding* b = Find(key);
        if (b == nullptr) throw Error(where + "unknown key '" + key + "'");
        const std::string at =
            "config '" + source + "', line " + std::to_string(v.source().begin.line) + ": ";
        if (b->spec.type == "string") {
          if (!v.is_string()) throw Error(at + "'" + key + "' must be a string");
          SetString(*b, *v.template value<std::string>(), at, &staged);
        } else if (b->spec.type == "bool") {
          if (!v.is_boolean()) throw Error(at + "'" + key + "' must be true or false");
          b->set_number(staged, *v.template value<bool>() ? 1.0 : 0.0);
        } else {
          if (!v.is_number()) throw Error(at + "'" + key + "' must be a number");
          SetNumber(*b, *v.template value<double>(), at, &staged);
        }
      }
    }
    try {
      if (validate_) validate_(staged);
    } catch (const Error& e) {
      throw Error(where + e.what());
    }
    *out = staged;
  }

  // Whether `key` belongs to this schema.
  bool Has(std::string_view key) const { return Find(key) != nullptr; }

  // One "section.key=value" assignment (from --set).
  void ApplySetting(std::string_view assignment, C* out) const {
    C staged = *out;
    const std::size_t eq = assignment.find('=');
    if (eq == std::string_view::npos)
      throw Error("--set '" + std::string(assignment) + "': expected key=value");
    const std::string key(assignment.substr(0, eq));
    const std::string value(assignment.substr(eq + 1));
    const Binding* b = Find(key);
    if (b == nullptr) throw Error("--set: unknown key '" + key + "'");
    const std::string where = "--set: ";
    if (b->spec.type == "string") {
      SetString(*b, value, where, &staged);
    } else if (b->spec.type == "bool") {
      if (value != "true" && value != "false") throw Error(where + "'" + key + "' must be true or false");
      b->set_number(staged, value == "true" ? 1.0 : 0.0);
    } else {
      double v = 0.0;
      auto [p, ec] = std::from_chars(value.data(), value.data() + value.size(), v);
      if (ec != std::errc() || p != value.data() + value.size()) {
        throw Error(where + "'" + key + "' = '" + value + "' is not a number");
      }
      SetNumber(*b, v, where, &staged);
    }
    try {
      if (validate_) validate_(staged);
    } catch (const Error& e) {
      throw Error(where + e.what());
    }
    *out = staged;
  }

  // The effective configuration as TOML, each key with its documentation and range.
  // The keys whose values differ between `a` and `b`, in declaration order.
  std::vector<std::string> Changed(const C& a, const C& b) const {
    std::vector<std::string> out;
    for (const auto& binding : bindings_)
      if (binding.get(a) != binding.get(b)) out.push_back(binding.spec.key);
    return out;
  }

  std::string ToToml(const C& config) const {
    std::ostringstream out;
    out.precision(10);
    std::string section;
    for (const auto& b : bindings_) {
      const std::string sec = b.spec.key.substr(0, b.spec.key.find('.'));
      const std::string name = b.spec.key.substr(b.spec.key.find('.') + 1);
      if (sec != section) {
        out << (section.empty() ? "" : "\n") << "[" << sec << "]\n";
        section = sec;
      }
      out << "# " << b.spec.doc;
      if (b.spec.type == "string") {
        if (!b.spec.choices.empty()) {
          out << " (one of";
          for (const auto& c : b.spec.choices) out << " " << c;
          out << ")";
        }
      } else if (b.spec.type != "bool") {
        out << " [" << b.spec.min << ", " << b.spec.max << "]";
      }
      out << "\n" << name << " = " << b.get(config) << "\n";
    }
    return out.str();
  }

 private:
  struct Binding {
    ConfigKey spec;
    std::function<std::string(const C&)> get;
    std::function<void(C&, double)> set_number;
    std::function<void(C&, const std::string&)> set_string;
  };

  static int FirstNonAscii(std::string_view t) {
    int line = 1;
    for (char c : t) {
      if (c == '\n') ++line;
      if (static_cast<unsigned char>(c) >= 0x80) return line;
    }
    return 0;
  }

  static std::string Format(double v, bool integral) {
    if (integral) return std::to_string(static_cast<long long>(v));
    std::ostringstream num;
    num.precision(10);
    num << v;
    std::string s = num.str();
    if (s.find_first_of(".en") == std::string::npos) s += ".0";
    return s;
  }
  static std::string Quote(const std::string& s) {
    std::string out = "\"";
    for (char c : s) {
      if (c == '"' || c == '\\') out += '\\';
      out += c;
    }
    out += '"';
    return out;
  }

  const Binding* Find(std::string_view key) const {
    for (const auto& b : bindings_) {
      if (b.spec.key == key) return &b;
    }
    return nullptr;
  }
  static void SetNumber(const Binding& b, double v, const std::string& where, C* config) {
    if (!std::isfinite(v) || v < b.spec.min || v > b.spec.max) {
      std::ostringstream msg;
      msg << where << "'" << b.spec.key << "' = " << v << " is out of range [" << b.spec.min << ", "
          << b.spec.max << "]";
      throw Error(msg.str());
    }
    if (b.spec.type == "int" && v != std::floor(v))
      throw Error(where + "'" + b.spec.key + "' must be an integer");
    b.set_number(*config, v);
  }
  static void SetString(const Binding& b, const std::string& v, const std::string& where, C* config) {
    if (!b.spec.choices.empty() &&
        std::find(b.spec.choices.begin(), b.spec.choices.end(), v) == b.spec.choices.end()) {
      std::string list;
      for (const auto& c : b.spec.choices) {
        if (!list.empty()) list += ", ";
        list += c;
      }
      throw Error(where + "'" + b.spec.key + "' = '" + v + "' is not one of " + list);
    }
    b.set_string(*config, v);
  }

  std::vector<std::string> sections_;
  Validator validate_;
  std::vector<Binding> bindings_;
};

}  // namespace speechmesh
