#include "core/face/visual.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "core/base/error.h"
#include "core/speech/label_stream.h"
#include "tests/support/test_util.h"

namespace speechmesh {
namespace {

using test::DefaultInventory;
using test::Ph;

TEST(Spline, InterpolatesTheSamplesAndCubicsExactlyInside) {
  // A natural cubic spline reproduces its knots, and a linear function everywhere.
  Tracks y(6, 2);
  for (int i = 0; i < 6; ++i) {
    y(i, 0) = static_cast<float>(3 * i - 1);
    y(i, 1) = static_cast<float>(std::sin(i * 0.7));
  }
  const Tracks u = UpsampleCubic(y, 25.0, 50.0, 11);
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(u(2 * i, 0), y(i, 0), 1e-5);
    EXPECT_NEAR(u(2 * i, 1), y(i, 1), 1e-5);
  }
  for (int k = 0; k < 11; ++k) EXPECT_NEAR(u(k, 0), 1.5 * k - 1.0, 1e-4) << k;
  // Midpoints of a smooth signal: close to the signal, closer than linear interpolation.
  double spline_err = 0, linear_err = 0;
  for (int i = 1; i < 4; ++i) {
    const double truth = std::sin((i + 0.5) * 0.7);
    spline_err += std::abs(u(2 * i + 1, 1) - truth);
    linear_err += std::abs(0.5 * (y(i, 1) + y(i + 1, 1)) - truth);
  }
  EXPECT_LT(spline_err, 0.5 * linear_err);
  // Beyond the last sample the last value is held.
  const Tracks longer = UpsampleCubic(y, 25.0, 50.0, 14);
  EXPECT_FLOAT_EQ(longer(13, 0), y(5, 0));
}

// A PCA whose two parameters move the lips: y0 opens (lower lip down), y1 moves both lips together.
PcaModel LipPca() {
  Eigen::VectorXf mean(6);
  mean << 0, 0.2f, 0, 0, -0.2f, 0;  // upper lip at y = 0.2, lower at y = -0.2
  Eigen::MatrixXf basis = Eigen::MatrixXf::Zero(6, 2);
  basis(4, 0) = -1.0f;  // opening
  basis(1, 1) = 1.0f;   // both lips up
  basis(4, 1) = 1.0f;
  return PcaModel(mean, basis, Eigen::Vector2d(1, 1), 2.0);
}

TEST(Bilabial, PaperRuleClosesTheMostClosedFrameAndLeavesClosedOnesAlone) {
  const PcaModel pca = LipPca();
  const LipVertices lips{0, 1};
  // 40 frames at 50 fps: the lips open (0.4 + 0.5) except a dip at frame 20 (an "m" label 380-420 ms).
  Tracks y(40, 2);
  for (int k = 0; k < 40; ++k) {
    y(k, 0) = 0.5f - 0.3f * std::exp(-0.5f * std::pow((k - 20) / 1.0f, 2.0f));
    y(k, 1) = 0.0f;
  }
  LabelSequence labels;
  labels.labels = {
      {0, 380000, Ph("aa"), "", 0}, {380000, 420000, Ph("m"), "", 0}, {420000, 800000, Ph("aa"), "", 0}};
  const double closed = 0.0, rest = 0.4;
  BilabialOptions paper;
  paper.rule = ClosureRule::kPaper;
  const double before = LipDistance(pca, {y.row(20).data(), 2}, lips);
  EXPECT_NEAR(before, 0.4 + 0.2, 1e-5);
  Tracks z = y;
  const BilabialReport r =
      ApplyBilabialConstraint(&z, labels, DefaultInventory(), pca, lips, closed, rest, 50.0, paper);
  EXPECT_EQ(r.bilabials, 1);
  EXPECT_EQ(r.closed, 1);
  const Eigen::VectorXf row = z.row(20).transpose();
  EXPECT_LT(LipDistance(pca, {row.data(), 2}, lips), closed + 0.05 * (rest - closed) + 1e-6);
  // Spread over the neighbours, fading out: frame 24 (outside +-3) untouched, 21 moved less than 20.
  EXPECT_FLOAT_EQ(z(24, 0), y(24, 0));
  EXPECT_GT(std::abs(z(20, 0) - y(20, 0)), std::abs(z(22, 0) - y(22, 0)));
  // Already closed: left alone.
  Tracks closed_y = z;
  const BilabialReport again =
      ApplyBilabialConstraint(&closed_y, labels, DefaultInventory(), pca, lips, closed, rest, 50.0, paper);
  EXPECT_EQ(again.already_closed, 1);
  EXPECT_EQ(closed_y, z);
}

TEST(Bilabial, HoldSpanFollowsTheLabelsTiming) {
  const BilabialOptions o;  // stops release in their last 20 ms
  const Micros hop = 20000;
  // A 140 ms m from 380 ms: frames at 380 .. 500 ms.
  ClosureSpan s = HoldSpan(380000, 520000, false, hop, o);
  EXPECT_EQ(s.first, 19);
  EXPECT_EQ(s.last, 25);
  // A 100 ms p: its closure ends 20 ms before the label does, at 460 ms: frames 19 .. 22.
  s = HoldSpan(380000, 480000, true, hop, o);
  EXPECT_EQ(s.first, 19);
  EXPECT_EQ(s.last, 22);
  // A 10 ms b loses at most half to its release: [400, 405) ms holds frame 20.
  s = HoldSpan(400000, 410000, true, hop, o);
  EXPECT_EQ(s.first, 20);
  EXPECT_EQ(s.last, 20);
  // No frame time inside [405, 410) ms: the frame nearest its middle (407.5 ms), 20, and the one nearest
  // the label's centre (410 ms), 21.
  s = HoldSpan(405000, 415000, true, hop, o);
  EXPECT_EQ(s.first, 20);
  EXPECT_EQ(s.last, 21);
  // A 40 ms p from 400 ms closes until 420 ms (frame 20), and its centre, 420 ms, is frame 21.
  s = HoldSpan(400000, 440000, true, hop, o);
  EXPECT_EQ(s.first, 20);
  EXPECT_EQ(s.last, 21);
  // A label that runs on holds on.
  s = HoldSpan(380000, kUnknownEnd, true, hop, o);
  EXPECT_EQ(s.first, 19);
  EXPECT_GT(s.last, 1000000);
  // Hann ramps of 3 frames: 0.5 + 0.5 cos(pi j / 4).
  s = HoldSpan(380000, 520000, false, hop, o);
  EXPECT_FLOAT_EQ(HoldWeight(22, s, 3), 1.0f);
  EXPECT_FLOAT_EQ(HoldWeight(18, s, 3), static_cast<float>(0.5 + 0.5 * std::cos(std::numbers::pi / 4)));
  EXPECT_FLOAT_EQ(HoldWeight(27, s, 3), 0.5f);
  EXPECT_FLOAT_EQ(HoldWeight(16, s, 3), static_cast<float>(0.5 + 0.5 * std::cos(3 * std::numbers::pi / 4)));
  EXPECT_EQ(HoldWeight(15, s, 3), 0.0f);
  EXPECT_EQ(HoldWeight(29, s, 3), 0.0f);
  EXPECT_TRUE(IsBilabialStop(DefaultInventory(), Ph("p")));
  EXPECT_TRUE(IsBilabialStop(DefaultInventory(), Ph("b")));
  EXPECT_FALSE(IsBilabialStop(DefaultInventory(), Ph("m")));
  EXPECT_FALSE(IsBilabialStop(DefaultInventory(), Ph("aa")));
  EXPECT_EQ(ParseClosureRule("paper"), ClosureRule::kPaper);
  EXPECT_THROW(ParseClosureRule("tight"), Error);
}

TEST(Bilabial, HoldRuleKeepsTheLipsClosedThroughTheOcclusionWithSmoothRamps) {
  const PcaModel pca = LipPca();
  const LipVertices lips{0, 1};
  // Lips open all through a 140 ms m (380-520 ms: frames 19..25), closing late, as a forest does: the
  // paper's rule would close one frame near its end.
  Tracks y(50, 2);
  for (int k = 0; k < 50; ++k) {
    y(k, 0) = 0.6f - 0.35f * std::exp(-0.5f * std::pow((k - 26) / 1.5f, 2.0f));
    y(k, 1) = 0.02f * static_cast<float>(k % 3);  // a little motion of both lips together
  }
  LabelSequence labels;
  labels.labels = {
      {0, 380000, Ph("aa"), "", 0}, {380000, 520000, Ph("m"), "", 0}, {520000, 1000000, Ph("aa"), "", 0}};
  const double closed = 0.0, rest = 0.4, target = closed + 0.05 * (rest - closed);
  Tracks z = y;
  const BilabialReport r =
      ApplyBilabialConstraint(&z, labels, DefaultInventory(), pca, lips, closed, rest, 50.0);
  EXPECT_EQ(r.bilabials, 1);
  EXPECT_EQ(r.closed + r.closed_by_gradient, 1);
  auto dist = [&](const Tracks& t, int k) {
    const Eigen::VectorXf row = t.row(k).transpose();
    return LipDistance(pca, {row.data(), 2}, lips);
  };
  for (int k = 19; k <= 25; ++k) EXPECT_LE(dist(z, k), target + 1e-6) << "frame " << k;
  // The ramps: each frame between its own opening and closure (no overshoot), closing monotonically on the
  // way in and opening monotonically on the way out; outside them the track is untouched.
  for (int k = 16; k <= 18; ++k) {
    EXPECT_LT(dist(z, k), dist(y, k)) << k;
    EXPECT_GE(dist(z, k), closed - 1e-6) << k;
    EXPECT_GT(dist(z, k), dist(z, k + 1)) << k;
  }
  for (int k = 26; k <= 28; ++k) {
    EXPECT_LE(dist(z, k), dist(y, k) + 1e-6) << k;
    EXPECT_GE(dist(z, k), closed - 1e-6) << k;
    EXPECT_GE(dist(z, k), dist(z, k - 1) - 1e-6) << k;
  }
  for (int k : {0, 15, 29, 49}) EXPECT_EQ(z.row(k), y.row(k)) << k;
  // The same track under the paper's rule leaves most of the occlusion open.
  BilabialOptions paper;
  paper.rule = ClosureRule::kPaper;
  Tracks p = y;
  ApplyBilabialConstraint(&p, labels, DefaultInventory(), pca, lips, closed, rest, 50.0, paper);
  int open = 0;
  for (int k = 19; k <= 25; ++k) open += dist(p, k) > target + 1e-6;
  EXPECT_GE(open, 3);
}

TEST(Silence, LongSilencesBecomeTheNeutralFaceKeepingMargins) {
  LabelSequence labels;
  labels.labels = {{0, 200000, Ph("sil"), "", 0},
                   {200000, 500000, Ph("aa"), "", 0},
                   {500000, 1200000, Ph("sil"), "", 0},
                   {1200000, 1400000, Ph("m"), "", 0},
                   {1400000, 1600000, Ph("sil"), "", 0}};
  const auto mask = LongSilenceFrames(labels, DefaultInventory(), 50.0, 80, {});
  // 500-1200 ms minus 100 ms margins = 600-1100 ms: frames 30..55. The leading 200 ms (no speech before:
  // no margin there) is under 300 ms, the 200 ms at the end too.
  for (int k = 0; k < 80; ++k) EXPECT_EQ(mask[static_cast<std::size_t>(k)], k >= 30 && k <= 55) << k;
  Tracks y = Tracks::Constant(80, 2, 5.0f);
  const Eigen::Vector2f neutral(1.0f, -1.0f);
  ReplaceSilence(&y, labels, DefaultInventory(), neutral, 50.0);
  EXPECT_FLOAT_EQ(y(43, 0), 1.0f);  // middle of the stretch: the neutral face
  EXPECT_FLOAT_EQ(y(29, 0), 5.0f);  // margin kept
  EXPECT_GT(y(30, 0), 1.0f);        // cross-fade at the stretch's edge
  EXPECT_LT(y(30, 0), 5.0f);
}

TEST(LowPass, LearnsCutoffsFromTheSpectrumOfTheTracks) {
  // Parameter 0 oscillates at 2 Hz, parameter 1 at 8 Hz: 95 % of the energy lies just above each.
  std::vector<Tracks> tracks;
  for (int s = 0; s < 3; ++s) {
    Tracks t(200, 2);
    for (int k = 0; k < 200; ++k) {
      t(k, 0) = static_cast<float>(std::sin(2 * std::numbers::pi * 2.0 * k / 50.0 + s));
      t(k, 1) = static_cast<float>(std::sin(2 * std::numbers::pi * 8.0 * k / 50.0 + s));
    }
    tracks.push_back(t);
  }
  const LowPassBank lp = LowPassBank::Learn(tracks, 50.0, 0.95);
  EXPECT_NEAR(lp.cutoff_hz()[0], 2.1, 0.4);
  EXPECT_NEAR(lp.cutoff_hz()[1], 8.1, 0.5);
}

TEST(LowPass, ZeroPhaseHasNoLagAndRemovesHighFrequencies) {
  const LowPassBank lp({3.0}, 50.0);
  // A slow 0.5 Hz sine passes with no lag.
  Tracks y(400, 1);
  for (int k = 0; k < 400; ++k) y(k, 0) = static_cast<float>(std::sin(2 * std::numbers::pi * 0.5 * k / 50.0));
  const Tracks z = lp.ZeroPhase(y);
  double zero_err = 0.0;
  for (int k = 50; k < 350; ++k)
    zero_err = std::max(zero_err, static_cast<double>(std::abs(z(k, 0) - y(k, 0))));
  EXPECT_LT(zero_err, 0.01);
  // High frequencies are removed: a 15 Hz tone is attenuated by more than 10x.
  for (int k = 0; k < 400; ++k)
    y(k, 0) = static_cast<float>(std::sin(2 * std::numbers::pi * 15.0 * k / 50.0));
  const Tracks h = lp.ZeroPhase(y);
  EXPECT_LT(h.block(50, 0, 300, 1).cwiseAbs().maxCoeff(), 0.1f);
  EXPECT_THROW(LowPassBank({30.0}, 50.0), Error);
}

TEST(LowPass, TheLinearPhaseSmootherIsSymmetricHasNoLagAndHoldsTheEnds) {
  const int half = 3;
  const FirSmoother fir({3.0, 12.0}, 50.0, half);
  // Symmetric taps summing to one; at 3 Hz all positive (so a step does not overshoot), at 12 Hz the sinc's
  // first negative lobe is inside the window.
  for (int d = 0; d < 2; ++d) {
    double sum = 0.0;
    for (int n = -half; n <= half; ++n) {
      EXPECT_DOUBLE_EQ(fir.tap(d, n), fir.tap(d, -n));
      if (d == 0) {
        EXPECT_GT(fir.tap(d, n), 0.0);
      }
      sum += fir.tap(d, n);
    }
    EXPECT_NEAR(sum, 1.0, 1e-12);
  }
  EXPECT_LT(fir.tap(1, 3), 0.0);
  // The taps from their definition: sinc at the cut-off under a Hann window, normalised.
  {
    double ref[7], sum = 0.0;
    for (int n = -3; n <= 3; ++n) {
      const double x = std::numbers::pi * (2 * 3.0 / 50.0) * n;
      ref[n + 3] = (n == 0 ? 1.0 : std::sin(x) / x) * (0.5 + 0.5 * std::cos(std::numbers::pi * n / 4.0));
      sum += ref[n + 3];
    }
    for (int n = -3; n <= 3; ++n) EXPECT_NEAR(fir.tap(0, n), ref[n + 3] / sum, 1e-12);
  }
  // A naive convolution with held ends, written here, gives the same track.
  Tracks y(60, 2);
  for (int k = 0; k < 60; ++k) {
    y(k, 0) = static_cast<float>(std::sin(0.3 * k) + (k > 30 ? 1.0 : 0.0));
    y(k, 1) = static_cast<float>(std::cos(0.7 * k));
  }
  const Tracks s = fir.Smooth(y);
  for (int k = 0; k < 60; ++k) {
    for (int d = 0; d < 2; ++d) {
      double acc = 0.0;
      for (int n = -half; n <= half; ++n) acc += fir.tap(d, n) * y(std::clamp(k + n, 0, 59), d);
      EXPECT_NEAR(s(k, d), acc, 1e-6) << k << "," << d;
    }
  }
  // No lag: the cross-correlation of a slow chirp with its smoothed self peaks at lag 0, and a step
  // rises monotonically from its old to its new value, centred where the input steps.
  Tracks chirp(300, 1), step(40, 1);
  for (int k = 0; k < 300; ++k) chirp(k, 0) = static_cast<float>(std::sin(0.002 * k * k));
  for (int k = 0; k < 40; ++k) step(k, 0) = k >= 20 ? 1.0f : 0.0f;
  const FirSmoother one({3.0}, 50.0, half);
  const Tracks cs = one.Smooth(chirp), ss = one.Smooth(step);
  int best_lag = 99;
  double best = -1e9;
  for (int lag = -5; lag <= 5; ++lag) {
    double c = 0.0;
    for (int k = 10; k < 290; ++k) c += chirp(k, 0) * cs(k + lag, 0);
    if (c > best) {
      best = c;
      best_lag = lag;
    }
  }
  EXPECT_EQ(best_lag, 0);
  for (int k = 1; k < 40; ++k) EXPECT_GE(ss(k, 0), ss(k - 1, 0));
  EXPECT_FLOAT_EQ(ss(0, 0), 0.0f);
  EXPECT_FLOAT_EQ(ss(39, 0), 1.0f);
  EXPECT_NEAR(ss(19, 0) + ss(20, 0), 1.0, 1e-6);  // symmetric about the step
  // L = 0 passes the track through; bad settings are refused.
  EXPECT_EQ(FirSmoother({3.0, 12.0}, 50.0, 0).Smooth(y), y);
  EXPECT_THROW(FirSmoother({30.0}, 50.0, 3), Error);
  EXPECT_THROW(FirSmoother({3.0}, 50.0, -1), Error);
}

}  // namespace
}  // namespace speechmesh
