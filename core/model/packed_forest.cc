#include "core/model/packed_forest.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <string>
#include <unordered_map>

#include "core/base/error.h"

namespace speechmesh {

namespace {
// How far after an inner node the child its word leads to is: the left child, or the right one `right`
// after it (the next slot inside a block, the next block across a block's edge).
inline std::uint32_t ChildOffset(std::uint32_t word, int feature_bits, bool right) {
  const std::uint32_t exit = (word >> feature_bits) & 1u;
  return (word >> (feature_bits + 1)) + ((0u - static_cast<std::uint32_t>(right)) & (1u + 7u * exit));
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
    // Each tree starts on a block boundary, so that its blocks are cache lines (the storage is aligned).
    packed.resize((packed.size() + kBlock - 1) / kBlock * kBlock, Node{0.0f, 0});
    const std::size_t base = packed.size();
    p.tree_nodes_.push_back(base);
    // A leaf holds its number in leaf_offsets in its threshold's bits until the values are deduplicated.
    auto leaf = [&](const ForestNode& n) {
      const auto number = static_cast<std::uint32_t>(leaf_offsets.size());
      leaf_offsets.push_back(n.left);
      return Node{std::bit_cast<float>(number), p.leaf_mark_};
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
      // The word holds how far after this node its left child is (children always come later).
      const std::uint64_t offset = exit == 1 || in_block < 3 ? high - slot : 0;
      packed[base + slot] = {n.threshold,
                             static_cast<std::uint32_t>((offset << 1 | exit) << p.feature_bits_) |
                                 static_cast<std::uint32_t>(n.feature)};
    }
    const std::uint64_t pair0 = blocks * kBlock;
    if (pair0 + pairs.size() >= index_limit || leaf_offsets.size() >= 0xFFFFFFFFull) return std::nullopt;
    for (const auto& [slot, pair] : patches)
      packed[base + slot].word |= static_cast<std::uint32_t>((pair0 + pair - slot) << (p.feature_bits_ + 1));
    packed.insert(packed.end(), pairs.begin(), pairs.end());
  }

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
  // The leaves' values, quantised; equal ones are stored once (a fully grown tree's leaf is mostly one
  // training frame, and every tree has leaves of the same frames), so that they fit in cache. A leaf node's
  // word then holds its value's number.
  std::vector<std::int16_t> q(d);
  std::unordered_map<std::string, std::uint32_t> unique;  // a value's bytes -> its number
  std::vector<std::uint32_t> value_of(leaf_offsets.size());
  std::vector<std::int16_t> values;
  unique.reserve(leaf_offsets.size());
  for (std::size_t l = 0; l < leaf_offsets.size(); ++l) {
    for (std::size_t k = 0; k < d; ++k) {
      const double v = std::nearbyint(
          static_cast<double>(leaf_values[static_cast<std::size_t>(leaf_offsets[l]) + k]) / step[k]);
      q[k] = static_cast<std::int16_t>(
          std::clamp<double>(v, -static_cast<double>(qmax), static_cast<double>(qmax)));
    }
    const auto [it, added] =
        unique.try_emplace(std::string(reinterpret_cast<const char*>(q.data()), d * sizeof(std::int16_t)),
                           static_cast<std::uint32_t>(values.size() / d));
    if (added) values.insert(values.end(), q.begin(), q.end());
    value_of[l] = it->second;
  }
  if (values.size() / d >= index_limit) return std::nullopt;
  for (Node& n : packed) {
    if ((n.word & p.leaf_mark_) != p.leaf_mark_) continue;
    const std::uint32_t id = value_of[std::bit_cast<std::uint32_t>(n.threshold)];
    n = Node{0.0f, id << (p.feature_bits_ + 1) | p.leaf_mark_};
  }
  p.nodes_.assign(packed.begin(), packed.end());
  p.leaves_.assign(values.begin(), values.end());
  p.n_leaves_ = leaf_offsets.size();
  return p;
}

std::size_t PackedForest::bytes() const {
  return nodes_.size() * sizeof(Node) + leaves_.size() * sizeof(std::int16_t) +
         tree_nodes_.size() * sizeof(std::size_t);
}

void PackedForest::Predict(const float* x, float* y) const {
  const auto d = static_cast<std::size_t>(output_dim_);
  std::fill(y, y + d, 0.0f);
  const std::size_t trees = tree_nodes_.size();
  const int fb = feature_bits_;
  const std::uint32_t mark = leaf_mark_;
  // kLanes trees at a time, each lane taking the next tree as soon as its own reaches a leaf, so no lane
  // idles while a deeper tree finishes. Each step prefetches the node it goes to. A leaf's values (few
  // distinct ones: they stay in cache) are added when it is reached; the order of the sums does not matter,
  // they are exact.
  auto add_leaf = [&](std::uint32_t word) {
    const std::int16_t* q = leaves_.data() + (word >> (fb + 1)) * d;
    for (std::size_t k = 0; k < d; ++k) y[k] += static_cast<float>(q[k]);
  };
  const Node* at[kLanes];
  std::size_t next = 0, active = 0;
  for (; active < kLanes && next < trees; ++active, ++next) at[active] = nodes_.data() + tree_nodes_[next];
  // While every lane has a tree, in a loop of fixed length (its lanes in registers).
  bool full = active == kLanes;
  while (full) {
#pragma GCC unroll 16
    for (std::size_t g = 0; g < kLanes; ++g) {
      const Node n = *at[g];
      const std::uint32_t f = n.word & mark;
      if (f != mark) [[likely]] {
        at[g] += ChildOffset(n.word, fb, !(x[f] <= n.threshold));
        __builtin_prefetch(at[g]);
        continue;
      }
      add_leaf(n.word);
      if (next < trees) {
        at[g] = nodes_.data() + tree_nodes_[next++];
      } else {
        at[g] = nullptr;  // done: the loop below finishes the others
        full = false;
      }
    }
  }
  if (active == kLanes) {  // gather the lanes still walking
    active = 0;
    for (std::size_t g = 0; g < kLanes; ++g) {
      if (at[g] != nullptr) at[active++] = at[g];
    }
  }
  while (active > 0) {
    for (std::size_t g = 0; g < active;) {
      const Node n = *at[g];
      const std::uint32_t f = n.word & mark;
      if (f != mark) {
        at[g] += ChildOffset(n.word, fb, !(x[f] <= n.threshold));
        __builtin_prefetch(at[g]);
        ++g;
        continue;
      }
      add_leaf(n.word);
      if (next < trees) {
        at[g] = nodes_.data() + tree_nodes_[next++];
        ++g;
      } else {
        at[g] = at[--active];  // no tree left: the last lane takes this one's place
      }
    }
  }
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
          at[g] += ChildOffset(nd.word, fb, !(x[frame[g]][f] <= nd.threshold));
          __builtin_prefetch(base + at[g]);
          ++g;
          continue;
        }
        const std::int16_t* q = leaves_.data() + (nd.word >> (fb + 1)) * d;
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
