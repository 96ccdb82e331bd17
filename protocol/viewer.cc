// The viewer family (WebSocket, `speechmesh web` <-> the viewer page): subscribe, subscribed, streams,
// gateway.
#include <algorithm>

#include "protocol/messages.h"
#include "protocol/wire.h"

namespace speechmesh::protocol {
namespace {

using namespace wire;

constexpr auto kSubscribeFields = std::make_tuple(Required(
    "streams",
    [](auto& p, const ViewerSubscribe& s) {
      p.pack_array(static_cast<std::uint32_t>(s.streams.size() + (s.all ? 1 : 0)));
      if (s.all) p.pack(std::string("*"));
      for (const auto& n : s.streams) p.pack(n);
    },
    [](const Reader& r, const char* k, ViewerSubscribe& s) {
      const msgpack::object& arr = r.Get(k);
      if (arr.type != msgpack::type::ARRAY) {
        throw DecodeError(ErrorKind::kMalformed, "subscribe: 'streams' is not an array");
      }
      if (arr.via.array.size > kMaxViewerStreams) {
        throw DecodeError(ErrorKind::kOversized, "subscribe: " + std::to_string(arr.via.array.size) +
                                                     " streams (at most " +
                                                     std::to_string(kMaxViewerStreams) + ")");
      }
      for (std::uint32_t i = 0; i < arr.via.array.size; ++i) {
        const msgpack::object& o = arr.via.array.ptr[i];
        if (o.type != msgpack::type::STR)
          throw DecodeError(ErrorKind::kMalformed, "subscribe: a stream is not a string");
        const std::string name(o.via.str.ptr, o.via.str.size);
        if (name == "*") {
          s.all = true;
          continue;
        }
        if (!ValidStreamId(name)) {
          throw DecodeError(
              ErrorKind::kInvalid,
              "subscribe: a stream must be 1-64 characters of A-Z a-z 0-9 _ . - or \"*\" (got " +
                  std::to_string(name.size()) + " characters)");
        }
        if (std::find(s.streams.begin(), s.streams.end(), name) == s.streams.end()) s.streams.push_back(name);
      }
    }));

constexpr auto kStreamFields =
    std::make_tuple(Value<&ViewerStream::stream>("stream"), Value<&ViewerStream::source>("source"),
                    Value<&ViewerStream::labels>("labels"), Value<&ViewerStream::active>("active"));

struct Streams {
  std::vector<ViewerStream> streams;
  std::string model_sha256;
};
constexpr auto kStreamsFields = std::make_tuple(
    Required(
        "streams",
        [](auto& p, const Streams& m) {
          p.pack_array(static_cast<std::uint32_t>(m.streams.size()));
          for (const auto& st : m.streams) PackMap(p, kStreamFields, st);
        },
        [](const Reader& r, const char* k, Streams& m) {
          const msgpack::object& arr = r.Get(k);
          if (arr.type != msgpack::type::ARRAY)
            throw DecodeError(ErrorKind::kMalformed, "streams message: 'streams'");
          for (std::uint32_t i = 0; i < arr.via.array.size; ++i) {
            ViewerStream st;
            ReadFields(Reader(arr.via.array.ptr[i], "streams message: stream"), kStreamFields, st);
            m.streams.push_back(std::move(st));
          }
        }),
    Optional(
        "model_sha256", [](auto& p, const Streams& m) { PackValue(p, m.model_sha256); },
        [](const Reader& r, const char* k, Streams& m) { m.model_sha256 = r.Str(k); }));

struct Gateway {
  std::int64_t clock_ns = 0, dropped = 0;
};
constexpr auto kGatewayFields =
    std::make_tuple(Value<&Gateway::clock_ns>("clock_ns"), Value<&Gateway::dropped>("dropped"));

}  // namespace

ViewerSubscribe DecodeViewerRequest(std::span<const std::uint8_t> bytes) {
  if (bytes.size() > kMaxViewerMessageBytes) {
    throw DecodeError(ErrorKind::kOversized, "viewer request: " + std::to_string(bytes.size()) +
                                                 " bytes (at most " + std::to_string(kMaxViewerMessageBytes) +
                                                 ")");
  }
  const msgpack::object_handle h = Parse(bytes, "viewer request");
  return Guard([&] {
    const Reader r(h.get(), "viewer request");
    const std::string type = Header(r, "viewer request", true);
    if (type != "subscribe") {
      throw DecodeError(ErrorKind::kUnknownType, "viewer request: unknown type '" + type.substr(0, 32) + "'");
    }
    ViewerSubscribe s;
    ReadFields(r, kSubscribeFields, s);
    return s;
  });
}

std::string EncodeViewerSubscribe(const ViewerSubscribe& s, std::string_view type) {
  return EncodeMessage(type, kSubscribeFields, s);
}

std::string EncodeViewerStreams(const std::vector<ViewerStream>& streams, std::string_view model_sha256) {
  return EncodeMessage("streams", kStreamsFields, Streams{streams, std::string(model_sha256)});
}

std::vector<ViewerStream> DecodeViewerStreams(std::span<const std::uint8_t> bytes) {
  const msgpack::object_handle h = Parse(bytes, "streams message");
  return Guard([&] {
    const Reader r(h.get(), "streams message");
    if (Header(r, "streams message", false) != "streams")
      throw DecodeError(ErrorKind::kUnknownType, "not a streams message");
    Streams m;
    ReadFields(r, kStreamsFields, m);
    return m.streams;
  });
}

std::string EncodeViewerGateway(std::int64_t clock_ns, std::int64_t dropped) {
  return EncodeMessage("gateway", kGatewayFields, Gateway{clock_ns, dropped});
}

}  // namespace speechmesh::protocol
