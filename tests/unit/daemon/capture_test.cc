// The capture helper's record protocol (daemon/capture.h): records written to a real pipe come back whole
// and in order however the bytes are split, and a stream that is not the protocol is refused. The
// playback helper's queue (daemon/playback.h): its delay after a pause, and none between samples that
// follow one another.
#include "daemon/capture.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <random>
#include <thread>

#include "core/base/error.h"
#include "daemon/playback.h"

namespace speechmesh::daemon {
namespace {

std::vector<std::byte> Bytes(const std::string& s) {
  const auto b = std::as_bytes(std::span<const char>(s.data(), s.size()));
  return {b.begin(), b.end()};
}

TEST(Capture, RecordsThroughAPipeComeBackWholeHoweverTheBytesAreSplit) {
  int fds[2];
  ASSERT_EQ(::pipe(fds), 0);
  // Written by hand below: kind, 4-byte little-endian length, payload.
  std::vector<std::pair<CaptureRecord, std::vector<std::byte>>> sent;
  std::mt19937 rng(7);
  for (int i = 0; i < 200; ++i) {
    const CaptureRecord kind =
        i % 3 == 0 ? CaptureRecord::kAudio : (i % 3 == 1 ? CaptureRecord::kOverflow : CaptureRecord::kOpened);
    std::vector<std::byte> payload(static_cast<std::size_t>(rng() % 3000));
    for (auto& b : payload) b = static_cast<std::byte>(rng());
    sent.emplace_back(kind, payload);
  }
  std::thread writer([&] {
    for (const auto& [kind, payload] : sent) ASSERT_TRUE(WriteCaptureRecord(fds[1], kind, payload));
    ::close(fds[1]);
  });
  // The bytes as they arrive, checked against the format by hand.
  std::vector<std::byte> all;
  for (std::byte buf[4096];;) {
    const ssize_t n = ::read(fds[0], buf, sizeof buf);
    if (n <= 0) break;
    all.insert(all.end(), buf, buf + n);
  }
  writer.join();
  ::close(fds[0]);
  ASSERT_GE(all.size(), 5u);
  EXPECT_EQ(all[0], static_cast<std::byte>(sent[0].first));
  EXPECT_EQ(static_cast<std::size_t>(all[1]) | static_cast<std::size_t>(all[2]) << 8, sent[0].second.size());
  // Fed in random pieces (1 byte to 10 kB).
  CaptureReader reader;
  std::size_t at = 0, got = 0;
  while (at < all.size()) {
    const std::size_t n = std::min<std::size_t>(all.size() - at, 1 + rng() % 10000);
    reader.Feed(std::span<const std::byte>(all.data() + at, n));
    at += n;
    CaptureRecord kind;
    std::span<const std::byte> payload;
    while (reader.Next(&kind, &payload)) {
      ASSERT_LT(got, sent.size());
      EXPECT_EQ(kind, sent[got].first) << got;
      EXPECT_TRUE(
          std::equal(payload.begin(), payload.end(), sent[got].second.begin(), sent[got].second.end()))
          << got;
      ++got;
    }
  }
  EXPECT_EQ(got, sent.size());
}

TEST(Capture, AStreamThatIsNotTheProtocolIsRefused) {
  CaptureReader unknown;
  unknown.Feed(Bytes(std::string("X\x01\0\0\0z", 6)));
  CaptureRecord kind;
  std::span<const std::byte> payload;
  try {
    unknown.Next(&kind, &payload);
    FAIL() << "an unknown kind was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("unknown record kind 88"), std::string::npos) << e.what();
  }
  CaptureReader huge;
  huge.Feed(Bytes(std::string("A\0\0\0\x10", 5)));  // 256 MiB
  EXPECT_THROW(huge.Next(&kind, &payload), Error);
  // A record cut short is not a record yet.
  CaptureReader partial;
  partial.Feed(Bytes(std::string("E\x05\0\0\0abc", 8)));
  EXPECT_FALSE(partial.Next(&kind, &payload));
  partial.Feed(Bytes("de"));
  ASSERT_TRUE(partial.Next(&kind, &payload));
  EXPECT_EQ(kind, CaptureRecord::kError);
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(payload.data()), payload.size()), "abcde");
  // A payload larger than the limit is never written.
  int fds[2];
  ASSERT_EQ(::pipe(fds), 0);
  std::vector<std::byte> big(kMaxCapturePayload + 1);
  EXPECT_FALSE(WriteCaptureRecord(fds[1], CaptureRecord::kAudio, big));
  ::close(fds[0]);
  ::close(fds[1]);
}

std::vector<float> Ramp(float from, std::size_t n) {
  std::vector<float> v(n);
  for (std::size_t i = 0; i < n; ++i) v[i] = from + static_cast<float>(i);
  return v;
}

TEST(VoiceQueue, AnUtteranceAfterAPauseIsDelayedOneThatFollowsWithoutAPauseIsNot) {
  VoiceQueue q(1000, 48);
  std::vector<float> out(32);
  // Nothing queued: silence, and no samples counted.
  EXPECT_EQ(q.Pull(out), 0u);
  for (float v : out) EXPECT_EQ(v, 0.0f);
  // The first utterance: 48 zeros, then its samples.
  EXPECT_EQ(q.Push(Ramp(1, 40)), 40u);
  std::vector<float> played;
  auto pull = [&](std::size_t n) {
    std::vector<float> b(n, -1.0f);
    const std::size_t got = q.Pull(b);
    played.insert(played.end(), b.begin(), b.end());
    return got;
  };
  EXPECT_EQ(pull(60), 60u);  // 48 zeros and 12 samples: all queued
  // More of it arrives before the queue runs dry: no second delay.
  EXPECT_EQ(q.Push(Ramp(41, 20)), 20u);
  EXPECT_EQ(pull(48), 48u);
  std::vector<float> want(48, 0.0f);
  for (float v : Ramp(1, 60)) want.push_back(v);
  EXPECT_EQ(played, want);
  // Run dry (a pause): the next utterance is delayed again, and what was missing is silence.
  played.clear();
  EXPECT_EQ(pull(10), 0u);
  EXPECT_EQ(played, std::vector<float>(10, 0.0f));
  played.clear();
  EXPECT_EQ(q.Push(Ramp(100, 5)), 5u);
  EXPECT_EQ(pull(48 + 5 + 3), 48u + 5u);
  want.assign(48, 0.0f);
  for (float v : Ramp(100, 5)) want.push_back(v);
  want.insert(want.end(), 3, 0.0f);
  EXPECT_EQ(played, want);
}

TEST(VoiceQueue, PushTakesAtMostItsRoomAndRoomAlwaysLeavesTheDelay) {
  VoiceQueue q(100, 30);
  const std::size_t room = q.room();
  EXPECT_GE(room, 100u);
  // More than the room: it takes exactly the room, and the delay still fits before it.
  EXPECT_EQ(q.Push(Ramp(1, room + 50)), room);
  EXPECT_EQ(q.room(), 0u);
  EXPECT_EQ(q.Push(Ramp(1, 5)), 0u);
  std::vector<float> all(room + 30 + 10);
  EXPECT_EQ(q.Pull(all), room + 30);
  for (std::size_t i = 0; i < 30; ++i) EXPECT_EQ(all[i], 0.0f);
  for (std::size_t i = 0; i < room; ++i) EXPECT_EQ(all[30 + i], static_cast<float>(i + 1));
  for (std::size_t i = room + 30; i < all.size(); ++i) EXPECT_EQ(all[i], 0.0f);
  // A queue without delay plays what it is given at once.
  VoiceQueue none(10, 0);
  EXPECT_EQ(none.Push(Ramp(7, 3)), 3u);
  std::vector<float> three(3);
  EXPECT_EQ(none.Pull(three), 3u);
  EXPECT_EQ(three, Ramp(7, 3));
}

// The helper sets the delay again before each push (the device's latency, as its callbacks see it): an
// utterance that starts on a dry queue gets the delay set last, never more than the one constructed with;
// one that follows without a pause gets none.
TEST(VoiceQueue, EachUtteranceGetsTheDelaySetLastAtMostTheConstructedOne) {
  VoiceQueue q(1000, 40);
  auto zeros_before = [&](std::size_t n) {
    std::vector<float> b(200, -1.0f);
    q.Pull(b);
    std::size_t z = 0;
    while (z < b.size() && b[z] == 0.0f) ++z;
    EXPECT_EQ(b[z], 1.0f);
    std::vector<float> rest(200);
    while (q.Pull(rest) > 0) {
    }
    return z == n;
  };
  q.SetDelay(25);
  EXPECT_EQ(q.Push(Ramp(1, 10)), 10u);
  EXPECT_TRUE(zeros_before(25));
  q.SetDelay(500);  // more than constructed: the constructed 40
  EXPECT_EQ(q.Push(Ramp(1, 10)), 10u);
  EXPECT_TRUE(zeros_before(40));
  q.SetDelay(0);
  EXPECT_EQ(q.Push(Ramp(1, 10)), 10u);
  EXPECT_TRUE(zeros_before(0));
  // Set while an utterance plays: the samples that follow it without a pause are not delayed.
  q.SetDelay(30);
  EXPECT_EQ(q.Push(Ramp(1, 10)), 10u);
  q.SetDelay(5);
  EXPECT_EQ(q.Push(Ramp(11, 10)), 10u);
  std::vector<float> b(40, -1.0f);
  EXPECT_EQ(q.Pull(b), 40u);
  std::vector<float> want(30, 0.0f);
  for (float v : Ramp(1, 10)) want.push_back(v);
  EXPECT_EQ(b, want);
}

// A producer thread and a consumer thread (the helper's reader and its audio callback): every sample
// pushed is played once, in order, and only delays (zeros) come between them.
TEST(VoiceQueue, AProducerAndAConsumerThreadLoseNothing) {
  VoiceQueue q(256, 64);
  constexpr std::size_t kTotal = 200000;
  std::thread producer([&] {
    std::size_t next = 1;
    while (next <= kTotal) {
      const std::size_t n = std::min<std::size_t>(1 + next % 97, kTotal + 1 - next);
      const std::size_t took = q.Push(Ramp(static_cast<float>(next), n));
      next += took;
      if (took == 0) std::this_thread::yield();
    }
  });
  std::vector<float> nonzero;
  std::vector<float> block(37);
  while (nonzero.size() < kTotal) {
    q.Pull(block);
    for (float v : block)
      if (v != 0.0f) nonzero.push_back(v);
  }
  producer.join();
  ASSERT_EQ(nonzero.size(), kTotal);
  for (std::size_t i = 0; i < kTotal; ++i) ASSERT_EQ(nonzero[i], static_cast<float>(i + 1)) << i;
}

}  // namespace
}  // namespace speechmesh::daemon
