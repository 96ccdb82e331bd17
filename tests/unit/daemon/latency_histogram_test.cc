// The daemon's per-stream latency histogram (daemon/stream.h) against the exact nearest-rank percentiles of
// the same values, sorted: never below them, and at most a bin's width (1/32 of the value, or one unit)
// above.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "daemon/stream.h"

namespace speechmesh::daemon {
namespace {

std::int64_t ExactPercentile(std::vector<std::int64_t> v, double p) {
  std::sort(v.begin(), v.end());
  const auto rank = std::max<std::int64_t>(1, static_cast<std::int64_t>(std::ceil(p / 100.0 * v.size())));
  return v[static_cast<std::size_t>(rank - 1)];
}

TEST(LatencyHistogram, BinsAreContiguousAndAtMostAThirtySecondOfTheirValuesWide) {
  std::uint64_t last_edge = 0;
  std::size_t last_bin = 0;
  for (std::uint64_t u = 0; u < (1u << 24); u += 1 + u / 4096) {
    const std::size_t b = LatencyHistogram::BinOf(u);
    ASSERT_LT(b, LatencyHistogram::kBins);
    const std::uint64_t edge = LatencyHistogram::UpperEdge(b);
    ASSERT_GT(edge, u) << u;
    const std::uint64_t lower = b == 0 ? 0 : LatencyHistogram::UpperEdge(b - 1);
    ASSERT_LE(lower, u) << u;
    ASSERT_LE(edge - lower, std::max<std::uint64_t>(1, lower / 32)) << u;
    ASSERT_GE(b, last_bin);
    ASSERT_GE(edge, last_edge);
    last_bin = b;
    last_edge = edge;
  }
  EXPECT_EQ(LatencyHistogram::BinOf(std::uint64_t{1} << 30), LatencyHistogram::kBins - 1);
}

TEST(LatencyHistogram, PercentilesAreTheExactOnesRoundedUpToTheirBin) {
  std::mt19937_64 rng(3);
  // Log-uniform from 1 us to 10 s, as frame latencies spread over a loaded daemon's range.
  std::uniform_real_distribution<double> log_ns(std::log(1000.0), std::log(1e10));
  for (int trial = 0; trial < 20; ++trial) {
    LatencyHistogram h;
    std::vector<std::int64_t> v;
    const int n = 1 + trial * 997;
    for (int i = 0; i < n; ++i) {
      v.push_back(static_cast<std::int64_t>(std::exp(log_ns(rng))));
      h.Add(v.back());
    }
    ASSERT_EQ(h.count(), n);
    EXPECT_EQ(h.max(), *std::max_element(v.begin(), v.end()));
    for (double p : {0.1, 1.0, 50.0, 90.0, 99.0, 99.9, 100.0}) {
      const std::int64_t exact = ExactPercentile(v, p);
      const std::int64_t got = h.Percentile(p);
      EXPECT_GE(got, exact) << "p" << p << " of " << n;
      EXPECT_LE(got, exact + std::max<std::int64_t>(1000, exact / 32)) << "p" << p << " of " << n;
    }
  }
}

TEST(LatencyHistogram, BeyondItsRangeAnswersTheMaximumAndResetEmptiesIt) {
  LatencyHistogram h;
  EXPECT_EQ(h.Percentile(99), 0);
  h.Add(-5);  // a clock step: counted as 0
  EXPECT_EQ(h.Percentile(50), 0);
  for (int i = 0; i < 10; ++i) h.Add(40'000'000'000LL + i);  // 40 s, beyond 2^24 us
  EXPECT_EQ(h.Percentile(99), 40'000'000'009LL);
  h.Reset();
  EXPECT_EQ(h.count(), 0);
  EXPECT_EQ(h.Percentile(99), 0);
  h.Add(5'000'000);                        // 5 ms: in a bin of 128 us
  EXPECT_EQ(h.Percentile(50), 5'000'000);  // capped at the maximum
  h.Add(4'000'000);
  EXPECT_EQ(h.Percentile(50), 4'032'000);  // the upper edge of 4 ms's bin: 4,000 us is in [3,968, 4,032)
}

}  // namespace
}  // namespace speechmesh::daemon
