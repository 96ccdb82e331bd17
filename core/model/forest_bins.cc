#include "core/model/forest_bins.h"

#include <algorithm>
#include <cstring>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif
#include <numeric>
#include <string>

#include "core/base/cpu_clones.h"
#include "core/base/error.h"

namespace speechmesh {

namespace {

using V8f = float __attribute__((vector_size(32)));
using V4f = float __attribute__((vector_size(16)));
using V4d = double __attribute__((vector_size(32)));
constexpr std::size_t kMaxBins = 256;

}  // namespace

FeatureBins ComputeFeatureBins(const FeatureMatrix& x, int max_bins,
                               const RandomForest::ParallelFor& parallel) {
  if (max_bins < 2 || max_bins > static_cast<int>(kMaxBins)) {
    throw Error("forest.max_bins: must be 0 (the exact search) or in [2, 256], not " +
                std::to_string(max_bins));
  }
  if (!x.allFinite()) throw Error("forest: the training features hold NaN or infinite values");
  FeatureBins bins;
  const auto n = static_cast<std::size_t>(x.rows());
  bins.rows = x.rows();
  bins.features = static_cast<std::size_t>(x.cols());
  bins.code.resize(n * bins.features);
  bins.upper.resize(bins.features);
  parallel(
      static_cast<int>(x.cols()),
      [&](int feature) {
        const Eigen::Index f = feature;
        std::vector<std::int32_t> order(n);
        std::iota(order.begin(), order.end(), 0);
        std::sort(order.begin(), order.end(),
                  [&](std::int32_t a, std::int32_t b) { return x(a, f) < x(b, f); });
        std::size_t distinct = n > 0 ? 1 : 0;
        for (std::size_t i = 1; i < n; ++i) distinct += x(order[i - 1], f) < x(order[i], f);
        std::uint8_t* col = bins.code.data() + static_cast<std::size_t>(f) * n;
        std::vector<float>& upper = bins.upper[static_cast<std::size_t>(f)];
        std::size_t start = 0;  // rows before the current bin
        std::size_t values_left = distinct;
        int bin = 0;
        for (std::size_t i = 0; i < n;) {
          const float v = x(order[i], f);
          std::size_t j = i + 1;  // [i, j): the run of rows equal to v
          while (j < n && !(v < x(order[j], f))) ++j;
          for (std::size_t k = i; k < j; ++k) col[order[k]] = static_cast<std::uint8_t>(bin);
          --values_left;
          const std::size_t bins_after = static_cast<std::size_t>(max_bins - bin - 1);
          // Close the bin when it holds its share of the rows not yet binned, or when every value left
          // can still have a bin of its own.
          if (j < n && bins_after > 0 &&
              (values_left <= bins_after || (j - start) * (bins_after + 1) >= n - start)) {
            const float vb = x(order[j], f);
            float t = 0.5f * (v + vb);
            if (!(t < vb)) t = v;  // rounding: keep the split strict
            upper.push_back(t);
            start = j;
            ++bin;
          }
          i = j;
        }
      },
      [](int) {});
  bins.row_code.resize(bins.code.size());
  for (std::size_t f = 0; f < bins.features; ++f)
    for (std::size_t r = 0; r < n; ++r) bins.row_code[r * bins.features + f] = bins.code[f * n + r];
  return bins;
}

BinnedSamples::BinnedSamples(const FeatureBins& bins, const FeatureMatrix& y, std::span<const int> rows)
    : bins_(bins), d_(static_cast<std::size_t>(y.cols())) {
  const auto n_all = static_cast<std::size_t>(bins.rows);
  std::vector<std::int32_t> count(n_all, 0);
  for (int r : rows) ++count[static_cast<std::size_t>(r)];
  stride_ = (d_ + 1 + 7) / 8 * 8;
  for (std::size_t r = 0; r < n_all; ++r) m_ += count[r] > 0;
  for (int side = 0; side < 2; ++side) {
    row_[side].resize(m_);
    wy_[side].assign(m_ * stride_, 0.0f);
  }
  std::size_t i = 0;
  for (std::size_t r = 0; r < n_all; ++r) {
    if (count[r] == 0) continue;
    row_[0][i] = static_cast<std::int32_t>(r);
    const auto w = static_cast<float>(count[r]);
    float* out = wy_[0].data() + i * stride_;
    for (std::size_t k = 0; k < d_; ++k)
      out[k] = w * y(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(k));
    out[d_] = w;
    ++i;
  }
  int most = 1;  // bins of the most finely cut feature
  for (std::size_t f = 0; f < bins.features; ++f) most = std::max(most, bins.bins(static_cast<int>(f)));
  for (Histogram& h : hist_) h.sums.assign(static_cast<std::size_t>(most) * stride_, 0.0f);
  inv_.resize(rows.size() + 1);
  inv_[0] = 0.0f;
  for (std::size_t w = 1; w < inv_.size(); ++w) inv_[w] = 1.0f / static_cast<float>(w);
  total_.assign(stride_, 0.0);
  total_f_.assign(stride_, 0.0f);
  left_.assign(stride_, 0.0);
  mask_.assign(stride_, 0.0f);
  std::fill(mask_.begin(), mask_.begin() + static_cast<std::ptrdiff_t>(d_), 1.0f);
}

void BinnedSamples::Sums(std::size_t b, std::size_t e) {
  std::fill(total_.begin(), total_.end(), 0.0);
  const float* wy = wy_[side_].data();
  for (std::size_t p = b; p < e; ++p) {
    const float* v = wy + p * stride_;
    for (std::size_t k = 0; k <= d_; ++k) total_[k] += v[k];
  }
  weight_ = total_[d_];
  for (std::size_t k = 0; k < total_f_.size(); ++k) total_f_[k] = static_cast<float>(total_[k]);
  tt_ = 0.0;
  for (std::size_t k = 0; k < d_; ++k) tt_ += total_[k] * total_[k];
}

void BinnedSamples::Mean(std::vector<float>* out) const {
  for (std::size_t k = 0; k < d_; ++k) out->push_back(static_cast<float>(total_[k] / weight_));
}

namespace {

// The loops below are built for 1 to 4 eight-float vectors a sample (up to 31 outputs) with the count
// known to the compiler (Q), else for any count (Q = 0). Unaligned loads and stores by memcpy: a
// std::vector of floats is not guaranteed 32-byte alignment.
// K features' histograms in one pass over the samples: each sample's weighted targets are loaded once for
// all K, and the K histograms' read-modify-writes do not wait on each other (two samples in a row often
// fall in the same bin of one feature). Each histogram gets the adds of a pass of its own, in the same
// order. occupied[f] == nullptr: feature f's occupied bins are not marked (Scan finds them by weight).
template <int Q, int K>
__attribute__((always_inline)) inline void AccumulateQ(std::size_t stride, const std::int32_t* rows,
                                                       const float* wy, const BinCodes* columns,
                                                       std::size_t b, std::size_t e, float* const* hist,
                                                       std::uint64_t* const* occupied) {
  const std::size_t q = Q > 0 ? static_cast<std::size_t>(Q) : stride / 8;
  for (std::size_t p = b; p < e; ++p) {
    const std::int32_t row = rows[p];
    const float* v = wy + p * stride;
    // Held in registers for the K features (named, not an array, which the compiler kept in memory).
    V8f v0{}, v1{}, v2{}, v3{};
    if constexpr (Q >= 1) std::memcpy(&v0, v, sizeof v0);
    if constexpr (Q >= 2) std::memcpy(&v1, v + 8, sizeof v1);
    if constexpr (Q >= 3) std::memcpy(&v2, v + 16, sizeof v2);
    if constexpr (Q >= 4) std::memcpy(&v3, v + 24, sizeof v3);
    for (int f = 0; f < K; ++f) {
      const std::size_t c = columns[f][row];
      if (occupied[f] != nullptr) occupied[f][c >> 6] |= std::uint64_t{1} << (c & 63);
      float* h = hist[f] + c * stride;
      for (std::size_t j = 0; j < q; ++j) {
        V8f hv, x;
        std::memcpy(&hv, h + 8 * j, sizeof hv);
        if constexpr (Q > 0) {
          x = j == 0 ? v0 : j == 1 ? v1 : j == 2 ? v2 : v3;
        } else {
          std::memcpy(&x, v + 8 * j, sizeof x);
        }
        hv += x;
        std::memcpy(h + 8 * j, &hv, sizeof hv);
      }
    }
  }
}

// The sums of a's and of b's lanes, in a fixed order.
inline void Sum8x2(const V8f& a, const V8f& b, float* sa, float* sb) {
  const V4f a4 = __builtin_shufflevector(a, a, 0, 1, 2, 3) + __builtin_shufflevector(a, a, 4, 5, 6, 7);
  const V4f b4 = __builtin_shufflevector(b, b, 0, 1, 2, 3) + __builtin_shufflevector(b, b, 4, 5, 6, 7);
  const V4f c = __builtin_shufflevector(a4, b4, 0, 1, 4, 5) + __builtin_shufflevector(a4, b4, 2, 3, 6, 7);
  *sa = c[0] + c[1];
  *sb = c[2] + c[3];
}

// ||S_L||^2 and ||S_R||^2 lane by lane (their lanes' sums are the norms), for left sums l[0..q) of a node
// whose sums are t[0..q): `mask` keeps the target lanes of the last vector (not the weight, not the
// padding). Both scores below start from these.
__attribute__((always_inline)) inline void SquaredNorms(const V8f* l, const V8f* t, std::size_t q,
                                                        const V8f& mask, V8f* n1, V8f* n2) {
  *n1 = V8f{};
  *n2 = V8f{};
  for (std::size_t j = 0; j < q; ++j) {
    const V8f lm = j + 1 == q ? l[j] * mask : l[j];
    const V8f r = j + 1 == q ? (t[j] - l[j]) * mask : t[j] - l[j];
    *n1 += lm * lm;
    *n2 += r * r;
  }
}

// ||S_L||^2 / n_L + ||S_R||^2 / n_R in float (SquaredNorms' arguments); inv[w] = 1 / w.
__attribute__((always_inline)) inline float SplitScore(const V8f* l, const V8f* t, std::size_t q,
                                                       const V8f& mask, float nl, float nr,
                                                       const float* inv) {
  V8f n1, n2;
  SquaredNorms(l, t, q, mask, &n1, &n2);
  float s1, s2;
  Sum8x2(n1, n2, &s1, &s2);
  // Through int32: a conversion to an unsigned type costs a compare and a branch.
  return s1 * inv[static_cast<std::int32_t>(nl)] + s2 * inv[static_cast<std::int32_t>(nr)];
}

// Eight vectors' lane sums at once, each added as Sum8x2 adds one (lanes i and i + 4, then the pairs
// (0, 1) + (2, 3), then the two halves), so each has Sum8x2's bits. Lane k of *out sums v[kSlot[k]].
__attribute__((always_inline)) inline void Sum8Transposed(const V8f* v, V8f* out) {
  V8f x[4], z[2];
  for (int i = 0; i < 4; ++i)  // (a0+a4, a1+a5, a2+a6, a3+a7 | b0+b4, ...)
    x[i] = __builtin_shufflevector(v[2 * i], v[2 * i + 1], 0, 1, 2, 3, 8, 9, 10, 11) +
           __builtin_shufflevector(v[2 * i], v[2 * i + 1], 4, 5, 6, 7, 12, 13, 14, 15);
  for (int i = 0; i < 2; ++i)  // within each 128-bit half: (a04+a26, a15+a37, c04+c26, c15+c37 | b.., d..)
    z[i] = __builtin_shufflevector(x[2 * i], x[2 * i + 1], 0, 1, 8, 9, 4, 5, 12, 13) +
           __builtin_shufflevector(x[2 * i], x[2 * i + 1], 2, 3, 10, 11, 6, 7, 14, 15);
  *out = __builtin_shufflevector(z[0], z[1], 0, 2, 8, 10, 4, 6, 12, 14) +
         __builtin_shufflevector(z[0], z[1], 1, 3, 9, 11, 5, 7, 13, 15);
}
constexpr int kSlot[8] = {0, 2, 4, 6, 1, 3, 5, 7};  // the vector whose sum is lane k; its own inverse

// The scan of `count` occupied bins (in order) in float: returns k such that the split after bins[k]
// scores best and above *best (the first such k of the best score), or -1. The weight is lane `wlane` of a
// sample's floats (a whole number); `mask` is 1 on the target lanes of the last vector, 0 on the weight
// and padding. Every bin read is cleared (all but the last).
// First pass, in bin order: the left sums, and each split's SquaredNorms. Second pass, eight splits at once:
// the lane sums (Sum8Transposed: the same bits as SplitScore's Sum8x2), s1 / n_L + s2 / n_R as SplitScore
// computes it (1 / w in float is the table's value: division is exact to the rounding), and the best of them.
template <int Q>
__attribute__((always_inline)) inline int ScanQ(std::size_t stride, float* hist, const int* bins, int count,
                                                const float* total, const V8f& mask, std::size_t wlane,
                                                float weight, float min_leaf, float* best) {
  constexpr std::size_t kMaxQ = 4;
  const std::size_t q = Q > 0 ? static_cast<std::size_t>(Q) : stride / 8;
  V8f t[Q > 0 ? Q : kMaxQ], l[Q > 0 ? Q : kMaxQ];
  V8f* tv = t;
  V8f* lv = l;
  std::vector<V8f> big;  // more than kMaxQ vectors (Q = 0 only)
  if (q > kMaxQ) {
    big.resize(2 * q);
    tv = big.data();
    lv = big.data() + q;
  }
  for (std::size_t j = 0; j < q; ++j) {
    std::memcpy(&tv[j], total + 8 * j, sizeof(V8f));
    lv[j] = V8f{};
  }
  const int splits = count - 1;  // after each occupied bin but the last
  if (splits <= 0) return -1;
  const int groups = (splits + 7) / 8;
  V8f n1[kMaxBins], n2[kMaxBins];  // by split, each group of eight in kSlot order
  alignas(32) float nl_of[kMaxBins];
  float nl = 0.0f;
  const V8f zero{};
  for (int k = 0; k < splits; ++k) {
    float* h = hist + static_cast<std::size_t>(bins[k]) * stride;
    nl += h[wlane];
    for (std::size_t j = 0; j < q; ++j) {
      V8f hv;
      std::memcpy(&hv, h + 8 * j, sizeof hv);
      lv[j] += hv;
      std::memcpy(h + 8 * j, &zero, sizeof zero);
    }
    const int slot = (k & ~7) + kSlot[k & 7];  // the split k of its group of eight is lane k & 7
    SquaredNorms(lv, tv, q, mask, &n1[slot], &n2[slot]);
    nl_of[k] = nl;
  }
  for (int k = splits; k < 8 * groups; ++k) {  // the last group's unused lanes
    const int slot = (k & ~7) + kSlot[k & 7];
    n1[slot] = zero;
    n2[slot] = zero;
    nl_of[k] = 0.0f;
  }
  const V8f ones = zero + 1.0f, leaf = zero + min_leaf, w = zero + weight;
  const V8f none = zero - 1.0f;
  V8f top = none;
  alignas(32) float score[kMaxBins];
  using V8i = std::int32_t __attribute__((vector_size(32)));
  const V8i lane{0, 1, 2, 3, 4, 5, 6, 7};
  for (int g = 0; g < groups; ++g) {
    V8f s1, s2, vl;
    Sum8Transposed(n1 + 8 * g, &s1);
    Sum8Transposed(n2 + 8 * g, &s2);
    std::memcpy(&vl, nl_of + 8 * g, sizeof vl);
    const V8f vr = w - vl;
    const V8f sc = s1 * (ones / vl) + s2 * (ones / vr);
    // A split leaving less than min_leaf on a side, or past the last, scores -1 (below any score).
    const auto valid = (vl >= leaf) & (vr >= leaf) & (lane < splits - 8 * g);
    const V8f kept = valid ? sc : none;
    std::memcpy(score + 8 * g, &kept, sizeof kept);
    top = top > kept ? top : kept;
  }
  float most = -1.0f;
  for (int i = 0; i < 8; ++i) most = std::max(most, top[i]);
  if (!(most > *best)) return -1;
  *best = most;
  int found = 0;
  while (score[found] != most) ++found;
  return found;
}

template <int Q>
__attribute__((always_inline)) inline std::size_t PartitionQ(std::size_t stride, BinCodes column, int edge,
                                                             const std::int32_t* src_row, const float* src_wy,
                                                             std::int32_t* dst_row, float* dst_wy,
                                                             std::size_t b, std::size_t e) {
  const std::size_t bytes = Q > 0 ? 32 * static_cast<std::size_t>(Q) : stride * sizeof(float);
  std::size_t mid = b;
  for (std::size_t p = b; p < e; ++p) mid += column[src_row[p]] <= edge;
  std::size_t kl = b, kr = mid;  // next slot of the left part and of the right part
  for (std::size_t p = b; p < e; ++p) {
    const std::size_t to = column[src_row[p]] <= edge ? kl++ : kr++;
    dst_row[to] = src_row[p];
    std::memcpy(dst_wy + to * stride, src_wy + p * stride, bytes);
  }
  return mid;
}

}  // namespace

// The switch over Q is spelled out in each cloned function: a shared dispatcher (a lambda or a template
// taking one) would be compiled for the baseline target, not the clone's, and take the loop with it.
SPEECHMESH_CPU_CLONES void BinnedSamples::Accumulate(int k, const int* features, std::size_t b,
                                                     std::size_t e) {
  const std::int32_t* rows = row_[side_].data();
  const float* wy = wy_[side_].data();
  BinCodes columns[kPass] = {};
  float* hist[kPass] = {};
  std::uint64_t* occupied[kPass] = {};
  for (int i = 0; i < k; ++i) {
    Histogram& h = hist_[i];
    const int bins = bins_.bins(features[i]);
    columns[i] = bins_.Codes(features[i], e - b);
    // A node of many samples fills most bins: Scan finds them by their weight instead.
    h.marked = e - b <= static_cast<std::size_t>(kMarkPerBin * bins);
    h.bins = bins;
    hist[i] = h.sums.data();
    occupied[i] = h.marked ? h.occupied : nullptr;
  }
  const bool all = k == kPass;
  switch (stride_ / 8) {
    case 1:
      all ? AccumulateQ<1, kPass>(stride_, rows, wy, columns, b, e, hist, occupied)
          : AccumulateQ<1, 1>(stride_, rows, wy, columns, b, e, hist, occupied);
      break;
    case 2:
      all ? AccumulateQ<2, kPass>(stride_, rows, wy, columns, b, e, hist, occupied)
          : AccumulateQ<2, 1>(stride_, rows, wy, columns, b, e, hist, occupied);
      break;
    case 3:
      all ? AccumulateQ<3, kPass>(stride_, rows, wy, columns, b, e, hist, occupied)
          : AccumulateQ<3, 1>(stride_, rows, wy, columns, b, e, hist, occupied);
      break;
    case 4:
      all ? AccumulateQ<4, kPass>(stride_, rows, wy, columns, b, e, hist, occupied)
          : AccumulateQ<4, 1>(stride_, rows, wy, columns, b, e, hist, occupied);
      break;
    default:
      all ? AccumulateQ<0, kPass>(stride_, rows, wy, columns, b, e, hist, occupied)
          : AccumulateQ<0, 1>(stride_, rows, wy, columns, b, e, hist, occupied);
      break;
  }
}

SPEECHMESH_CPU_CLONES int BinnedSamples::Scan(int which, float min_leaf, float* best, int* occupied) {
  Histogram& h = hist_[which];
  int bins[kMaxBins];
  int count = 0;
  if (h.marked) {
    for (int w = 0; w < 4; ++w) {
      for (std::uint64_t word = h.occupied[w]; word != 0; word &= word - 1)
        bins[count++] = 64 * w + __builtin_ctzll(word);
      h.occupied[w] = 0;
    }
  } else {  // a bin holds samples exactly when its weight, a sum of whole counts, is not 0
    for (int bin = 0; bin < h.bins; ++bin) {
      bins[count] = bin;
      count += h.sums[static_cast<std::size_t>(bin) * stride_ + d_] != 0.0f;
    }
  }
  *occupied = count;
  V8f mask;
  std::memcpy(&mask, mask_.data() + stride_ - 8, sizeof mask);
  float* hist = h.sums.data();
  const float* total = total_f_.data();
  const auto weight = static_cast<float>(weight_);
  int k = -1;
  switch (stride_ / 8) {
    case 1:
      k = ScanQ<1>(stride_, hist, bins, count, total, mask, d_, weight, min_leaf, best);
      break;
    case 2:
      k = ScanQ<2>(stride_, hist, bins, count, total, mask, d_, weight, min_leaf, best);
      break;
    case 3:
      k = ScanQ<3>(stride_, hist, bins, count, total, mask, d_, weight, min_leaf, best);
      break;
    case 4:
      k = ScanQ<4>(stride_, hist, bins, count, total, mask, d_, weight, min_leaf, best);
      break;
    default:
      k = ScanQ<0>(stride_, hist, bins, count, total, mask, d_, weight, min_leaf, best);
      break;
  }
  if (count > 0)  // the last bin, which no split follows
    std::memset(hist + static_cast<std::size_t>(bins[count - 1]) * stride_, 0, stride_ * sizeof(float));
  // Any edge between this bin and the node's next occupied one splits the node alike: the middle one.
  return k < 0 ? -1 : bins[k] + (bins[k + 1] - 1 - bins[k]) / 2;
}

double BinnedSamples::Score(std::size_t b, std::size_t e, int feature, int edge) {
  BinCodes column = bins_.Codes(feature, e - b);
  const std::int32_t* rows = row_[side_].data();
  const float* wy = wy_[side_].data();
  std::vector<double>& left = left_;
  std::fill(left.begin(), left.end(), 0.0);
  for (std::size_t p = b; p < e; ++p) {
    if (column[rows[p]] > edge) continue;
    const float* v = wy + p * stride_;
    for (std::size_t k = 0; k <= d_; ++k) left[k] += v[k];
  }
  double n1 = 0.0, n2 = 0.0;
  for (std::size_t k = 0; k < d_; ++k) {
    n1 += left[k] * left[k];
    n2 += (total_[k] - left[k]) * (total_[k] - left[k]);
  }
  return n1 / left[d_] + n2 / (weight_ - left[d_]);
}

float BinnedSamples::TinyScore(std::size_t b, unsigned mask, float weight_left) const {
  const std::size_t q = stride_ / 8;
  const float* wy = wy_[side_].data() + b * stride_;
  V8f l[kTinyQ]{};
  for (unsigned bits = mask; bits != 0; bits &= bits - 1) {
    const float* v = wy + static_cast<std::size_t>(__builtin_ctz(bits)) * stride_;
    for (std::size_t j = 0; j < q; ++j) {
      V8f vv;
      std::memcpy(&vv, v + 8 * j, sizeof vv);
      l[j] += vv;
    }
  }
  V8f t[kTinyQ], mask_v;
  for (std::size_t j = 0; j < q; ++j) std::memcpy(&t[j], total_f_.data() + 8 * j, sizeof t[j]);
  std::memcpy(&mask_v, mask_.data() + stride_ - 8, sizeof mask_v);
  const float weight_right = static_cast<float>(weight_) - weight_left;
  return SplitScore(l, t, q, mask_v, weight_left, weight_right, inv_.data());
}

// A node of at most kTiny samples: a split of it is the set of samples on its left (a bit mask): for each
// feature and sample, those whose bin is at most the sample's. Each set's score is computed once for all
// the features giving it; no sorting, few branches. The first feature in candidate order reaching the best
// score wins, as in the scan.
int BinnedSamples::BestTiny(std::size_t b, std::size_t e, std::span<const int> features, float min_leaf,
                            int* feature, std::uint64_t* constant) {
  const std::size_t n = e - b;
  const std::int32_t* rows = row_[side_].data() + b;
  const float* wy = wy_[side_].data() + b * stride_;
  const unsigned full = (1u << n) - 1;
  float memo[1 << kTiny];
  std::uint64_t seen[(1 << kTiny) / 64] = {};
  const auto weight = static_cast<float>(weight_);
  float top = -1.0f;
  int best_f = -1;
  unsigned best_mask = 0;
  for (int f : features) {
    if (bins_.bins(f) < 2 || Known(constant, f)) continue;
    BinCodes column = bins_.Codes(f, e - b);
    std::uint8_t c[kTiny] = {};
    bool one = true;
    for (std::size_t i = 0; i < n; ++i) {
      c[i] = column[rows[i]];
      one = one && c[i] == c[0];
    }
    if (one) {
      Mark(constant, f);
      continue;
    }
#if defined(__SSE2__)
    __m128i cv = _mm_setzero_si128();
    std::memcpy(&cv, c, kTiny);
#endif
    for (std::size_t i = 0; i < n; ++i) {
#if defined(__SSE2__)  // the samples j with c[j] <= c[i], at once: min(c[j], c[i]) == c[j]
      const __m128i ci = _mm_set1_epi8(static_cast<char>(c[i]));
      const unsigned mask =
          static_cast<unsigned>(_mm_movemask_epi8(_mm_cmpeq_epi8(_mm_min_epu8(cv, ci), cv))) & full;
#else
      unsigned mask = 0;
      for (std::size_t j = 0; j < n; ++j) mask |= static_cast<unsigned>(c[j] <= c[i]) << j;
#endif
      if (mask == full) continue;
      if (!(seen[mask >> 6] >> (mask & 63) & 1)) {
        seen[mask >> 6] |= std::uint64_t{1} << (mask & 63);
        float wl = 0.0f;
        for (unsigned bits = mask; bits != 0; bits &= bits - 1)
          wl += wy[static_cast<std::size_t>(__builtin_ctz(bits)) * stride_ + d_];
        memo[mask] = wl < min_leaf || weight - wl < min_leaf ? -1.0f : TinyScore(b, mask, wl);
      }
      if (memo[mask] > top) {
        top = memo[mask];
        best_f = f;
        best_mask = mask;
      }
    }
  }
  if (best_f < 0) return -1;
  *feature = best_f;
  BinCodes column = bins_.Codes(best_f, e - b);
  int lo = 0, hi = 255;  // the largest bin on the left, the smallest on the right
  for (std::size_t i = 0; i < n; ++i) {
    const int ci = column[rows[i]];
    if (best_mask >> i & 1) {
      lo = std::max(lo, ci);
    } else {
      hi = std::min(hi, ci);
    }
  }
  return lo + (hi - 1 - lo) / 2;
}

Split BinnedSamples::Best(int side, std::size_t b, std::size_t e, std::span<const int> features, int min_leaf,
                          std::uint64_t* constant) {
  side_ = side;
  Sums(b, e);
  Split best;
  if (e - b < 2 || weight_ < 2.0 * min_leaf) return best;
  // The scan chooses in float; the chosen split's score, which decides whether the node splits at all,
  // is then computed in double from its samples.
  if (e - b <= kTiny && stride_ / 8 <= kTinyQ) {
    split_bin_ = BestTiny(b, e, features, static_cast<float>(min_leaf), &best.feature, constant);
    if (best.feature < 0) return best;
    best.score = Score(b, e, best.feature, split_bin_);
    best.threshold =
        bins_.upper[static_cast<std::size_t>(best.feature)][static_cast<std::size_t>(split_bin_)];
    return best;
  }
  float best_score = -1.0f;
  // The features to search, kPass a pass over the samples, each scanned in candidate order.
  todo_.clear();
  for (int f : features)
    if (bins_.bins(f) >= 2 && !Known(constant, f)) todo_.push_back(f);  // one value in all the data, or here
  for (std::size_t i = 0; i < todo_.size();) {
    const int k = i + kPass <= todo_.size() ? kPass : 1;
    Accumulate(k, todo_.data() + i, b, e);
    for (int j = 0; j < k; ++j) {
      const int f = todo_[i + static_cast<std::size_t>(j)];
      int occupied = 0;
      const int edge = Scan(j, static_cast<float>(min_leaf), &best_score, &occupied);
      if (occupied == 1) Mark(constant, f);
      if (edge >= 0) {
        best.feature = f;
        split_bin_ = edge;
      }
    }
    i += static_cast<std::size_t>(k);
  }
  if (best.feature < 0) return best;
  best.score = Score(b, e, best.feature, split_bin_);
  best.threshold = bins_.upper[static_cast<std::size_t>(best.feature)][static_cast<std::size_t>(split_bin_)];
  return best;
}

std::size_t BinnedSamples::Partition(std::size_t b, std::size_t e, int feature) {
  BinCodes column = bins_.Codes(feature, e - b);
  const std::int32_t* sr = row_[side_].data();
  const float* sw = wy_[side_].data();
  std::int32_t* dr = row_[1 - side_].data();
  float* dw = wy_[1 - side_].data();
  switch (stride_ / 8) {
    case 1:
      return PartitionQ<1>(stride_, column, split_bin_, sr, sw, dr, dw, b, e);
    case 2:
      return PartitionQ<2>(stride_, column, split_bin_, sr, sw, dr, dw, b, e);
    case 3:
      return PartitionQ<3>(stride_, column, split_bin_, sr, sw, dr, dw, b, e);
    case 4:
      return PartitionQ<4>(stride_, column, split_bin_, sr, sw, dr, dw, b, e);
    default:
      return PartitionQ<0>(stride_, column, split_bin_, sr, sw, dr, dw, b, e);
  }
}

}  // namespace speechmesh
