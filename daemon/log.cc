#include "daemon/log.h"

#include <spdlog/async.h>
#include <spdlog/sinks/stdout_color_sinks.h>

#include "core/base/error.h"
#include "daemon/stream.h"

namespace speechmesh::daemon {

void SetUpLogging(const std::string& level) {
  const spdlog::level::level_enum l = spdlog::level::from_str(level);
  if (l == spdlog::level::off && level != "off")
    throw Error("log level '" + level + "' is not one of trace debug info warn error off");
  if (spdlog::get("speechmeshd") == nullptr) {
    spdlog::init_thread_pool(8192, 1);
    auto sink = std::make_shared<spdlog::sinks::stderr_color_sink_mt>();
    auto logger = std::make_shared<spdlog::async_logger>("speechmeshd", sink, spdlog::thread_pool(),
                                                         spdlog::async_overflow_policy::overrun_oldest);
    spdlog::set_default_logger(logger);
    spdlog::set_pattern("%Y-%m-%dT%H:%M:%S.%e %^%l%$ %v");
  }
  spdlog::set_level(l);
  spdlog::flush_on(spdlog::level::warn);
}

void RateLimitedLog::Warn(const std::string& message) {
  const std::int64_t now = MonotonicNs();
  std::int64_t start = window_start_ns_.load();
  if (now - start > 1000000000LL && window_start_ns_.compare_exchange_strong(start, now)) in_window_.store(0);
  if (in_window_.fetch_add(1) < per_second_) {
    const std::int64_t skipped = suppressed_.exchange(0);
    if (skipped > 0) {
      spdlog::warn("{} ({} similar messages suppressed)", message, skipped);
    } else {
      spdlog::warn("{}", message);
    }
  } else {
    suppressed_.fetch_add(1);
    suppressed_total_.fetch_add(1);
  }
}

}  // namespace speechmesh::daemon
