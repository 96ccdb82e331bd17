#include "demo/demo_signal.h"

#include <cmath>
#include <numbers>

#include "core/base/error.h"

namespace speechmesh {
namespace {

class Lcg {
 public:
  explicit Lcg(std::uint64_t seed) : state_(seed * 6364136223846793005ULL + 1442695040888963407ULL) {}
  double Uniform() {  // [-1, 1)
    state_ = state_ * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(state_ >> 11) / static_cast<double>(1ULL << 52) - 1.0;
  }

 private:
  std::uint64_t state_;
};

enum class Kind { kSilence, kVowel, kNasal, kFricative, kStop };

struct Segment {
  const char* phone;
  Kind kind;
  double ms;
  double f1, f2;  // formants (vowels, nasals); noise centre (fricatives)
};

// "sil m aa s iy p uw sh ae n d sil b ow f ih m sil"
constexpr Segment kScript[] = {
    {"sil", Kind::kSilence, 300, 0, 0},    {"m", Kind::kNasal, 80, 250, 1200},
    {"aa", Kind::kVowel, 180, 730, 1090},  {"s", Kind::kFricative, 120, 5500, 0},
    {"iy", Kind::kVowel, 160, 270, 2290},  {"p", Kind::kStop, 90, 0, 0},
    {"uw", Kind::kVowel, 170, 300, 870},   {"sh", Kind::kFricative, 130, 3000, 0},
    {"ae", Kind::kVowel, 170, 660, 1720},  {"n", Kind::kNasal, 70, 250, 1700},
    {"d", Kind::kStop, 60, 0, 0},          {"sil", Kind::kSilence, 250, 0, 0},
    {"b", Kind::kStop, 70, 0, 0},          {"ow", Kind::kVowel, 200, 570, 840},
    {"f", Kind::kFricative, 110, 7000, 0}, {"ih", Kind::kVowel, 140, 390, 1990},
    {"m", Kind::kNasal, 110, 250, 1300},   {"sil", Kind::kSilence, 300, 0, 0},
};

double Resonance(double f, double centre, double bandwidth) {
  const double d = (f - centre) / bandwidth;
  return 1.0 / (1.0 + d * d);
}

}  // namespace

DemoUtterance MakeDemoUtterance(const PhonemeInventory& inventory, std::uint64_t seed, int sample_rate) {
  DemoUtterance u;
  u.sample_rate = sample_rate;
  u.labels.source = "built-in demo";
  u.labels.format = LabelFormat::kPlain;
  u.labels.symbol_set = "inventory";
  Lcg rng(seed);
  const double fs = sample_rate;
  double phase = 0.0;
  double lp = 0.0;  // one-pole state for shaped noise
  Micros t_us = 0;
  for (const Segment& seg : kScript) {
    const auto id = inventory.Find(seg.phone);
    if (!id) throw Error(std::string("demo: the inventory has no phoneme '") + seg.phone + "'");
    const auto n = static_cast<std::size_t>(std::llround(seg.ms * fs / 1000.0));
    const double loud = 0.6 + 0.3 * rng.Uniform();
    for (std::size_t i = 0; i < n; ++i) {
      const double pos = static_cast<double>(i) / static_cast<double>(n);
      const double env = std::sin(std::numbers::pi * pos);
      double x = 0.0;
      switch (seg.kind) {
        case Kind::kSilence:
          x = 0.001 * rng.Uniform();
          break;
        case Kind::kVowel:
        case Kind::kNasal: {
          const double f0 = 110.0 + 20.0 * std::sin(2.0 * std::numbers::pi * 3.0 * t_us / 1e6);
          phase += 2.0 * std::numbers::pi * f0 / fs;
          const double gain = seg.kind == Kind::kNasal ? 0.35 : 1.0;
          for (int h = 1; h * f0 < 4000.0; ++h) {
            const double f = h * f0;
            const double a = Resonance(f, seg.f1, 90.0) + 0.6 * Resonance(f, seg.f2, 120.0) + 0.05;
            x += gain * a * std::sin(h * phase) / h;
          }
          x *= 0.25 * loud * std::sqrt(env);
          break;
        }
        case Kind::kFricative: {
          const double white = rng.Uniform();
          const double a = std::exp(-2.0 * std::numbers::pi * seg.f1 / fs);
          lp = white - a * lp;  // crude high-frequency emphasis
          x = 0.15 * loud * env * lp;
          break;
        }
        case Kind::kStop:
          // Closure silence, then a short burst in the last 20 %.
          x = pos < 0.8 ? 0.001 * rng.Uniform() : 0.3 * loud * rng.Uniform() * (1.0 - pos) * 5.0;
          break;
      }
      u.samples.push_back(static_cast<float>(x));
    }
    const Micros end = t_us + static_cast<Micros>(std::llround(seg.ms * 1000.0));
    u.labels.labels.push_back({t_us, end, *id, seg.phone, 0});
    t_us = end;
  }
  return u;
}

}  // namespace speechmesh
