// The landmark take's pose normaliser, gap handling, rest shape and retargeting (core/face/landmark_take.h),
// and the spline through frame times (core/face/visual.h), against hand-built shapes and transforms.
#include "core/face/landmark_take.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>
#include <random>

#include "core/eval/real_faces.h"
#include "core/face/visual.h"
#include "tests/support/test_util.h"

namespace speechmesh {
namespace {

// A face-like shape in y-up units: eyes at (+-0.5, 0), a nose below, a mouth whose inner lips are `gap`
// apart, the jaw around it. Distinct points everywhere, so fits are well posed.
Points2 Face(double gap, double mouth_width = 0.9) {
  Points2 p(2, face68::kPoints);
  for (int i = 0; i < 17; ++i) {  // jaw
    const double a = std::numbers::pi * (i / 16.0);
    p.col(i) << -std::cos(a) * 0.9, -0.3 - std::sin(a) * 1.1;
  }
  for (int i = 17; i < 27; ++i) p.col(i) << -0.8 + 0.16 * (i - 17) + (i > 21 ? 0.1 : 0.0), 0.35;  // brows
  for (int i = 27; i < 31; ++i) p.col(i) << 0.0, -0.1 - 0.12 * (i - 27);  // nose bridge
  for (int i = 31; i < 36; ++i) p.col(i) << -0.2 + 0.1 * (i - 31), -0.55 - 0.02 * std::abs(i - 33);
  const double eye[6][2] = {{-0.7, 0}, {-0.6, 0.05}, {-0.4, 0.05}, {-0.3, 0}, {-0.4, -0.05}, {-0.6, -0.05}};
  for (int i = 0; i < 6; ++i) {
    p.col(36 + i) << eye[i][0], eye[i][1];
    p.col(42 + i) << eye[i][0] + 1.0, eye[i][1];
  }
  const double w = mouth_width / 2;
  for (int i = 0; i < 12; ++i) {  // outer lips, 48 (left corner) round to 59
    const double a = std::numbers::pi * i / 6.0;
    p.col(48 + i) << -w * std::cos(a), -0.95 + (0.12 + gap / 2) * std::sin(a);
  }
  // Inner lips: 60 and 64 corners, 61-63 upper, 65-67 lower.
  p.col(60) << -0.8 * w, -0.95;
  p.col(64) << 0.8 * w, -0.95;
  for (int i = 0; i < 3; ++i) {
    const double x = (-0.4 + 0.4 * i) * w;
    p.col(61 + i) << x, -0.95 + gap / 2;
    p.col(67 - i) << x, -0.95 - gap / 2;
  }
  return p;
}

Points2 ToImage(const Points2& up, const Similarity& s) {
  Points2 img = s.Apply(up);
  img.row(1) *= -1.0;  // image y runs down
  return img;
}

TEST(LandmarkTake, FitSimilarityRecoversAKnownTransform) {
  const Points2 a = Face(0.1);
  Similarity s;
  s.scale = 83.0;
  s.angle = 0.31;
  s.translation << 120.5, -64.25;
  const Points2 b = s.Apply(a);
  const Similarity f = FitSimilarity(a, b, face68::StablePoints());
  EXPECT_NEAR(f.scale, 83.0, 1e-9);
  EXPECT_NEAR(f.angle, 0.31, 1e-12);
  EXPECT_NEAR(f.translation.x(), 120.5, 1e-9);
  EXPECT_NEAR(f.translation.y(), -64.25, 1e-9);
  // The inverse takes b back onto a.
  EXPECT_LT((f.Inverse().Apply(b) - a).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_NE(
      test::ErrorOf([&] { FitSimilarity(a, b, std::span<const int>(face68::StablePoints()).first(1)); }),
      "<no error>");
}

// A take whose head turns, moves and zooms while the mouth opens and closes: the normaliser must give back
// the mouth's motion alone, in units of the inter-ocular distance.
TEST(LandmarkTake, PoseNormalisationRemovesHeadMotionAndKeepsTheMouth) {
  std::vector<TrackedFrame> frames;
  std::vector<double> gaps;
  for (int k = 0; k < 100; ++k) {
    const double gap = 0.15 * (0.5 + 0.5 * std::sin(k * 0.3));
    gaps.push_back(gap);
    Similarity head;
    head.scale = 80.0 * (1.0 + 0.1 * std::sin(k * 0.05));  // 80 px between the eyes' centres
    head.angle = 0.2 * std::sin(k * 0.07);
    head.translation << 200.0 + 10.0 * k / 100.0, -150.0 + 5.0 * std::cos(k * 0.1);
    TrackedFrame f;
    f.time_s = k / 25.0;
    f.found = true;
    f.points = ToImage(Face(gap), head);
    frames.push_back(f);
  }
  const LandmarkTake t = NormalizeLandmarkTake(frames, {}, "test");
  ASSERT_EQ(t.segments.size(), 1U);
  const LandmarkSegment& s = t.segments[0];
  ASSERT_EQ(s.frames.rows(), 100);
  for (int k = 0; k < 100; ++k) {
    const Points2 p = RowAsPoints(s.frames.row(k));
    // The stable points do not move (the face's own points have IOD 1: the eye centres are 1 apart).
    EXPECT_NEAR(InnerLipGap(p), gaps[static_cast<std::size_t>(k)], 2e-3) << "frame " << k;
    EXPECT_NEAR((p.col(27) - RowAsPoints(s.frames.row(0)).col(27)).norm(), 0.0, 1e-3);
  }
  EXPECT_NEAR(t.iod_pixels, 80.0, 8.0);
  EXPECT_NEAR(t.head.rotation_deg_p95, 0.2 * 180 / std::numbers::pi, 2.5);
  EXPECT_GT(t.head.scale_ratio_p95, 1.05);
  EXPECT_EQ(t.tracked, 100);
  EXPECT_EQ(t.interpolated, 0);
  // The rest shape is the most closed frames' mean: its gap is near the smallest.
  EXPECT_LT(InnerLipGap(t.rest), 0.02);
}

TEST(LandmarkTake, ShortGapsAreInterpolatedAndLongOnesSplitTheTake) {
  std::vector<TrackedFrame> frames;
  for (int k = 0; k < 200; ++k) {
    TrackedFrame f;
    f.time_s = k / 25.0;
    // Frames 50-52 (120 ms) and 100-124 (1 s) have no face.
    f.found = !(k >= 50 && k <= 52) && !(k >= 100 && k <= 124);
    Similarity head;
    head.scale = 60.0;
    head.translation << 100, -100;
    if (f.found) f.points = ToImage(Face(0.01 * (k % 10)), head);
    frames.push_back(f);
  }
  const LandmarkTake t = NormalizeLandmarkTake(frames, {}, "test");
  ASSERT_EQ(t.segments.size(), 2U);
  EXPECT_EQ(t.segments[0].frames.rows(), 100);
  EXPECT_EQ(t.segments[1].frames.rows(), 75);
  EXPECT_NEAR(t.segments[1].times.front(), 125 / 25.0, 1e-12);
  EXPECT_EQ(t.interpolated, 3);
  EXPECT_EQ(t.dropped, 25);
  // Frame 51 lies halfway between 49 and 53 in time: its gap is their mean.
  const double g49 = InnerLipGap(RowAsPoints(t.segments[0].frames.row(49)));
  const double g53 = InnerLipGap(RowAsPoints(t.segments[0].frames.row(53)));
  EXPECT_NEAR(InnerLipGap(RowAsPoints(t.segments[0].frames.row(51))), 0.5 * (g49 + g53), 1e-6);
  EXPECT_FALSE(t.segments[0].tracked[51]);

  // No face anywhere: an error naming the source.
  for (auto& f : frames) f.found = false;
  EXPECT_NE(test::ErrorOf([&] { NormalizeLandmarkTake(frames, {}, "video 'x.mp4'"); }).find("video 'x.mp4'"),
            std::string::npos);
}

TEST(LandmarkTake, RetargetMovesTheRestOntoTheTargetAndScalesTheMotion) {
  const Points2 rest = Face(0.0, 0.8), target = Face(0.0, 1.0);
  Eigen::MatrixXd frames(2, 2 * face68::kPoints);
  frames.row(0) = PointsAsRow(rest);
  frames.row(1) = PointsAsRow(Face(0.2, 0.8));
  const Eigen::MatrixXd out = Retarget(frames, rest, target);
  EXPECT_LT((out.row(0) - PointsAsRow(target)).cwiseAbs().maxCoeff(), 1e-12);
  // The opening of 0.2 scaled by the mouth widths' ratio 1.0 / 0.8.
  EXPECT_NEAR(InnerLipGap(RowAsPoints(out.row(1))), 0.2 * 1.25, 1e-9);
}

TEST(UpsampleCubicAt, EqualsTheUniformSplineAtUniformTimesAndIsExactForCubics) {
  Tracks y(12, 2);
  std::vector<double> t;
  for (int i = 0; i < 12; ++i) {
    y(i, 0) = static_cast<float>(std::sin(i * 0.7));
    y(i, 1) = static_cast<float>(i * i);
    t.push_back(i / 25.0);
  }
  const Tracks a = UpsampleCubic(y, 25.0, 50.0, 30), b = UpsampleCubicAt(y, t, 50.0, 30);
  EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 1e-4);
  // Uneven times (a 30 fps clip with jitter): a straight line stays a straight line.
  std::vector<double> u;
  Tracks line(20, 1);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> jitter(-0.004, 0.004);
  for (int i = 0; i < 20; ++i) {
    u.push_back(i / 30.0 + (i ? jitter(rng) : 0.0));
    line(i, 0) = static_cast<float>(2.0 + 3.0 * u.back());
  }
  const Tracks c = UpsampleCubicAt(line, u, 50.0, 31);
  for (int k = 0; k < 31; ++k) {
    const double x = std::min(k / 50.0, u.back());
    EXPECT_NEAR(c(k, 0), 2.0 + 3.0 * x, 1e-4) << k;
  }
  std::vector<double> bad = u;
  bad[5] = bad[4];
  EXPECT_NE(test::ErrorOf([&] { UpsampleCubicAt(line, bad, 50.0, 10); }), "<no error>");
}

TEST(RealFaces, TheNormalisedGapIsTheInnerLipsOverTheMouthWidth) {
  FeatureMatrix pts = FeatureMatrix::Zero(2, 3 * face68::kPoints);
  const double gaps[] = {0.0, 0.18};
  for (int f = 0; f < 2; ++f) {
    const Points2 p = Face(gaps[f], 0.9);
    for (int k = 0; k < face68::kPoints; ++k) {
      pts(f, 3 * k) = static_cast<float>(p(0, k));
      pts(f, 3 * k + 1) = static_cast<float>(p(1, k));
    }
  }
  const std::vector<double> g = NormalisedLipGap(pts);
  EXPECT_NEAR(g[0], 0.0, 1e-6);
  EXPECT_NEAR(g[1], 0.18 / 0.9, 1e-6);  // Face() puts the outer corners 0.9 apart
}

TEST(RealFaces, ClosuresAreRunsOfClosedFramesFoundWithinTheSlack) {
  // Truth closed at frames 2-3 and 9; the prediction closes at frame 5 (80 ms after the first run's end,
  // beyond 45 ms of slack) and at frame 10 (40 ms after the second: found).
  const std::vector<double> truth = {0.3, 0.3, 0.01, 0.02, 0.3, 0.3, 0.3, 0.3, 0.3, 0.0, 0.3, 0.3};
  const std::vector<double> pred = {0.3, 0.3, 0.3, 0.3, 0.3, 0.01, 0.3, 0.3, 0.3, 0.3, 0.03, 0.3};
  std::vector<double> t;
  for (int k = 0; k < 12; ++k) t.push_back(k * 0.04);
  int closures = 0, found = 0;
  CountClosures(truth, pred, t, 0.04, 0.045, &closures, &found);
  EXPECT_EQ(closures, 2);
  EXPECT_EQ(found, 1);
  CountClosures(truth, pred, t, 0.04, 0.085, &closures, &found);
  EXPECT_EQ(found, 2);
}

}  // namespace
}  // namespace speechmesh
