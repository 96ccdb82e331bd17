// The forest's histogram split search (ForestOptions::max_bins > 0, the default).
//
// - Each feature's training values are cut once, for the whole forest, into at most max_bins bins of
//   about equal counts (ComputeFeatureBins); a feature with at most max_bins distinct values gets a bin
//   per value, and so the exact search's candidate splits.
// - A split between bins b and b + 1 tests x <= upper[b], midway between the largest training value of bin
//   b and the smallest of bin b + 1, so it sends every training row of a bin the way of its bin.
// - A node's best split is scanned from one histogram per candidate feature (each occupied bin's summed
//   weighted targets and weight) by the exact search's criterion, ||S_L||^2 / n_L + ||S_R||^2 / n_R, in
//   float; the chosen split's score, which decides whether the node splits, is recomputed in double.
// - A feature constant over a node is skipped in the nodes below it; a node of at most kTiny (8) samples
//   is searched by sets of samples instead.
// - A split moves only the node's own samples into the child ranges, never every feature's sorted list;
//   the bins' codes (a byte per row and feature) are shared by every tree (memory: bench/forest_bench
//   --memory-rows).
//
// Training allocates; a BinnedSamples is used by one thread at a time. Results depend only on the data,
// the rows and the features asked, never on the CPU the scan runs on (both builds of the loops do the
// same operations in the same order).
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "core/base/matrix.h"
#include "core/model/regressor.h"

namespace speechmesh {

// The most outputs the binned search handles (four eight-float vectors a sample, less the weight); a
// forest of more outputs is grown by the exact search.
inline constexpr int kBinnedMaxOutputs = 31;

// A node's set of features known to hold one value (bin) over it, a bit each (nullptr: none known, none
// kept); both split searches read and set it.
inline bool Known(const std::uint64_t* constant, int f) {
  return constant != nullptr && (constant[f >> 6] >> (f & 63) & 1);
}
inline void Mark(std::uint64_t* constant, int f) {
  if (constant != nullptr) constant[f >> 6] |= std::uint64_t{1} << (f & 63);
}

// One feature's bins of the training rows: codes[row].
struct BinCodes {
  const std::uint8_t* base;
  std::size_t row_stride;
  std::uint8_t operator[](std::int32_t row) const { return base[static_cast<std::size_t>(row) * row_stride]; }
};

struct FeatureBins {
  Eigen::Index rows = 0;
  std::size_t features = 0;
  // The bins of x(r, f) twice: feature-major (code[f * rows + r]: a feature's bins of a large node's
  // samples are near each other) and row-major (row_code[r * features + f]: a small node's samples have
  // all their features' bins in a few cache lines).
  std::vector<std::uint8_t> code, row_code;
  std::vector<std::vector<float>> upper;  // upper[f][b]: x(r, f) <= upper[f][b] exactly when its bin <= b
  int bins(int f) const { return static_cast<int>(upper[static_cast<std::size_t>(f)].size()) + 1; }
  // Feature f's codes, in the layout suited to a node of n samples.
  BinCodes Codes(int f, std::size_t n) const {
    if (n <= kRowMajorUpTo) return {row_code.data() + static_cast<std::size_t>(f), features};
    return {code.data() + static_cast<std::size_t>(f) * static_cast<std::size_t>(rows), 1};
  }
  static constexpr std::size_t kRowMajorUpTo = 1024;
};

// Throws speechmesh::Error unless 2 <= max_bins <= 256 and x is finite. The features are binned through
// `parallel` (any order and concurrency give the same bins).
FeatureBins ComputeFeatureBins(const FeatureMatrix& x, int max_bins,
                               const RandomForest::ParallelFor& parallel = RandomForest::SequentialFor);

// One tree's samples for the histogram search; the same interface as the exact search's samples, so one
// tree-growing loop drives either. A bootstrap sample's repeated row is one sample weighted by its count.
class BinnedSamples {
 public:
  BinnedSamples(const FeatureBins& bins, const FeatureMatrix& y, std::span<const int> rows);

  std::size_t size() const { return m_; }
  std::size_t outputs() const { return d_; }
  // The best split of node [b, e) (whose samples are in buffer `side`: 0 at the root, alternating with
  // depth) over `features`, with at least min_leaf weight on each side; leaves the node's sums for
  // ParentScore() and Mean(). `constant`, when given, is a bit per feature: those set are known to fall
  // in one bin over the node and are skipped; those found so are set.
  Split Best(int side, std::size_t b, std::size_t e, std::span<const int> features, int min_leaf,
             std::uint64_t* constant = nullptr);
  double ParentScore() const { return weight_ > 0 ? tt_ / weight_ : 0.0; }  // ||S_T||^2 / W
  void Mean(std::vector<float>* out) const;                                 // S_T / W, appended
  // Applies Best()'s split to node [b, e): its samples go to the other buffer, left part first. Returns
  // where the right part starts.
  std::size_t Partition(std::size_t b, std::size_t e, int feature);

 private:
  void Sums(std::size_t b, std::size_t e);
  // The histograms of features[0..k) (k = 1 or 2) over node [b, e), into hist_[0..k).
  void Accumulate(int k, const int* features, std::size_t b, std::size_t e);
  // Histogram `which`'s occupied bins in order; the best split after one of them but the last if it beats
  // *best (its edge bin, or -1), clearing the histogram; *occupied = how many bins the node's samples fill.
  int Scan(int which, float min_leaf, float* best, int* occupied);
  // Nodes of at most kTiny samples (and at most kTinyQ vectors a sample): the best split by sets of samples.
  static constexpr std::size_t kTiny = 8, kTinyQ = 4;
  int BestTiny(std::size_t b, std::size_t e, std::span<const int> features, float min_leaf, int* feature,
               std::uint64_t* constant);
  float TinyScore(std::size_t b, unsigned mask, float weight_left) const;
  // ||S_L||^2 / n_L + ||S_R||^2 / n_R of node [b, e) split after `edge` of `feature`, in double.
  double Score(std::size_t b, std::size_t e, int feature, int edge);

  const FeatureBins& bins_;
  std::size_t d_ = 0, m_ = 0;
  std::size_t stride_ = 0;  // floats per sample: d_ weighted targets, the weight, zeros up to a multiple of 8
  std::vector<std::int32_t> row_[2];  // the node-ordered samples' rows of x, in two buffers
  std::vector<float> wy_[2];          // and their weighted targets and weight
  struct Histogram {
    std::vector<float> sums;                   // the most bins of a feature x stride_
    std::uint64_t occupied[4] = {0, 0, 0, 0};  // the bins Accumulate filled, when marked
    bool marked = true;
    int bins = 0;  // the bins of the feature in it
  };
  static constexpr int kPass = 2;  // features a pass over a node's samples (the last few: one)
  Histogram hist_[kPass];
  std::vector<int> todo_;                // Best()'s features to search
  static constexpr int kMarkPerBin = 2;  // a node of at most 2 samples a bin marks its occupied bins
  std::vector<double> total_;            // the node's summed weighted targets and weight
  std::vector<float> total_f_;           // the same in float, for the scan
  std::vector<double> left_;             // Score()'s left sums
  std::vector<float> inv_;               // inv_[w] = 1 / w for every whole weight up to the tree's
  std::vector<float> mask_;              // 1 on the target lanes, 0 on the weight and padding
  int side_ = 0;
  double weight_ = 0.0, tt_ = 0.0;
  int split_bin_ = -1;
};

}  // namespace speechmesh
