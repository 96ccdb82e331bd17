// A preallocated lock-free single-producer single-consumer ring buffer (JACK's ring buffer discipline):
// one thread pushes, one thread pops, neither ever blocks, locks or allocates after construction. A push
// that does not fit is refused whole, so the caller can count what it dropped.
//
// Every page of the storage is mapped at construction, so that no push ever takes a page fault: a ring of
// 64 KiB or more by one mmap(MAP_POPULATE) (cheaper a page than a fault each), a smaller one written whole.
#pragma once

#include <sys/mman.h>

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <memory>
#include <new>
#include <span>
#include <type_traits>

namespace speechmesh {

template <typename T>
class SpscRing {
 public:
  // Holds up to `capacity` items (rounded up to a power of two).
  // Throws std::bad_alloc when the memory cannot be had.
  explicit SpscRing(std::size_t capacity) {
    std::size_t n = 1;
    while (n < capacity + 1) n <<= 1;
    const std::size_t bytes = n * sizeof(T);
    if (bytes >= kMapAtLeast) {
      void* p =
          mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS | MAP_POPULATE, -1, 0);
      if (p == MAP_FAILED) throw std::bad_alloc();
      buf_.reset(static_cast<T*>(p));  // zero pages, every one mapped
      buf_.get_deleter().bytes = bytes;
    } else {
      buf_.reset(static_cast<T*>(::operator new[](bytes, std::align_val_t{alignof(T)})));
      std::fill(buf_.get(), buf_.get() + n, T{});
    }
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
    const std::span<const T> one[] = {items};
    return PushParts(one);
  }
  bool Push(const T& item) { return Push(std::span<const T>(&item, 1)); }
  // Every part, one after the other, published together (the consumer sees all of them or none), or
  // nothing (returns false).
  bool PushParts(std::span<const std::span<const T>> parts) {
    const std::size_t w = write_.load(std::memory_order_relaxed);
    const std::size_t r = read_.load(std::memory_order_acquire);
    std::size_t total = 0;
    for (const auto& p : parts) total += p.size();
    if (total > mask_ - ((w - r) & mask_)) return false;
    std::size_t at = w;
    for (const auto& p : parts) {
      CopyIn(at, p.data(), p.size());
      at += p.size();
    }
    write_.store(at, std::memory_order_release);
    return true;
  }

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
    CopyOut(r, out.data(), n);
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
  // n items to or from the ring from position `at` on: at most two contiguous pieces, the second from the
  // start of the storage when they wrap, each one copy, not an item by item loop through the mask.
  void CopyIn(std::size_t at, const T* from, std::size_t n) {
    const std::size_t i = at & mask_, first = std::min(n, mask_ + 1 - i);
    std::copy_n(from, first, buf_.get() + i);
    std::copy_n(from + first, n - first, buf_.get());
  }
  void CopyOut(std::size_t at, T* to, std::size_t n) const {
    const std::size_t i = at & mask_, first = std::min(n, mask_ + 1 - i);
    std::copy_n(buf_.get() + i, first, to);
    std::copy_n(buf_.get(), n - first, to + first);
  }
  static constexpr std::size_t kMapAtLeast = std::size_t{64} << 10;
  static_assert(alignof(T) <= 4096);
  struct Free {
    std::size_t bytes = 0;  // mapped (0: from operator new)
    void operator()(T* p) const {
      if (bytes > 0) {
        munmap(p, bytes);
      } else {
        ::operator delete[](p, std::align_val_t{alignof(T)});
      }
    }
  };
  std::unique_ptr<T[], Free> buf_;
  std::size_t mask_ = 0;
  alignas(64) std::atomic<std::size_t> write_{0};
  alignas(64) std::atomic<std::size_t> read_{0};
};

}  // namespace speechmesh
