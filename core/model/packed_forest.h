// The random forest laid out for prediction: the same trees as RandomForest's flat node array (which
// stays the model file's format and the exact reference), repacked when a forest is built or loaded.
//
// - A node is 8 bytes: a float threshold and a word holding the feature, how far the right child is from
//   the left, and how far after the node the left child is (children come after their parent). A leaf has
//   the all-ones feature and the number of its value.
// - Each tree is cut into blocks of one cache line (8 nodes), three levels of a subtree in heap order,
//   numbered breadth first, so one miss brings three levels of the walk.
// - Leaf values are 16-bit integers, step_k = max|leaf_k| / qmax, qmax = min(32767, floor((2^24 - 1) /
//   trees)), summed exactly in float and scaled once by step_k / trees: output k is within step_k / 2 (plus
//   float rounding of the mean) of the exact forest's mean, with the same bits however it is evaluated.
// - Equal quantised leaf values are stored once (the trees' leaves repeat the same training frames).
// - Traversal walks several trees (one frame) or several frames (one tree) in lockstep, so that their memory
//   accesses overlap. Nodes and leaves sit on huge pages where the system allows (core/base/huge_pages.h).
//
// Pure and immutable after Pack(); Predict() and PredictRows() are const, thread-safe and do not allocate.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <vector>

#include "core/base/huge_pages.h"

namespace speechmesh {

// RandomForest's node: an inner node tests x[feature] <= threshold (NaN goes right); a leaf has
// feature -1 and its output values at the leaf array's offset `left`.
struct ForestNode {
  std::int32_t feature;
  float threshold;
  std::int32_t left;
  std::int32_t right;
};

class PackedForest {
 public:
  // The packed layout of a forest whose structure RandomForest has already validated. Empty when the
  // forest does not fit the layout (more than 2^23 - 1 features, or a tree with more nodes or leaves than
  // the word's high bits can number): the caller then predicts with the exact nodes. Throws
  // speechmesh::Error when a node is reached along more than one path (a malformed file).
  static std::optional<PackedForest> Pack(int input_dim, int output_dim, std::span<const ForestNode> nodes,
                                          std::span<const std::int32_t> roots,
                                          std::span<const float> leaf_values);

  // One frame: x has input_dim values, y receives output_dim.
  void Predict(const float* x, float* y) const;
  // Many frames, tree by tree (each tree stays in cache while every frame goes down it): x[i] and y[i]
  // are frame i's input and output. Gives the same bits as Predict() on each frame.
  void PredictRows(std::span<const float* const> x, std::span<float* const> y) const;

  int input_dim() const { return input_dim_; }
  int output_dim() const { return output_dim_; }
  int n_trees() const { return static_cast<int>(tree_nodes_.size()); }
  // The quantisation step of output k; the prediction is within step(k) / 2 (+ float rounding) of the
  // exact forest's mean.
  float step(int k) const { return step_[static_cast<std::size_t>(k)]; }
  std::size_t bytes() const;
  // The forest's leaves, and how many distinct values they hold (each stored once).
  std::size_t leaves() const { return n_leaves_; }
  std::size_t distinct_leaf_values() const {
    return output_dim_ > 0 ? leaves_.size() / static_cast<std::size_t>(output_dim_) : 0;
  }

 private:
  struct Node {
    float threshold;
    std::uint32_t word;  // (left child or leaf number) << (feature_bits_ + 1) | across-blocks bit
                         // << feature_bits_ | feature (all ones: a leaf)
  };
  static constexpr int kLanes = 16;           // traversals in lockstep
  static constexpr std::uint64_t kBlock = 8;  // nodes per 64-byte block: three levels (7) and a spare
  int input_dim_ = 0, output_dim_ = 0;
  int feature_bits_ = 0;
  std::uint32_t leaf_mark_ = 0;
  std::vector<Node, HugePageAllocator<Node>> nodes_;
  std::vector<std::size_t> tree_nodes_;  // first node of each tree
  // output_dim values per distinct leaf value (leaves of equal quantised values share one)
  std::vector<std::int16_t, HugePageAllocator<std::int16_t>> leaves_;
  std::size_t n_leaves_ = 0;
  std::vector<float> step_, factor_;  // per output: step_k and step_k / trees
};

}  // namespace speechmesh
