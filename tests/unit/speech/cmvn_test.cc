// The causal cepstral normalisation: against a naive re-implementation of its definition, on hand-made
// frames; its properties on real speech (a gain does not change the normalised features once the estimate
// has settled; pauses and a noise floor do not move it; a quiet microphone is taken up at the release
// rate); streaming equals offline with it on; the prior is the training speech's statistics and survives
// the model file.
#include "core/speech/cmvn.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "core/speech/audio.h"
#include "core/speech/features.h"
#include "core/speech/mfcc.h"
#include "tests/support/test_util.h"

namespace speechmesh {
namespace {

// The definition, written out once more on doubles.
struct NaiveCmvn {
  NormConfig c;
  MfccConfig m;
  std::vector<double> mean, var, energies;
  long n = 0;
  NaiveCmvn(const NormConfig& cfg, const MfccConfig& mf) : c(cfg), m(mf) {
    mean.assign(c.prior_mean.begin(), c.prior_mean.end());
    var.assign(c.prior_var.begin(), c.prior_var.end());
  }
  std::vector<double> Apply(const std::vector<double>& x, double energy_db) {
    energies.push_back(energy_db);
    const auto window = static_cast<std::size_t>(c.floor_window_ms / m.hop_ms);
    double floor = energy_db;
    for (std::size_t i = energies.size() > window ? energies.size() - window : 0; i < energies.size(); ++i)
      floor = std::min(floor, energies[i]);
    if (energy_db > floor + c.gate_db) {
      const double a = m.hop_ms / c.window_ms;
      for (std::size_t i = 0; i < x.size(); ++i) {
        const double d = x[i] - mean[i];
        mean[i] += a * d;
        var[i] = (1 - a) * (var[i] + a * d * d);
      }
      ++n;
    }
    std::vector<double> y = x;
    for (std::size_t i = c.c0 ? 0 : 1; i < x.size(); ++i) {
      y[i] = x[i] - mean[i];
      if (c.mode == NormMode::kMvn) y[i] /= std::sqrt(var[i]);
    }
    return y;
  }
};

TEST(Cmvn, FollowsItsDefinitionFrameByFrame) {
  MfccConfig m;
  m.num_ceps = 4;
  for (NormMode mode : {NormMode::kCmn, NormMode::kMvn}) {
    for (bool c0 : {true, false}) {
      NormConfig c;
      c.mode = mode;
      c.c0 = c0;
      c.window_ms = 400.0;
      c.prior_mean = {-10.0f, 1.0f, 0.5f, -0.2f};
      c.prior_var = {4.0f, 1.0f, 0.5f, 0.25f};
      RunningCmvn run(c, m);
      NaiveCmvn ref(c, m);
      std::mt19937 rng(3);
      std::normal_distribution<double> nd;
      for (int f = 0; f < 600; ++f) {
        // Loud stretches, pauses 40 dB down, and a quiet stretch.
        const double level = f % 100 < 60 ? -5.0 : (f < 400 ? -55.0 : -25.0);
        std::vector<double> x = {level + nd(rng), nd(rng), 0.5 * nd(rng), 2.0 + nd(rng)};
        std::vector<float> xf(x.begin(), x.end());
        for (std::size_t i = 0; i < x.size(); ++i) x[i] = xf[i];  // the same float inputs
        const float energy = static_cast<float>(level + nd(rng));
        run.Apply(xf, energy);
        const auto y = ref.Apply(x, energy);
        for (std::size_t i = 0; i < y.size(); ++i) ASSERT_NEAR(xf[i], y[i], 1e-3 * (1 + std::abs(y[i]))) << f;
      }
      EXPECT_EQ(run.speech_frames(), ref.n);
      EXPECT_GT(ref.n, 300);
      EXPECT_LT(ref.n, 600);  // the pauses did not count
    }
  }
}

TEST(Cmvn, ConfigurationErrorsNameTheKey) {
  NormConfig c;
  c.prior_mean = {1.0f, 2.0f};
  c.prior_var = {1.0f, 2.0f};
  EXPECT_NE(test::ErrorOf([&] { c.Validate(13); }).find("2 means and 2 variances for 13"), std::string::npos);
  c.prior_mean.assign(13, 0.0f);
  c.prior_var.assign(13, 1.0f);
  c.prior_var[5] = 0.0f;
  EXPECT_NE(test::ErrorOf([&] { c.Validate(13); }).find("coefficient 5"), std::string::npos);
  c.prior_var[5] = 1.0f;
  c.window_ms = 0.0;
  EXPECT_NE(test::ErrorOf([&] { c.Validate(13); }).find("norm.window_ms"), std::string::npos);
  EXPECT_NE(test::ErrorOf([] { ParseNormMode("z"); }).find("unknown normalisation 'z'"), std::string::npos);
}

TEST(Cmvn, ThePriorIsTheSpeechFramesStatistics) {
  MfccConfig m;
  m.num_ceps = 2;
  NormConfig c;
  c.gate_db = 10.0;
  // The gate: more than 10 dB above the lowest energy of the last 2 s (every frame here), starting afresh
  // on each utterance. a: -40 is its own floor (not speech), -25 and -15 are speech, -45 is the new floor;
  // b: -60 is the floor, -45 is speech.
  FeatureMatrix a(4, 2), b(2, 2);
  a << 50.0, 50.0, 0.0, 1.0, -5.0, 3.0, -30.0, 100.0;
  b << 10.0, -1.0, 9.0, -3.0;
  const std::vector<FeatureMatrix> u = {a, b};
  const std::vector<std::vector<float>> e = {{-40.0f, -25.0f, -15.0f, -45.0f}, {-60.0f, -45.0f}};
  LearnNormPrior(u, e, m, &c);
  // Speech rows: (0, 1), (-5, 3), (9, -3).
  const double m0 = 4.0 / 3.0, m1 = 1.0 / 3.0;
  EXPECT_NEAR(c.prior_mean[0], m0, 1e-5);
  EXPECT_NEAR(c.prior_mean[1], m1, 1e-5);
  EXPECT_NEAR(c.prior_var[0], ((0 - m0) * (0 - m0) + (-5 - m0) * (-5 - m0) + (9 - m0) * (9 - m0)) / 3.0,
              1e-4);
  EXPECT_NEAR(c.prior_var[1], ((1 - m1) * (1 - m1) + (3 - m1) * (3 - m1) + (-3 - m1) * (-3 - m1)) / 3.0,
              1e-4);
  const std::vector<FeatureMatrix> none = {FeatureMatrix(0, 2)};
  const std::vector<std::vector<float>> no_energy = {{}};
  EXPECT_NE(test::ErrorOf([&] { LearnNormPrior(none, no_energy, m, &c); }).find("no speech"),
            std::string::npos);
  EXPECT_NE(test::ErrorOf([&] { LearnNormPrior(u, no_energy, m, &c); }).find("one energy track"),
            std::string::npos);
}

std::vector<float> RealSpeech(int repeats) {
  const Audio a = ReadAudioFile(test::SharedData("cmu-arctic/arctic_a0009.wav"));
  std::vector<float> out;
  for (int r = 0; r < repeats; ++r) {
    out.insert(out.end(), a.samples.begin(), a.samples.end());
    out.insert(out.end(), 8000, 0.0f);
  }
  // A noise floor, as a microphone has (-66 dBFS).
  std::mt19937 rng(1);
  std::normal_distribution<float> nd(0.0f, 0.0005f);
  for (float& x : out) x += nd(rng);
  return out;
}

NormConfig PriorFrom(const std::vector<float>& x, NormMode mode, const MfccConfig& m) {
  NormConfig c;
  c.mode = mode;
  std::vector<std::vector<float>> e(1);
  const std::vector<FeatureMatrix> u = {ComputeMfcc(x, m, nullptr, &e[0])};
  LearnNormPrior(u, e, m, &c);
  return c;
}

TEST(Cmvn, AGainDoesNotChangeTheNormalisedSpeechOnceSettled) {
  SPEECHMESH_REQUIRE_DATA(test::SharedData("cmu-arctic/arctic_a0009.wav"));
  const MfccConfig m;
  const auto x = RealSpeech(6);  // 21 s
  std::vector<float> quiet = x;
  for (float& v : quiet) v *= 0.1f;  // -20 dB: within the gate of the prior's level
  for (NormMode mode : {NormMode::kCmn, NormMode::kMvn}) {
    const NormConfig c = PriorFrom(x, mode, m);
    const FeatureMatrix raw_a = ComputeMfcc(x, m), raw_b = ComputeMfcc(quiet, m);
    const FeatureMatrix a = ComputeMfcc(x, m, &c), b = ComputeMfcc(quiet, m, &c);
    // Raw c0 differs by 20 dB all along; normalised, it agrees after 10 s (3 time constants).
    std::vector<float> energy;
    ComputeMfcc(x, m, nullptr, &energy);
    const Eigen::Index k0 = 50 * 10;
    double raw_gap = 0.0, gap = 0.0, spread = 0.0;
    int n = 0;
    for (Eigen::Index k = k0; k < a.rows(); ++k) {
      if (energy[static_cast<std::size_t>(k)] < *std::max_element(energy.begin(), energy.end()) - 25.0f)
        continue;  // speech only
      raw_gap += std::abs(raw_a(k, 0) - raw_b(k, 0));
      gap += std::abs(a(k, 0) - b(k, 0));
      spread += std::abs(a(k, 0));
      ++n;
    }
    ASSERT_GT(n, 300);
    EXPECT_NEAR(raw_gap / n, DbToC0(20.0, m.num_filters), 0.5);
    EXPECT_LT(gap / n, 0.1 * raw_gap / n) << NormModeName(mode);
    EXPECT_LT(gap / n, 0.3 * spread / n) << NormModeName(mode);
  }
}

TEST(Cmvn, PausesDoNotMoveTheEstimateAndAQuietMicrophoneIsTakenUp) {
  SPEECHMESH_REQUIRE_DATA(test::SharedData("cmu-arctic/arctic_a0009.wav"));
  const MfccConfig m;
  const auto speech = RealSpeech(1);
  NormConfig c = PriorFrom(speech, NormMode::kCmn, m);
  {
    // Speech, then 6 s of the noise floor alone: not one noise frame updates the estimate.
    RunningCmvn run(c, m);
    MfccStream s(m, 0, 4096);
    std::vector<float> x = speech;
    x.insert(x.end(), 16000 * 6, 0.0f);
    std::mt19937 rng(2);
    std::normal_distribution<float> nd(0.0f, 0.0005f);
    for (std::size_t i = speech.size(); i < x.size(); ++i) x[i] = nd(rng);
    s.AcceptWaveform(std::span<const float>(x).first(speech.size()));
    std::vector<float> f(13);
    std::int64_t j = 0;
    for (; j < s.end_frame(); ++j) {
      std::copy(s.Frame(j).begin(), s.Frame(j).end(), f.begin());
      run.Apply(f, s.EnergyDb(j));
    }
    const long after_speech = run.speech_frames();
    const std::vector<float> mean(run.mean().begin(), run.mean().end());
    EXPECT_GT(after_speech, 80);
    s.AcceptWaveform(std::span<const float>(x).subspan(speech.size()));
    for (; j < s.end_frame(); ++j) {
      std::copy(s.Frame(j).begin(), s.Frame(j).end(), f.begin());
      run.Apply(f, s.EnergyDb(j));
    }
    EXPECT_EQ(run.speech_frames(), after_speech);
    for (int i = 0; i < 13; ++i)
      EXPECT_EQ(run.mean()[static_cast<std::size_t>(i)], mean[static_cast<std::size_t>(i)]);
  }
  {
    // 40 dB quieter than the prior: it counts from its first words, and the estimate moves to it.
    std::vector<float> quiet = RealSpeech(4);
    for (float& v : quiet) v *= 0.01f;
    RunningCmvn run(c, m);
    std::vector<float> energy;
    const FeatureMatrix raw = ComputeMfcc(quiet, m, nullptr, &energy);
    long at_1s = -1;
    for (Eigen::Index k = 0; k < raw.rows(); ++k) {
      std::vector<float> f(raw.row(k).data(), raw.row(k).data() + 13);
      run.Apply(f, energy[static_cast<std::size_t>(k)]);
      if (k == 50) at_1s = run.speech_frames();
    }
    EXPECT_GT(at_1s, 10);
    EXPECT_GT(run.speech_frames(), 100);
    EXPECT_NEAR(run.mean()[0], raw.col(0).maxCoeff() - DbToC0(8.0, m.num_filters),
                DbToC0(8.0, m.num_filters));
  }
}

TEST(Cmvn, StreamingWithNormalisationEqualsOffline) {
  FeatureConfig c;
  c.set = FeatureSet::kC;
  c.norm.mode = NormMode::kMvn;
  c.norm.c0 = false;
  c.norm.window_ms = 500.0;
  std::mt19937 rng(4);
  std::normal_distribution<float> nd(0.0f, 0.1f);
  std::vector<float> x(16000 * 3);
  for (std::size_t i = 0; i < x.size(); ++i) x[i] = nd(rng) * (i % 16000 < 9000 ? 1.0f : 0.01f);
  c.norm.prior_mean.assign(13, 0.0f);
  c.norm.prior_var.assign(13, 1.0f);
  std::vector<float> energy;
  ComputeMfcc(x, c.mfcc, nullptr, &energy);
  c.norm.prior_mean[0] = ComputeMfcc(x, c.mfcc).col(0).maxCoeff();
  const FeatureMatrix offline = ComputeFeatures(x, nullptr, c, test::DefaultInventory());
  const FeatureMatrix raw = ComputeFeatures(
      x, nullptr,
      [&] {
        FeatureConfig r = c;
        r.norm.mode = NormMode::kNone;
        return r;
      }(),
      test::DefaultInventory());
  EXPECT_GT((offline - raw).cwiseAbs().maxCoeff(), 0.5f);  // the normalisation did something
  FeatureStream fs(c, test::DefaultInventory().size(), test::DefaultInventory().silence());
  std::vector<float> row(static_cast<std::size_t>(fs.dim()));
  std::int64_t next = 0;
  for (std::size_t at = 0; at < x.size();) {
    const std::size_t n = std::min<std::size_t>(1 + rng() % 700, x.size() - at);
    fs.AcceptWaveform(std::span<const float>(x).subspan(at, n));
    at += n;
    if (at == x.size()) fs.InputFinished();
    for (; next < fs.end_frame(); ++next) {
      ASSERT_EQ(fs.ComputeFrame(next, row), FeatureStream::FrameStatus::kOk);
      for (Eigen::Index j = 0; j < offline.cols(); ++j)
        ASSERT_EQ(row[static_cast<std::size_t>(j)], offline(next, j));
    }
  }
  EXPECT_EQ(next, offline.rows());
}

}  // namespace
}  // namespace speechmesh
