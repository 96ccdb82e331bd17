// Logging for the daemon: spdlog with an asynchronous sink whose queue drops the oldest message when
// full (never blocks the caller), and a rate limit for messages a peer can trigger at will.
#pragma once

#include <spdlog/spdlog.h>

#include <atomic>
#include <cstdint>
#include <string>

namespace speechmesh::daemon {

// Installs the process-wide async logger ("speechmeshd") at `level` (trace .. off). Throws on a bad level.
void SetUpLogging(const std::string& level);

// Lets through at most `per_second` messages per second and counts the rest, which the next message
// that gets through reports. Thread-safe.
class RateLimitedLog {
 public:
  explicit RateLimitedLog(int per_second = 10) : per_second_(per_second) {}
  void Warn(const std::string& message);
  std::int64_t suppressed() const { return suppressed_total_.load(); }

 private:
  int per_second_;
  std::atomic<std::int64_t> window_start_ns_{0};
  std::atomic<int> in_window_{0};
  std::atomic<std::int64_t> suppressed_{0};
  std::atomic<std::int64_t> suppressed_total_{0};
};

}  // namespace speechmesh::daemon
