#include "core/face/visual.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "core/base/error.h"
#include "tests/test_util.h"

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

TEST(Bilabial, ClosesTheLipsAtEveryBilabialAndLeavesClosedOnesAlone) {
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
  const double before = LipDistance(pca, {y.row(20).data(), 2}, lips);
  EXPECT_NEAR(before, 0.4 + 0.2, 1e-5);
  Tracks z = y;
  const BilabialReport r =
      ApplyBilabialConstraint(&z, labels, DefaultInventory(), pca, lips, closed, rest, 50.0);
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
      ApplyBilabialConstraint(&closed_y, labels, DefaultInventory(), pca, lips, closed, rest, 50.0);
  EXPECT_EQ(again.already_closed, 1);
  EXPECT_EQ(closed_y, z);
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

TEST(LowPass, ZeroPhaseHasNoLagAndCausalHasItsReportedDelay) {
  const LowPassBank lp({3.0}, 50.0);
  // A slow 0.5 Hz sine passes with no lag zero-phase; the causal filter lags by its group delay.
  Tracks y(400, 1);
  for (int k = 0; k < 400; ++k) y(k, 0) = static_cast<float>(std::sin(2 * std::numbers::pi * 0.5 * k / 50.0));
  const Tracks z = lp.ZeroPhase(y);
  const Tracks c = lp.CausalFilter(y);
  double zero_err = 0.0;
  for (int k = 50; k < 350; ++k)
    zero_err = std::max(zero_err, static_cast<double>(std::abs(z(k, 0) - y(k, 0))));
  EXPECT_LT(zero_err, 0.01);
  const double delay = lp.GroupDelayFrames(0);
  EXPECT_GT(delay, 1.0);
  EXPECT_NEAR(lp.MaxGroupDelayMs(), delay * 20.0, 1e-9);
  // The causal output matches the input shifted by the group delay.
  double shifted_err = 0.0;
  for (int k = 100; k < 350; ++k) {
    const double t = k - delay;
    const double truth = std::sin(2 * std::numbers::pi * 0.5 * t / 50.0);
    shifted_err = std::max(shifted_err, std::abs(c(k, 0) - truth));
  }
  EXPECT_LT(shifted_err, 0.02);
  // High frequencies are removed: a 15 Hz tone is attenuated by more than 10x.
  for (int k = 0; k < 400; ++k)
    y(k, 0) = static_cast<float>(std::sin(2 * std::numbers::pi * 15.0 * k / 50.0));
  const Tracks h = lp.ZeroPhase(y);
  EXPECT_LT(h.block(50, 0, 300, 1).cwiseAbs().maxCoeff(), 0.1f);
  EXPECT_THROW(LowPassBank({30.0}, 50.0), Error);
}

}  // namespace
}  // namespace speechmesh
