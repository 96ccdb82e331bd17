// The stream rings (daemon/spsc_ring.h): what goes in comes out in order, a push that does not fit is
// refused whole, and no push takes a page fault.
#include "daemon/spsc_ring.h"

#include <gtest/gtest.h>
#include <sys/resource.h>

#include <cstdint>
#include <deque>
#include <random>
#include <thread>
#include <vector>

namespace speechmesh::daemon {
namespace {

// Random pushes and pops against a deque, over many turns of the ring, for a ring written whole at
// construction (small) and one mapped by mmap (large).
void AgainstADeque(std::size_t capacity, std::uint32_t seed) {
  SpscRing<std::int32_t> ring(capacity);
  ASSERT_GE(ring.capacity(), capacity);
  std::deque<std::int32_t> ref;
  std::mt19937 rng(seed);
  std::int32_t next = 0;
  std::vector<std::int32_t> in, out;
  std::int64_t pushed = 0;
  while (pushed < static_cast<std::int64_t>(ring.capacity()) * 5) {
    const std::size_t want = std::uniform_int_distribution<std::size_t>(0, capacity / 3 + 1)(rng);
    in.resize(want);
    for (auto& v : in) v = next++;
    const bool fits = want <= ring.capacity() - ref.size();
    ASSERT_EQ(ring.free_space(), ring.capacity() - ref.size());
    ASSERT_EQ(ring.Push(in), fits) << want << " items into " << ref.size() << " of " << ring.capacity();
    if (fits) {
      ref.insert(ref.end(), in.begin(), in.end());
      pushed += static_cast<std::int64_t>(want);
    } else {
      next -= static_cast<std::int32_t>(want);  // refused whole: nothing of it went in
    }
    ASSERT_EQ(ring.size(), ref.size());
    std::int32_t head = -1;
    ASSERT_EQ(ring.Peek(&head), !ref.empty());
    if (!ref.empty()) {
      ASSERT_EQ(head, ref.front());
    }
    out.resize(std::uniform_int_distribution<std::size_t>(0, capacity / 3 + 1)(rng));
    const std::size_t got = ring.Pop(out);
    ASSERT_EQ(got, std::min(out.size(), ref.size()));
    for (std::size_t i = 0; i < got; ++i) {
      ASSERT_EQ(out[i], ref.front());
      ref.pop_front();
    }
  }
}

TEST(SpscRing, GivesBackWhatWentInInOrderAndRefusesAPushThatDoesNotFitWhole) {
  AgainstADeque(10, 1);     // 16 slots, written at construction
  AgainstADeque(70000, 2);  // 128 Ki slots of 4 bytes: mapped
  SpscRing<double> one(1);
  EXPECT_EQ(one.capacity(), 1u);
  EXPECT_TRUE(one.Push(2.5));
  EXPECT_FALSE(one.Push(3.5));  // full
  double v = 0;
  EXPECT_TRUE(one.Pop(&v));
  EXPECT_EQ(v, 2.5);
  EXPECT_FALSE(one.Pop(&v));
}

std::int64_t MinorFaults() {
  rusage u{};
  getrusage(RUSAGE_THREAD, &u);
  return u.ru_minflt;
}

// A stream's rings are filled by the ingest thread: its first pass over a ring must not fault page by page
// (12.8 us a fault on this project's VM, against 1.3 us a page mapped at once).
TEST(SpscRing, ItsFirstFillTakesNoPageFault) {
  for (const std::size_t capacity : {std::size_t{1000}, std::size_t{64000}, std::size_t{262143}}) {
    std::vector<float> chunk(320, 0.25f);  // touched before counting
    SpscRing<float> ring(capacity);
    const std::int64_t before = MinorFaults();
    std::size_t filled = 0;
    while (ring.Push(chunk)) filled += chunk.size();
    const std::int64_t faults = MinorFaults() - before;
    EXPECT_GE(filled + chunk.size(), ring.capacity());
    // Filling 64 or 256 pages one fault each would count that many.
    EXPECT_LE(faults, 2) << capacity << " floats: " << faults << " page faults while filling";
  }
}

// One producer and one consumer thread: every item arrives once, in order, whatever the interleaving.
TEST(SpscRing, TwoThreadsPassEveryItemInOrder) {
  SpscRing<std::int64_t> ring(1000);
  constexpr std::int64_t kItems = 200000;
  std::thread producer([&] {
    std::mt19937 rng(7);
    std::vector<std::int64_t> chunk;
    std::int64_t next = 0;
    while (next < kItems) {
      chunk.resize(std::min<std::int64_t>(kItems - next, std::uniform_int_distribution<int>(1, 300)(rng)));
      for (std::size_t i = 0; i < chunk.size(); ++i) chunk[i] = next + static_cast<std::int64_t>(i);
      if (ring.Push(chunk)) {
        next += static_cast<std::int64_t>(chunk.size());
      } else {
        std::this_thread::yield();
      }
    }
  });
  std::vector<std::int64_t> out(257);
  std::int64_t expect = 0;
  bool in_order = true;
  while (expect < kItems) {
    const std::size_t n = ring.Pop(out);
    for (std::size_t i = 0; i < n; ++i) in_order = in_order && out[i] == expect++;
    if (n == 0) std::this_thread::yield();
  }
  producer.join();
  EXPECT_TRUE(in_order);
  EXPECT_EQ(expect, kItems);
  EXPECT_EQ(ring.size(), 0u);
}

}  // namespace
}  // namespace speechmesh::daemon
