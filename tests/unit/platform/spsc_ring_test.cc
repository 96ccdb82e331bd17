// The stream rings (platform/spsc_ring.h): what goes in comes out in order, a push that does not fit is
// refused whole, and no push takes a page fault. The inference threads' outboxes (platform/outbox.h) built on
// them: every message whole, in each thread's order. The wake word the daemon's threads sleep on
// (platform/wake_word.h): no wake-up lost.
#include "platform/spsc_ring.h"

#include <gtest/gtest.h>
#include <sys/resource.h>

#include <atomic>
#include <cstdint>
#include <deque>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "platform/outbox.h"
#include "platform/wake_word.h"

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
// (a fault costs far more than a page mapped at once).
TEST(SpscRing, ItsFirstFillTakesNoPageFault) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  GTEST_SKIP() << "a sanitizer's shadow memory is faulted in as the ring is first written (an eighth of it "
                  "under ASan): the release build checks this";
#endif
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

// Two producer threads put numbered messages of varied lengths, a forwarder thread takes them: each
// thread's messages arrive whole and in its order, and every one that was put arrives once.
TEST(Outboxes, EveryMessagePutArrivesWholeInItsThreadsOrder) {
  Outboxes boxes(2, 4096, 512);
  constexpr int kMessages = 20000;
  std::atomic<int> done{0};
  std::int64_t put[2] = {0, 0};
  auto producer = [&](std::size_t k) {
    std::mt19937 rng(static_cast<std::uint32_t>(k) + 11);
    for (int i = 0; i < kMessages; ++i) {
      const std::string topic = "frame.t" + std::to_string(k);
      // The payload: its number, then filler whose length and bytes follow from it.
      std::string payload = std::to_string(i) + ":";
      payload.append(static_cast<std::size_t>(std::uniform_int_distribution<int>(0, 300)(rng)),
                     static_cast<char>('a' + i % 26));
      while (!boxes.Put(k, topic, payload)) {  // full: the forwarder is behind, or asleep
        boxes.Notify();
        std::this_thread::yield();
      }
      ++put[k];
      if (i % 64 == 0) boxes.Notify();
    }
    // Done before the last notify, as the daemon sets its stop flag before its last wake: the other way
    // round, the forwarder could read the wake count after the notify and `done` before it, then sleep for
    // ever.
    done.fetch_add(1);
    boxes.Notify();
  };
  std::thread a(producer, 0), b(producer, 1);
  int next[2] = {0, 0};
  bool whole = true;
  std::int64_t got = 0;
  for (;;) {
    const std::uint32_t seen = boxes.wake_count();
    const bool finished = done.load() == 2;
    const std::size_t n = boxes.Take([&](std::string_view topic, std::span<const std::uint8_t> payload) {
      const std::size_t k = topic == "frame.t0" ? 0 : 1;
      const std::string p(reinterpret_cast<const char*>(payload.data()), payload.size());
      const std::size_t colon = p.find(':');
      const int i = std::stoi(p.substr(0, colon));
      whole = whole && (topic == "frame.t0" || topic == "frame.t1") && i == next[k] &&
              p.find_first_not_of(static_cast<char>('a' + i % 26), colon + 1) == std::string::npos;
      next[k] = i + 1;
      ++got;
    });
    if (n == 0 && finished) break;
    if (n == 0) boxes.Wait(seen);
  }
  a.join();
  b.join();
  EXPECT_TRUE(whole);
  EXPECT_EQ(next[0], kMessages);
  EXPECT_EQ(next[1], kMessages);
  EXPECT_EQ(got, put[0] + put[1]);
}

TEST(Outboxes, AMessageThatDoesNotFitIsRefusedAndTheRingStaysUsable) {
  Outboxes boxes(1, 1000, 600);  // a ring of 1,023 bytes
  const std::string big(601, 'x');
  EXPECT_FALSE(boxes.Put(0, "t", std::string_view(big).substr(0, 600)));  // 1 + 600 > 600
  const std::string part(520, 'y');
  EXPECT_TRUE(boxes.Put(0, "t", part));
  EXPECT_FALSE(boxes.Put(0, "t", part));  // 2 x (8 + 1 + 520) bytes > 1,023
  std::size_t sizes = 0;
  EXPECT_EQ(
      boxes.Take([&](std::string_view t, std::span<const std::uint8_t> p) { sizes += t.size() + p.size(); }),
      1u);
  EXPECT_EQ(sizes, 521u);
  EXPECT_TRUE(boxes.Put(0, "t", part));
}

// A ping-pong of two threads that each sleep on the other's word whenever the ball is not theirs: a lost
// wake-up would leave both asleep for ever (the test's timeout), and each thread must see every one of
// the other's moves, in turn.
TEST(WakeWord, TwoThreadsHandAPingPongBallBackAndForthWithoutALostWakeUp) {
  WakeWord to_a, to_b;
  std::atomic<int> ball{0};  // even: A's turn, odd: B's
  constexpr int kRounds = 100000;
  auto play = [&](WakeWord& mine, WakeWord& theirs, int parity) {
    int moves = 0;
    for (;;) {
      const std::uint32_t seen = mine.count();
      const int b = ball.load(std::memory_order_acquire);
      if (b >= 2 * kRounds) return moves;
      if (b % 2 == parity) {
        ball.store(b + 1, std::memory_order_release);
        ++moves;
        theirs.Notify();
        continue;
      }
      mine.Wait(seen);
    }
  };
  int b_moves = 0;
  std::thread b([&] { b_moves = play(to_b, to_a, 1); });
  const int a_moves = play(to_a, to_b, 0);
  b.join();
  EXPECT_EQ(a_moves, kRounds);
  EXPECT_EQ(b_moves, kRounds);
  EXPECT_EQ(ball.load(), 2 * kRounds);
}

// Notify() before Wait(): the waiter does not sleep (the word moved since it read the count).
TEST(WakeWord, ANotifyBetweenCountAndWaitIsNotLost) {
  WakeWord w;
  const std::uint32_t seen = w.count();
  w.Notify();
  w.Wait(seen);  // returns at once; a lost notify would hang here
  EXPECT_EQ(w.count(), seen + 1);
}

}  // namespace
}  // namespace speechmesh::daemon
