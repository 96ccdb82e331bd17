// An allocator for large read-mostly arrays that are read at random (the packed forest's nodes and
// leaves): blocks of 2 MiB or more are fresh anonymous pages (mmap), aligned to 2 MiB and advised as huge
// pages before their first touch (Linux's MADV_HUGEPAGE, honoured when transparent huge pages are
// "always" or "madvise"), so that a random read does not also miss the TLB. Smaller blocks, and other
// systems, come from operator new. The advice is only a hint: if the kernel declines it, nothing changes
// but speed.
//
// Stateless and thread-safe; allocation may block in the kernel like any large allocation.
#pragma once

#include <cstddef>
#include <new>

namespace speechmesh {

void* AllocateHugePageHint(std::size_t bytes);               // throws std::bad_alloc
void FreeHugePageHint(void* p, std::size_t bytes) noexcept;  // bytes: as allocated

template <class T>
struct HugePageAllocator {
  using value_type = T;
  HugePageAllocator() = default;
  template <class U>
  HugePageAllocator(const HugePageAllocator<U>&) noexcept {}  // NOLINT: allocators convert implicitly
  T* allocate(std::size_t n) { return static_cast<T*>(AllocateHugePageHint(n * sizeof(T))); }
  void deallocate(T* p, std::size_t n) noexcept { FreeHugePageHint(p, n * sizeof(T)); }
  template <class U>
  bool operator==(const HugePageAllocator<U>&) const noexcept {
    return true;
  }
};

}  // namespace speechmesh
