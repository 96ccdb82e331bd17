// The one clock the programs stamp time with: CLOCK_MONOTONIC (std::chrono::steady_clock on Linux), in
// nanoseconds. Lock-free, no allocation, a vDSO call: safe on real-time threads.
#pragma once

#include <time.h>

#include <cstdint>

namespace speechmesh {

inline std::int64_t MonotonicNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

}  // namespace speechmesh
