// The nearest-rank percentile: the smallest sample with at least p % of the samples at or below it.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

namespace speechmesh {

// p in [0, 100]; 0 when `v` is empty. Sorts its own copy of `v`.
inline double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double rank = std::ceil(std::clamp(p, 0.0, 100.0) / 100.0 * static_cast<double>(v.size()));
  const auto i = static_cast<std::size_t>(rank);
  return v[std::min(v.size() - 1, i == 0 ? 0 : i - 1)];
}

}  // namespace speechmesh
