#include "core/regressor.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <numeric>

#include "core/error.h"
#include "core/random.h"

#if defined(__SANITIZE_THREAD__)
#define SPEECHMESH_SWEEP_CLONES
#else
#define SPEECHMESH_SWEEP_CLONES __attribute__((target_clones("avx2", "default")))
#endif

namespace speechmesh {

FeatureMatrix Regressor::PredictBatch(const FeatureMatrix& x) const {
  if (x.cols() != input_dim()) {
    throw Error(kind() + ": features have " + std::to_string(x.cols()) + " columns, the model expects " +
                std::to_string(input_dim()));
  }
  FeatureMatrix y(x.rows(), output_dim());
  for (Eigen::Index r = 0; r < x.rows(); ++r) {
    Predict({x.row(r).data(), static_cast<std::size_t>(x.cols())},
            {y.row(r).data(), static_cast<std::size_t>(y.cols())});
  }
  return y;
}

void ForestOptions::Validate() const {
  if (n_trees < 1 || n_trees > 100000) throw Error("forest.n_trees: must be in [1, 100000]");
  if (max_depth < 0) throw Error("forest.max_depth: must be >= 0 (0 = unlimited)");
  if (min_samples_leaf < 1) throw Error("forest.min_samples_leaf: must be >= 1");
  if (!(max_features > 0.0)) throw Error("forest.max_features: must be > 0");
}

namespace {

// Dense ranks of each feature's values over all rows (ties share a rank), feature-major.
struct Ranks {
  std::vector<std::uint32_t> r;
  int bits = 1;  // bits needed for the largest rank
  Eigen::Index rows = 0;
  std::uint32_t At(int feature, int row) const {
    return r[static_cast<std::size_t>(feature) * static_cast<std::size_t>(rows) +
             static_cast<std::size_t>(row)];
  }
};

Ranks ComputeRanks(const FeatureMatrix& x) {
  Ranks k;
  k.rows = x.rows();
  k.r.resize(static_cast<std::size_t>(x.rows() * x.cols()));
  std::vector<int> order(static_cast<std::size_t>(x.rows()));
  std::uint32_t max_rank = 0;
  for (Eigen::Index f = 0; f < x.cols(); ++f) {
    std::iota(order.begin(), order.end(), 0);
    std::sort(order.begin(), order.end(), [&](int a, int b) { return x(a, f) < x(b, f); });
    std::uint32_t rank = 0;
    for (std::size_t i = 0; i < order.size(); ++i) {
      if (i > 0 && x(order[i - 1], f) < x(order[i], f)) ++rank;
      k.r[static_cast<std::size_t>(f) * static_cast<std::size_t>(x.rows()) +
          static_cast<std::size_t>(order[i])] = rank;
    }
    max_rank = std::max(max_rank, rank);
  }
  while (k.bits < 32 && (max_rank >> k.bits) != 0) ++k.bits;
  return k;
}

// Split search with reusable scratch space (one per tree). Each candidate feature's samples are ordered by
// their precomputed rank (a radix sort of integer keys), so no float sorting happens per node.
class Splitter {
 public:
  Splitter(const FeatureMatrix& x, const FeatureMatrix& y, const Ranks& ranks)
      : x_(x), y_(y), ranks_(ranks), d_(static_cast<int>(y.cols())) {
    left_.resize(static_cast<std::size_t>(d_));
    total_.resize(static_cast<std::size_t>(d_));
    buckets_.resize(1u << kDigit);
  }

  Split Best(std::span<const int> rows, std::span<const int> features, int min_leaf) {
    Split best;
    const std::size_t n = rows.size();
    if (n < 2 * static_cast<std::size_t>(min_leaf)) return best;
    const auto d = static_cast<std::size_t>(d_);
    // The node's targets, contiguous in node order, and per sample y.y and S_T.y (S_T: the node's sum).
    ynode_.resize(n * d);
    std::fill(total_.begin(), total_.end(), 0.0);
    for (std::size_t i = 0; i < n; ++i) {
      const float* yr = y_.row(rows[i]).data();
      for (std::size_t k = 0; k < d; ++k) {
        ynode_[i * d + k] = yr[k];
        total_[k] += yr[k];
      }
    }
    yy_.resize(n);
    ty_.resize(n);
    double tt = 0.0;
    for (std::size_t k = 0; k < d; ++k) tt += total_[k] * total_[k];
    for (std::size_t i = 0; i < n; ++i) {
      double a = 0.0, b = 0.0;
      for (std::size_t k = 0; k < d; ++k) {
        const double v = ynode_[i * d + k];
        a += v * v;
        b += v * total_[k];
      }
      yy_[i] = a;
      ty_[i] = b;
    }
    keys_.resize(n);
    tmp_.resize(n);
    best.score = -1.0;
    std::size_t best_a = 0, best_b = 0;
    for (int f : features) {
      for (std::size_t i = 0; i < n; ++i) {
        keys_[i] = (static_cast<std::uint64_t>(ranks_.At(f, rows[i])) << 32) | static_cast<std::uint64_t>(i);
      }
      SortKeys();
      if ((keys_.front() >> 32) == (keys_.back() >> 32)) continue;  // constant feature here
      const std::size_t pos = Sweep(n, min_leaf, tt, &best.score);
      if (pos != kNone) {
        best.feature = f;
        best_a = keys_[pos] & 0xFFFFFFFFu;
        best_b = keys_[pos + 1] & 0xFFFFFFFFu;
      }
    }
    if (best.feature < 0) {
      best.score = 0.0;
      return best;
    }
    const float va = x_(rows[best_a], best.feature), vb = x_(rows[best_b], best.feature);
    float t = 0.5f * (va + vb);
    if (!(t < vb)) t = va;  // rounding: keep the split strict
    best.threshold = t;
    return best;
  }

  double ParentScore(std::span<const int> rows) const {
    double s = 0.0;
    for (double v : total_) s += v * v;
    return rows.empty() ? 0.0 : s / static_cast<double>(rows.size());
  }

 private:
  static constexpr int kDigit = 11;
  static constexpr std::size_t kNone = static_cast<std::size_t>(-1);

  // One pass over the samples in key order: ||S_L||^2 and S_T.S_L are kept up to date incrementally
  // (||S_L + y||^2 = ||S_L||^2 + 2 S_L.y + y.y), so each step costs two length-D loops. Returns the position
  // i of the best split between keys_[i] and keys_[i + 1] if it beats *best, else kNone.
  // Built for AVX2 too, chosen at run time: the length-D loops are the forest's hot spot. (Not under
  // ThreadSanitizer, whose runtime is not up yet when the loader runs the clone's resolver.)
  SPEECHMESH_SWEEP_CLONES std::size_t Sweep(std::size_t n, int min_leaf, double tt, double* best) {
    const auto d = static_cast<std::size_t>(d_);
    double* left = left_.data();
    std::fill(left, left + d, 0.0);
    double sl = 0.0, tl = 0.0;
    std::size_t found = kNone;
    for (std::size_t i = 0; i + 1 < n; ++i) {
      const std::size_t j = keys_[i] & 0xFFFFFFFFu;
      const float* yr = ynode_.data() + j * d;
      double dot = 0.0;
      for (std::size_t k = 0; k < d; ++k) {
        dot += left[k] * yr[k];
        left[k] += yr[k];
      }
      sl += 2.0 * dot + yy_[j];
      tl += ty_[j];
      const std::size_t nl = i + 1, nr = n - nl;
      if (nl < static_cast<std::size_t>(min_leaf)) continue;
      if (nr < static_cast<std::size_t>(min_leaf)) break;
      if ((keys_[i] >> 32) == (keys_[i + 1] >> 32)) continue;  // equal values: no threshold between them
      const double sr = tt - 2.0 * tl + sl;                    // ||S_T - S_L||^2
      const double score = sl / static_cast<double>(nl) + sr / static_cast<double>(nr);
      if (score > *best) {
        *best = score;
        found = i;
      }
    }
    return found;
  }

  // Sorts keys_ by their upper 32 bits (the rank), keeping the order of equal ranks (the lower bits).
  void SortKeys() {
    const std::size_t n = keys_.size();
    if (n < 512) {
      std::sort(keys_.begin(), keys_.end());
      return;
    }
    for (int shift = 32; shift < 32 + ranks_.bits; shift += kDigit) {
      std::fill(buckets_.begin(), buckets_.end(), 0u);
      const std::uint64_t mask = (1u << kDigit) - 1;
      for (std::uint64_t k : keys_) ++buckets_[(k >> shift) & mask];
      std::uint32_t sum = 0;
      for (auto& b : buckets_) {
        const std::uint32_t c = b;
        b = sum;
        sum += c;
      }
      for (std::uint64_t k : keys_) tmp_[buckets_[(k >> shift) & mask]++] = k;
      keys_.swap(tmp_);
    }
  }

  const FeatureMatrix& x_;
  const FeatureMatrix& y_;
  const Ranks& ranks_;
  int d_;
  std::vector<std::uint64_t> keys_, tmp_;
  std::vector<std::uint32_t> buckets_;
  std::vector<double> left_, total_, yy_, ty_;
  std::vector<float> ynode_;
};

RandomForest::Tree GrowTreeRanked(const FeatureMatrix& x, const FeatureMatrix& y, const Ranks& ranks,
                                  const ForestOptions& o, int tree_index) {
  Rng rng(o.seed * 0x9E3779B97F4A7C15ULL + static_cast<std::uint64_t>(tree_index) + 1);
  const int n = static_cast<int>(x.rows());
  const int nf = static_cast<int>(x.cols());
  const int d = static_cast<int>(y.cols());
  std::vector<int> rows(static_cast<std::size_t>(n));
  if (o.bootstrap) {
    for (int& r : rows) r = static_cast<int>(rng.Next() % static_cast<std::uint64_t>(n));
  } else {
    std::iota(rows.begin(), rows.end(), 0);
  }
  const int mtry = std::clamp(o.max_features > 1.0 ? static_cast<int>(o.max_features)
                                                   : static_cast<int>(std::ceil(o.max_features * nf)),
                              1, nf);
  std::vector<int> all_features(static_cast<std::size_t>(nf));
  std::iota(all_features.begin(), all_features.end(), 0);
  Splitter splitter(x, y, ranks);
  RandomForest::Tree t;
  struct Work {
    int node, begin, end, depth;
  };
  std::vector<Work> stack;
  t.nodes.push_back({-1, 0.0f, 0, 0});
  stack.push_back({0, 0, n, 0});
  std::vector<int> features(static_cast<std::size_t>(mtry));
  std::vector<int> scratch;
  scratch.reserve(rows.size());
  while (!stack.empty()) {
    const Work w = stack.back();
    stack.pop_back();
    const std::span<int> node_rows(rows.data() + w.begin, static_cast<std::size_t>(w.end - w.begin));
    // Candidate features: a partial Fisher-Yates shuffle.
    for (int i = 0; i < mtry; ++i) {
      const int j = i + static_cast<int>(rng.Next() % static_cast<std::uint64_t>(nf - i));
      std::swap(all_features[static_cast<std::size_t>(i)], all_features[static_cast<std::size_t>(j)]);
      features[static_cast<std::size_t>(i)] = all_features[static_cast<std::size_t>(i)];
    }
    Split s;
    const bool can_split = (o.max_depth == 0 || w.depth < o.max_depth) &&
                           node_rows.size() >= 2 * static_cast<std::size_t>(o.min_samples_leaf);
    if (can_split) s = splitter.Best(node_rows, features, o.min_samples_leaf);
    const double parent = can_split ? splitter.ParentScore(node_rows) : 0.0;
    if (s.feature < 0 || !(s.score > parent * (1.0 + 1e-12) + 1e-12)) {
      // Leaf: the mean of its samples.
      std::vector<double> sum(static_cast<std::size_t>(d), 0.0);
      for (int r : node_rows) {
        for (int k = 0; k < d; ++k) sum[static_cast<std::size_t>(k)] += y(r, k);
      }
      t.nodes[static_cast<std::size_t>(w.node)] = {-1, 0.0f, static_cast<std::int32_t>(t.leaves.size()), 0};
      for (int k = 0; k < d; ++k)
        t.leaves.push_back(static_cast<float>(sum[static_cast<std::size_t>(k)] / node_rows.size()));
      continue;
    }
    // Stable partition through a scratch buffer (std::stable_partition would allocate per node).
    scratch.clear();
    int kept = 0;
    for (int r : node_rows) {
      if (x(r, s.feature) <= s.threshold) {
        node_rows[static_cast<std::size_t>(kept++)] = r;
      } else {
        scratch.push_back(r);
      }
    }
    std::copy(scratch.begin(), scratch.end(), node_rows.begin() + kept);
    const int split_at = w.begin + kept;
    const int left = static_cast<int>(t.nodes.size());
    t.nodes.push_back({-1, 0.0f, 0, 0});
    t.nodes.push_back({-1, 0.0f, 0, 0});
    t.nodes[static_cast<std::size_t>(w.node)] = {s.feature, s.threshold, left, left + 1};
    stack.push_back({left + 1, split_at, w.end, w.depth + 1});
    stack.push_back({left, w.begin, split_at, w.depth + 1});
  }
  return t;
}

}  // namespace

RandomForest::Tree RandomForest::GrowTree(const FeatureMatrix& x, const FeatureMatrix& y,
                                          const ForestOptions& o, int tree_index) {
  return GrowTreeRanked(x, y, ComputeRanks(x), o, tree_index);
}

Split FindBestSplit(const FeatureMatrix& x, const FeatureMatrix& y, std::span<const int> rows,
                    std::span<const int> features, int min_leaf) {
  const Ranks ranks = ComputeRanks(x);
  Splitter s(x, y, ranks);
  return s.Best(rows, features, min_leaf);
}

RandomForest::RandomForest(int input_dim, int output_dim, std::vector<Node> nodes,
                           std::vector<std::int32_t> roots, std::vector<float> leaf_values)
    : input_dim_(input_dim),
      output_dim_(output_dim),
      nodes_(std::move(nodes)),
      roots_(std::move(roots)),
      leaf_values_(std::move(leaf_values)) {
  // Validate the structure once, so that prediction never reads out of bounds.
  const auto n = static_cast<std::int64_t>(nodes_.size());
  if (input_dim_ < 1 || output_dim_ < 1) throw Error("forest: dimensions must be positive");
  for (std::int32_t r : roots_) {
    if (r < 0 || r >= n) throw Error("forest: a tree root is out of range");
  }
  for (std::int64_t i = 0; i < n; ++i) {
    const Node& nd = nodes_[static_cast<std::size_t>(i)];
    if (nd.feature < 0) {
      if (nd.left < 0 ||
          static_cast<std::int64_t>(nd.left) + output_dim_ > static_cast<std::int64_t>(leaf_values_.size())) {
        throw Error("forest: node " + std::to_string(i) + " points outside the leaf values");
      }
    } else if (nd.feature >= input_dim_ || nd.left <= i || nd.right <= i || nd.left >= n || nd.right >= n) {
      // Children follow their parent, so every path ends: no cycles.
      throw Error("forest: node " + std::to_string(i) + " is malformed");
    }
  }
}

void RandomForest::SequentialFor(int count, const std::function<void(int)>& task,
                                 const std::function<void(int)>& on_done) {
  for (int i = 0; i < count; ++i) {
    task(i);
    on_done(i);
  }
}

RandomForest RandomForest::Train(const FeatureMatrix& x, const FeatureMatrix& y, const ForestOptions& o,
                                 const Progress& progress, const ParallelFor& parallel) {
  o.Validate();
  if (x.rows() != y.rows() || x.rows() < 1) {
    throw Error("forest: " + std::to_string(x.rows()) + " feature rows and " + std::to_string(y.rows()) +
                " target rows");
  }
  if (!x.allFinite() || !y.allFinite()) throw Error("forest: the training data holds NaN or infinite values");
  std::vector<Tree> trees(static_cast<std::size_t>(o.n_trees));
  const Ranks ranks = ComputeRanks(x);  // once, shared read-only by every tree
  int done = 0;
  parallel(
      o.n_trees, [&](int t) { trees[static_cast<std::size_t>(t)] = GrowTreeRanked(x, y, ranks, o, t); },
      [&](int) {
        ++done;
        if (progress) progress(done, o.n_trees);
      });
  // Concatenate in tree order: the result does not depend on which thread grew which tree.
  std::vector<Node> nodes;
  std::vector<std::int32_t> roots;
  std::vector<float> leaves;
  for (const Tree& t : trees) {
    const auto base = static_cast<std::int32_t>(nodes.size());
    const auto leaf_base = static_cast<std::int32_t>(leaves.size());
    roots.push_back(base);
    for (Node nd : t.nodes) {
      if (nd.feature < 0) {
        nd.left += leaf_base;
      } else {
        nd.left += base;
        nd.right += base;
      }
      nodes.push_back(nd);
    }
    leaves.insert(leaves.end(), t.leaves.begin(), t.leaves.end());
  }
  return RandomForest(static_cast<int>(x.cols()), static_cast<int>(y.cols()), std::move(nodes),
                      std::move(roots), std::move(leaves));
}

void RandomForest::Predict(std::span<const float> x, std::span<float> y) const {
  std::fill(y.begin(), y.end(), 0.0f);
  const Node* nodes = nodes_.data();
  const float* leaves = leaf_values_.data();
  for (std::int32_t root : roots_) {
    const Node* nd = nodes + root;
    while (nd->feature >= 0)
      nd = nodes + (x[static_cast<std::size_t>(nd->feature)] <= nd->threshold ? nd->left : nd->right);
    const float* v = leaves + nd->left;
    for (int k = 0; k < output_dim_; ++k) y[static_cast<std::size_t>(k)] += v[k];
  }
  const float inv = 1.0f / static_cast<float>(roots_.size());
  for (float& v : y) v *= inv;
}

int RandomForest::max_depth_reached() const {
  int best = 0;
  for (std::int32_t root : roots_) {
    std::vector<std::pair<std::int32_t, int>> stack = {{root, 0}};
    while (!stack.empty()) {
      auto [i, dep] = stack.back();
      stack.pop_back();
      best = std::max(best, dep);
      const Node& nd = nodes_[static_cast<std::size_t>(i)];
      if (nd.feature >= 0) {
        stack.push_back({nd.left, dep + 1});
        stack.push_back({nd.right, dep + 1});
      }
    }
  }
  return best;
}

RidgeRegression::RidgeRegression(Eigen::VectorXf x_mean, Eigen::VectorXf x_scale, Eigen::MatrixXf weights,
                                 Eigen::VectorXf bias)
    : x_mean_(std::move(x_mean)),
      x_scale_(std::move(x_scale)),
      weights_(std::move(weights)),
      bias_(std::move(bias)) {
  if (x_scale_.size() != x_mean_.size() || weights_.rows() != x_mean_.size() ||
      weights_.cols() != bias_.size()) {
    throw Error("ridge: inconsistent sizes");
  }
}

RidgeRegression RidgeRegression::Train(const FeatureMatrix& x, const FeatureMatrix& y,
                                       const RidgeOptions& o) {
  if (x.rows() != y.rows() || x.rows() < 2)
    throw Error("ridge: needs matching feature and target rows (>= 2)");
  if (!(o.alpha >= 0.0)) throw Error("ridge.alpha: must be >= 0");
  const Eigen::MatrixXd xd = x.cast<double>();
  const Eigen::VectorXd mean = xd.colwise().mean().transpose();
  Eigen::VectorXd scale =
      ((xd.rowwise() - mean.transpose()).colwise().squaredNorm() / static_cast<double>(x.rows()))
          .cwiseSqrt()
          .transpose();
  for (Eigen::Index i = 0; i < scale.size(); ++i) {
    if (!(scale(i) > 1e-12)) scale(i) = 1.0;  // constant feature
  }
  const Eigen::MatrixXd xs = (xd.rowwise() - mean.transpose()).array().rowwise() / scale.transpose().array();
  const Eigen::VectorXd ymean = y.cast<double>().colwise().mean().transpose();
  const Eigen::MatrixXd yc = y.cast<double>().rowwise() - ymean.transpose();
  Eigen::MatrixXd a = xs.transpose() * xs;
  a.diagonal().array() += o.alpha;
  const Eigen::MatrixXd w = a.ldlt().solve(xs.transpose() * yc);
  return RidgeRegression(mean.cast<float>(), scale.cast<float>(), w.cast<float>(), ymean.cast<float>());
}

void RidgeRegression::Predict(std::span<const float> x, std::span<float> y) const {
  const Eigen::Index nf = x_mean_.size();
  const Eigen::Index d = bias_.size();
  for (Eigen::Index k = 0; k < d; ++k) {
    float acc = bias_(k);
    for (Eigen::Index i = 0; i < nf; ++i)
      acc += (x[static_cast<std::size_t>(i)] - x_mean_(i)) / x_scale_(i) * weights_(i, k);
    y[static_cast<std::size_t>(k)] = acc;
  }
}

}  // namespace speechmesh
