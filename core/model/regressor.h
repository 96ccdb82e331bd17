// Regression from speech features X to face parameters Y (paper §3.5): a multi-output random forest whose
// splits minimise the summed squared error over all outputs (the paper's Frobenius loss (2)), and ridge
// regression behind the same interface as the linear baseline.
//
// Training allocates. Core starts no threads: the forest's trees are grown through a ParallelFor the
// caller hands in (tools/parallel.h runs it on a thread pool); the result depends only on the data, the
// options and the seed, never on how the trees were scheduled. Prediction is const and thread-safe, and
// Predict() and PredictRows() do not allocate. The forest predicts through its packed layout
// (core/model/packed_forest.h: within half a quantisation step of the exact mean); PredictExact() walks
// the stored nodes in float, the reference.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "core/base/matrix.h"
#include "core/model/packed_forest.h"

namespace speechmesh {

class Regressor {
 public:
  virtual ~Regressor() = default;
  virtual std::string kind() const = 0;
  virtual int input_dim() const = 0;
  virtual int output_dim() const = 0;
  // One frame: x has input_dim() values, y receives output_dim(). Does not allocate.
  virtual void Predict(std::span<const float> x, std::span<float> y) const = 0;
  // Many frames at once: x[i] (input_dim() values) gives y[i] (output_dim()), the same values as
  // Predict() of each. Does not allocate. The default calls Predict() per frame.
  virtual void PredictRows(std::span<const float* const> x, std::span<float* const> y) const;
  // Many frames (rows of x), through PredictRows().
  FeatureMatrix PredictBatch(const FeatureMatrix& x) const;
};

struct ForestOptions {
  int n_trees = 100;
  int max_depth = 0;  // 0: unlimited
  // 5, not 1: on the quick start's corpus, the held-out error of 100 trees is within 0.1 % of 1's, with a
  // quarter of the nodes and half the memory (docs/performance.md, "Forest size against error").
  int min_samples_leaf = 5;
  double max_features = 1.0 / 3.0;  // share of the features tried at each split (<= 1), or a count (> 1)
  bool bootstrap = true;
  std::uint64_t seed = 1;
  // Split search: each feature cut into at most this many bins of about equal counts, a node's splits
  // found from their histograms (core/model/forest_bins.h); 0: the exact search over every threshold
  // between a node's sorted values, the reference. 64 rather than 256: faster, and lower held-out error on
  // the demo corpora and closer to the rig on real speech (docs/performance.md, "64 bins, not 256").
  int max_bins = 64;
  void Validate() const;  // throws speechmesh::Error naming the option
};

// The best split of the samples `rows` over the features `features`: the feature and threshold (go left
// when x <= threshold) maximising ||S_L||^2 / n_L + ||S_R||^2 / n_R (equivalently minimising the summed
// squared error of both children over all outputs), with at least `min_leaf` samples on each side; with
// max_bins > 0, among the thresholds between the features' bins (ForestOptions::max_bins).
struct Split {
  int feature = -1;  // -1: no valid split
  float threshold = 0.0f;
  double score = 0.0;  // ||S_L||^2 / n_L + ||S_R||^2 / n_R
};
// `constant`, when given, is a bit per feature (bit f % 64 of word f / 64): those set are skipped as known
// to hold one value (one bin) over the rows, and those found so are set, as a tree passes them down.
Split FindBestSplit(const FeatureMatrix& x, const FeatureMatrix& y, std::span<const int> rows,
                    std::span<const int> features, int min_leaf, int max_bins = 0,
                    std::uint64_t* constant = nullptr);

class RandomForest final : public Regressor {
 public:
  // Node of the flat array: an inner node tests x[feature] <= threshold; a leaf has feature -1 and its
  // output_dim() values at leaf_values()[left].
  using Node = ForestNode;

  using Progress = std::function<void(int done, int total)>;
  // Runs task(i) for i in [0, count), in any order and concurrently if it likes; calls on_done(i) after
  // each task, one call at a time. The default runs everything in order on the calling thread.
  using ParallelFor = std::function<void(int count, const std::function<void(int)>& task,
                                         const std::function<void(int)>& on_done)>;
  static void SequentialFor(int count, const std::function<void(int)>& task,
                            const std::function<void(int)>& on_done);

  static RandomForest Train(const FeatureMatrix& x, const FeatureMatrix& y, const ForestOptions& options,
                            const Progress& progress = {}, const ParallelFor& parallel = SequentialFor);
  // One tree of Train(): pure, for any scheduler.
  struct Tree {
    std::vector<Node> nodes;
    std::vector<float> leaves;
  };
  static Tree GrowTree(const FeatureMatrix& x, const FeatureMatrix& y, const ForestOptions& options,
                       int tree_index);
  // Validates the structure and packs it for prediction. Throws speechmesh::Error naming what is wrong.
  RandomForest(int input_dim, int output_dim, std::vector<Node> nodes, std::vector<std::int32_t> roots,
               std::vector<float> leaf_values);

  std::string kind() const override { return "forest"; }
  int input_dim() const override { return input_dim_; }
  int output_dim() const override { return output_dim_; }
  void Predict(std::span<const float> x, std::span<float> y) const override;
  void PredictRows(std::span<const float* const> x, std::span<float* const> y) const override;
  // The exact forest: the stored nodes and float leaf values, summed in tree order.
  void PredictExact(std::span<const float> x, std::span<float> y) const;
  // The layout Predict() uses (null when the forest does not fit it; Predict() is then PredictExact()).
  const PackedForest* packed() const { return packed_ ? &*packed_ : nullptr; }

  int n_trees() const { return static_cast<int>(roots_.size()); }
  const std::vector<Node>& nodes() const { return nodes_; }
  const std::vector<std::int32_t>& roots() const { return roots_; }
  const std::vector<float>& leaf_values() const { return leaf_values_; }
  int max_depth_reached() const;

 private:
  int input_dim_ = 0, output_dim_ = 0;
  std::vector<Node> nodes_;
  std::vector<std::int32_t> roots_;
  std::vector<float> leaf_values_;
  std::optional<PackedForest> packed_;
};

struct RidgeOptions {
  double alpha = 10.0;  // L2 penalty on the standardised features
};

class RidgeRegression final : public Regressor {
 public:
  static RidgeRegression Train(const FeatureMatrix& x, const FeatureMatrix& y,
                               const RidgeOptions& options = {});
  RidgeRegression(Eigen::VectorXf x_mean, Eigen::VectorXf x_scale, Eigen::MatrixXf weights,
                  Eigen::VectorXf bias);

  std::string kind() const override { return "ridge"; }
  int input_dim() const override { return static_cast<int>(x_mean_.size()); }
  int output_dim() const override { return static_cast<int>(bias_.size()); }
  void Predict(std::span<const float> x, std::span<float> y) const override;

  const Eigen::VectorXf& x_mean() const { return x_mean_; }
  const Eigen::VectorXf& x_scale() const { return x_scale_; }
  const Eigen::MatrixXf& weights() const { return weights_; }  // input_dim x output_dim, on scaled inputs
  const Eigen::VectorXf& bias() const { return bias_; }

 private:
  Eigen::VectorXf x_mean_, x_scale_;
  Eigen::MatrixXf weights_;
  Eigen::VectorXf bias_;
};

}  // namespace speechmesh
