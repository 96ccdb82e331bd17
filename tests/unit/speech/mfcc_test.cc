#include "core/speech/mfcc.h"

#include <gtest/gtest.h>
#include <sndfile.h>

#include <cmath>
#include <numbers>
#include <random>

#include "core/base/error.h"
#include "core/speech/audio.h"
#include "tests/support/naive_mfcc.h"
#include "tests/support/test_util.h"

namespace speechmesh {
namespace {

using test::NaiveMfccAt;
using test::NaivePreemphasis;

std::vector<float> Noise(std::size_t n, unsigned seed, float amp = 0.3f) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> d(0.0f, amp);
  std::vector<float> x(n);
  for (auto& v : x) v = d(rng);
  return x;
}

std::vector<float> Tone(std::size_t n, double hz, double rate = 16000.0, double amp = 0.5) {
  std::vector<float> x(n);
  for (std::size_t i = 0; i < n; ++i)
    x[i] = static_cast<float>(amp * std::sin(2.0 * std::numbers::pi * hz * i / rate));
  return x;
}

TEST(Mfcc, FrameCountIsOnePlusFloorSamplesOverHop) {
  MfccConfig cfg;
  for (std::size_t n : {640u, 641u, 959u, 960u, 961u, 16000u, 16319u}) {
    const auto m = ComputeMfcc(Noise(n, 1), cfg);
    EXPECT_EQ(m.rows(), static_cast<Eigen::Index>(1 + n / 320)) << n << " samples";
    EXPECT_EQ(m.cols(), 13);
  }
}

TEST(Mfcc, MatchesNaiveReferenceOnNoise) {
  MfccConfig cfg;
  const auto x = Noise(16000 / 2 + 77, 7);
  const auto m = ComputeMfcc(x, cfg);
  const auto y = NaivePreemphasis(x, 0.97);
  double worst = 0.0;
  for (Eigen::Index j = 0; j < m.rows(); ++j) {
    const auto ref = NaiveMfccAt(y, j * 320, {});
    for (int c = 0; c < 13; ++c)
      worst = std::max(worst, std::abs(ref[static_cast<std::size_t>(c)] - m(j, c)));
  }
  // float FFT and float accumulation against a double direct DFT.
  EXPECT_LT(worst, 2e-3);
}

TEST(Mfcc, MatchesNaiveReferenceOnRealSpeech) {
  const std::string wav = test::SharedData("cmu-arctic/arctic_a0009.wav");
  SPEECHMESH_REQUIRE_DATA(wav);
  const Audio a = ReadAudioFile(wav);
  ASSERT_EQ(a.sample_rate, 16000);
  const auto m = ComputeMfcc(a.samples, {});
  const auto y = NaivePreemphasis(a.samples, 0.97);
  // Every 7th frame keeps the O(N^2) reference quick; includes the first and the last (zero padded).
  std::vector<Eigen::Index> frames;
  for (Eigen::Index j = 0; j < m.rows(); j += 7) frames.push_back(j);
  frames.push_back(m.rows() - 1);
  for (Eigen::Index j : frames) {
    const auto ref = NaiveMfccAt(y, j * 320, {});
    for (int c = 0; c < 13; ++c) {
      EXPECT_NEAR(m(j, c), ref[static_cast<std::size_t>(c)],
                  2e-3 * std::max(1.0, std::abs(ref[static_cast<std::size_t>(c)])))
          << "frame " << j << " coefficient " << c;
    }
  }
}

TEST(Mfcc, NonDefaultSettingsMatchNaiveReference) {
  MfccConfig cfg;
  cfg.window_ms = 25.0;
  cfg.hop_ms = 10.0;
  cfg.fft_size = 512;
  cfg.num_filters = 40;
  cfg.low_hz = 20.0;
  cfg.high_hz = 7600.0;
  cfg.num_ceps = 20;
  cfg.preemphasis = 0.9;
  test::NaiveMfccParams p{16000, 0.9, 400, 160, 512, 40, 20.0, 7600.0, 1e-10, 20};
  const auto x = Noise(4000, 3);
  const auto m = ComputeMfcc(x, cfg);
  ASSERT_EQ(m.rows(), 1 + 4000 / 160);
  const auto y = NaivePreemphasis(x, 0.9);
  for (Eigen::Index j = 0; j < m.rows(); j += 3) {
    const auto ref = NaiveMfccAt(y, j * 160, p);
    for (int c = 0; c < 20; ++c)
      EXPECT_NEAR(m(j, c), ref[static_cast<std::size_t>(c)], 2e-3) << j << "," << c;
  }
}

TEST(Mfcc, ToneOf1kHzPeaksInTheBandHolding1kHz) {
  MfccConfig cfg;
  MfccComputer comp(cfg);
  const auto x = Tone(640, 1000.0);
  std::vector<float> y(640), out(13);
  for (std::size_t n = 0; n < 640; ++n) y[n] = x[n] - (n ? 0.97f * x[n - 1] : 0.0f);
  comp.Compute(y, out);
  const auto lm = comp.last_log_mel();
  const auto peak = std::max_element(lm.begin(), lm.end()) - lm.begin();
  // The band whose mel range contains 1 kHz with the largest weight there (computed from the formula).
  const double m1k = HzToMel(1000.0);
  const double step = HzToMel(8000.0) / 27.0;
  const int expected = static_cast<int>(std::lround(m1k / step)) - 1;  // the filter centred nearest 1 kHz
  EXPECT_EQ(peak, expected);
  EXPECT_GT(m1k, step * expected);        // 1 kHz lies inside that filter: above its lower edge
  EXPECT_LT(m1k, step * (expected + 2));  // and below its upper edge
}

TEST(Mfcc, SilenceGivesTheFloor) {
  const auto m = ComputeMfcc(std::vector<float>(3200, 0.0f), {});
  const double floor_log = std::log(1e-10);
  for (Eigen::Index j = 0; j < m.rows(); ++j) {
    EXPECT_NEAR(m(j, 0), std::sqrt(26.0) * floor_log, 1e-3);  // orthonormal DCT of a constant
    for (int c = 1; c < 13; ++c) EXPECT_NEAR(m(j, c), 0.0, 1e-3);
  }
}

TEST(Mfcc, FilterWeightsAreTrianglesInMelWithPeakOne) {
  MfccConfig cfg;
  MfccComputer comp(cfg);
  const double step = HzToMel(8000.0) / 27.0;
  for (int f = 0; f < 26; ++f) {
    float peak = 0.0f;
    for (int k = 0; k <= 512; ++k) {
      const double m = HzToMel(k * 16000.0 / 1024.0);
      const double l = step * f, c = step * (f + 1), r = step * (f + 2);
      const double w = (m > l && m <= c) ? (m - l) / (c - l) : (m > c && m < r) ? (r - m) / (r - c) : 0.0;
      EXPECT_NEAR(comp.FilterWeight(f, k), w, 1e-6) << "filter " << f << " bin " << k;
      peak = std::max(peak, comp.FilterWeight(f, k));
    }
    EXPECT_LE(peak, 1.0f);
    EXPECT_GT(peak, 0.5f) << "filter " << f << " has a bin near its centre";
  }
}

// A copy shares the tables and has its own FFT and scratch: each gives the naive reference's cepstra on
// its own frames, whichever ran last, and a stream copied midway goes on with the original's bits.
TEST(Mfcc, ACopyComputesWhatTheOriginalDoesAndAStreamCopyGoesOnFromTheSameState) {
  MfccConfig cfg;
  MfccComputer a(cfg);
  MfccComputer b(a);
  const std::vector<double> y = NaivePreemphasis(Noise(16000, 7), 0.97);
  const auto n = static_cast<std::size_t>(cfg.window_samples());
  std::vector<float> frame(n), out(static_cast<std::size_t>(cfg.num_ceps));
  for (int j = 2; j < 20; ++j) {
    const auto centre = static_cast<std::size_t>(j * 320);
    for (std::size_t i = 0; i < n; ++i) frame[i] = static_cast<float>(y[centre - n / 2 + i]);
    (j % 2 == 0 ? a : b).Compute(frame, out);  // taking turns
    const std::vector<double> ref = NaiveMfccAt(y, static_cast<std::int64_t>(centre), {});
    for (std::size_t c = 0; c < out.size(); ++c) EXPECT_NEAR(out[c], ref[c], 2e-3) << "frame " << j;
  }
  for (int f = 0; f < cfg.num_filters; ++f) EXPECT_EQ(a.FilterWeight(f, 40), b.FilterWeight(f, 40));

  const std::vector<float> sig = Noise(24000, 8);
  MfccStream s(cfg, -8);
  s.AcceptWaveform(std::span<const float>(sig).first(9000));
  MfccStream t(s);
  s.AcceptWaveform(std::span<const float>(sig).subspan(9000));
  t.AcceptWaveform(std::span<const float>(sig).subspan(9000));
  ASSERT_EQ(s.end_frame(), t.end_frame());
  ASSERT_GT(s.end_frame(), 70);
  for (std::int64_t j = s.oldest_retained_frame(); j < s.end_frame(); ++j) {
    const auto fs = s.Frame(j), ft = t.Frame(j);
    EXPECT_TRUE(std::equal(fs.begin(), fs.end(), ft.begin())) << "frame " << j;
  }
}

TEST(MfccStream, AnyChunkingYieldsTheOfflineFrames) {
  const auto x = Noise(16000 * 3 + 123, 11);
  const auto offline = ComputeMfcc(x, {});
  for (std::size_t chunk : {1u, 7u, 319u, 320u, 641u, 4096u, 48000u}) {
    MfccStream s({}, 0, 4096);
    for (std::size_t at = 0; at < x.size(); at += chunk) {
      s.AcceptWaveform(std::span<const float>(x).subspan(at, std::min(chunk, x.size() - at)));
    }
    s.InputFinished();
    ASSERT_EQ(s.end_frame(), offline.rows()) << "chunk " << chunk;
    float worst = 0.0f;
    for (Eigen::Index j = 0; j < offline.rows(); ++j) {
      const auto f = s.Frame(j);
      for (int c = 0; c < 13; ++c)
        worst = std::max(worst, std::abs(f[static_cast<std::size_t>(c)] - offline(j, c)));
    }
    EXPECT_LE(worst, 1e-5f) << "chunk " << chunk;
  }
}

TEST(MfccStream, FramesBecomeReadyExactlyWhenTheirWindowIsComplete) {
  MfccStream s({});
  const auto x = Noise(2000, 5);
  for (std::size_t n = 1; n <= x.size(); ++n) {
    s.AcceptWaveform(std::span<const float>(x).subspan(n - 1, 1));
    // Frame j needs samples up to j * 320 + 320 (exclusive).
    const std::int64_t expected = n >= 320 ? static_cast<std::int64_t>((n - 320) / 320 + 1) : 0;
    ASSERT_EQ(s.end_frame(), expected) << n;
  }
}

TEST(MfccStream, NegativeFirstFrameYieldsFramesOnLeadingZeros) {
  const auto x = Noise(3000, 9);
  MfccStream s({}, -7);
  s.AcceptWaveform(x);
  s.InputFinished(7);
  EXPECT_EQ(s.first_frame(), -7);
  EXPECT_EQ(s.end_frame(), 1 + 3000 / 320 + 7);
  const auto y = NaivePreemphasis(x, 0.97);
  for (std::int64_t j : {-7, -2, -1, 0, 3, 9, 12, 16}) {
    const auto ref = NaiveMfccAt(y, j * 320, {});
    const auto f = s.Frame(j);
    for (int c = 0; c < 13; ++c)
      EXPECT_NEAR(f[static_cast<std::size_t>(c)], ref[static_cast<std::size_t>(c)], 2e-3) << j;
  }
}

TEST(MfccStream, RetainsOnlyTheNewestFrames) {
  MfccStream s({}, 0, 8);
  s.AcceptWaveform(Noise(320 * 20, 2));
  EXPECT_EQ(s.end_frame(), 20);
  EXPECT_EQ(s.oldest_retained_frame(), 12);
  EXPECT_THROW(s.Frame(11), std::out_of_range);
  EXPECT_NO_THROW(s.Frame(19));
  EXPECT_THROW(s.Frame(20), std::out_of_range);
}

TEST(MfccConfig, InvalidValuesNameTheField) {
  auto expect_error = [](MfccConfig c, const std::string& field) {
    try {
      c.Validate();
      ADD_FAILURE() << "no error for " << field;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  MfccConfig c;
  c.fft_size = 512;
  expect_error(c, "mfcc.fft_size");
  c = {};
  c.num_ceps = 30;
  expect_error(c, "mfcc.num_ceps");
  c = {};
  c.high_hz = 9000;
  expect_error(c, "mfcc.high_hz");
  c = {};
  c.preemphasis = 1.0;
  expect_error(c, "mfcc.preemphasis");
}

}  // namespace
}  // namespace speechmesh
