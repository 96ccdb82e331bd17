#include "core/speech/features.h"

#include <gtest/gtest.h>

#include <random>

#include "core/base/error.h"
#include "core/speech/audio.h"
#include "tests/support/naive_mfcc.h"
#include "tests/support/test_util.h"

namespace speechmesh {
namespace {

using test::DefaultInventory;
using test::Ph;

std::vector<float> Noise(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> d(0.0f, 0.2f);
  std::vector<float> x(n);
  for (auto& v : x) v = d(rng);
  return x;
}

LabelSequence SomeLabels(Micros total) {
  LabelSequence s;
  s.source = "some";
  const char* cycle[] = {"sil", "m", "aa", "p", "iy", "s", "uw", "b"};
  Micros t = 0;
  for (int i = 0; t < total; ++i) {
    const Micros d = 40000 + (i * 37 % 9) * 15000;
    s.labels.push_back({t, t + d, Ph(cycle[i % 8]), "", 0});
    t += d;
  }
  return s;
}

TEST(ContextLayout, DefaultIsFifteenFramesAndA160msLookahead) {
  const auto l = MakeContextLayout({}, {});
  EXPECT_EQ(l.first_offset, -7);
  EXPECT_EQ(l.last_offset, 7);
  EXPECT_EQ(l.frames(), 15);
  EXPECT_EQ(l.audio_lookahead_us, 160000);
  FeatureConfig c;
  EXPECT_EQ(FeatureDim(c, 40), 15 * 13 + 40);
  EXPECT_EQ(FeatureLookahead(c).audio_us, 160000);
  EXPECT_EQ(FeatureLookahead(c).labels_us, 140000);
}

TEST(ContextLayout, AsymmetricAndZeroLookahead) {
  auto l = MakeContextLayout({300, 0}, {});
  EXPECT_EQ(l.first_offset, -14);  // window [t - 300, t]: centres t - 280 .. t - 20
  EXPECT_EQ(l.last_offset, -1);
  EXPECT_EQ(l.audio_lookahead_us, 0);
  l = MakeContextLayout({160, 80}, {});
  EXPECT_EQ(l.last_offset, 3);
  EXPECT_EQ(l.audio_lookahead_us, 80000);
  l = MakeContextLayout({160, 50}, {});
  EXPECT_EQ(l.last_offset, 1);  // 50 - 20 = 30 ms: one hop
  EXPECT_EQ(l.audio_lookahead_us, 40000);
  EXPECT_THROW(MakeContextLayout({0, 0}, {}), Error);
}

TEST(Features, ContextMatrixHoldsTheNeighbouringMfccFramesOnZeroPadding) {
  const auto x = Noise(16000 / 2 + 100, 3);  // 26 frames
  FeatureConfig c;
  c.set = FeatureSet::kC;
  const auto m = ComputeFeatures(x, nullptr, c, DefaultInventory());
  ASSERT_EQ(m.rows(), 1 + static_cast<Eigen::Index>(x.size()) / 320);
  ASSERT_EQ(m.cols(), 195);
  const auto y = test::NaivePreemphasis(x, 0.97);
  // Frames 0, the middle and the last: their context reaches into the padding at both ends.
  for (Eigen::Index k : {Eigen::Index{0}, Eigen::Index{3}, Eigen::Index{12}, m.rows() - 1}) {
    for (int i = -7; i <= 7; ++i) {
      const auto ref = test::NaiveMfccAt(y, (k + i) * 320, {});
      for (int cc = 0; cc < 13; ++cc) {
        EXPECT_NEAR(m(k, (i + 7) * 13 + cc), ref[static_cast<std::size_t>(cc)], 2e-3)
            << k << " " << i << " " << cc;
      }
    }
  }
}

TEST(Features, XIsCFollowedByS) {
  const auto x = Noise(16000, 4);
  const auto labels = SomeLabels(1'000'000);
  FeatureConfig cx, cc, cs;
  cc.set = FeatureSet::kC;
  cs.set = FeatureSet::kS;
  const auto X = ComputeFeatures(x, &labels, cx, DefaultInventory());
  const auto C = ComputeFeatures(x, nullptr, cc, DefaultInventory());
  const auto S = ComputeSpv(labels, X.rows(), cs, DefaultInventory());
  ASSERT_EQ(X.cols(), C.cols() + S.cols());
  EXPECT_EQ(X.leftCols(C.cols()), C);
  EXPECT_EQ(X.rightCols(S.cols()), S);
  const auto names = FeatureNames(cx, DefaultInventory());
  ASSERT_EQ(static_cast<Eigen::Index>(names.size()), X.cols());
  EXPECT_EQ(names.front(), "c0@-140");
  EXPECT_EQ(names[7 * 13 + 4], "c4@0");
  EXPECT_EQ(names[194], "c12@+140");
  EXPECT_EQ(names[195], "sil");
  EXPECT_THROW(ComputeFeatures(x, nullptr, cx, DefaultInventory()), Error);
}

TEST(FeatureStream, LiveAudioAndLaggingLabelsGiveTheOfflineFrames) {
  std::mt19937 rng(9);
  const auto x = Noise(16000 * 3 + 211, 5);
  const auto labels = SomeLabels(3'100'000);
  for (FeatureSet set : {FeatureSet::kX, FeatureSet::kP, FeatureSet::kC}) {
    FeatureConfig c;
    c.set = set;
    c.context = {200, 60};
    const auto offline = ComputeFeatures(x, &labels, c, DefaultInventory());
    FeatureStream fs(c, DefaultInventory().size(), DefaultInventory().silence(), 64, 32);
    std::vector<float> row(static_cast<std::size_t>(fs.dim()));
    std::int64_t next = 0;
    std::size_t next_label = 0;
    std::size_t at = 0;
    auto drain = [&] {
      for (; next < fs.end_frame(); ++next) {
        ASSERT_EQ(fs.ComputeFrame(next, row), FeatureStream::FrameStatus::kOk);
        for (Eigen::Index j = 0; j < offline.cols(); ++j) {
          ASSERT_EQ(row[static_cast<std::size_t>(j)], offline(next, j))
              << "set " << FeatureSetName(set) << " frame " << next;
        }
      }
    };
    while (at < x.size()) {
      const std::size_t n = std::min<std::size_t>(1 + rng() % 900, x.size() - at);
      fs.AcceptWaveform(std::span<const float>(x).subspan(at, n));
      at += n;
      // Labels arrive with unknown ends, up to ~200 ms behind the audio.
      const Micros audio_us = static_cast<Micros>(at) * 1000000 / 16000;
      while (next_label < labels.labels.size() && labels.labels[next_label].start + 200000 < audio_us) {
        const auto& l = labels.labels[next_label++];
        ASSERT_EQ(fs.PushLabel({l.start, kUnknownEnd, l.phone}), LabelStream::Status::kOk);
        fs.SetLabelWatermark(l.start);
      }
      drain();
    }
    fs.InputFinished();
    for (; next_label < labels.labels.size(); ++next_label) {
      const auto& l = labels.labels[next_label];
      fs.PushLabel({l.start, kUnknownEnd, l.phone});
      drain();
    }
    fs.CloseLabel(labels.labels.back().end);
    fs.LabelsFinished();
    drain();
    EXPECT_EQ(next, offline.rows()) << FeatureSetName(set);
    EXPECT_EQ(fs.ComputeFrame(next, row), FeatureStream::FrameStatus::kNotReady);
  }
}

TEST(FeatureStream, ZeroLookaheadFramesAreReadyWhenTheirTimeArrives) {
  FeatureConfig c;
  c.set = FeatureSet::kC;
  c.context = {300, 0};
  FeatureStream fs(c, DefaultInventory().size(), DefaultInventory().silence());
  const auto x = Noise(3200, 1);
  for (std::size_t n = 1; n <= x.size(); ++n) {
    fs.AcceptWaveform(std::span<const float>(x).subspan(n - 1, 1));
    // Frame k at sample 320 k needs audio up to 320 k (its last MFCC window ends there).
    ASSERT_EQ(fs.end_frame(), static_cast<std::int64_t>(n / 320) + 1) << n;
  }
}

TEST(FeatureStream, DefaultLookaheadFramesWaitFor160msOfAudio) {
  FeatureConfig c;
  c.set = FeatureSet::kC;
  FeatureStream fs(c, DefaultInventory().size(), DefaultInventory().silence());
  fs.AcceptWaveform(Noise(320 * 10 - 1, 2));
  // Frame k needs audio to 320 k + 2560 samples (160 ms).
  EXPECT_EQ(fs.end_frame(), 2);  // 320 * 2 + 2560 = 3200 > 3199
  fs.AcceptWaveform(Noise(1, 3));
  EXPECT_EQ(fs.end_frame(), 3);
}

TEST(FeatureStream, AFallenBehindConsumerIsToldFramesWereLost) {
  FeatureConfig c;
  c.set = FeatureSet::kC;
  FeatureStream fs(c, DefaultInventory().size(), DefaultInventory().silence(), 16);
  fs.AcceptWaveform(Noise(320 * 60, 2));
  std::vector<float> row(static_cast<std::size_t>(fs.dim()));
  EXPECT_EQ(fs.ComputeFrame(0, row), FeatureStream::FrameStatus::kLost);
  EXPECT_EQ(fs.ComputeFrame(fs.end_frame() - 1, row), FeatureStream::FrameStatus::kOk);
}

TEST(Features, RealSpeechWithRealLabels) {
  const std::string wav = test::SharedData("cmu-arctic/arctic_a0009.wav");
  const std::string lab = test::SharedData("cmu-arctic/arctic_a0009_phone.lab");
  SPEECHMESH_REQUIRE_DATA(wav);
  const Audio a = ReadAudioFile(wav);
  const auto labels = ReadLabelFile(lab, DefaultInventory());
  FeatureConfig c;
  const auto X = ComputeFeatures(a.samples, &labels, c, DefaultInventory());
  EXPECT_EQ(X.rows(), 1 + static_cast<Eigen::Index>(a.samples.size()) / 320);
  EXPECT_TRUE(X.allFinite());
  // S is in [0, 1]; in the middle of a long phoneme its own entry is the largest.
  const auto S = X.rightCols(DefaultInventory().size());
  EXPECT_GE(S.minCoeff(), 0.0f);
  EXPECT_LE(S.maxCoeff(), 1.0f);
  const auto& first = labels.labels[0];  // sil, 0-130 ms
  const Eigen::Index k = (first.start + first.end) / 2 / 20000;
  Eigen::Index best = 0;
  S.row(k).maxCoeff(&best);
  EXPECT_EQ(best, first.phone);
}

}  // namespace
}  // namespace speechmesh
