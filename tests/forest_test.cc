#include <gtest/gtest.h>

#include <cmath>
#include <numeric>
#include <random>

#include "core/base/error.h"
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

// Brute force: every threshold between distinct values of every feature, SSE summed over outputs.
double BruteForceSse(const FeatureMatrix& x, const FeatureMatrix& y, const std::vector<int>& rows,
                     int min_leaf, int* best_feature, float* best_threshold) {
  double best = 1e300;
  for (int f = 0; f < x.cols(); ++f) {
    std::vector<float> vals;
    for (int r : rows) vals.push_back(x(r, f));
    std::sort(vals.begin(), vals.end());
    for (std::size_t i = 0; i + 1 < vals.size(); ++i) {
      if (!(vals[i] < vals[i + 1])) continue;
      const float t = 0.5f * (vals[i] + vals[i + 1]);
      double sse = 0.0;
      int nl = 0, nr = 0;
      for (int side = 0; side < 2; ++side) {
        Eigen::VectorXd mean = Eigen::VectorXd::Zero(y.cols());
        int cnt = 0;
        for (int r : rows) {
          if ((x(r, f) <= t) == (side == 0)) {
            mean += y.row(r).cast<double>().transpose();
            ++cnt;
          }
        }
        (side == 0 ? nl : nr) = cnt;
        if (cnt == 0) continue;
        mean /= cnt;
        for (int r : rows) {
          if ((x(r, f) <= t) == (side == 0))
            sse += (y.row(r).cast<double>().transpose() - mean).squaredNorm();
        }
      }
      if (nl < min_leaf || nr < min_leaf) continue;
      if (sse < best - 1e-9) {
        best = sse;
        *best_feature = f;
        *best_threshold = t;
      }
    }
  }
  return best;
}

TEST(Forest, SplitSearchMatchesBruteForce) {
  for (unsigned seed = 1; seed <= 20; ++seed) {
    FeatureMatrix x, y;
    RandomData(25, 4, 3, seed, &x, &y);
    std::vector<int> rows(25);
    std::iota(rows.begin(), rows.end(), 0);
    const std::vector<int> features = {0, 1, 2, 3};
    const int min_leaf = 1 + static_cast<int>(seed % 3);
    const Split s = FindBestSplit(x, y, rows, features, min_leaf);
    int bf = -1;
    float bt = 0.0f;
    BruteForceSse(x, y, rows, min_leaf, &bf, &bt);
    EXPECT_EQ(s.feature, bf) << "seed " << seed;
    EXPECT_FLOAT_EQ(s.threshold, bt) << "seed " << seed;
  }
}

// A bootstrap sample (rows repeated) over features with many tied values: the split search counts each
// repeat (the forest weights distinct rows by their count) and never splits between equal values.
TEST(Forest, SplitSearchWithRepeatedRowsAndTiesMatchesBruteForce) {
  for (unsigned seed = 1; seed <= 30; ++seed) {
    FeatureMatrix x, y;
    RandomData(40, 5, 3, seed, &x, &y);
    for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = std::round(x.data()[i] * 3.0f) / 3.0f;
    std::mt19937 rng(seed);
    std::vector<int> rows(40);
    for (int& r : rows) r = static_cast<int>(rng() % 40);
    const std::vector<int> features = {0, 1, 2, 3, 4};
    const int min_leaf = 1 + static_cast<int>(seed % 4);
    const Split s = FindBestSplit(x, y, rows, features, min_leaf);
    int bf = -1;
    float bt = 0.0f;
    BruteForceSse(x, y, rows, min_leaf, &bf, &bt);
    EXPECT_EQ(s.feature, bf) << "seed " << seed;
    if (bf >= 0) {
      // The same partition of the rows (the threshold may sit anywhere between the same two values).
      for (int r : rows)
        EXPECT_EQ(x(r, bf) <= s.threshold, x(r, bf) <= bt) << "seed " << seed << " row " << r;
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
  const FeatureMatrix p = f.PredictBatch(x);
  EXPECT_LT((p - y).cwiseAbs().maxCoeff(), 1e-5f);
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
