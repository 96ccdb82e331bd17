#include "core/feature_config.h"

#include <toml++/toml.h>

#include <charconv>
#include <cmath>
#include <functional>
#include <sstream>

#include "core/error.h"

namespace speechmesh {
namespace {

struct Binding {
  ConfigKey spec;
  std::function<double(const FeatureConfig&)> get_number;
  std::function<void(FeatureConfig&, double)> set_number;
  std::function<std::string(const FeatureConfig&)> get_string;
  std::function<void(FeatureConfig&, const std::string&)> set_string;
};

template <typename T>
Binding Number(std::string key, std::string doc, double min, double max, T FeatureConfig::*section,
               auto T::*field) {
  using V = std::remove_reference_t<decltype(std::declval<T>().*field)>;
  Binding b;
  b.spec = {std::move(key), std::is_integral_v<V> ? "int" : "float", std::move(doc), min, max, {}};
  b.get_number = [section, field](const FeatureConfig& c) {
    return static_cast<double>((c.*section).*field);
  };
  b.set_number = [section, field](FeatureConfig& c, double v) { (c.*section).*field = static_cast<V>(v); };
  return b;
}

const std::vector<Binding>& Bindings() {
  static const std::vector<Binding> kBindings = [] {
    std::vector<Binding> b;
    b.push_back(Number("mfcc.sample_rate", "model sample rate in Hz; audio is resampled to it", 1000, 384000,
                       &FeatureConfig::mfcc, &MfccConfig::sample_rate));
    b.push_back(Number("mfcc.preemphasis", "pre-emphasis y[n] = x[n] - a x[n-1] over the whole signal", 0.0,
                       0.999, &FeatureConfig::mfcc, &MfccConfig::preemphasis));
    b.push_back(Number("mfcc.window_ms", "analysis window length (symmetric Hamming)", 1.0, 1000.0,
                       &FeatureConfig::mfcc, &MfccConfig::window_ms));
    b.push_back(Number("mfcc.hop_ms",
                       "hop between MFCC frames, also the visual frame period (20 ms = 50 fps)", 1.0, 1000.0,
                       &FeatureConfig::mfcc, &MfccConfig::hop_ms));
    b.push_back(Number("mfcc.fft_size", "FFT length; the window is zero-padded to it (even, >= window)", 16,
                       1 << 20, &FeatureConfig::mfcc, &MfccConfig::fft_size));
    b.push_back(Number("mfcc.num_filters", "triangular filters evenly spaced on the HTK mel scale", 1, 512,
                       &FeatureConfig::mfcc, &MfccConfig::num_filters));
    b.push_back(Number("mfcc.low_hz", "lowest filter edge in Hz", 0.0, 192000.0, &FeatureConfig::mfcc,
                       &MfccConfig::low_hz));
    b.push_back(Number("mfcc.high_hz", "highest filter edge in Hz; 0 means the Nyquist frequency", 0.0,
                       192000.0, &FeatureConfig::mfcc, &MfccConfig::high_hz));
    b.push_back(Number("mfcc.log_floor", "floor applied to filter energies before the natural log", 1e-30,
                       1.0, &FeatureConfig::mfcc, &MfccConfig::log_floor));
    b.push_back(Number("mfcc.num_ceps",
                       "cepstral coefficients kept (c0 included), after an orthonormal DCT-II", 1, 512,
                       &FeatureConfig::mfcc, &MfccConfig::num_ceps));
    b.push_back(Number("context.past_ms", "context window extent before the frame time", 0.0, 5000.0,
                       &FeatureConfig::context, &ContextConfig::past_ms));
    b.push_back(Number("context.future_ms",
                       "context window extent after the frame time; the audio look-ahead follows from it",
                       0.0, 5000.0, &FeatureConfig::context, &ContextConfig::future_ms));
    b.push_back(Number("spv.extra_ms", "J: added to each phoneme's duration to form its SPV window", 0.0,
                       10000.0, &FeatureConfig::spv, &SpvConfig::extra_ms));
    b.push_back(Number(
        "spv.future_ms",
        "label look-ahead of S: < 0 uses whole occurrences (the paper); >= 0 only labels up to t + this",
        -1.0, 10000.0, &FeatureConfig::spv, &SpvConfig::future_ms));
    b.push_back(Number("spv.sigma", "Gaussian width of the SPV window, relative to its half length", 0.01,
                       10.0, &FeatureConfig::spv, &SpvConfig::sigma));
    Binding set;
    set.spec = {"features.set",
                "string",
                "feature set: x = [C, S], c = MFCC context C, p = one-hot labels P, s = S",
                0,
                0,
                {"x", "c", "p", "s"}};
    set.get_string = [](const FeatureConfig& c) { return std::string(FeatureSetName(c.set)); };
    set.set_string = [](FeatureConfig& c, const std::string& v) { c.set = ParseFeatureSet(v); };
    b.push_back(std::move(set));
    return b;
  }();
  return kBindings;
}

const Binding* FindBinding(std::string_view key) {
  for (const auto& b : Bindings()) {
    if (b.spec.key == key) return &b;
  }
  return nullptr;
}

void SetNumber(const Binding& b, double v, const std::string& where, FeatureConfig* config) {
  if (!std::isfinite(v) || v < b.spec.min || v > b.spec.max) {
    std::ostringstream msg;
    msg << where << "'" << b.spec.key << "' = " << v << " is out of range [" << b.spec.min << ", "
        << b.spec.max << "]";
    throw Error(msg.str());
  }
  if (b.spec.type == "int" && v != std::floor(v)) {
    throw Error(where + "'" + b.spec.key + "' must be an integer");
  }
  b.set_number(*config, v);
}

void SetString(const Binding& b, const std::string& v, const std::string& where, FeatureConfig* config) {
  if (std::find(b.spec.choices.begin(), b.spec.choices.end(), v) == b.spec.choices.end()) {
    std::string list;
    for (const auto& c : b.spec.choices) list += (list.empty() ? "" : ", ") + c;
    throw Error(where + "'" + b.spec.key + "' = '" + v + "' is not one of " + list);
  }
  b.set_string(*config, v);
}

constexpr const char* kSections[] = {"mfcc", "context", "spv", "features"};

}  // namespace

const std::vector<ConfigKey>& FeatureConfigKeys() {
  static const std::vector<ConfigKey> kKeys = [] {
    std::vector<ConfigKey> k;
    for (const auto& b : Bindings()) k.push_back(b.spec);
    return k;
  }();
  return kKeys;
}

void ApplyFeatureToml(std::string_view text, const std::string& source, FeatureConfig* out) {
  // All or nothing: the caller's configuration changes only when the whole document is valid.
  FeatureConfig staged = *out;
  FeatureConfig* config = &staged;
  toml::table t;
  try {
    t = toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    std::ostringstream msg;
    msg << "config '" << source << "', line " << e.source().begin.line << ": " << e.description();
    throw Error(msg.str());
  }
  const std::string where = "config '" + source + "': ";
  for (const char* section : kSections) {
    const toml::node* node = t.get(section);
    if (node == nullptr) continue;
    const toml::table* tab = node->as_table();
    if (tab == nullptr) throw Error(where + "'" + section + "' must be a table");
    for (const auto& [k, v] : *tab) {
      const std::string key = std::string(section) + "." + std::string(k.str());
      const Binding* b = FindBinding(key);
      if (b == nullptr) throw Error(where + "unknown key '" + key + "'");
      const std::string at = "config '" + source + "', line " + std::to_string(v.source().begin.line) + ": ";
      if (b->spec.type == "string") {
        auto s = v.value<std::string>();
        if (!s || !v.is_string()) throw Error(at + "'" + key + "' must be a string");
        SetString(*b, *s, at, config);
      } else {
        if (!v.is_number()) throw Error(at + "'" + key + "' must be a number");
        SetNumber(*b, *v.value<double>(), at, config);
      }
    }
  }
  try {
    config->Validate();
  } catch (const Error& e) {
    throw Error(where + e.what());
  }
  *out = staged;
}

void ApplyFeatureSetting(std::string_view assignment, FeatureConfig* out) {
  FeatureConfig staged = *out;
  FeatureConfig* config = &staged;
  const std::size_t eq = assignment.find('=');
  if (eq == std::string_view::npos) {
    throw Error("--set '" + std::string(assignment) + "': expected key=value");
  }
  const std::string key(assignment.substr(0, eq));
  const std::string value(assignment.substr(eq + 1));
  const Binding* b = FindBinding(key);
  if (b == nullptr) throw Error("--set: unknown key '" + key + "'");
  const std::string where = "--set: ";
  if (b->spec.type == "string") {
    SetString(*b, value, where, config);
  } else {
    double v = 0.0;
    auto [p, ec] = std::from_chars(value.data(), value.data() + value.size(), v);
    if (ec != std::errc() || p != value.data() + value.size()) {
      throw Error(where + "'" + key + "' = '" + value + "' is not a number");
    }
    SetNumber(*b, v, where, config);
  }
  config->Validate();
  *out = staged;
}

std::string FeatureConfigToToml(const FeatureConfig& config) {
  std::ostringstream out;
  out.precision(10);
  std::string section;
  for (const auto& b : Bindings()) {
    const std::string sec = b.spec.key.substr(0, b.spec.key.find('.'));
    const std::string name = b.spec.key.substr(b.spec.key.find('.') + 1);
    if (sec != section) {
      out << (section.empty() ? "" : "\n") << "[" << sec << "]\n";
      section = sec;
    }
    out << "# " << b.spec.doc;
    if (b.spec.type == "string") {
      out << " (one of";
      for (const auto& c : b.spec.choices) out << " " << c;
      out << ")\n" << name << " = \"" << b.get_string(config) << "\"\n";
    } else {
      out << " [" << b.spec.min << ", " << b.spec.max << "]\n";
      const double v = b.get_number(config);
      out << name << " = ";
      if (b.spec.type == "int") {
        out << static_cast<long long>(v);
      } else {
        std::ostringstream num;
        num.precision(10);
        num << v;
        std::string s = num.str();
        if (s.find_first_of(".e") == std::string::npos) s += ".0";
        out << s;
      }
      out << "\n";
    }
  }
  return out.str();
}

}  // namespace speechmesh
