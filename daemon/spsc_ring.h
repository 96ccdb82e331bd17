// A preallocated lock-free single-producer single-consumer ring buffer (JACK's ring buffer discipline):
// one thread pushes, one thread pops, neither ever blocks, locks or allocates after construction. A push
// that does not fit is refused whole, so the caller can count what it dropped.
//
// The storage is written at construction (every page touched: no page fault later, as a real-time
// producer needs), or with `touch_now` false left to the kernel to map as the producer first fills it: a
// daemon's network streams each hold most of a megabyte of rings, and touching them all when a
// thousand talkers join at once stalls ingest for seconds (page faults are costly in a VM), while their
// producer (the ingest thread) is not a real-time one. The consumer only reads what was pushed.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <memory>
#include <new>
#include <span>
#include <type_traits>

namespace speechmesh::daemon {

template <typename T>
class SpscRing {
 public:
  // Holds up to `capacity` items (rounded up to a power of two).
  explicit SpscRing(std::size_t capacity, bool touch_now = true) {
    std::size_t n = 1;
    while (n < capacity + 1) n <<= 1;
    buf_.reset(static_cast<T*>(::operator new[](n * sizeof(T), std::align_val_t{alignof(T)})));
    if (touch_now) std::fill(buf_.get(), buf_.get() + n, T{});
    mask_ = n - 1;
  }
  SpscRing(const SpscRing&) = delete;
  SpscRing& operator=(const SpscRing&) = delete;

  std::size_t capacity() const { return mask_; }
  // Producer side.
  std::size_t free_space() const {
    const std::size_t w = write_.load(std::memory_order_relaxed);
    const std::size_t r = read_.load(std::memory_order_acquire);
    return mask_ - ((w - r) & mask_);
  }
  // All of `items`, or nothing (returns false).
  bool Push(std::span<const T> items) {
    const std::size_t w = write_.load(std::memory_order_relaxed);
    const std::size_t r = read_.load(std::memory_order_acquire);
    if (items.size() > mask_ - ((w - r) & mask_)) return false;
    for (std::size_t i = 0; i < items.size(); ++i) buf_[(w + i) & mask_] = items[i];
    write_.store(w + items.size(), std::memory_order_release);
    return true;
  }
  bool Push(const T& item) { return Push(std::span<const T>(&item, 1)); }

  // Consumer side.
  std::size_t size() const {
    const std::size_t w = write_.load(std::memory_order_acquire);
    const std::size_t r = read_.load(std::memory_order_relaxed);
    return (w - r) & mask_;
  }
  // Up to out.size() items; returns how many.
  std::size_t Pop(std::span<T> out) {
    const std::size_t w = write_.load(std::memory_order_acquire);
    const std::size_t r = read_.load(std::memory_order_relaxed);
    const std::size_t n = std::min(out.size(), (w - r) & mask_);
    for (std::size_t i = 0; i < n; ++i) out[i] = buf_[(r + i) & mask_];
    read_.store(r + n, std::memory_order_release);
    return n;
  }
  bool Pop(T* item) { return Pop(std::span<T>(item, 1)) == 1; }
  // The next item without taking it.
  bool Peek(T* item) const {
    const std::size_t w = write_.load(std::memory_order_acquire);
    const std::size_t r = read_.load(std::memory_order_relaxed);
    if (w == r) return false;
    *item = buf_[r & mask_];
    return true;
  }

 private:
  static_assert(std::is_trivially_copyable_v<T> && std::is_trivially_destructible_v<T>);
  struct Free {
    void operator()(T* p) const { ::operator delete[](p, std::align_val_t{alignof(T)}); }
  };
  std::unique_ptr<T[], Free> buf_;
  std::size_t mask_ = 0;
  alignas(64) std::atomic<std::size_t> write_{0};
  alignas(64) std::atomic<std::size_t> read_{0};
};

}  // namespace speechmesh::daemon
