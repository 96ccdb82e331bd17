#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/speech/features.h"
#include "core/speech/label_stream.h"
#include "tests/support/test_util.h"

namespace speechmesh {
namespace {

using test::DefaultInventory;
using test::Ph;

// The SPV from its definition, in seconds and doubles, looping over every label for every frame.
std::vector<std::vector<double>> NaiveSpv(const LabelSequence& s, int frames, int phones, double J = 0.28,
                                          double sigma = 0.4) {
  std::vector<std::vector<double>> out(static_cast<std::size_t>(frames),
                                       std::vector<double>(static_cast<std::size_t>(phones), 0.0));
  for (int k = 0; k < frames; ++k) {
    const double t = 0.02 * k;
    for (const auto& l : s.labels) {
      const double b = l.start / 1e6, e = l.end / 1e6;
      const double c = 0.5 * (b + e), h = 0.5 * ((e - b) + J);
      if (std::abs(t - c) <= h + 1e-12) {
        const double w = std::exp(-0.5 * std::pow((t - c) / (sigma * h), 2));
        auto& v = out[static_cast<std::size_t>(k)][static_cast<std::size_t>(l.phone)];
        v = std::max(v, w);
      }
    }
  }
  return out;
}

LabelSequence RandomLabels(std::mt19937& rng, Micros total_us) {
  std::uniform_int_distribution<int> phone(0, DefaultInventory().size() - 1);
  std::uniform_int_distribution<Micros> dur(0, 250000);
  LabelSequence s;
  s.source = "random";
  Micros t = 0;
  while (t < total_us) {
    // Durations on a 1 us grid, zero-length ones included, occasionally repeating a phoneme.
    const Micros d = dur(rng) < 5000 ? 0 : dur(rng);
    const PhoneId p = (!s.labels.empty() && rng() % 4 == 0) ? s.labels.back().phone : phone(rng);
    s.labels.push_back({t, t + d, p, "", 0});
    t += d;
  }
  return s;
}

FeatureConfig SpvConfigOnly() {
  FeatureConfig c;
  c.set = FeatureSet::kS;
  return c;
}

TEST(Spv, HandComputedWindowOfOnePhoneme) {
  // One "aa" over [100 ms, 200 ms]: c = 150 ms, h = (100 + 280) / 2 = 190 ms, sigma h = 76 ms.
  LabelSequence s;
  s.labels = {{0, 100000, Ph("sil"), "", 0}, {100000, 200000, Ph("aa"), "", 0}};
  const auto m = ComputeSpv(s, 20, SpvConfigOnly(), DefaultInventory());
  const auto aa = static_cast<Eigen::Index>(Ph("aa"));
  EXPECT_NEAR(m(0, aa), std::exp(-0.5 * std::pow(150.0 / 76.0, 2)), 1e-6);   // t = 0: 150 ms < h from c
  EXPECT_NEAR(m(7, aa), std::exp(-0.5 * std::pow(10.0 / 76.0, 2)), 1e-6);    // t = 140 ms
  EXPECT_NEAR(m(17, aa), std::exp(-0.5 * std::pow(190.0 / 76.0, 2)), 1e-6);  // t = 340 ms: the window's edge
  EXPECT_EQ(m(18, aa), 0.0f);                                                // t = 360 ms: outside
  // The silence window: [0, 100 ms] -> c = 50, h = 190 ms.
  EXPECT_NEAR(m(0, Ph("sil")), std::exp(-0.5 * std::pow(50.0 / 76.0, 2)), 1e-6);
  for (int p = 0; p < DefaultInventory().size(); ++p) {
    if (p != Ph("aa") && p != Ph("sil")) {
      EXPECT_EQ(m(7, p), 0.0f);
    }
  }
}

TEST(Spv, OverlappingWindowsOfOnePhonemeTakeTheMaximum) {
  LabelSequence s;
  s.labels = {
      {0, 100000, Ph("m"), "", 0}, {100000, 160000, Ph("aa"), "", 0}, {160000, 260000, Ph("m"), "", 0}};
  const auto m = ComputeSpv(s, 25, SpvConfigOnly(), DefaultInventory());
  const auto ref = NaiveSpv(s, 25, DefaultInventory().size());
  for (int k = 0; k < 25; ++k) {
    const double w1 = SpvWeight(0, 100000, k * 20000, 280000, 0.4);
    const double w2 = SpvWeight(160000, 260000, k * 20000, 280000, 0.4);
    EXPECT_NEAR(m(k, Ph("m")), std::max(w1, w2), 1e-7) << k;
    EXPECT_NEAR(m(k, Ph("m")), ref[static_cast<std::size_t>(k)][static_cast<std::size_t>(Ph("m"))], 1e-6)
        << k;
  }
}

TEST(Spv, MatchesNaiveDefinitionOnRealLabels) {
  const std::string path = test::SharedData("cmu-arctic/arctic_a0009_phone.lab");
  SPEECHMESH_REQUIRE_DATA(path);
  const auto s = ReadLabelFile(path, DefaultInventory());
  const int frames = static_cast<int>(s.end_time() / 20000) + 10;
  const auto m = ComputeSpv(s, frames, SpvConfigOnly(), DefaultInventory());
  const auto ref = NaiveSpv(s, frames, DefaultInventory().size());
  for (int k = 0; k < frames; ++k) {
    for (int p = 0; p < DefaultInventory().size(); ++p) {
      ASSERT_NEAR(m(k, p), ref[static_cast<std::size_t>(k)][static_cast<std::size_t>(p)], 1e-6)
          << k << "," << p;
    }
  }
}

TEST(LabelStream, IncrementalEqualsOfflineExactly) {
  std::mt19937 rng(42);
  for (int trial = 0; trial < 30; ++trial) {
    const auto labels = RandomLabels(rng, 4'000'000);
    const int frames = static_cast<int>(labels.end_time() / 20000) + 12;
    const auto offline = ComputeSpv(labels, frames, SpvConfigOnly(), DefaultInventory());
    LabelStream ls({}, DefaultInventory().size(), DefaultInventory().silence(), 64);
    std::vector<float> row(static_cast<std::size_t>(DefaultInventory().size()));
    int next = 0;
    auto read_ready = [&] {
      for (; next < frames && ls.SpvReady(next * 20000); ++next) {
        ls.Spv(next * 20000, row);
        for (int p = 0; p < DefaultInventory().size(); ++p) {
          ASSERT_EQ(row[static_cast<std::size_t>(p)], offline(next, p))
              << "trial " << trial << " frame " << next;
        }
        ls.Prune(next * 20000 - 140001);
      }
    };
    // Events arrive with unknown ends (the next start closes them); the watermark trails behind.
    for (std::size_t i = 0; i < labels.labels.size(); ++i) {
      const auto& l = labels.labels[i];
      const bool known_end = rng() % 3 == 0;
      ASSERT_EQ(ls.Push({l.start, known_end ? l.end : kUnknownEnd, l.phone}), LabelStream::Status::kOk);
      if (known_end && i + 1 < labels.labels.size() && rng() % 2 == 0) {
        ls.SetWatermark(labels.labels[i + 1].start);
      } else {
        ls.SetWatermark(l.start);
      }
      read_ready();
    }
    // If the last event's end was unknown, close it where the labels end; then all labels are in.
    ls.CloseOpen(labels.labels.back().end);
    ls.Finish();
    read_ready();
    EXPECT_EQ(next, frames) << "trial " << trial;
  }
}

TEST(LabelStream, ReadinessNeedsLabelsHalfJBeyondTheFrame) {
  LabelStream ls({}, DefaultInventory().size(), DefaultInventory().silence());
  EXPECT_EQ(ls.spv_lookahead(), 140000);
  ASSERT_EQ(ls.Push({0, 200000, Ph("aa")}), LabelStream::Status::kOk);
  ls.SetWatermark(300000);
  EXPECT_TRUE(ls.SpvReady(159999));
  EXPECT_FALSE(ls.SpvReady(160000));  // an event may still start at 300 ms and reach back to 160 ms
  // An open event blocks every frame its window may reach.
  ASSERT_EQ(ls.Push({300000, kUnknownEnd, Ph("m")}), LabelStream::Status::kOk);
  ls.SetWatermark(900000);
  EXPECT_TRUE(ls.SpvReady(159999));
  EXPECT_FALSE(ls.SpvReady(160000));
  ASSERT_EQ(ls.CloseOpen(400000), LabelStream::Status::kOk);
  EXPECT_TRUE(ls.SpvReady(759999));
  EXPECT_FALSE(ls.SpvReady(760000));
}

TEST(LabelStream, ACutShorterThanHalfJNeedsTheLabelsOnlyToTheCut) {
  // A label look-ahead cut of 20 ms (a live budget's): S(t) counts only what starts by t + 20 ms, cut
  // there, so it is final once the labels are known past t + 20 ms, not t + J/2 = 140 ms.
  SpvConfig cut;
  cut.future_ms = 20.0;
  LabelStream ls(cut, DefaultInventory().size(), DefaultInventory().silence());
  EXPECT_EQ(ls.spv_cut_us(), 20000);
  ASSERT_EQ(ls.Push({0, 200000, Ph("aa")}), LabelStream::Status::kOk);
  ls.SetWatermark(200000);
  EXPECT_TRUE(ls.SpvReady(179999));
  EXPECT_FALSE(ls.SpvReady(180000));  // an event may still start at 200 ms, inside t + 20 ms
  // An open event runs at least to the watermark: past t + 20 ms its cut end is known.
  ASSERT_EQ(ls.Push({200000, kUnknownEnd, Ph("m")}), LabelStream::Status::kOk);
  ls.SetWatermark(300000);
  EXPECT_TRUE(ls.SpvReady(279999));
  EXPECT_FALSE(ls.SpvReady(280000));
  // Its value at t = 250 ms: the "m" window of [200, 270] ms (cut at t + 20), by the definition.
  std::vector<float> out(static_cast<std::size_t>(DefaultInventory().size()));
  ls.Spv(250000, out);
  const double c = 0.235, h = 0.5 * (0.070 + 0.28);
  EXPECT_NEAR(out[static_cast<std::size_t>(Ph("m"))], std::exp(-0.5 * std::pow((0.25 - c) / (0.4 * h), 2)),
              1e-6);
  // With the whole labels the same frame gives the same value: the event ends later than the cut.
  LabelStream whole(cut, DefaultInventory().size(), DefaultInventory().silence());
  ASSERT_EQ(whole.Push({0, 200000, Ph("aa")}), LabelStream::Status::kOk);
  ASSERT_EQ(whole.Push({200000, 500000, Ph("m")}), LabelStream::Status::kOk);
  whole.Finish();
  std::vector<float> ref(out.size());
  whole.Spv(250000, ref);
  for (std::size_t i = 0; i < out.size(); ++i) EXPECT_FLOAT_EQ(out[i], ref[i]) << i;
  // A cut of J/2 or more changes nothing in the readiness: the whole windows count.
  SpvConfig wide;
  wide.future_ms = 160.0;
  EXPECT_EQ(LabelStream(wide, DefaultInventory().size(), DefaultInventory().silence()).spv_cut_us(), -1);
}

TEST(LabelStream, RejectsBadEventsWithAStatus) {
  LabelStream ls({}, DefaultInventory().size(), DefaultInventory().silence(), 4);
  EXPECT_EQ(ls.Push({0, 100, 999}), LabelStream::Status::kUnknownPhone);
  EXPECT_EQ(ls.Push({-5, 100, 1}), LabelStream::Status::kBadTime);
  EXPECT_EQ(ls.Push({50, 10, 1}), LabelStream::Status::kBadTime);
  EXPECT_EQ(ls.Push({0, 100, 1}), LabelStream::Status::kOk);
  EXPECT_EQ(ls.Push({50, 200, 1}), LabelStream::Status::kOverlap);
  EXPECT_EQ(ls.Push({100, kUnknownEnd, 2}), LabelStream::Status::kOk);
  EXPECT_EQ(ls.Push({90, 300, 1}), LabelStream::Status::kOutOfOrder);
  ls.SetWatermark(500);
  EXPECT_EQ(ls.Push({400, 600, 1}), LabelStream::Status::kBeforeWatermark);
  EXPECT_EQ(ls.Push({600, 700, 1}), LabelStream::Status::kOk);  // closes the open one at 600
  EXPECT_EQ(ls.PhoneAt(599), 2);
  // A gap is filled with silence; the store is full at 4.
  EXPECT_EQ(ls.Push({800, 900, 3}), LabelStream::Status::kFull);
  EXPECT_EQ(ls.size(), 3u);
  ls.Prune(701);
  EXPECT_EQ(ls.size(), 0u);
  EXPECT_EQ(ls.Push({800, 900, 3}), LabelStream::Status::kOk);
  EXPECT_EQ(ls.PhoneAt(750), DefaultInventory().silence());
  EXPECT_EQ(ls.PhoneAt(850), 3);
}

TEST(PFeature, OneHotPhonemesAtTheContextTimes) {
  LabelSequence s;
  s.source = "hand";
  s.labels = {
      {0, 100000, Ph("sil"), "", 0}, {100000, 300000, Ph("aa"), "", 0}, {300000, 400000, Ph("m"), "", 0}};
  FeatureConfig c;
  c.set = FeatureSet::kP;
  const std::vector<float> audio(16000 / 2, 0.0f);  // 0.5 s: 26 frames
  const auto m = ComputeFeatures(audio, &s, c, DefaultInventory());
  const int np = DefaultInventory().size();
  ASSERT_EQ(m.rows(), 26);
  ASSERT_EQ(m.cols(), 15 * np);
  // Frame 10 (200 ms) samples 60, 80, ..., 340 ms.
  for (int i = 0; i < 15; ++i) {
    const int t_ms = 200 + 20 * (i - 7);
    const PhoneId expected = t_ms < 100 ? Ph("sil") : t_ms < 300 ? Ph("aa") : Ph("m");
    for (int p = 0; p < np; ++p)
      EXPECT_EQ(m(10, i * np + p), p == expected ? 1.0f : 0.0f) << t_ms << " " << p;
  }
  // Before the labels start and after they end: silence.
  EXPECT_EQ(m(0, 0 * np + Ph("sil")), 1.0f);
  EXPECT_EQ(m(25, 14 * np + Ph("sil")), 1.0f);
}

}  // namespace
}  // namespace speechmesh
