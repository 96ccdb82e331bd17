#include "core/model/regressor.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>
#include <optional>

#include "core/base/cpu_clones.h"
#include "core/base/error.h"
#include "core/base/random.h"
#include "core/model/forest_bins.h"

namespace speechmesh {

FeatureMatrix Regressor::PredictBatch(const FeatureMatrix& x) const {
  if (x.cols() != input_dim()) {
    throw Error(kind() + ": features have " + std::to_string(x.cols()) + " columns, the model expects " +
                std::to_string(input_dim()));
  }
  FeatureMatrix y(x.rows(), output_dim());
  // Blocks of rows: enough frames per tree to keep it in cache, few enough for the pointers.
  constexpr Eigen::Index kBlock = 256;
  std::vector<const float*> xs;
  std::vector<float*> ys;
  for (Eigen::Index r0 = 0; r0 < x.rows(); r0 += kBlock) {
    xs.clear();
    ys.clear();
    for (Eigen::Index r = r0; r < std::min(x.rows(), r0 + kBlock); ++r) {
      xs.push_back(x.row(r).data());
      ys.push_back(y.row(r).data());
    }
    PredictRows(xs, ys);
  }
  return y;
}

void Regressor::PredictRows(std::span<const float* const> x, std::span<float* const> y) const {
  const auto in = static_cast<std::size_t>(input_dim());
  const auto out = static_cast<std::size_t>(output_dim());
  for (std::size_t i = 0; i < std::min(x.size(), y.size()); ++i) Predict({x[i], in}, {y[i], out});
}

void ForestOptions::Validate() const {
  if (n_trees < 1 || n_trees > 100000) throw Error("forest.n_trees: must be in [1, 100000]");
  if (max_depth < 0) throw Error("forest.max_depth: must be >= 0 (0 = unlimited)");
  if (min_samples_leaf < 1) throw Error("forest.min_samples_leaf: must be >= 1");
  if (!(max_features > 0.0)) throw Error("forest.max_features: must be > 0");
  if (max_bins != 0 && (max_bins < 2 || max_bins > 256))
    throw Error("forest.max_bins: must be 0 (the exact search) or in [2, 256], not " +
                std::to_string(max_bins));
}

namespace {

// Dense ranks of each feature's values over all rows (ties share a rank), and each feature's rows in rank
// order; both feature-major. Computed once per forest and shared read-only by the trees.
struct Ranks {
  std::vector<std::uint32_t> r;
  std::vector<std::int32_t> order;
  Eigen::Index rows = 0;
  std::uint32_t At(int feature, int row) const {
    return r[static_cast<std::size_t>(feature) * static_cast<std::size_t>(rows) +
             static_cast<std::size_t>(row)];
  }
  const std::int32_t* Order(int feature) const {
    return order.data() + static_cast<std::size_t>(feature) * static_cast<std::size_t>(rows);
  }
};

Ranks ComputeRanks(const FeatureMatrix& x) {
  Ranks k;
  k.rows = x.rows();
  k.r.resize(static_cast<std::size_t>(x.rows() * x.cols()));
  k.order.resize(k.r.size());
  std::vector<int> order(static_cast<std::size_t>(x.rows()));
  for (Eigen::Index f = 0; f < x.cols(); ++f) {
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return x(a, f) < x(b, f); });
    std::uint32_t rank = 0;
    const std::size_t base = static_cast<std::size_t>(f) * static_cast<std::size_t>(x.rows());
    for (std::size_t i = 0; i < order.size(); ++i) {
      if (i > 0 && x(order[i - 1], f) < x(order[i], f)) ++rank;
      k.r[base + static_cast<std::size_t>(order[i])] = rank;
      k.order[base + i] = order[i];
    }
  }
  return k;
}

using V4f = float __attribute__((vector_size(16)));
using V4d = double __attribute__((vector_size(32)));

// One tree's samples and their split search. A bootstrap sample holds each row some number of times;
// here each distinct row appears once with that count as its weight (about 63 % of the rows), which
// gives the same splits and leaves as the repeated rows would. Every feature keeps the tree's samples in
// rank order (from the forest's presorted order); a node is the same range [b, e) of every list, and a
// split partitions each list stably, so no node ever sorts.
class TreeSamples {
 public:
  TreeSamples(const FeatureMatrix& x, const FeatureMatrix& y, const Ranks& ranks, std::span<const int> rows)
      : x_(x), d_(static_cast<std::size_t>(y.cols())), nf_(static_cast<std::size_t>(x.cols())) {
    const auto n_all = static_cast<std::size_t>(x.rows());
    std::vector<std::int32_t> count(n_all, 0);
    for (int r : rows) ++count[static_cast<std::size_t>(r)];
    std::vector<std::int32_t> local(n_all, -1);
    for (std::size_t r = 0; r < n_all; ++r) {
      if (count[r] == 0) continue;
      local[r] = static_cast<std::int32_t>(row_.size());
      row_.push_back(static_cast<std::int32_t>(r));
    }
    m_ = row_.size();
    // Weighted targets w*y and per sample ||w*y||^2 and w.
    dp_ = (d_ + 3) / 4 * 4;  // rows padded with zeros to whole 4-vectors for the sweep
    wy_.assign(m_ * dp_, 0.0f);
    info_.resize(m_);
    for (std::size_t i = 0; i < m_; ++i) {
      const auto w = static_cast<float>(count[static_cast<std::size_t>(row_[i])]);
      double yy = 0.0;
      for (std::size_t k = 0; k < d_; ++k) {
        const float v = w * y(row_[i], static_cast<Eigen::Index>(k));
        wy_[i * dp_ + k] = v;
        yy += static_cast<double>(v) * v;
      }
      info_[i] = {yy, 0.0, static_cast<double>(w)};
    }
    for (int side = 0; side < 2; ++side) list_[side].resize(m_ * nf_);
    for (std::size_t f = 0; f < nf_; ++f) {
      const std::int32_t* order = ranks.Order(static_cast<int>(f));
      Entry* out = list_[0].data() + f * m_;
      for (std::size_t p = 0; p < n_all; ++p) {
        const std::int32_t l = local[static_cast<std::size_t>(order[p])];
        if (l >= 0) *out++ = {static_cast<std::uint32_t>(l), ranks.At(static_cast<int>(f), order[p])};
      }
    }
    left_.resize(dp_);
    total_.resize(d_);
    flag_.resize(m_);
  }

  std::size_t size() const { return m_; }
  std::size_t outputs() const { return d_; }

  // The best split of node [b, e) over `features`, whose lists are in buffer `side` (0 at the root,
  // alternating with depth); also leaves the node's sums for ParentScore and Mean. `constant`, when
  // given, is a bit per feature: those set are known to hold one value over the node and are skipped;
  // those found so are set.
  Split Best(int side, std::size_t b, std::size_t e, std::span<const int> features, int min_leaf,
             std::uint64_t* constant = nullptr) {
    side_ = side;
    Sums(b, e);
    Split best;
    if (e - b < 2 || weight_ < 2.0 * min_leaf) return best;
    best.score = -1.0;
    std::size_t best_pos = kNone;
    for (int f : features) {
      if (Known(constant, f)) continue;
      const Entry* list = List(f);
      if (list[b].rank == list[e - 1].rank) {  // constant feature here
        Mark(constant, f);
        continue;
      }
      const std::size_t pos = Sweep(list, b, e, static_cast<double>(min_leaf), &best.score);
      if (pos != kNone) {
        best.feature = f;
        best_pos = pos;
      }
    }
    if (best.feature < 0) {
      best.score = 0.0;
      return best;
    }
    const Entry* list = List(best.feature);
    const float va = x_(row_[list[best_pos].i], best.feature);
    const float vb = x_(row_[list[best_pos + 1].i], best.feature);
    float t = 0.5f * (va + vb);
    if (!(t < vb)) t = va;  // rounding: keep the split strict
    best.threshold = t;
    split_pos_ = best_pos;
    return best;
  }

  // After Best(): the node's summed weight, ||S_T||^2 / W, and the leaf value S_T / W.
  double Weight() const { return weight_; }
  double ParentScore() const { return weight_ > 0 ? tt_ / weight_ : 0.0; }
  void Mean(std::vector<float>* out) const {
    for (std::size_t k = 0; k < d_; ++k) out->push_back(static_cast<float>(total_[k] / weight_));
  }

  // Applies the split Best() found to node [b, e): every feature's range is copied to the other buffer
  // as left part, right part (stable, branch-free). Returns where the right part starts; the children's
  // lists are in buffer 1 - side.
  std::size_t Partition(std::size_t b, std::size_t e, int feature) {
    const Entry* chosen = List(feature);
    const std::size_t mid = split_pos_ + 1;
    for (std::size_t p = b; p < e; ++p) flag_[chosen[p].i] = p < mid;
    const int to = 1 - side_;
    for (std::size_t f = 0; f < nf_; ++f) {
      const Entry* src = list_[side_].data() + f * m_;
      Entry* dst = list_[to].data() + f * m_;
      if (static_cast<int>(f) == feature) {  // already in that order
        std::copy(src + b, src + e, dst + b);
        continue;
      }
      std::size_t kl = b, kr = mid;  // next slot of the left part and of the right part
      for (std::size_t p = b; p < e; ++p) {
        const Entry en = src[p];
        const std::size_t l = flag_[en.i];
        dst[l ? kl : kr] = en;  // a select, not a branch
        kl += l;
        kr += 1 - l;
      }
    }
    return mid;
  }

 private:
  struct Info {
    double yy, ty, w;  // ||w*y||^2, S_T.(w*y) for the current node, weight
  };
  static constexpr std::size_t kNone = static_cast<std::size_t>(-1);
  struct Entry {
    std::uint32_t i;     // local sample index
    std::uint32_t rank;  // its value's rank in this feature (kept here: the sweep reads it in order)
  };

  const Entry* List(int feature) const {
    return list_[side_].data() + static_cast<std::size_t>(feature) * m_;
  }

  // The node's S_T, ||S_T||^2, weight, and per sample S_T.(w*y).
  void Sums(std::size_t b, std::size_t e) {
    std::fill(total_.begin(), total_.end(), 0.0);
    weight_ = 0.0;
    const Entry* list = List(0);
    for (std::size_t p = b; p < e; ++p) {
      const std::size_t i = list[p].i;
      const float* yr = wy_.data() + i * dp_;
      for (std::size_t k = 0; k < d_; ++k) total_[k] += yr[k];
      weight_ += info_[i].w;
    }
    tt_ = 0.0;
    for (std::size_t k = 0; k < d_; ++k) tt_ += total_[k] * total_[k];
    for (std::size_t p = b; p < e; ++p) {
      const std::size_t i = list[p].i;
      const float* yr = wy_.data() + i * dp_;
      double t = 0.0;
      for (std::size_t k = 0; k < d_; ++k) t += total_[k] * yr[k];
      info_[i].ty = t;
    }
  }

  // One pass over the node in rank order: ||S_L||^2 and S_T.S_L are kept up to date incrementally
  // (||S_L + v||^2 = ||S_L||^2 + 2 S_L.v + v.v), so each step costs one length-D pass, in 4-wide double
  // vectors (GCC's vector extensions: four independent sums instead of one chain of D dependent adds).
  // Returns the position p of the best split between list[p] and list[p + 1] if it beats *best, else
  // kNone. Built for AVX2 too, chosen at run time (core/base/cpu_clones.h): the same bits either way.
  SPEECHMESH_CPU_CLONES std::size_t Sweep(const Entry* list, std::size_t b, std::size_t e, double min_leaf,
                                          double* best) {
    const std::size_t q = dp_ / 4;
    // Unaligned loads and stores (memcpy): a std::vector of vector-extension types is not guaranteed
    // their 32-byte alignment.
    double* left = left_.data();
    std::fill(left_.begin(), left_.end(), 0.0);
    double sl = 0.0, tl = 0.0, nl = 0.0;
    const double total_w = weight_, tt = tt_;
    std::size_t found = kNone;
    for (std::size_t p = b; p + 1 < e; ++p) {
      const std::size_t i = list[p].i;
      const float* yr = wy_.data() + i * dp_;
      V4d acc = {0.0, 0.0, 0.0, 0.0};
      for (std::size_t j = 0; j < q; ++j) {
        V4f f;
        std::memcpy(&f, yr + 4 * j, sizeof f);
        const V4d v = __builtin_convertvector(f, V4d);
        V4d l;
        std::memcpy(&l, left + 4 * j, sizeof l);
        acc += l * v;
        l += v;
        std::memcpy(left + 4 * j, &l, sizeof l);
      }
      const double dot = (acc[0] + acc[1]) + (acc[2] + acc[3]);
      const Info& in = info_[i];
      sl += 2.0 * dot + in.yy;
      tl += in.ty;
      nl += in.w;
      const double nr = total_w - nl;
      if (nl < min_leaf) continue;
      if (nr < min_leaf) break;
      if (list[p].rank == list[p + 1].rank) continue;  // equal values: no threshold between them
      const double sr = tt - 2.0 * tl + sl;            // ||S_T - S_L||^2
      const double score = sl / nl + sr / nr;
      if (score > *best) {
        *best = score;
        found = p;
      }
    }
    return found;
  }

  const FeatureMatrix& x_;
  std::size_t d_, nf_, m_ = 0, dp_ = 0;
  std::vector<std::int32_t> row_;  // local index -> row of x
  std::vector<float> wy_;
  std::vector<Info> info_;
  // Each feature's samples in rank order, in two buffers (a node's children go to the other one).
  std::vector<Entry> list_[2];
  std::vector<std::uint8_t> flag_;
  int side_ = 0;
  std::vector<double> left_, total_;
  double weight_ = 0.0, tt_ = 0.0;
  std::size_t split_pos_ = 0;
};

// A tree's bootstrap sample (or every row once).
std::vector<int> TreeRows(const ForestOptions& o, int n, Rng& rng) {
  std::vector<int> rows(static_cast<std::size_t>(n));
  if (o.bootstrap) {
    for (int& r : rows) r = static_cast<int>(rng.Below(static_cast<std::uint64_t>(n)));
  } else {
    std::iota(rows.begin(), rows.end(), 0);
  }
  return rows;
}

Rng TreeRng(const ForestOptions& o, int tree_index) {
  return Rng(o.seed * 0x9E3779B97F4A7C15ULL + static_cast<std::uint64_t>(tree_index) + 1);
}

// Grows one tree depth first over `samples` (TreeSamples: the exact search; BinnedSamples: the
// histograms), drawing each node's candidate features from rng.
template <class Samples>
RandomForest::Tree GrowTreeWith(Samples& samples, int nf, const ForestOptions& o, Rng& rng) {
  const int mtry = std::clamp(o.max_features > 1.0 ? static_cast<int>(o.max_features)
                                                   : static_cast<int>(std::ceil(o.max_features * nf)),
                              1, nf);
  std::vector<int> all_features(static_cast<std::size_t>(nf));
  std::iota(all_features.begin(), all_features.end(), 0);
  RandomForest::Tree t;
  // A tree of m distinct samples has at most 2m - 1 nodes and m leaves.
  t.nodes.reserve(2 * samples.size());
  t.leaves.reserve(samples.size() * static_cast<std::size_t>(samples.outputs()));
  struct Work {
    int node;
    std::size_t begin, end;
    int depth;
  };
  std::vector<Work> stack;
  // The features known to hold one value over a node (a bit each): a child's samples are some of its
  // parent's, so a constant feature stays so below and is never searched again. known[k] is the set of
  // the node at stack[k], `here` the set of the node being split.
  const std::size_t words = (static_cast<std::size_t>(nf) + 63) / 64;
  std::vector<std::uint64_t> known(words), here(words);
  t.nodes.push_back({-1, 0.0f, 0, 0});
  stack.push_back({0, 0, samples.size(), 0});
  std::vector<int> features(static_cast<std::size_t>(mtry));
  while (!stack.empty()) {
    const Work w = stack.back();
    stack.pop_back();
    if (w.end - w.begin < 2) {  // one sample: a leaf, and no features drawn
      samples.Best(w.depth % 2, w.begin, w.end, {}, o.min_samples_leaf);
      t.nodes[static_cast<std::size_t>(w.node)] = {-1, 0.0f, static_cast<std::int32_t>(t.leaves.size()), 0};
      samples.Mean(&t.leaves);
      continue;
    }
    const std::size_t slot = stack.size();
    std::copy_n(known.begin() + static_cast<std::ptrdiff_t>(slot * words), words, here.begin());
    // Candidate features: a partial Fisher-Yates shuffle.
    for (int i = 0; i < mtry; ++i) {
      const int j = i + static_cast<int>(rng.Below(static_cast<std::uint64_t>(nf - i)));
      std::swap(all_features[static_cast<std::size_t>(i)], all_features[static_cast<std::size_t>(j)]);
      features[static_cast<std::size_t>(i)] = all_features[static_cast<std::size_t>(i)];
    }
    const bool may_split = o.max_depth == 0 || w.depth < o.max_depth;
    const Split s = samples.Best(w.depth % 2, w.begin, w.end,
                                 may_split ? std::span<const int>(features) : std::span<const int>(),
                                 o.min_samples_leaf, here.data());
    const double parent = samples.ParentScore();
    if (s.feature < 0 || !(s.score > parent * (1.0 + 1e-12) + 1e-12)) {
      // Leaf: the (weighted) mean of its samples.
      t.nodes[static_cast<std::size_t>(w.node)] = {-1, 0.0f, static_cast<std::int32_t>(t.leaves.size()), 0};
      samples.Mean(&t.leaves);
      continue;
    }
    const std::size_t split_at = samples.Partition(w.begin, w.end, s.feature);
    const int left = static_cast<int>(t.nodes.size());
    t.nodes.push_back({-1, 0.0f, 0, 0});
    t.nodes.push_back({-1, 0.0f, 0, 0});
    t.nodes[static_cast<std::size_t>(w.node)] = {s.feature, s.threshold, left, left + 1};
    stack.push_back({left + 1, split_at, w.end, w.depth + 1});
    stack.push_back({left, w.begin, split_at, w.depth + 1});
    known.resize(std::max(known.size(), (slot + 2) * words));
    for (std::size_t c = slot; c < slot + 2; ++c)
      std::copy(here.begin(), here.end(), known.begin() + static_cast<std::ptrdiff_t>(c * words));
  }
  return t;
}

// What the trees share, computed once per forest: the presorted ranks (exact search) or the bins.
struct SplitData {
  std::optional<Ranks> ranks;
  std::optional<FeatureBins> bins;
  SplitData(const FeatureMatrix& x, int max_bins,
            const RandomForest::ParallelFor& parallel = RandomForest::SequentialFor) {
    if (max_bins > 0) {
      bins = ComputeFeatureBins(x, max_bins, parallel);
    } else {
      ranks = ComputeRanks(x);
    }
  }
};

RandomForest::Tree GrowTreeShared(const FeatureMatrix& x, const FeatureMatrix& y, const SplitData& data,
                                  const ForestOptions& o, int tree_index) {
  Rng rng = TreeRng(o, tree_index);
  const std::vector<int> rows = TreeRows(o, static_cast<int>(x.rows()), rng);
  if (data.bins) {
    BinnedSamples samples(*data.bins, y, rows);
    return GrowTreeWith(samples, static_cast<int>(x.cols()), o, rng);
  }
  TreeSamples samples(x, y, *data.ranks, rows);
  return GrowTreeWith(samples, static_cast<int>(x.cols()), o, rng);
}

}  // namespace

RandomForest::Tree RandomForest::GrowTree(const FeatureMatrix& x, const FeatureMatrix& y,
                                          const ForestOptions& o, int tree_index) {
  return GrowTreeShared(x, y, SplitData(x, y.cols() > kBinnedMaxOutputs ? 0 : o.max_bins), o, tree_index);
}

Split FindBestSplit(const FeatureMatrix& x, const FeatureMatrix& y, std::span<const int> rows,
                    std::span<const int> features, int min_leaf, int max_bins, std::uint64_t* constant) {
  if (max_bins > 0 && y.cols() <= kBinnedMaxOutputs) {
    const FeatureBins bins = ComputeFeatureBins(x, max_bins);
    BinnedSamples samples(bins, y, rows);
    return samples.Best(0, 0, samples.size(), features, min_leaf, constant);
  }
  const Ranks ranks = ComputeRanks(x);
  TreeSamples samples(x, y, ranks, rows);
  return samples.Best(0, 0, samples.size(), features, min_leaf, constant);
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
  packed_ = PackedForest::Pack(input_dim_, output_dim_, nodes_, roots_, leaf_values_);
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
  // once, shared read-only by every tree; the binned search up to kBinnedMaxOutputs outputs
  const SplitData data(x, y.cols() > kBinnedMaxOutputs ? 0 : o.max_bins, parallel);
  int done = 0;
  parallel(
      o.n_trees, [&](int t) { trees[static_cast<std::size_t>(t)] = GrowTreeShared(x, y, data, o, t); },
      [&](int) {
        ++done;
        if (progress) progress(done, o.n_trees);
      });
  // Concatenate in tree order: the result does not depend on which thread grew which tree.
  std::vector<Node> nodes;
  std::vector<std::int32_t> roots;
  std::vector<float> leaves;
  std::size_t node_count = 0, leaf_count = 0;
  for (const Tree& t : trees) {
    node_count += t.nodes.size();
    leaf_count += t.leaves.size();
  }
  nodes.reserve(node_count);
  leaves.reserve(leaf_count);
  roots.reserve(trees.size());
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
  if (packed_) {
    packed_->Predict(x.data(), y.data());
  } else {
    PredictExact(x, y);
  }
}

void RandomForest::PredictRows(std::span<const float* const> x, std::span<float* const> y) const {
  if (packed_) {
    packed_->PredictRows(x, y);
  } else {
    Regressor::PredictRows(x, y);
  }
}

void RandomForest::PredictExact(std::span<const float> x, std::span<float> y) const {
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

}  // namespace speechmesh
