// A thread pool for RandomForest::ParallelFor (core starts no threads of its own).
#pragma once

#include <algorithm>
#include <atomic>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace speechmesh {

// Runs the tasks on `threads` threads (0: all cores); on_done calls are serialised. The first exception a
// task throws is rethrown once every thread has stopped.
inline std::function<void(int, const std::function<void(int)>&, const std::function<void(int)>&)>
ThreadPoolFor(int threads) {
  return [threads](int count, const std::function<void(int)>& task, const std::function<void(int)>& on_done) {
    const int n = std::max(
        1, std::min(count, threads > 0 ? threads : static_cast<int>(std::thread::hardware_concurrency())));
    std::atomic<int> next{0};
    std::mutex m;
    std::exception_ptr failure;
    auto worker = [&] {
      for (int i = next++; i < count; i = next++) {
        try {
          task(i);
          std::lock_guard<std::mutex> lock(m);
          on_done(i);
        } catch (...) {
          std::lock_guard<std::mutex> lock(m);
          if (!failure) failure = std::current_exception();
          next = count;
        }
      }
    };
    std::vector<std::thread> pool;
    for (int i = 1; i < n; ++i) pool.emplace_back(worker);
    worker();
    for (auto& t : pool) t.join();
    if (failure) std::rethrow_exception(failure);
  };
}

}  // namespace speechmesh
