#include "core/model/packed_forest.h"

#include <algorithm>
#include <bit>
#include <cmath>

#include "core/base/error.h"

namespace speechmesh {

namespace {
// The child an inner node's word leads to: the left child, or the right one `right` after it (the next
// slot inside a block, the next block across a block's edge).
inline std::uint32_t Child(std::uint32_t word, int feature_bits, bool right) {
  const std::uint32_t exit = (word >> feature_bits) & 1u;
  return (word >> (feature_bits + 1)) + static_cast<std::uint32_t>(right) * (1u + 7u * exit);
}
}  // namespace

std::optional<PackedForest> PackedForest::Pack(int input_dim, int output_dim,
                                               std::span<const ForestNode> nodes,
                                               std::span<const std::int32_t> roots,
                                               std::span<const float> leaf_values) {
  PackedForest p;
  p.input_dim_ = input_dim;
  p.output_dim_ = output_dim;
  // The feature field holds 0 .. input_dim - 1, and all ones marks a leaf.
  p.feature_bits_ = std::bit_width(static_cast<std::uint32_t>(input_dim));
  if (p.feature_bits_ > 23 || roots.empty()) return std::nullopt;
  p.leaf_mark_ = (1u << p.feature_bits_) - 1u;
  const std::uint64_t index_limit = 1ull << (31 - p.feature_bits_);
  const std::size_t trees = roots.size();
  const std::int64_t qmax = std::min<std::int64_t>(32767, 16777215 / static_cast<std::int64_t>(trees));
  if (qmax < 1) return std::nullopt;

  const auto d = static_cast<std::size_t>(output_dim);
  std::vector<std::int32_t> leaf_offsets;  // each packed leaf's offset in leaf_values
  struct Place {
    std::int32_t node;   // in `nodes`
    std::uint64_t slot;  // in the tree's blocks
  };
  std::vector<Place> queue;
  std::vector<Node> packed;  // copied to p.nodes_ at its final size
  packed.reserve(nodes.size() * 2);
  std::size_t placed = 0;
  std::vector<Node> pairs;  // a tree's leaf pairs, placed after its blocks
  std::vector<std::pair<std::uint64_t, std::uint64_t>> patches;  // (slot, pair) whose parent word waits
  for (std::int32_t root : roots) {
    // Blocks of kBlock slots, each a complete subtree of three levels in heap order (slot s has its
    // children at 2s + 1 and 2s + 2); a node on a block's third level has its two children at slot 0
    // of two adjacent new blocks, or, when both are leaves, side by side after the tree's blocks (a
    // block for one leaf would be mostly empty). Blocks are handed out breadth first.
    const std::size_t base = packed.size();
    p.tree_nodes_.push_back(base);
    p.tree_leaves_.push_back(leaf_offsets.size());
    const std::size_t tree_leaf0 = leaf_offsets.size();
    auto leaf = [&](const ForestNode& n) {
      const std::uint64_t number = leaf_offsets.size() - tree_leaf0;
      leaf_offsets.push_back(n.left);
      return Node{0.0f, static_cast<std::uint32_t>(number << (p.feature_bits_ + 1)) | p.leaf_mark_};
    };
    std::uint64_t blocks = 1;
    packed.resize(base + kBlock, Node{0.0f, 0});
    pairs.clear();
    patches.clear();
    queue.assign(1, Place{root, 0});
    for (std::size_t at = 0; at < queue.size(); ++at) {
      if (++placed > nodes.size()) throw Error("forest: a node is reached along more than one path");
      const auto [index, slot] = queue[at];
      const ForestNode& n = nodes[static_cast<std::size_t>(index)];
      if (n.feature < 0) {
        packed[base + slot] = leaf(n);
        continue;
      }
      const std::uint64_t in_block = slot % kBlock;
      std::uint64_t high = 0, exit = 0;
      const ForestNode& l = nodes[static_cast<std::size_t>(n.left)];
      const ForestNode& r = nodes[static_cast<std::size_t>(n.right)];
      if (in_block < 3) {
        high = slot + in_block + 1;  // 2s + 1 within the block
      } else if (l.feature < 0 && r.feature < 0) {
        placed += 2;
        patches.emplace_back(slot, pairs.size());
        pairs.push_back(leaf(l));
        pairs.push_back(leaf(r));
      } else {
        high = blocks * kBlock;
        exit = 1;
        blocks += 2;
        if (blocks * kBlock >= index_limit) return std::nullopt;
        packed.resize(base + blocks * kBlock, Node{0.0f, 0});
      }
      if (exit == 1 || in_block < 3) {
        queue.push_back({n.left, high});
        queue.push_back({n.right, high + (exit ? kBlock : 1)});
      }
      packed[base + slot] = {n.threshold, static_cast<std::uint32_t>((high << 1 | exit) << p.feature_bits_) |
                                              static_cast<std::uint32_t>(n.feature)};
    }
    const std::uint64_t pair0 = blocks * kBlock;
    if (pair0 + pairs.size() >= index_limit || leaf_offsets.size() - tree_leaf0 >= index_limit) {
      return std::nullopt;
    }
    for (const auto& [slot, pair] : patches)
      packed[base + slot].word |= static_cast<std::uint32_t>((pair0 + pair) << (p.feature_bits_ + 1));
    packed.insert(packed.end(), pairs.begin(), pairs.end());
  }

  p.nodes_.assign(packed.begin(), packed.end());

  // One quantisation step per output, from the largest leaf value.
  std::vector<double> max_abs(d, 0.0);
  for (std::int32_t off : leaf_offsets) {
    for (std::size_t k = 0; k < d; ++k) {
      max_abs[k] = std::max(max_abs[k],
                            std::fabs(static_cast<double>(leaf_values[static_cast<std::size_t>(off) + k])));
    }
  }
  p.step_.resize(d);
  p.factor_.resize(d);
  std::vector<double> step(d);
  for (std::size_t k = 0; k < d; ++k) {
    step[k] = max_abs[k] > 0.0 ? max_abs[k] / static_cast<double>(qmax) : 1.0;
    p.step_[k] = static_cast<float>(step[k]);
    p.factor_[k] = static_cast<float>(step[k] / static_cast<double>(trees));
  }
  p.leaves_.assign(leaf_offsets.size() * d, 0);
  for (std::size_t l = 0; l < leaf_offsets.size(); ++l) {
    for (std::size_t k = 0; k < d; ++k) {
      const double q = std::nearbyint(
          static_cast<double>(leaf_values[static_cast<std::size_t>(leaf_offsets[l]) + k]) / step[k]);
      p.leaves_[l * d + k] = static_cast<std::int16_t>(
          std::clamp<double>(q, -static_cast<double>(qmax), static_cast<double>(qmax)));
    }
  }
  return p;
}

std::size_t PackedForest::bytes() const {
  return nodes_.size() * sizeof(Node) + leaves_.size() * sizeof(std::int16_t) +
         (tree_nodes_.size() + tree_leaves_.size()) * sizeof(std::size_t);
}

void PackedForest::Predict(const float* x, float* y) const {
  const auto d = static_cast<std::size_t>(output_dim_);
  std::fill(y, y + d, 0.0f);
  const std::size_t trees = tree_nodes_.size();
  const int fb = feature_bits_;
  const std::uint32_t mark = leaf_mark_;
  // kLanes trees at a time, each lane taking the next tree as soon as its own reaches a leaf, so no lane
  // idles while a deeper tree finishes. Each step prefetches the node it goes to, and a leaf is only
  // prefetched when reached: its values are summed once every kLeafBatch leaves are known, so a missing
  // leaf never holds up the walks. The order of the sums does not matter: they are exact.
  constexpr std::size_t kLeafBatch = 32;
  const std::int16_t* pending[kLeafBatch];
  std::size_t n_pending = 0;
  auto flush = [&] {
    for (std::size_t i = 0; i < n_pending; ++i) {
      const std::int16_t* q = pending[i];
      for (std::size_t k = 0; k < d; ++k) y[k] += static_cast<float>(q[k]);
    }
    n_pending = 0;
  };
  const Node* at[kLanes];
  std::size_t tree_of[kLanes];
  std::size_t next = 0, active = 0;
  for (; active < kLanes && next < trees; ++active, ++next) {
    at[active] = nodes_.data() + tree_nodes_[next];
    tree_of[active] = next;
  }
  while (active > 0) {
    for (std::size_t g = 0; g < active;) {
      const Node n = *at[g];
      const std::uint32_t f = n.word & mark;
      if (f != mark) {
        at[g] = nodes_.data() + tree_nodes_[tree_of[g]] + Child(n.word, fb, !(x[f] <= n.threshold));
        __builtin_prefetch(at[g]);
        ++g;
        continue;
      }
      const std::int16_t* q = leaves_.data() + (tree_leaves_[tree_of[g]] + (n.word >> (fb + 1))) * d;
      __builtin_prefetch(q);
      __builtin_prefetch(q + d - 1);
      pending[n_pending++] = q;
      if (n_pending == kLeafBatch) flush();
      if (next < trees) {
        at[g] = nodes_.data() + tree_nodes_[next];
        tree_of[g] = next++;
        ++g;
      } else {
        // No tree left: the last lane takes this one's place.
        --active;
        at[g] = at[active];
        tree_of[g] = tree_of[active];
      }
    }
  }
  flush();
  for (std::size_t k = 0; k < d; ++k) y[k] *= factor_[k];
}

void PackedForest::PredictRows(std::span<const float* const> x, std::span<float* const> y) const {
  const auto d = static_cast<std::size_t>(output_dim_);
  const std::size_t n = std::min(x.size(), y.size());
  for (std::size_t i = 0; i < n; ++i) std::fill(y[i], y[i] + d, 0.0f);
  const int fb = feature_bits_;
  const std::uint32_t mark = leaf_mark_;
  // Tree by tree; within a tree, kLanes frames at a time, each lane taking the next frame when its own
  // reaches a leaf.
  for (std::size_t t = 0; t < tree_nodes_.size(); ++t) {
    const Node* base = nodes_.data() + tree_nodes_[t];
    const std::int16_t* tree_leaves = leaves_.data() + tree_leaves_[t] * d;
    std::uint32_t at[kLanes];
    std::size_t frame[kLanes];
    std::size_t next = 0, active = 0;
    for (; active < kLanes && next < n; ++active, ++next) {
      at[active] = 0;
      frame[active] = next;
    }
    while (active > 0) {
      for (std::size_t g = 0; g < active;) {
        const Node nd = base[at[g]];
        const std::uint32_t f = nd.word & mark;
        if (f != mark) {
          at[g] = Child(nd.word, fb, !(x[frame[g]][f] <= nd.threshold));
          __builtin_prefetch(base + at[g]);
          ++g;
          continue;
        }
        const std::int16_t* q = tree_leaves + (nd.word >> (fb + 1)) * d;
        float* out = y[frame[g]];
        for (std::size_t k = 0; k < d; ++k) out[k] += static_cast<float>(q[k]);
        if (next < n) {
          at[g] = 0;
          frame[g] = next++;
          ++g;
        } else {
          --active;
          at[g] = at[active];
          frame[g] = frame[active];
        }
      }
    }
  }
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t k = 0; k < d; ++k) y[i][k] *= factor_[k];
  }
}

}  // namespace speechmesh
