#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "core/base/error.h"
#include "core/model/forest_bins.h"
#include "core/model/regressor.h"
#include "platform/thread_pool.h"

namespace speechmesh {
namespace {

void RandomData(int n, int f, int d, unsigned seed, FeatureMatrix* x, FeatureMatrix* y) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  x->resize(n, f);
  y->resize(n, d);
  for (Eigen::Index i = 0; i < x->size(); ++i) x->data()[i] = u(rng);
  for (Eigen::Index i = 0; i < y->size(); ++i) y->data()[i] = u(rng);
}

// The SSE summed over outputs of splitting `rows` at x(., f) <= t; a side with fewer than min_leaf rows: -1.
double SplitSse(const FeatureMatrix& x, const FeatureMatrix& y, const std::vector<int>& rows, int f, float t,
                int min_leaf) {
  double sse = 0.0;
  for (int side = 0; side < 2; ++side) {
    Eigen::VectorXd mean = Eigen::VectorXd::Zero(y.cols());
    int cnt = 0;
    for (int r : rows) {
      if ((x(r, f) <= t) == (side == 0)) {
        mean += y.row(r).cast<double>().transpose();
        ++cnt;
      }
    }
    if (cnt < min_leaf || cnt == 0) return -1.0;
    mean /= cnt;
    for (int r : rows) {
      if ((x(r, f) <= t) == (side == 0)) sse += (y.row(r).cast<double>().transpose() - mean).squaredNorm();
    }
  }
  return sse;
}

// Brute force over given thresholds per feature: the first (feature, threshold) of least SSE.
double BruteForceOver(const FeatureMatrix& x, const FeatureMatrix& y, const std::vector<int>& rows,
                      const std::vector<std::vector<float>>& thresholds, int min_leaf, int* best_feature,
                      float* best_threshold) {
  double best = 1e300;
  for (int f = 0; f < x.cols(); ++f) {
    for (float t : thresholds[static_cast<std::size_t>(f)]) {
      const double sse = SplitSse(x, y, rows, f, t, min_leaf);
      if (sse >= 0.0 && sse < best - 1e-9) {
        best = sse;
        *best_feature = f;
        *best_threshold = t;
      }
    }
  }
  return best;
}

// Brute force: every threshold between distinct values of every feature, SSE summed over outputs.
double BruteForceSse(const FeatureMatrix& x, const FeatureMatrix& y, const std::vector<int>& rows,
                     int min_leaf, int* best_feature, float* best_threshold) {
  std::vector<std::vector<float>> thresholds(static_cast<std::size_t>(x.cols()));
  for (int f = 0; f < x.cols(); ++f) {
    std::vector<float> vals;
    for (int r : rows) vals.push_back(x(r, f));
    std::sort(vals.begin(), vals.end());
    for (std::size_t i = 0; i + 1 < vals.size(); ++i) {
      if (vals[i] < vals[i + 1])
        thresholds[static_cast<std::size_t>(f)].push_back(0.5f * (vals[i] + vals[i + 1]));
    }
  }
  return BruteForceOver(x, y, rows, thresholds, min_leaf, best_feature, best_threshold);
}

// Both searches: the exact one (max_bins 0) and the histograms, whose 256 bins hold one value each here.
TEST(Forest, SplitSearchMatchesBruteForce) {
  for (int max_bins : {0, 256})
    for (unsigned seed = 1; seed <= 20; ++seed) {
      FeatureMatrix x, y;
      RandomData(25, 4, 3, seed, &x, &y);
      std::vector<int> rows(25);
      std::iota(rows.begin(), rows.end(), 0);
      const std::vector<int> features = {0, 1, 2, 3};
      const int min_leaf = 1 + static_cast<int>(seed % 3);
      const Split s = FindBestSplit(x, y, rows, features, min_leaf, max_bins);
      int bf = -1;
      float bt = 0.0f;
      BruteForceSse(x, y, rows, min_leaf, &bf, &bt);
      EXPECT_EQ(s.feature, bf) << "seed " << seed << " max_bins " << max_bins;
      EXPECT_FLOAT_EQ(s.threshold, bt) << "seed " << seed << " max_bins " << max_bins;
    }
}

// A bootstrap sample (rows repeated) over features with many tied values: the split search counts each
// repeat (the forest weights distinct rows by their count) and never splits between equal values.
TEST(Forest, SplitSearchWithRepeatedRowsAndTiesMatchesBruteForce) {
  for (int max_bins : {0, 256})
    for (unsigned seed = 1; seed <= 30; ++seed) {
      FeatureMatrix x, y;
      RandomData(40, 5, 3, seed, &x, &y);
      for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = std::round(x.data()[i] * 3.0f) / 3.0f;
      std::mt19937 rng(seed);
      std::vector<int> rows(40);
      for (int& r : rows) r = static_cast<int>(rng() % 40);
      const std::vector<int> features = {0, 1, 2, 3, 4};
      const int min_leaf = 1 + static_cast<int>(seed % 4);
      const Split s = FindBestSplit(x, y, rows, features, min_leaf, max_bins);
      int bf = -1;
      float bt = 0.0f;
      BruteForceSse(x, y, rows, min_leaf, &bf, &bt);
      EXPECT_EQ(s.feature, bf) << "seed " << seed << " max_bins " << max_bins;
      if (bf >= 0) {
        // The same partition of the rows (the threshold may sit anywhere between the same two values).
        for (int r : rows)
          EXPECT_EQ(x(r, bf) <= s.threshold, x(r, bf) <= bt) << "seed " << seed << " row " << r;
      }
    }
}

// Bins of about equal counts: each holds floor or ceil of the rows per bin when values are distinct, equal
// values share one, every training value falls in its bin by the stored thresholds, and a feature with
// few values gets one bin per value.
TEST(Forest, FeatureBinsAreEqualCountsAndTheirThresholdsSeparateThem) {
  FeatureMatrix x, y;
  RandomData(1000, 3, 1, 5, &x, &y);
  for (int r = 0; r < 1000; ++r) x(r, 1) = static_cast<float>(r % 7);  // 7 values
  for (int r = 0; r < 1000; ++r) x(r, 2) = r < 600 ? -2.0f : x(r, 0);  // 60 % one value, the least
  const FeatureBins bins = ComputeFeatureBins(x, 16);
  ASSERT_EQ(bins.bins(0), 16);
  EXPECT_EQ(bins.bins(1), 7);
  for (int f = 0; f < 3; ++f) {
    const auto& up = bins.upper[static_cast<std::size_t>(f)];
    for (std::size_t b = 1; b < up.size(); ++b) EXPECT_LT(up[b - 1], up[b]) << "feature " << f;
    std::vector<int> count(static_cast<std::size_t>(bins.bins(f)), 0);
    for (int r = 0; r < 1000; ++r) {
      const int c = bins.code[static_cast<std::size_t>(f) * 1000 + static_cast<std::size_t>(r)];
      ASSERT_EQ(bins.row_code[static_cast<std::size_t>(r) * 3 + static_cast<std::size_t>(f)], c);
      ASSERT_LT(c, bins.bins(f));
      ++count[static_cast<std::size_t>(c)];
      for (std::size_t b = 0; b < up.size(); ++b)
        ASSERT_EQ(x(r, f) <= up[b], c <= static_cast<int>(b))
            << "feature " << f << " row " << r << " edge " << b;
    }
    if (f == 0) {
      for (int c : count) EXPECT_TRUE(c == 62 || c == 63) << c;  // 1000 / 16 = 62.5
    }
    if (f == 2) {
      EXPECT_EQ(count[0], 600);  // the tied value is one bin; the other 400 rows share the other 15
      for (std::size_t b = 1; b < count.size(); ++b)
        EXPECT_TRUE(count[b] == 26 || count[b] == 27) << count[b];
    }
  }
  EXPECT_THROW(ComputeFeatureBins(x, 1), Error);
  EXPECT_THROW(ComputeFeatureBins(x, 257), Error);
}

// With fewer bins than values, the histogram search finds the best split among the bins' edges: the
// brute force over those thresholds, on a large node (the histogram scan) and on nodes of at most 8
// samples (the search by sets of samples), bootstrap-weighted.
TEST(Forest, BinnedSplitSearchIsTheBestAmongTheBinEdges) {
  // 6 and 8 rows: the search by sets; 60: a histogram whose occupied bins are marked as they fill; 1500,
  // with 256 bins: one whose occupied bins are found by their weight.
  // Four features or five (two a pass over the samples, the fifth alone).
  for (int n : {6, 8, 60, 1500}) {
    for (unsigned seed = 1; seed <= (n > 60 ? 4u : 25u); ++seed) {
      FeatureMatrix x, y;
      const int nf = 4 + static_cast<int>(seed % 2);
      RandomData(n, nf, 3, seed * 7 + static_cast<unsigned>(n), &x, &y);
      const int max_bins = n > 60 ? 256 : n > 8 ? 8 : 4;
      std::mt19937 rng(seed);
      std::vector<int> rows(static_cast<std::size_t>(n));
      for (int& r : rows) r = static_cast<int>(rng() % static_cast<unsigned>(n));
      const int min_leaf = 1 + static_cast<int>(seed / 2 % 2);
      std::vector<int> features(static_cast<std::size_t>(nf));
      std::iota(features.begin(), features.end(), 0);
      const Split s = FindBestSplit(x, y, rows, features, min_leaf, max_bins);
      const FeatureBins bins = ComputeFeatureBins(x, max_bins);
      int bf = -1;
      float bt = 0.0f;
      const double best = BruteForceOver(x, y, rows, bins.upper, min_leaf, &bf, &bt);
      ASSERT_GE(bf, 0) << "n " << n << " seed " << seed;
      ASSERT_GE(s.feature, 0) << "n " << n << " seed " << seed;
      // The same SSE (a tie between two features may pick either), and a threshold among the edges.
      EXPECT_NEAR(SplitSse(x, y, rows, s.feature, s.threshold, min_leaf), best, 1e-6 * (1.0 + best))
          << "n " << n << " seed " << seed;
      const auto& up = bins.upper[static_cast<std::size_t>(s.feature)];
      EXPECT_NE(std::find(up.begin(), up.end(), s.threshold), up.end()) << "n " << n << " seed " << seed;
    }
  }
}

// Two splits of a feature scoring the same to the last bit: the first, in threshold order, is taken (as
// the exact search takes it), whichever lanes of the scan's groups of eight splits the two fall in. Rows
// x = 1..m (m = 9..30: a histogram, not the search by sets) with targets 0, 1 x (m - 2), 0: the splits
// after 1 and after m - 1 score (m - 2)^2 / (m - 1) a target, above any other split.
TEST(Forest, TiedSplitsOfAFeatureGoToTheFirst) {
  for (int outputs : {1, 17}) {
    for (int m = 9; m <= 30; ++m) {
      FeatureMatrix x(m, 2), y(m, outputs);
      for (int r = 0; r < m; ++r) {
        x(r, 0) = 0.0f;  // no split
        x(r, 1) = static_cast<float>(r + 1);
        for (int k = 0; k < outputs; ++k) y(r, k) = r == 0 || r == m - 1 ? 0.0f : 1.0f;
      }
      std::vector<int> rows(static_cast<std::size_t>(m));
      std::iota(rows.begin(), rows.end(), 0);
      for (int max_bins : {0, 256}) {
        const Split s = FindBestSplit(x, y, rows, std::vector<int>{0, 1}, 1, max_bins);
        const std::string at = "outputs " + std::to_string(outputs) + ", m " + std::to_string(m) +
                               ", max_bins " + std::to_string(max_bins);
        EXPECT_EQ(s.feature, 1) << at;
        EXPECT_FLOAT_EQ(s.threshold, 1.5f) << at;
        const double tie = outputs * (m - 2.0) * (m - 2.0) / (m - 1.0);
        EXPECT_NEAR(s.score, tie, 1e-9 * tie) << at;
      }
    }
  }
}

// A feature that holds one value over a node's rows (not over all the data) is marked as constant there;
// a marked feature is skipped, the split then the best of the others; the marks change no split. Both
// searches, and the histograms' three paths (by sets, bins marked as they fill, bins found by weight).
TEST(Forest, AFeatureOfOneValueOverTheRowsIsMarkedAndAMarkedOneSkipped) {
  for (int max_bins : {0, 256}) {
    for (int n : {6, 60, 1500}) {
      FeatureMatrix x, y;
      RandomData(2 * n, 4, 3, 11 + static_cast<unsigned>(n), &x, &y);
      std::vector<int> rows(static_cast<std::size_t>(n));
      std::iota(rows.begin(), rows.end(), 0);  // the node: the first n rows of 2n
      for (int r : rows) {
        x(r, 2) = 0.25f;                          // one value over the node, others outside it
        y(r, 0) = x(r, 1) > 0.1f ? 3.0f : -3.0f;  // feature 1 splits best
      }
      const std::vector<int> all = {0, 1, 2, 3};
      const std::string at = "max_bins " + std::to_string(max_bins) + ", n " + std::to_string(n);
      const Split plain = FindBestSplit(x, y, rows, all, 1, max_bins);
      std::uint64_t constant = 0;
      const Split marked = FindBestSplit(x, y, rows, all, 1, max_bins, &constant);
      EXPECT_EQ(constant, std::uint64_t{1} << 2) << at;
      EXPECT_EQ(marked.feature, 1) << at;
      EXPECT_EQ(marked.feature, plain.feature) << at;
      EXPECT_EQ(marked.threshold, plain.threshold) << at;
      EXPECT_EQ(marked.score, plain.score) << at;
      // Feature 1 marked (as a parent would pass it down): the best of 0, 2 and 3, which is 0's or 3's.
      constant = std::uint64_t{1} << 1;
      const Split skipped = FindBestSplit(x, y, rows, all, 1, max_bins, &constant);
      const Split others = FindBestSplit(x, y, rows, std::vector<int>{0, 3}, 1, max_bins);
      EXPECT_EQ(constant, (std::uint64_t{1} << 1) | (std::uint64_t{1} << 2)) << at;
      EXPECT_EQ(skipped.feature, others.feature) << at;
      EXPECT_NE(skipped.feature, 1) << at;
      EXPECT_EQ(skipped.threshold, others.threshold) << at;
    }
  }
}

// The marks pass from a node to its children only. Here the root splits at x1 = 0; where x1 <= 0, x0
// holds one value (marked in that child, searched first) and the targets are one; where x1 > 0 only x0
// tells them apart. A full tree of either search then predicts new points there by x0's sign, which a
// tree that kept the first child's marks could not (it would split by x1 alone).
TEST(Forest, AFeatureConstantInOneSubtreeStillSplitsItsSibling) {
  for (int max_bins : {0, 256}) {
    FeatureMatrix x, y;
    RandomData(200, 2, 2, 5, &x, &y);
    for (Eigen::Index r = 0; r < x.rows(); ++r) {
      if (x(r, 1) <= 0.0f) x(r, 0) = 0.5f;
      const float v = x(r, 1) <= 0.0f ? -10.0f : x(r, 0) > 0.0f ? 4.0f : -4.0f;
      y(r, 0) = y(r, 1) = v;
    }
    ForestOptions o;
    o.n_trees = 1;
    o.bootstrap = false;
    o.max_features = 1.0;
    o.max_bins = max_bins;
    const RandomForest f = RandomForest::Train(x, y, o);
    std::mt19937 rng(9);
    std::uniform_real_distribution<float> u(0.05f, 0.95f);
    std::vector<float> out(2);
    for (int i = 0; i < 20; ++i) {
      const float p[2] = {i % 2 == 0 ? u(rng) : -u(rng), u(rng)};
      f.PredictExact({p, 2}, out);
      EXPECT_EQ(out[0], p[0] > 0.0f ? 4.0f : -4.0f)
          << "max_bins " << max_bins << ", x0 " << p[0] << ", x1 " << p[1];
    }
  }
}

TEST(Forest, OneFullTreeReproducesItsTrainingTargets) {
  FeatureMatrix x, y;
  RandomData(200, 5, 4, 7, &x, &y);
  ForestOptions o;
  o.n_trees = 1;
  o.bootstrap = false;
  o.min_samples_leaf = 1;
  o.max_features = 1.0;
  const RandomForest f = RandomForest::Train(x, y, o);
  std::vector<float> out(4);
  for (int r = 0; r < x.rows(); ++r) {
    f.PredictExact({x.row(r).data(), 5}, out);
    for (int k = 0; k < 4; ++k) EXPECT_NEAR(out[static_cast<std::size_t>(k)], y(r, k), 1e-6f);
  }
  // The packed layout: within half its quantisation step (|y| <= 1 here: a step of 1 / 32767).
  ASSERT_NE(f.packed(), nullptr);
  const FeatureMatrix p = f.PredictBatch(x);
  EXPECT_LT((p - y).cwiseAbs().maxCoeff(), 0.5f / 32767.0f * 1.001f);
}

// More outputs than the binned search holds (a landmark model of many components): the forest is grown by
// the exact search, whatever max_bins says, and one full tree still reproduces its training targets.
TEST(Forest, MoreOutputsThanTheBinnedSearchHoldsGrowByTheExactSearch) {
  FeatureMatrix x, y;
  RandomData(120, 5, kBinnedMaxOutputs + 9, 11, &x, &y);
  ForestOptions o;
  o.n_trees = 2;
  o.max_bins = 64;
  const RandomForest binned_asked = RandomForest::Train(x, y, o);
  o.max_bins = 0;
  const RandomForest exact = RandomForest::Train(x, y, o);
  EXPECT_EQ(binned_asked.PredictBatch(x), exact.PredictBatch(x));
  o.n_trees = 1;
  o.bootstrap = false;
  o.max_features = 1.0;
  o.max_bins = 64;
  o.min_samples_leaf = 1;  // grown until each leaf is one row: it reproduces the training targets
  const RandomForest full = RandomForest::Train(x, y, o);
  std::vector<float> out(static_cast<std::size_t>(y.cols()));
  for (int r = 0; r < x.rows(); ++r) {
    full.PredictExact({x.row(r).data(), 5}, out);
    for (int k = 0; k < y.cols(); ++k) EXPECT_NEAR(out[static_cast<std::size_t>(k)], y(r, k), 1e-6f);
  }
}

TEST(Forest, LearnsANonLinearMultiOutputFunction) {
  // y1 = sin(2 x0) + x1^2, y2 = |x2| - x0 x1, y3 = step(x3): 2,000 training, 500 test samples.
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-1.5f, 1.5f);
  auto make = [&](int n, FeatureMatrix* x, FeatureMatrix* y) {
    x->resize(n, 6);
    y->resize(n, 3);
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < 6; ++j) (*x)(i, j) = u(rng);
      (*y)(i, 0) = std::sin(2 * (*x)(i, 0)) + (*x)(i, 1) * (*x)(i, 1);
      (*y)(i, 1) = std::abs((*x)(i, 2)) - (*x)(i, 0) * (*x)(i, 1);
      (*y)(i, 2) = (*x)(i, 3) > 0.3f ? 1.0f : -1.0f;
    }
  };
  FeatureMatrix xt, yt, xv, yv;
  make(2000, &xt, &yt);
  make(500, &xv, &yv);
  ForestOptions o;
  o.n_trees = 60;
  o.max_features = 0.5;
  const RandomForest f = RandomForest::Train(xt, yt, o, {}, ThreadPoolFor(2));
  const double mse = (f.PredictBatch(xv) - yv).rowwise().squaredNorm().mean();
  const double var = (yv.rowwise() - yv.colwise().mean()).rowwise().squaredNorm().mean();
  std::printf("forest on a known function: held-out MSE %.4f, target variance %.4f (R^2 %.3f)\n", mse, var,
              1 - mse / var);
  EXPECT_LT(mse, 0.1 * var);  // explains more than 90 % of the variance
  const RidgeRegression r = RidgeRegression::Train(xt, yt, {});
  const double ridge_mse = (r.PredictBatch(xv) - yv).rowwise().squaredNorm().mean();
  EXPECT_GT(ridge_mse, 2.0 * mse);  // the linear baseline cannot fit it
  // The exact search, the reference: the histograms' 256 bins over 2,000 rows cost little accuracy.
  o.max_bins = 0;
  const RandomForest exact = RandomForest::Train(xt, yt, o, {}, ThreadPoolFor(2));
  const double exact_mse = (exact.PredictBatch(xv) - yv).rowwise().squaredNorm().mean();
  std::printf("the same forest by the exact search: held-out MSE %.4f\n", exact_mse);
  EXPECT_LT(mse, 1.1 * exact_mse);
  EXPECT_GT(mse, 0.9 * exact_mse);
}

TEST(Forest, IdenticalAcrossThreadCounts) {
  FeatureMatrix x, y;
  RandomData(300, 8, 3, 11, &x, &y);
  ForestOptions o;
  o.n_trees = 12;
  const RandomForest a = RandomForest::Train(x, y, o);  // sequential
  const RandomForest b = RandomForest::Train(x, y, o, {}, ThreadPoolFor(2));
  const RandomForest c = RandomForest::Train(x, y, o, {}, ThreadPoolFor(5));
  ASSERT_EQ(a.nodes().size(), b.nodes().size());
  ASSERT_EQ(a.nodes().size(), c.nodes().size());
  EXPECT_EQ(0,
            std::memcmp(a.nodes().data(), c.nodes().data(), a.nodes().size() * sizeof(RandomForest::Node)));
  EXPECT_EQ(a.leaf_values(), b.leaf_values());
  EXPECT_EQ(a.PredictBatch(x), c.PredictBatch(x));
  o.seed = 2;
  EXPECT_NE(RandomForest::Train(x, y, o).PredictBatch(x), a.PredictBatch(x));
}

TEST(Forest, ProgressAndOptionChecks) {
  FeatureMatrix x, y;
  RandomData(50, 3, 2, 1, &x, &y);
  ForestOptions o;
  o.n_trees = 7;
  std::vector<int> seen;
  RandomForest::Train(
      x, y, o,
      [&](int done, int total) {
        EXPECT_EQ(total, 7);
        seen.push_back(done);
      },
      ThreadPoolFor(3));
  EXPECT_EQ(seen, (std::vector<int>{1, 2, 3, 4, 5, 6, 7}));
  o.min_samples_leaf = 0;
  EXPECT_THROW(RandomForest::Train(x, y, o), Error);
  o = {};
  x(3, 1) = std::nanf("");
  EXPECT_THROW(RandomForest::Train(x, y, o), Error);
  // A malformed node array is rejected at construction, never read out of bounds.
  EXPECT_THROW(RandomForest(3, 2, {{0, 0.5f, 0, 0}}, {0}, {}), Error);
  EXPECT_THROW(RandomForest(3, 2, {{-1, 0.0f, 5, 0}}, {0}, {1.0f, 2.0f}), Error);
}

// The exact forest's mean in double, walking RandomForest's own nodes: the reference for the packed layout.
std::vector<double> ExactMean(const RandomForest& f, const float* x) {
  std::vector<double> y(static_cast<std::size_t>(f.output_dim()), 0.0);
  for (std::int32_t root : f.roots()) {
    const RandomForest::Node* n = &f.nodes()[static_cast<std::size_t>(root)];
    while (n->feature >= 0)
      n = &f.nodes()[static_cast<std::size_t>(x[n->feature] <= n->threshold ? n->left : n->right)];
    for (std::size_t k = 0; k < y.size(); ++k) y[k] += f.leaf_values()[static_cast<std::size_t>(n->left) + k];
  }
  for (double& v : y) v /= static_cast<double>(f.n_trees());
  return y;
}

// The step the header promises: max |leaf value| / min(32767, (2^24 - 1) / trees), per output.
std::vector<double> ExpectedSteps(const RandomForest& f) {
  const double qmax = std::min(32767, 16777215 / f.n_trees());
  std::vector<double> step(static_cast<std::size_t>(f.output_dim()), 0.0);
  for (const RandomForest::Node& n : f.nodes()) {
    if (n.feature >= 0) continue;
    for (std::size_t k = 0; k < step.size(); ++k)
      step[k] = std::max(
          step[k], std::fabs(static_cast<double>(f.leaf_values()[static_cast<std::size_t>(n.left) + k])));
  }
  for (double& s : step) s /= qmax;
  return step;
}

void ExpectPackedWithinHalfAStep(const RandomForest& f, const FeatureMatrix& x) {
  ASSERT_NE(f.packed(), nullptr);
  const std::vector<double> step = ExpectedSteps(f);
  std::vector<float> out(static_cast<std::size_t>(f.output_dim()));
  double worst = 0.0;  // in steps
  for (int r = 0; r < x.rows(); ++r) {
    f.Predict({x.row(r).data(), static_cast<std::size_t>(x.cols())}, out);
    const std::vector<double> ref = ExactMean(f, x.row(r).data());
    for (std::size_t k = 0; k < out.size(); ++k) {
      EXPECT_NEAR(f.packed()->step(static_cast<int>(k)), step[k], 1e-6 * step[k]);
      // Half a step, plus float rounding of the mean.
      EXPECT_LE(std::fabs(out[k] - ref[k]), 0.5 * step[k] + 1e-6 * std::fabs(ref[k]) + 1e-12)
          << "row " << r << " output " << k;
      worst = std::max(worst, std::fabs(out[k] - ref[k]) / step[k]);
    }
  }
  std::printf("packed forest, %d trees: largest error %.3f quantisation steps\n", f.n_trees(), worst);
}

TEST(PackedForest, PredictsWithinHalfAQuantisationStepOfTheExactForest) {
  FeatureMatrix x, y, xt, yt;
  RandomData(1500, 12, 5, 21, &x, &y);
  y.col(2) *= 40.0f;  // outputs of different ranges get their own steps
  y.col(4) *= 0.01f;
  RandomData(400, 12, 5, 22, &xt, &yt);
  ForestOptions o;
  o.n_trees = 30;
  ExpectPackedWithinHalfAStep(RandomForest::Train(x, y, o), xt);
  // Enough trees that their summed integers would pass 2^24 at 16 bits: the step grows instead.
  RandomData(60, 4, 2, 23, &x, &y);
  o.n_trees = 700;
  o.max_features = 1.0;
  ExpectPackedWithinHalfAStep(RandomForest::Train(x, y, o), x);
}

TEST(PackedForest, EqualLeafValuesAreStoredOnce) {
  // Fully grown trees: nearly every leaf is one training row, so 40 trees over 300 rows have thousands of
  // leaves but at most 300 distinct values (a leaf of several rows adds its mean).
  FeatureMatrix x, y;
  RandomData(300, 6, 4, 41, &x, &y);
  ForestOptions o;
  o.n_trees = 40;
  o.min_samples_leaf = 1;  // fully grown
  const RandomForest f = RandomForest::Train(x, y, o);
  ASSERT_NE(f.packed(), nullptr);
  const std::vector<double> step = ExpectedSteps(f);
  std::set<std::vector<long>> distinct;  // the leaves' quantised values, computed here
  std::size_t leaves = 0;
  for (const RandomForest::Node& n : f.nodes()) {
    if (n.feature >= 0) continue;
    ++leaves;
    std::vector<long> q;
    for (std::size_t k = 0; k < 4; ++k) {
      q.push_back(
          std::lrint(static_cast<double>(f.leaf_values()[static_cast<std::size_t>(n.left) + k]) / step[k]));
    }
    distinct.insert(q);
  }
  EXPECT_EQ(f.packed()->leaves(), leaves);
  EXPECT_EQ(f.packed()->distinct_leaf_values(), distinct.size());
  EXPECT_GT(leaves, 40u * 150u);
  EXPECT_LE(distinct.size(), 300u + leaves / 20);
  std::printf("%zu leaves, %zu distinct values\n", leaves, distinct.size());
  ExpectPackedWithinHalfAStep(f, x);
}

TEST(PackedForest, ManyFramesAtOnceGiveTheBitsOfOneAtATime) {
  FeatureMatrix x, y, xt, yt;
  RandomData(800, 9, 17, 31, &x, &y);
  RandomData(203, 9, 17, 32, &xt, &yt);  // not a multiple of the 8 lanes
  xt(5, 3) = std::nanf("");              // NaN goes right, as in the exact forest
  ForestOptions o;
  o.n_trees = 23;
  const RandomForest f = RandomForest::Train(x, y, o);
  FeatureMatrix one(xt.rows(), 17);
  for (int r = 0; r < xt.rows(); ++r) f.Predict({xt.row(r).data(), 9}, {one.row(r).data(), 17});
  EXPECT_EQ(f.PredictBatch(xt), one);
  // Frames in any order and any grouping.
  std::vector<const float*> xs;
  FeatureMatrix many(xt.rows(), 17);
  std::vector<float*> ys;
  for (int r = xt.rows() - 1; r >= 0; r -= 2) {
    xs.push_back(xt.row(r).data());
    ys.push_back(many.row(r).data());
  }
  f.PredictRows(xs, ys);
  for (int r = xt.rows() - 1; r >= 0; r -= 2) EXPECT_EQ(many.row(r), one.row(r)) << "row " << r;
  const std::vector<double> ref = ExactMean(f, xt.row(5).data());
  for (int k = 0; k < 17; ++k) EXPECT_NEAR(one(5, k), ref[static_cast<std::size_t>(k)], 1e-3);
}

TEST(PackedForest, AHandBuiltTreeInAnyNodeOrderAndSharedNodes) {
  // x0 <= 0.5 ? (x1 <= -1 ? A : B) : C, stored with the right child before the left and the leaves first
  // in the value array: A = (1, 10), B = (2, 20), C = (3, 30).
  const std::vector<RandomForest::Node> n = {
      {0, 0.5f, 2, 1},    // root: its left child is node 2, its right node 1
      {-1, 0.0f, 4, 0},   // C
      {1, -1.0f, 4, 3},   // left: node 4 (A), right: node 3 (B)
      {-1, 0.0f, 2, 0},   // B
      {-1, 0.0f, 0, 0}};  // A
  const RandomForest f(2, 2, n, {0}, {1, 10, 2, 20, 3, 30});
  ASSERT_NE(f.packed(), nullptr);
  std::vector<float> out(2);
  const float cases[][4] = {{0.0f, -2.0f, 1, 10},
                            {0.5f, -1.0f, 1, 10},
                            {0.0f, 0.0f, 2, 20},
                            {0.7f, -5.0f, 3, 30},
                            {std::nanf(""), -5.0f, 3, 30}};
  for (const auto& c : cases) {
    f.Predict({c, 2}, out);
    // One tree, steps 3 / 32767 and 30 / 32767: within half a step of the leaf.
    EXPECT_NEAR(out[0], c[2], 0.5 * 3.0 / 32767 * 1.0001) << c[0] << " " << c[1];
    EXPECT_NEAR(out[1], c[3], 0.5 * 30.0 / 32767 * 1.0001) << c[0] << " " << c[1];
  }
  // Two inner nodes pointing at the same children: the trees would hold more nodes than the file.
  const std::vector<RandomForest::Node> shared = {
      {0, 0.0f, 1, 2}, {0, 1.0f, 3, 4}, {0, -1.0f, 3, 4}, {-1, 0.0f, 0, 0}, {-1, 0.0f, 1, 0}};
  EXPECT_THROW(RandomForest(1, 1, shared, {0}, {1.0f, 2.0f}), Error);
}

TEST(Ridge, RecoversALinearMap) {
  FeatureMatrix x, y;
  RandomData(500, 4, 2, 9, &x, &y);
  for (int i = 0; i < 500; ++i) {
    y(i, 0) = 2.0f * x(i, 0) - x(i, 3) + 0.5f;
    y(i, 1) = -3.0f * x(i, 1);
  }
  const RidgeRegression r = RidgeRegression::Train(x, y, {.alpha = 1e-6});
  std::vector<float> out(2);
  const std::vector<float> in = {0.2f, -0.4f, 0.9f, 0.1f};
  r.Predict(in, out);
  EXPECT_NEAR(out[0], 2.0f * 0.2f - 0.1f + 0.5f, 1e-3f);
  EXPECT_NEAR(out[1], 1.2f, 1e-3f);
}

}  // namespace
}  // namespace speechmesh
