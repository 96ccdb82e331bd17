#include "core/base/huge_pages.h"

#include <cstdint>

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace speechmesh {

namespace {
constexpr std::size_t kHugePage = std::size_t{2} << 20;
constexpr std::size_t Rounded(std::size_t bytes) { return (bytes + kHugePage - 1) / kHugePage * kHugePage; }
}  // namespace

void* AllocateHugePageHint(std::size_t bytes) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  if (bytes >= kHugePage) {
    // Fresh pages from the kernel (malloc may hand back memory already faulted in as small pages),
    // trimmed to a 2 MiB-aligned range, advised before the first touch.
    const std::size_t size = Rounded(bytes);
    void* raw = mmap(nullptr, size + kHugePage, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (raw == MAP_FAILED) throw std::bad_alloc();
    const auto at = reinterpret_cast<std::uintptr_t>(raw);
    const std::uintptr_t aligned = (at + kHugePage - 1) / kHugePage * kHugePage;
    if (aligned > at) munmap(raw, aligned - at);
    if (const std::uintptr_t tail = at + size + kHugePage - (aligned + size); tail > 0) {
      munmap(reinterpret_cast<void*>(aligned + size), tail);
    }
    void* p = reinterpret_cast<void*>(aligned);
    (void)madvise(p, size, MADV_HUGEPAGE);  // a hint: its failure changes nothing but speed
    return p;
  }
#endif
  return ::operator new(bytes == 0 ? 1 : bytes);
}

void FreeHugePageHint(void* p, std::size_t bytes) noexcept {
  if (p == nullptr) return;
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  if (bytes >= kHugePage) {
    munmap(p, Rounded(bytes));
    return;
  }
#endif
  ::operator delete(p);
}

}  // namespace speechmesh
