// The wire protocol: round trips of every message, and every kind of bad input rejected with its kind.
#include <gtest/gtest.h>

#include <msgpack.hpp>
#include <random>

#include "protocol/messages.h"

namespace speechmesh::protocol {
namespace {

// Builds an arbitrary map with msgpack directly, independently of the encoders.
template <typename F>
std::string Raw(F&& fill) {
  msgpack::sbuffer b;
  msgpack::packer<msgpack::sbuffer> p(b);
  fill(p);
  return {b.data(), b.size()};
}

ErrorKind KindOf(const std::string& bytes) {
  try {
    DecodeIngest(Bytes(bytes));
  } catch (const DecodeError& e) {
    return e.kind();
  }
  ADD_FAILURE() << "decoded";
  return ErrorKind::kInvalid;
}

TEST(Protocol, IngestMessagesRoundTrip) {
  const std::vector<std::int16_t> pcm = {0, 1, -1, 32767, -32768};
  const auto a = std::get<AudioMsg>(DecodeIngest(Bytes(EncodeAudio("mic-1", 16000, 7, pcm))));
  EXPECT_EQ(a.stream, "mic-1");
  EXPECT_EQ(a.sample_rate, 16000);
  EXPECT_EQ(a.seq, 7);
  EXPECT_EQ(a.pcm, pcm);
  PhonemesMsg pm{"s", {{"p", 0.1, 0.2}, {"aa", 0.2, 0.35}}, 0.35};
  const auto b = std::get<PhonemesMsg>(DecodeIngest(Bytes(EncodePhonemes(pm))));
  ASSERT_EQ(b.events.size(), 2u);
  EXPECT_EQ(b.events[1].phoneme, "aa");
  EXPECT_DOUBLE_EQ(b.events[1].end, 0.35);
  EXPECT_DOUBLE_EQ(b.watermark, 0.35);
  pm.watermark = -1.0;
  EXPECT_LT(std::get<PhonemesMsg>(DecodeIngest(Bytes(EncodePhonemes(pm)))).watermark, 0.0);
  EXPECT_EQ(std::get<EndMsg>(DecodeIngest(Bytes(EncodeEnd("s")))).stream, "s");
}

TEST(Protocol, TheWireLayoutIsTheDocumentedOne) {
  // A message written by hand as docs/protocol.md describes it, with an extra key that must be ignored.
  const std::string m = Raw([](auto& p) {
    p.pack_map(7);
    p.pack(std::string("type"));
    p.pack(std::string("audio"));
    p.pack(std::string("v"));
    p.pack(1);
    p.pack(std::string("future_field"));
    p.pack_array(0);
    p.pack(std::string("stream"));
    p.pack(std::string("x"));
    p.pack(std::string("sample_rate"));
    p.pack(48000);
    p.pack(std::string("seq"));
    p.pack(3);
    p.pack(std::string("pcm"));
    const char bytes[4] = {1, 0, static_cast<char>(0xff), static_cast<char>(0xff)};
    p.pack_bin(4);
    p.pack_bin_body(bytes, 4);
  });
  const auto a = std::get<AudioMsg>(DecodeIngest(Bytes(m)));
  EXPECT_EQ(a.pcm, (std::vector<std::int16_t>{1, -1}));
  EXPECT_EQ(a.sample_rate, 48000);
}

TEST(Protocol, FramesEncodeWithoutSurprisesAndDecode) {
  FrameEncoder enc;
  const std::vector<float> c = {0.5f, -1.25f, 3.0f};
  const auto v = enc.Encode("abc", 42, 0.84, 100, 200, true, c);
  const FrameMsg f = DecodeFrame({reinterpret_cast<const std::uint8_t*>(v.data()), v.size()});
  EXPECT_EQ(f.stream, "abc");
  EXPECT_EQ(f.seq, 42);
  EXPECT_DOUBLE_EQ(f.t_media, 0.84);
  EXPECT_EQ(f.t_capture_ns, 100);
  EXPECT_EQ(f.t_publish_ns, 200);
  EXPECT_TRUE(f.degraded);
  EXPECT_EQ(f.coeffs, c);
  // Generic msgpack sees the documented keys.
  const auto h = msgpack::unpack(v.data(), v.size());
  const auto map = h.get().as<std::map<std::string, msgpack::object>>();
  for (const char* k : {"v", "type", "stream", "seq", "t_media", "t_capture_ns", "t_publish_ns", "coeffs"})
    EXPECT_TRUE(map.count(k)) << k;
  EXPECT_EQ(map.at("type").as<std::string>(), "frame");
  EXPECT_EQ(FrameTopic("abc"), "frame.abc");
}

TEST(Protocol, BadIngestMessagesAreRejectedByKind) {
  EXPECT_EQ(KindOf(""), ErrorKind::kMalformed);
  EXPECT_EQ(KindOf("\xc1"), ErrorKind::kMalformed);  // a reserved byte
  EXPECT_EQ(KindOf(Raw([](auto& p) { p.pack(5); })), ErrorKind::kMalformed);
  std::string good = EncodeEnd("s");
  EXPECT_EQ(KindOf(good + "x"), ErrorKind::kMalformed);                       // trailing bytes
  EXPECT_EQ(KindOf(good.substr(0, good.size() - 1)), ErrorKind::kMalformed);  // truncated
  auto with = [](int v, const char* type, const char* stream) {
    return Raw([&](auto& p) {
      p.pack_map(3);
      p.pack(std::string("v"));
      p.pack(v);
      p.pack(std::string("type"));
      p.pack(std::string(type));
      p.pack(std::string("stream"));
      p.pack(std::string(stream));
    });
  };
  EXPECT_EQ(KindOf(with(2, "end", "s")), ErrorKind::kVersion);
  EXPECT_EQ(KindOf(with(1, "nonsense", "s")), ErrorKind::kUnknownType);
  EXPECT_EQ(KindOf(with(1, "end", "../../etc/passwd")), ErrorKind::kInvalid);
  EXPECT_EQ(KindOf(with(1, "end", "")), ErrorKind::kInvalid);
  EXPECT_EQ(KindOf(with(1, "end", std::string(65, 'a').c_str())), ErrorKind::kInvalid);
  EXPECT_EQ(KindOf(with(1, "audio", "s")), ErrorKind::kMalformed);  // no pcm
  const std::vector<std::int16_t> big(48001);
  EXPECT_EQ(KindOf(EncodeAudio("s", 16000, 0, big)), ErrorKind::kOversized);
  EXPECT_EQ(KindOf(EncodeAudio("s", 100, 0, big)), ErrorKind::kInvalid);
  EXPECT_EQ(KindOf(EncodePhonemes({"s", {{"p", 0.3, 0.2}}, -1})), ErrorKind::kInvalid);  // ends before start
  EXPECT_EQ(KindOf(EncodePhonemes({"s", std::vector<PhonemeEventMsg>(4097, {"p", 0, 0}), -1})),
            ErrorKind::kOversized);
}

TEST(Protocol, ControlRequests) {
  EXPECT_TRUE(std::holds_alternative<ModelRequest>(DecodeControl(Bytes(EncodeModelRequest()))));
  EXPECT_TRUE(std::holds_alternative<StatusRequest>(DecodeControl(Bytes(EncodeStatusRequest()))));
  const auto s = std::get<SayRequest>(DecodeControl(Bytes(EncodeSay("Hello there.", "en-us"))));
  EXPECT_EQ(s.text, "Hello there.");
  EXPECT_EQ(s.voice, "en-us");
  // "v" may be left out of a request; a wrong one is rejected.
  const std::string no_v = Raw([](auto& p) {
    p.pack_map(1);
    p.pack(std::string("type"));
    p.pack(std::string("status"));
  });
  EXPECT_TRUE(std::holds_alternative<StatusRequest>(DecodeControl(Bytes(no_v))));
  try {
    DecodeControl(Bytes(EncodeSay(std::string(5000, 'a'))));
    FAIL();
  } catch (const DecodeError& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kOversized);
  }
}

TEST(Protocol, ModelAndStatusRepliesRoundTrip) {
  ModelInfo m;
  m.dim = 2;
  m.vertices = 3;
  m.mean = {0, 1, 2, 3, 4, 5, 6, 7, 8};
  m.basis.assign(18, 0.25f);
  m.faces = {{0, 1, 2}};
  m.landmarks = {{"upper_lip", 1}};
  m.sha256 = "ab";
  m.feature_set = "x";
  m.lookahead_ms = 260;
  const ModelInfo r = DecodeModelReply(Bytes(EncodeModelReply(m)));
  EXPECT_EQ(r.mean, m.mean);
  EXPECT_EQ(r.basis, m.basis);
  EXPECT_EQ(r.faces, m.faces);
  EXPECT_EQ(r.landmarks, m.landmarks);
  EXPECT_DOUBLE_EQ(r.lookahead_ms, 260);
  DaemonStatus d;
  d.version = "0.1";
  d.streams.push_back({});
  d.streams[0].stream = "a";
  d.streams[0].frames = 12;
  d.streams[0].latency_p99_us = 1.5;
  const DaemonStatus e = DecodeDaemonStatus(Bytes(EncodeDaemonStatus(d)));
  ASSERT_EQ(e.streams.size(), 1u);
  EXPECT_EQ(e.streams[0].frames, 12);
  EXPECT_DOUBLE_EQ(e.streams[0].latency_p99_us, 1.5);
  EXPECT_EQ(DecodeStreamStatus(Bytes(EncodeStreamStatus(d.streams[0]))).stream, "a");
}

TEST(Protocol, RandomBytesNeverCrashTheDecoders) {
  // Mutations of valid messages: every outcome is a message or a DecodeError, nothing else.
  std::mt19937 rng(5);
  const std::vector<std::string> seeds = {EncodeAudio("s", 16000, 1, std::vector<std::int16_t>(64, 3)),
                                          EncodePhonemes({"s", {{"m", 0.0, 0.1}}, 0.1}), EncodeEnd("s"),
                                          EncodeSay("hi")};
  int decoded = 0, rejected = 0;
  for (int i = 0; i < 20000; ++i) {
    std::string m = seeds[static_cast<std::size_t>(i) % seeds.size()];
    const int flips = 1 + static_cast<int>(rng() % 4);
    for (int f = 0; f < flips; ++f) m[rng() % m.size()] = static_cast<char>(rng());
    if (rng() % 4 == 0) m.resize(rng() % (m.size() + 1));
    try {
      DecodeIngest(Bytes(m));
      ++decoded;
    } catch (const DecodeError&) {
      ++rejected;
    }
    try {
      DecodeControl(Bytes(m));
    } catch (const DecodeError&) {
    }
  }
  EXPECT_GT(rejected, 1000);
  EXPECT_GT(decoded, 10);
}

}  // namespace
}  // namespace speechmesh::protocol
