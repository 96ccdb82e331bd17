// The wire protocol: round trips of every message, and every kind of bad input rejected with its kind.
#include <gtest/gtest.h>

#include <limits>
#include <map>
#include <msgpack.hpp>
#include <optional>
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
  EXPECT_LT(a.t0, 0.0);  // absent
  // The optional start time (a proxy's moved stream), and an empty chunk that carries only it.
  const auto moved = std::get<AudioMsg>(
      DecodeIngest(Bytes(EncodeAudio("mic-1", 48000, 9, std::span<const std::int16_t>(), 1.25))));
  EXPECT_DOUBLE_EQ(moved.t0, 1.25);
  EXPECT_TRUE(moved.pcm.empty());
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

TEST(Protocol, TheFramesClosureWeightRoundTripsExactlyAndAnOlderFrameReadsZero) {
  FrameEncoder enc;
  const std::vector<float> c = {0.25f};
  for (const float w : {0.0f, 1.0f, 0.37f, 1e-7f, 0.999999f}) {
    const auto v = enc.Encode("s", 1, 0.02, 1, 2, false, c, w);
    EXPECT_EQ(DecodeFrame({reinterpret_cast<const std::uint8_t*>(v.data()), v.size()}).closure, w);
    // On the wire under "closure": a float32, or an integer for a whole value (0, 1), as msgpack-c packs
    // every float.
    const auto h = msgpack::unpack(v.data(), v.size());
    const auto map = h.get().as<std::map<std::string, msgpack::object>>();
    ASSERT_TRUE(map.count("closure"));
    EXPECT_EQ(map.at("closure").type,
              w == 0.0f || w == 1.0f ? msgpack::type::POSITIVE_INTEGER : msgpack::type::FLOAT32);
    EXPECT_EQ(map.at("closure").as<float>(), w);
  }
  // A frame of an older daemon, written by hand: no "closure" key, read as 0.
  auto frame = [](auto&& closure, bool with) {
    return Raw([&](auto& p) {
      p.pack_map(with ? 9 : 8);
      p.pack(std::string("v"));
      p.pack(1);
      p.pack(std::string("type"));
      p.pack(std::string("frame"));
      p.pack(std::string("stream"));
      p.pack(std::string("s"));
      p.pack(std::string("seq"));
      p.pack(4);
      p.pack(std::string("t_media"));
      p.pack(0.08);
      p.pack(std::string("t_capture_ns"));
      p.pack(10);
      p.pack(std::string("t_publish_ns"));
      p.pack(20);
      p.pack(std::string("coeffs"));
      p.pack(std::vector<float>{1.0f, 2.0f});
      if (with) {
        p.pack(std::string("closure"));
        p.pack(closure);
      }
    });
  };
  const FrameMsg old = DecodeFrame(Bytes(frame(0, false)));
  EXPECT_EQ(old.closure, 0.0f);
  EXPECT_EQ(old.seq, 4);
  EXPECT_EQ(old.coeffs, (std::vector<float>{1.0f, 2.0f}));
  EXPECT_EQ(DecodeFrame(Bytes(frame(1, true))).closure, 1.0f);    // an integer weight is a number too
  EXPECT_EQ(DecodeFrame(Bytes(frame(0.5, true))).closure, 0.5f);  // and a float64
  // Outside [0, 1], NaN or infinite: invalid, naming the key; not a number: malformed.
  for (const float w : {-0.01f, 1.01f, 2.0f, std::numeric_limits<float>::quiet_NaN(),
                        std::numeric_limits<float>::infinity(), -std::numeric_limits<float>::infinity()}) {
    const auto v = enc.Encode("s", 1, 0.02, 1, 2, false, c, w);
    try {
      DecodeFrame({reinterpret_cast<const std::uint8_t*>(v.data()), v.size()});
      ADD_FAILURE() << "closure " << w << " decoded";
    } catch (const DecodeError& e) {
      EXPECT_EQ(e.kind(), ErrorKind::kInvalid) << w;
      EXPECT_NE(std::string(e.what()).find("'closure'"), std::string::npos) << e.what();
    }
  }
  try {
    DecodeFrame(Bytes(frame(std::string("shut"), true)));
    ADD_FAILURE() << "a string closure decoded";
  } catch (const DecodeError& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kMalformed);
    EXPECT_NE(std::string(e.what()).find("'closure'"), std::string::npos) << e.what();
  }
}

TEST(Protocol, TheFramesPhonemeRoundTripsAndIsAbsentWhenUnknown) {
  FrameEncoder enc;
  const std::vector<float> c = {0.25f, -1.0f};
  const auto with = enc.Encode("s", 7, 0.14, 1, 2, false, c, 0.5f, "sh");
  const FrameMsg f = DecodeFrame({reinterpret_cast<const std::uint8_t*>(with.data()), with.size()});
  EXPECT_EQ(f.phone, "sh");
  EXPECT_EQ(f.closure, 0.5f);
  EXPECT_EQ(f.coeffs, c);
  const auto h = msgpack::unpack(with.data(), with.size());
  using Map = std::map<std::string, msgpack::object>;
  EXPECT_EQ(h.get().as<Map>().at("phone").as<std::string>(), "sh");
  // No phoneme (a model that uses no labels): no key, read as empty.
  const auto without = enc.Encode("s", 7, 0.14, 1, 2, false, c, 0.5f);
  const auto h2 = msgpack::unpack(without.data(), without.size());
  EXPECT_EQ(h2.get().as<Map>().count("phone"), 0u);
  EXPECT_EQ(DecodeFrame({reinterpret_cast<const std::uint8_t*>(without.data()), without.size()}).phone, "");
  // An oversized name is refused, naming the key.
  const auto big = enc.Encode("s", 7, 0.14, 1, 2, false, c, 0.5f, std::string(40, 'x'));
  try {
    DecodeFrame({reinterpret_cast<const std::uint8_t*>(big.data()), big.size()});
    ADD_FAILURE() << "a 40-byte phone decoded";
  } catch (const DecodeError& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kInvalid);
    EXPECT_NE(std::string(e.what()).find("'phone'"), std::string::npos) << e.what();
  }
}

TEST(Protocol, ARefusalRoundTripsAndABadOneIsRejected) {
  MsgBuffer buf;
  const auto v = EncodeRefused("talker-7", "the daemon is at capacity: 2 streams admitted", &buf);
  const auto h = msgpack::unpack(v.data(), v.size());
  using Map = std::map<std::string, msgpack::object>;
  const Map m = h.get().as<Map>();
  EXPECT_EQ(m.size(), 4u);
  EXPECT_EQ(m.at("v").as<int>(), 1);
  EXPECT_EQ(m.at("type").as<std::string>(), "refused");
  const RefusedMsg r = DecodeRefused({reinterpret_cast<const std::uint8_t*>(v.data()), v.size()});
  EXPECT_EQ(r.stream, "talker-7");
  EXPECT_EQ(r.reason, "the daemon is at capacity: 2 streams admitted");
  EXPECT_EQ(RefusedTopic("talker-7"), "refused.talker-7");
  // Another type, a bad stream id, a missing reason.
  auto packed = [](const Map& fields) {
    msgpack::sbuffer b;
    msgpack::pack(b, fields);
    return std::string(b.data(), b.size());
  };
  auto kind_of = [](const std::string& s) -> std::optional<ErrorKind> {
    try {
      DecodeRefused(Bytes(s));
    } catch (const DecodeError& e) {
      return e.kind();
    }
    return std::nullopt;
  };
  msgpack::zone z;
  auto obj = [&z](auto v) { return msgpack::object(v, z); };
  EXPECT_EQ(
      kind_of(packed({{"v", obj(1)}, {"type", obj("status")}, {"stream", obj("a")}, {"reason", obj("r")}})),
      ErrorKind::kInvalid);
  EXPECT_EQ(kind_of(packed(
                {{"v", obj(1)}, {"type", obj("refused")}, {"stream", obj("a b")}, {"reason", obj("r")}})),
            ErrorKind::kInvalid);
  EXPECT_EQ(kind_of(packed({{"v", obj(1)}, {"type", obj("refused")}, {"stream", obj("a")}})),
            ErrorKind::kMalformed);
  EXPECT_EQ(
      kind_of(packed({{"v", obj(2)}, {"type", obj("refused")}, {"stream", obj("a")}, {"reason", obj("r")}})),
      ErrorKind::kVersion);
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
  // A t0 that is not a time >= 0.
  for (const double t0 : {-1.0, std::nan(""), 1e9}) {
    const std::string bad = Raw([&](auto& p) {
      p.pack_map(7);
      p.pack(std::string("v"));
      p.pack(1);
      p.pack(std::string("type"));
      p.pack(std::string("audio"));
      p.pack(std::string("stream"));
      p.pack(std::string("s"));
      p.pack(std::string("sample_rate"));
      p.pack(16000);
      p.pack(std::string("seq"));
      p.pack(0);
      p.pack(std::string("pcm"));
      p.pack_bin(0);
      p.pack(std::string("t0"));
      p.pack(t0);
    });
    EXPECT_EQ(KindOf(bad), ErrorKind::kInvalid) << t0;
  }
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
  d.spare_streams = 17;
  const DaemonStatus e = DecodeDaemonStatus(Bytes(EncodeDaemonStatus(d)));
  EXPECT_EQ(e.spare_streams, 17);
  ASSERT_EQ(e.streams.size(), 1u);
  EXPECT_EQ(e.streams[0].frames, 12);
  EXPECT_DOUBLE_EQ(e.streams[0].latency_p99_us, 1.5);
  EXPECT_EQ(DecodeStreamStatus(Bytes(EncodeStreamStatus(d.streams[0]))).stream, "a");
}

// ---- the web gateway's messages -----------------------------------------------------------------------

// A page's request written by hand: {"v":v, "type":type, "streams":...}; v < 0 leaves "v" out, and
// `streams` packs the value (or nothing, for a request without the key).
template <typename F>
std::string ViewerRequest(int v, const char* type, F&& streams, bool with_streams = true) {
  return Raw([&](auto& p) {
    p.pack_map((v >= 0 ? 1 : 0) + 1 + (with_streams ? 1 : 0));
    if (v >= 0) {
      p.pack(std::string("v"));
      p.pack(v);
    }
    p.pack(std::string("type"));
    p.pack(std::string(type));
    if (with_streams) {
      p.pack(std::string("streams"));
      streams(p);
    }
  });
}

std::string SubscribeTo(const std::vector<std::string>& names) {
  return ViewerRequest(1, "subscribe", [&](auto& p) { p.pack(names); });
}

struct Rejection {
  ErrorKind kind = ErrorKind::kMalformed;
  std::string what;
};
Rejection ViewerRejection(const std::string& bytes) {
  try {
    DecodeViewerRequest(Bytes(bytes));
  } catch (const DecodeError& e) {
    return {e.kind(), e.what()};
  }
  ADD_FAILURE() << "decoded";
  return {ErrorKind::kInvalid, "(decoded)"};
}

// A generic msgpack read of a message, independent of the decoders.
std::map<std::string, msgpack::object> MapOf(const std::string& bytes, msgpack::object_handle* keep) {
  *keep = msgpack::unpack(bytes.data(), bytes.size());
  return keep->get().as<std::map<std::string, msgpack::object>>();
}

TEST(Protocol, ViewerSubscribeRoundTripsWithNamesAStarAndNoDuplicates) {
  ViewerSubscribe names;
  names.streams = {"mic-1", "s.2", "tts_a"};
  const ViewerSubscribe a = DecodeViewerRequest(Bytes(EncodeViewerSubscribe(names)));
  EXPECT_FALSE(a.all);
  EXPECT_EQ(a.streams, names.streams);
  ViewerSubscribe star;
  star.all = true;
  const ViewerSubscribe b = DecodeViewerRequest(Bytes(EncodeViewerSubscribe(star)));
  EXPECT_TRUE(b.all);
  EXPECT_TRUE(b.streams.empty());
  // Written by hand: "*" among names, duplicates (kept once, in first-seen order), "v" left out, nothing.
  const ViewerSubscribe c = DecodeViewerRequest(Bytes(SubscribeTo({"b", "a", "*", "b", "a", "c", "*"})));
  EXPECT_TRUE(c.all);
  EXPECT_EQ(c.streams, (std::vector<std::string>{"b", "a", "c"}));
  const ViewerSubscribe d = DecodeViewerRequest(
      Bytes(ViewerRequest(-1, "subscribe", [](auto& p) { p.pack(std::vector<std::string>{"x"}); })));
  EXPECT_EQ(d.streams, (std::vector<std::string>{"x"}));
  const ViewerSubscribe none = DecodeViewerRequest(Bytes(SubscribeTo({})));
  EXPECT_FALSE(none.all);
  EXPECT_TRUE(none.streams.empty());
  // Sixteen names (the bound) and a 64-character one are fine; an unknown key is ignored.
  std::vector<std::string> sixteen;
  for (int i = 0; i < 16; ++i) sixteen.push_back("s" + std::to_string(i));
  EXPECT_EQ(DecodeViewerRequest(Bytes(SubscribeTo(sixteen))).streams, sixteen);
  EXPECT_EQ(DecodeViewerRequest(Bytes(SubscribeTo({std::string(64, 'z')}))).streams.size(), 1u);
  const std::string extra = Raw([](auto& p) {
    p.pack_map(3);
    p.pack(std::string("type"));
    p.pack(std::string("subscribe"));
    p.pack(std::string("future_field"));
    p.pack_map(0);
    p.pack(std::string("streams"));
    p.pack(std::vector<std::string>{"q"});
  });
  EXPECT_EQ(DecodeViewerRequest(Bytes(extra)).streams, (std::vector<std::string>{"q"}));
}

TEST(Protocol, TheGatewaysMessagesHaveTheDocumentedLayout) {
  // subscribed: the subscription in force, "*" first.
  ViewerSubscribe s;
  s.all = true;
  s.streams = {"a", "b"};
  msgpack::object_handle h;
  auto m = MapOf(EncodeViewerSubscribe(s, "subscribed"), &h);
  EXPECT_EQ(m.at("v").as<int>(), 1);
  EXPECT_EQ(m.at("type").as<std::string>(), "subscribed");
  EXPECT_EQ(m.at("streams").as<std::vector<std::string>>(), (std::vector<std::string>{"*", "a", "b"}));
  EXPECT_EQ(m.size(), 3u);
  m = MapOf(EncodeViewerSubscribe({}), &h);
  EXPECT_EQ(m.at("type").as<std::string>(), "subscribe");
  EXPECT_TRUE(m.at("streams").as<std::vector<std::string>>().empty());
  // streams: the daemon's stream list and model.
  const std::vector<ViewerStream> list = {{"default", "mic", "recognized", true},
                                          {"s8", "network", "network", false}};
  const std::string streams = EncodeViewerStreams(list, "ab12");
  const std::vector<ViewerStream> back = DecodeViewerStreams(Bytes(streams));
  ASSERT_EQ(back.size(), 2u);
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(back[i].stream, list[i].stream);
    EXPECT_EQ(back[i].source, list[i].source);
    EXPECT_EQ(back[i].labels, list[i].labels);
    EXPECT_EQ(back[i].active, list[i].active);
  }
  EXPECT_TRUE(DecodeViewerStreams(Bytes(EncodeViewerStreams({}, ""))).empty());
  m = MapOf(streams, &h);
  EXPECT_EQ(m.at("v").as<int>(), 1);
  EXPECT_EQ(m.at("type").as<std::string>(), "streams");
  EXPECT_EQ(m.at("model_sha256").as<std::string>(), "ab12");
  const auto entries = m.at("streams").as<std::vector<std::map<std::string, msgpack::object>>>();
  ASSERT_EQ(entries.size(), 2u);
  EXPECT_EQ(entries[1].at("source").as<std::string>(), "network");
  EXPECT_FALSE(entries[1].at("active").as<bool>());
  try {
    DecodeViewerStreams(Bytes(EncodeViewerGateway(1, 0)));
    ADD_FAILURE() << "a gateway message decoded as streams";
  } catch (const DecodeError& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kUnknownType);
  }
  // gateway: the gateway's clock and what this page lost, as integers.
  const std::int64_t clock = 1234567890123456789LL;
  m = MapOf(EncodeViewerGateway(clock, 42), &h);
  EXPECT_EQ(m.size(), 4u);
  EXPECT_EQ(m.at("v").as<int>(), 1);
  EXPECT_EQ(m.at("type").as<std::string>(), "gateway");
  EXPECT_EQ(m.at("clock_ns").type, msgpack::type::POSITIVE_INTEGER);
  EXPECT_EQ(m.at("clock_ns").as<std::int64_t>(), clock);
  EXPECT_EQ(m.at("dropped").as<std::int64_t>(), 42);
  EXPECT_EQ(MapOf(EncodeViewerGateway(0, 0), &h).at("dropped").as<std::int64_t>(), 0);
}

TEST(Protocol, BadViewerRequestsAreRejectedByKindNamingTheProblem) {
  auto expect = [](const std::string& bytes, ErrorKind kind, const std::string& says) {
    const Rejection r = ViewerRejection(bytes);
    EXPECT_EQ(r.kind, kind) << r.what;
    EXPECT_NE(r.what.find(says), std::string::npos) << "'" << r.what << "' does not say '" << says << "'";
  };
  // Size: 4,096 bytes is the bound, checked before parsing.
  auto padded = [](std::size_t pad) {
    return Raw([&](auto& p) {
      p.pack_map(3);
      p.pack(std::string("type"));
      p.pack(std::string("subscribe"));
      p.pack(std::string("streams"));
      p.pack(std::vector<std::string>{"a"});
      p.pack(std::string("pad"));
      p.pack(std::string(pad, 'x'));
    });
  };
  const std::size_t pad = 1000 + kMaxViewerMessageBytes - padded(1000).size();  // str16 either way
  ASSERT_EQ(padded(pad).size(), kMaxViewerMessageBytes);
  EXPECT_EQ(DecodeViewerRequest(Bytes(padded(pad))).streams, (std::vector<std::string>{"a"}));
  expect(padded(pad + 1), ErrorKind::kOversized, "4097 bytes (at most 4096)");
  expect(std::string(100000, '\x90'), ErrorKind::kOversized, "100000 bytes");
  // Streams: at most 16, each a stream id or "*", strings in an array.
  std::vector<std::string> seventeen;
  for (int i = 0; i < 17; ++i) seventeen.push_back("s" + std::to_string(i));
  expect(SubscribeTo(seventeen), ErrorKind::kOversized, "17 streams (at most 16)");
  std::vector<std::string> same(17, "a");  // counted before duplicates are removed
  expect(SubscribeTo(same), ErrorKind::kOversized, "17 streams");
  expect(SubscribeTo({"a", "../etc/passwd"}), ErrorKind::kInvalid, "a stream must be 1-64 characters");
  expect(SubscribeTo({""}), ErrorKind::kInvalid, "(got 0 characters)");
  expect(SubscribeTo({std::string(65, 'a')}), ErrorKind::kInvalid, "(got 65 characters)");
  expect(SubscribeTo({"a b"}), ErrorKind::kInvalid, "a stream must be");
  expect(SubscribeTo({"**"}), ErrorKind::kInvalid, "a stream must be");
  expect(ViewerRequest(1, "subscribe",
                       [](auto& p) {
                         p.pack_array(2);
                         p.pack(std::string("a"));
                         p.pack(7);
                       }),
         ErrorKind::kMalformed, "a stream is not a string");
  expect(ViewerRequest(1, "subscribe", [](auto& p) { p.pack(std::string("a")); }), ErrorKind::kMalformed,
         "'streams' is not an array");
  expect(ViewerRequest(1, "subscribe", [](auto& p) { p.pack_map(0); }), ErrorKind::kMalformed,
         "'streams' is not an array");
  expect(ViewerRequest(
             1, "subscribe", [](auto&) {}, false),
         ErrorKind::kMalformed, "'streams' is missing");
  // The header: type, version.
  auto some = [](auto& p) { p.pack(std::vector<std::string>{"a"}); };
  expect(ViewerRequest(1, "frame", some), ErrorKind::kUnknownType, "unknown type 'frame'");
  expect(ViewerRequest(1, "subscribed", some), ErrorKind::kUnknownType, "unknown type 'subscribed'");
  expect(ViewerRequest(1, std::string(500, 't').c_str(), some), ErrorKind::kUnknownType, "unknown type 'ttt");
  EXPECT_LT(ViewerRejection(ViewerRequest(1, std::string(500, 't').c_str(), some)).what.size(), 100u);
  expect(ViewerRequest(2, "subscribe", some), ErrorKind::kVersion, "protocol version 2");
  expect(ViewerRequest(0, "subscribe", some), ErrorKind::kVersion, "protocol version 0");
  const std::string no_type = Raw([](auto& p) {
    p.pack_map(1);
    p.pack(std::string("streams"));
    p.pack(std::vector<std::string>{"a"});
  });
  expect(no_type, ErrorKind::kMalformed, "'type' is missing");
  // Framing: trailing bytes, truncated, not a map, not msgpack, empty.
  const std::string good = SubscribeTo({"a"});
  expect(good + "x", ErrorKind::kMalformed, "1 bytes after the message");
  expect(good + good, ErrorKind::kMalformed, "bytes after the message");
  expect(good.substr(0, good.size() - 1), ErrorKind::kMalformed, "not msgpack");
  expect(Raw([](auto& p) { p.pack(std::vector<std::string>{"subscribe"}); }), ErrorKind::kMalformed,
         "not a map");
  expect(Raw([](auto& p) { p.pack(std::string("subscribe")); }), ErrorKind::kMalformed, "not a map");
  expect("\xc1", ErrorKind::kMalformed, "not msgpack");
  expect("", ErrorKind::kMalformed, "empty message");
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
