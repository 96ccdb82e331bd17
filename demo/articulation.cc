#include "demo/articulation.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>

#include "core/base/random.h"

namespace speechmesh {
namespace {

enum Art { kJaw, kClose, kPress, kRound, kSpread, kRaise, kTuck, kBlink, kBrow };

struct Spec {
  const char* phones;  // space-separated inventory names
  double jaw, round, spread, raise;
};

// Jaw opening, rounding, spread and upper-lip raise targets by phoneme class (0..1).
constexpr Spec kSpecs[] = {
    {"aa", 0.95, 0.0, 0.0, 0.0},           {"ae", 0.80, 0.0, 0.35, 0.1},   {"ah", 0.65, 0.0, 0.0, 0.0},
    {"ao", 0.75, 0.45, 0.0, 0.0},          {"aw", 0.85, 0.35, 0.0, 0.0},   {"ay", 0.85, 0.0, 0.2, 0.0},
    {"eh", 0.55, 0.0, 0.3, 0.0},           {"er", 0.35, 0.3, 0.0, 0.1},    {"ey", 0.45, 0.0, 0.5, 0.0},
    {"ih", 0.30, 0.0, 0.5, 0.0},           {"iy", 0.20, 0.0, 0.75, 0.0},   {"ow", 0.50, 0.65, 0.0, 0.0},
    {"oy", 0.55, 0.5, 0.0, 0.0},           {"uh", 0.35, 0.55, 0.0, 0.0},   {"uw", 0.25, 0.9, 0.0, 0.0},
    {"w", 0.15, 0.95, 0.0, 0.0},           {"r", 0.25, 0.4, 0.0, 0.15},    {"y", 0.20, 0.0, 0.4, 0.0},
    {"sh zh ch jh", 0.18, 0.45, 0.0, 0.4}, {"s z", 0.12, 0.0, 0.3, 0.1},   {"th dh", 0.25, 0.0, 0.1, 0.0},
    {"t d n l", 0.2, 0.0, 0.05, 0.0},      {"k g ng", 0.3, 0.0, 0.0, 0.0}, {"hh", 0.45, 0.0, 0.0, 0.0},
    {"f v", 0.15, 0.0, 0.0, 0.25},         {"p b m", 0.12, 0.0, 0.0, 0.0}, {"sil", 0.04, 0.0, 0.0, 0.0},
};

bool IsVowel(const std::string& p) {
  static const char* kVowels[] = {"aa", "ae", "ah", "ao", "aw", "ay", "eh", "er",
                                  "ey", "ih", "iy", "ow", "oy", "uh", "uw"};
  for (const char* v : kVowels) {
    if (p == v) return true;
  }
  return false;
}

// A smooth noise track: a sum of a few sinusoids with random frequencies and phases, in [-1, 1].
struct SmoothNoise {
  std::array<double, 4> f{}, ph{}, a{};
  explicit SmoothNoise(Rng& rng, double max_hz) {
    double total = 0.0;
    for (int i = 0; i < 4; ++i) {
      f[static_cast<std::size_t>(i)] = rng.Uniform(0.1, max_hz);
      ph[static_cast<std::size_t>(i)] = rng.Uniform(0.0, 2.0 * std::numbers::pi);
      a[static_cast<std::size_t>(i)] = rng.Uniform(0.5, 1.0);
      total += a[static_cast<std::size_t>(i)];
    }
    for (auto& v : a) v /= total;
  }
  double operator()(double t) const {
    double s = 0.0;
    for (int i = 0; i < 4; ++i) {
      s += a[static_cast<std::size_t>(i)] *
           std::sin(2.0 * std::numbers::pi * f[static_cast<std::size_t>(i)] * t +
                    ph[static_cast<std::size_t>(i)]);
    }
    return s;
  }
};

double RaisedCosineStep(double x) {  // 0 for x <= 0, 1 for x >= 1
  if (x <= 0.0) return 0.0;
  if (x >= 1.0) return 1.0;
  return 0.5 - 0.5 * std::cos(std::numbers::pi * x);
}

}  // namespace

ArticulationModel::ArticulationModel(const PhonemeInventory& inventory, MotionConfig config)
    : config_(config), inventory_(inventory), targets_(static_cast<std::size_t>(inventory.size())) {
  std::map<std::string, const Spec*> by_name;
  for (const Spec& s : kSpecs) {
    std::string names = s.phones;
    std::size_t at = 0;
    while (at < names.size()) {
      std::size_t sp = names.find(' ', at);
      if (sp == std::string::npos) sp = names.size();
      by_name[names.substr(at, sp - at)] = &s;
      at = sp + 1;
    }
  }
  for (int id = 0; id < inventory.size(); ++id) {
    const std::string& name = inventory.Name(id);
    Target& t = targets_[static_cast<std::size_t>(id)];
    const auto it = by_name.find(name);
    const Spec neutral{"", 0.25, 0.0, 0.0, 0.0};
    const Spec& s = it != by_name.end() ? *it->second : neutral;
    const bool vowel = IsVowel(name);
    const bool sil = id == inventory.silence();
    t.value[kJaw] = s.jaw;
    t.value[kRound] = s.round;
    t.value[kSpread] = s.spread;
    t.value[kRaise] = s.raise;
    t.value[kClose] = inventory.IsBilabial(id) ? 1.0 : 0.0;
    t.value[kPress] = (name == "p" || name == "b") ? 0.8 : name == "m" ? 0.4 : 0.0;
    t.value[kTuck] = (name == "f" || name == "v") ? 1.0 : 0.0;
    for (int k = 0; k < Articulation::kCount; ++k) {
      const auto ku = static_cast<std::size_t>(k);
      t.alpha[ku] = 1.0;
      t.before[ku] = 22.0;
      t.after[ku] = 28.0;
    }
    // Vowels own the jaw; consonants lend it to their neighbours.
    t.alpha[kJaw] = vowel ? 1.0 : sil ? 0.5 : 0.35;
    // Rounding: rounded sounds dominate and are anticipated ~150 ms ahead; others barely care.
    if (s.round > 0.0) {
      t.alpha[kRound] = 2.0;
      t.before[kRound] = 7.0;
      t.after[kRound] = 14.0;
    } else {
      t.alpha[kRound] = vowel ? 0.6 : 0.12;
    }
    t.alpha[kSpread] = s.spread > 0.0 ? 1.2 : vowel ? 0.5 : 0.15;
    // Closure and tuck: the sounds that need them dominate sharply.
    t.alpha[kClose] = inventory.IsBilabial(id) ? 8.0 : 0.6;
    t.before[kClose] = inventory.IsBilabial(id) ? 30.0 : 22.0;
    t.after[kClose] = inventory.IsBilabial(id) ? 35.0 : 28.0;
    t.alpha[kPress] = inventory.IsBilabial(id) ? 8.0 : 0.6;
    t.alpha[kTuck] = t.value[kTuck] > 0.0 ? 6.0 : 0.6;
    if (sil) {
      for (int k = 0; k < Articulation::kCount; ++k) {
        t.before[static_cast<std::size_t>(k)] = 9.0;
        t.after[static_cast<std::size_t>(k)] = 9.0;
      }
      t.alpha[kClose] = 0.5;
    }
  }
}

std::vector<double> ArticulationModel::Loudness(std::span<const float> audio, int rate, double fps,
                                                int frames) const {
  std::vector<double> out(static_cast<std::size_t>(std::max(frames, 0)), 0.0);
  const long half = static_cast<long>(0.015 * rate);
  const long n = static_cast<long>(audio.size());
  for (int k = 0; k < frames; ++k) {
    const long c = static_cast<long>(std::llround(k / fps * rate));
    double s = 0.0;
    long cnt = 0;
    for (long i = std::max(0L, c - half); i < std::min(n, c + half); ++i, ++cnt) {
      s += static_cast<double>(audio[static_cast<std::size_t>(i)]) * audio[static_cast<std::size_t>(i)];
    }
    const double rms = cnt ? std::sqrt(s / cnt) : 0.0;
    const double db = 20.0 * std::log10(rms + 1e-9);
    out[static_cast<std::size_t>(k)] =
        std::clamp((db - config_.loudness_floor_db) / config_.loudness_range_db, 0.0, 1.3);
  }
  return out;
}

std::vector<Articulation> ArticulationModel::Track(const LabelSequence& labels, std::span<const float> audio,
                                                   int rate, double fps, int frames) const {
  std::vector<Articulation> out(static_cast<std::size_t>(std::max(frames, 0)));
  const auto loud = Loudness(audio, rate, fps, frames);
  Rng rng(config_.seed);
  const SmoothNoise brow_noise(rng, 0.6), jaw_noise(rng, 0.8), head_noise(rng, 0.3);
  // Blink times: a Poisson process.
  std::vector<double> blinks;
  const double duration = frames / fps;
  for (double t = rng.Uniform(0.2, 1.5); t < duration;
       t += -std::log(1.0 - rng.Uniform()) / config_.blink_rate_hz) {
    blinks.push_back(t);
  }
  const auto& L = labels.labels;
  for (int k = 0; k < frames; ++k) {
    const double t = k / fps;
    std::array<double, Articulation::kCount> num{}, den{};
    // Only phonemes within a second contribute: their dominance elsewhere is negligible.
    for (const auto& l : L) {
      const double b = MicrosToSeconds(l.start), e = MicrosToSeconds(l.end);
      if (e < t - 1.0 || b > t + 1.0) continue;
      const double c = 0.5 * (b + e);
      const double tau = t - c;
      const Target& tg = targets_[static_cast<std::size_t>(l.phone)];
      for (int a = 0; a < Articulation::kCount; ++a) {
        const auto au = static_cast<std::size_t>(a);
        const double rate_s = tau < 0.0 ? tg.before[au] : tg.after[au];
        // The dominance is flat over the phoneme's own interval, then decays.
        const double dist = std::max(0.0, std::abs(tau) - 0.5 * (e - b));
        const double d = tg.alpha[au] * std::exp(-rate_s * dist);
        num[au] += d * tg.value[au];
        den[au] += d;
      }
    }
    std::array<double, Articulation::kCount> v{};
    for (int a = 0; a < Articulation::kCount; ++a) {
      const auto au = static_cast<std::size_t>(a);
      v[au] = den[au] > 0.0 ? num[au] / den[au] : 0.0;
    }
    // Bilabials: the lips are shut over the closure, with 35 ms raised-cosine ramps around it.
    for (const auto& l : L) {
      if (!inventory_.IsBilabial(l.phone)) continue;
      const double b = MicrosToSeconds(l.start), e = MicrosToSeconds(l.end);
      if (t < b - 0.05 || t > e + 0.05) continue;
      const double d = e - b;
      const double c0 = b + 0.1 * d, c1 = e - 0.15 * d, ramp = 0.035;
      const double env =
          std::min(RaisedCosineStep((t - (c0 - ramp)) / ramp), RaisedCosineStep(((c1 + ramp) - t) / ramp));
      v[kClose] = std::max(v[kClose], env);
      v[kPress] = std::max(v[kPress], env * targets_[static_cast<std::size_t>(l.phone)].value[kPress]);
    }
    // The jaw follows loudness: quiet speech opens less, loud more.
    const double gain = config_.jaw_loudness_gain;
    const double silence =
        labels.PhoneAt(SecondsToMicros(t), inventory_.silence()) == inventory_.silence() ? 1.0 : 0.0;
    v[kJaw] *= (1.0 - gain) + gain * loud[static_cast<std::size_t>(k)];
    v[kJaw] += config_.idle_motion * 0.04 * silence * (0.5 + 0.5 * jaw_noise(t));
    v[kBrow] = config_.idle_motion * (0.25 * silence + 0.1) * brow_noise(t) + 0.05 * head_noise(t);
    double blink = 0.0;
    for (double bt : blinks) {
      const double x = (t - bt) / 0.16;
      if (x > 0.0 && x < 1.0) blink = std::max(blink, std::sin(std::numbers::pi * x));
    }
    v[kBlink] = blink;
    out[static_cast<std::size_t>(k)] = Articulation::FromArray(v);
  }
  return out;
}

std::vector<Articulation> SmoothTrack(const std::vector<Articulation>& track, double fps, double sigma_s) {
  if (sigma_s <= 0.0 || track.empty()) return track;
  const double sigma = sigma_s * fps;
  const int r = static_cast<int>(std::ceil(3.0 * sigma));
  std::vector<double> w(static_cast<std::size_t>(2 * r + 1));
  for (int i = -r; i <= r; ++i)
    w[static_cast<std::size_t>(i + r)] = std::exp(-0.5 * (i / sigma) * (i / sigma));
  const int n = static_cast<int>(track.size());
  std::vector<Articulation> out(track.size());
  for (int k = 0; k < n; ++k) {
    std::array<double, Articulation::kCount> acc{};
    double total = 0.0;
    for (int i = -r; i <= r; ++i) {
      const int j = std::clamp(k + i, 0, n - 1);
      const auto a = track[static_cast<std::size_t>(j)].ToArray();
      for (int m = 0; m < Articulation::kCount; ++m)
        acc[static_cast<std::size_t>(m)] +=
            w[static_cast<std::size_t>(i + r)] * a[static_cast<std::size_t>(m)];
      total += w[static_cast<std::size_t>(i + r)];
    }
    for (auto& v : acc) v /= total;
    out[static_cast<std::size_t>(k)] = Articulation::FromArray(acc);
  }
  return out;
}

Articulation SampleTrack(const std::vector<Articulation>& track, double fps, double t) {
  if (track.empty()) return {};
  const double x = std::clamp(t * fps, 0.0, static_cast<double>(track.size() - 1));
  const auto i = static_cast<std::size_t>(std::floor(x));
  const std::size_t j = std::min(i + 1, track.size() - 1);
  const double f = x - static_cast<double>(i);
  const auto a = track[i].ToArray(), b = track[j].ToArray();
  std::array<double, Articulation::kCount> v{};
  for (int m = 0; m < Articulation::kCount; ++m) {
    v[static_cast<std::size_t>(m)] =
        (1.0 - f) * a[static_cast<std::size_t>(m)] + f * b[static_cast<std::size_t>(m)];
  }
  return Articulation::FromArray(v);
}

}  // namespace speechmesh
