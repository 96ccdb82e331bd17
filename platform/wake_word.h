// A wake-up word: a thread that found nothing to do sleeps on it until another thread bumps it. What
// std::atomic<std::uint32_t>'s wait() and notify_one() do, without libstdc++'s spin (sched_yield calls)
// before it sleeps. A Notify() makes a system call only when a thread sleeps (or is about to) on the word.
#pragma once

#include <linux/futex.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <atomic>
#include <climits>
#include <cstdint>

namespace speechmesh {

class WakeWord {
 public:
  // The count to wait on, read before looking for work.
  std::uint32_t count() const { return word_.load(std::memory_order_acquire); }
  // Sleeps until a Notify() after count() returned `seen` (at once if one came since). The sleeper count
  // goes up before the word is checked, and Notify() bumps the word before it reads the sleeper count
  // (all sequentially consistent), so either the sleeper sees the new word or the notifier sees it.
  void Wait(std::uint32_t seen) const {
    sleepers_.fetch_add(1, std::memory_order_seq_cst);
    while (word_.load(std::memory_order_seq_cst) == seen) {
      // The kernel sleeps only if the word still holds `seen`; a wake-up or a signal returns.
      syscall(SYS_futex, static_cast<const void*>(&word_), FUTEX_WAIT_PRIVATE, seen, nullptr, nullptr, 0);
    }
    sleepers_.fetch_sub(1, std::memory_order_release);
  }
  void Notify(bool all = false) {
    word_.fetch_add(1, std::memory_order_seq_cst);
    if (sleepers_.load(std::memory_order_seq_cst) != 0)
      syscall(SYS_futex, static_cast<const void*>(&word_), FUTEX_WAKE_PRIVATE, all ? INT_MAX : 1, nullptr,
              nullptr, 0);
  }

 private:
  static_assert(sizeof(std::atomic<std::uint32_t>) == 4 && std::atomic<std::uint32_t>::is_always_lock_free,
                "the futex is the atomic's own 32-bit word");
  mutable std::atomic<std::uint32_t> word_{0};
  mutable std::atomic<std::uint32_t> sleepers_{0};
};

}  // namespace speechmesh
