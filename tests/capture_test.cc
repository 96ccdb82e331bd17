// The capture helper's record protocol (daemon/capture.h): records written to a real pipe come back whole
// and in order however the bytes are split, and a stream that is not the protocol is refused.
#include "daemon/capture.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <random>

#include "core/error.h"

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

}  // namespace
}  // namespace speechmesh::daemon
