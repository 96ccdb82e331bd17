// The control family (REQ/REP): requests (model, status, say) and the model, error and ok replies.
#include "protocol/messages.h"
#include "protocol/wire.h"

namespace speechmesh::protocol {
namespace {

using namespace wire;

constexpr std::tuple<> kNoFields;

constexpr auto kSayFields =
    std::make_tuple(Required(
                        "text", [](auto& p, const SayRequest& m) { PackValue(p, m.text); },
                        [](const Reader& r, const char* k, SayRequest& m) {
                          m.text = r.Str(k);
                          if (m.text.size() > kMaxTextLength) {
                            throw DecodeError(ErrorKind::kOversized,
                                              "say: text of " + std::to_string(m.text.size()) +
                                                  " bytes (at most " + std::to_string(kMaxTextLength) + ")");
                          }
                        }),
                    When(
                        "voice", [](const SayRequest& m) { return !m.voice.empty(); },
                        [](auto& p, const SayRequest& m) { PackValue(p, m.voice); },
                        [](const Reader& r, const char* k, SayRequest& m) {
                          m.voice = r.Str(k);
                          if (m.voice.size() > 64)
                            throw DecodeError(ErrorKind::kInvalid, "say: 'voice' is longer than 64 bytes");
                        }));

// Read in this order: the sizes of mean, basis and neutral follow from D and vertices above them.
constexpr auto kModelFields = std::make_tuple(
    Value<&ModelInfo::dim>("D"), Value<&ModelInfo::fps>("fps"),
    Required(
        "vertices", [](auto& p, const ModelInfo& m) { PackValue(p, m.vertices); },
        [](const Reader& r, const char* k, ModelInfo& m) {
          m.vertices = static_cast<int>(r.Int(k));
          if (m.dim <= 0 || m.vertices <= 0)
            throw DecodeError(ErrorKind::kInvalid, "model reply: empty model");
        }),
    Required(
        "mean", [](auto& p, const ModelInfo& m) { Bin(p, m.mean.data(), m.mean.size()); },
        [](const Reader& r, const char* k, ModelInfo& m) {
          m.mean = r.BinVec<float>(k, 3 * static_cast<std::size_t>(m.vertices));
        }),
    Required(
        "basis", [](auto& p, const ModelInfo& m) { Bin(p, m.basis.data(), m.basis.size()); },
        [](const Reader& r, const char* k, ModelInfo& m) {
          m.basis =
              r.BinVec<float>(k, 3 * static_cast<std::size_t>(m.vertices) * static_cast<std::size_t>(m.dim));
        }),
    Required(
        "faces",
        [](auto& p, const ModelInfo& m) {
          Bin(p, m.faces.empty() ? nullptr : m.faces.front().data(), 3 * m.faces.size());
        },
        [](const Reader& r, const char* k, ModelInfo& m) {
          const std::vector<int> f = r.BinVec<int>(k);
          if (f.size() % 3 != 0)
            throw DecodeError(ErrorKind::kMalformed, "model reply: 'faces' is not triangles");
          for (std::size_t i = 0; i < f.size(); i += 3) m.faces.push_back({f[i], f[i + 1], f[i + 2]});
        }),
    Required(
        "landmarks",
        [](auto& p, const ModelInfo& m) {
          p.pack_map(static_cast<std::uint32_t>(m.landmarks.size()));
          for (const auto& [name, v] : m.landmarks) {
            p.pack(name);
            p.pack(v);
          }
        },
        [](const Reader& r, const char* k, ModelInfo& m) {
          const msgpack::object& lm = r.Get(k);
          if (lm.type != msgpack::type::MAP)
            throw DecodeError(ErrorKind::kMalformed, "model reply: 'landmarks' is not a map");
          for (std::uint32_t i = 0; i < lm.via.map.size; ++i) {
            m.landmarks.emplace_back(lm.via.map.ptr[i].key.as<std::string>(),
                                     lm.via.map.ptr[i].val.as<int>());
          }
        }),
    Value<&ModelInfo::sha256>("sha256"), Value<&ModelInfo::feature_set>("feature_set"),
    Value<&ModelInfo::lookahead_ms>("lookahead_ms"),
    When(
        "live_latency_ms", [](const ModelInfo& m) { return m.live_latency_ms > 0.0; },
        [](auto& p, const ModelInfo& m) { p.pack(m.live_latency_ms); },
        [](const Reader& r, const char* k, ModelInfo& m) { m.live_latency_ms = r.Num(k); }),
    When(
        "neutral", [](const ModelInfo& m) { return !m.neutral.empty(); },
        [](auto& p, const ModelInfo& m) { Bin(p, m.neutral.data(), m.neutral.size()); },
        [](const Reader& r, const char* k, ModelInfo& m) {
          m.neutral = r.BinVec<float>(k, static_cast<std::size_t>(m.dim));
        }),
    When(
        "channels", [](const ModelInfo& m) { return !m.channels.empty(); },
        [](auto& p, const ModelInfo& m) { p.pack(m.channels); },
        [](const Reader& r, const char* k, ModelInfo& m) {
          m.channels = r.Convert<std::vector<std::string>>(k);
          if (m.channels.size() != static_cast<std::size_t>(m.vertices))
            throw DecodeError(ErrorKind::kInvalid,
                              "model reply: 'channels' names " + std::to_string(m.channels.size()) +
                                  " weights, the model has " + std::to_string(m.vertices) + " points");
        }));

constexpr auto kErrorFields = std::make_tuple(Value<&ReplyHeader::error>("error"));

struct Ok {
  std::string_view what;
};
constexpr auto kOkFields = std::make_tuple(Required(
    "what", [](auto& p, const Ok& m) { PackValue(p, m.what); }, [](const Reader&, const char*, Ok&) {}));

}  // namespace

ControlRequest DecodeControl(std::span<const std::uint8_t> bytes) {
  const msgpack::object_handle h = Parse(bytes, "control request");
  return Guard([&]() -> ControlRequest {
    const Reader r(h.get(), "control request");
    const std::string type = Header(r, "control request", true);
    if (type == "model") return ModelRequest{};
    if (type == "status") return StatusRequest{};
    if (type == "say") {
      SayRequest s;
      ReadFields(r, kSayFields, s);
      return s;
    }
    throw DecodeError(ErrorKind::kUnknownType, "control request: unknown type '" + type.substr(0, 32) + "'");
  });
}

std::string EncodeModelRequest() { return EncodeMessage("model", kNoFields, ModelRequest{}); }

std::string EncodeStatusRequest() { return EncodeMessage("status", kNoFields, StatusRequest{}); }

std::string EncodeSay(std::string_view text, std::string_view voice) {
  return EncodeMessage("say", kSayFields, SayRequest{std::string(text), std::string(voice)});
}

std::string EncodeModelReply(const ModelInfo& m) { return EncodeMessage("model", kModelFields, m); }

ModelInfo DecodeModelReply(std::span<const std::uint8_t> bytes) {
  const msgpack::object_handle h = Parse(bytes, "model reply");
  return Guard([&] {
    const Reader r(h.get(), "model reply");
    if (Header(r, "model reply", false) != "model")
      throw DecodeError(ErrorKind::kUnknownType, "not a model reply");
    ModelInfo m;
    ReadFields(r, kModelFields, m);
    return m;
  });
}

std::string EncodeError(std::string_view message) {
  return EncodeMessage("error", kErrorFields, ReplyHeader{"error", std::string(message)});
}

ReplyHeader DecodeReplyHeader(std::span<const std::uint8_t> bytes) {
  const msgpack::object_handle h = Parse(bytes, "reply");
  return Guard([&] {
    const Reader r(h.get(), "reply");
    ReplyHeader out;
    out.type = Header(r, "reply", false);
    if (out.type == "error") ReadFields(r, kErrorFields, out);
    return out;
  });
}

std::string EncodeOk(std::string_view what) { return EncodeMessage("ok", kOkFields, Ok{what}); }

}  // namespace speechmesh::protocol
