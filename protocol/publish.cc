// The publish family (PUB: the daemon -> clients): frames, refusals, and their topics.
#include "protocol/messages.h"
#include "protocol/wire.h"

namespace speechmesh::protocol {
namespace {

using namespace wire;

// What FrameEncoder packs: a FrameMsg whose strings and coefficients are borrowed.
struct FrameView {
  std::string_view stream;
  std::int64_t seq = 0;
  double t_media = 0.0;
  std::int64_t t_capture_ns = 0;
  std::int64_t t_publish_ns = 0;
  bool degraded = false;
  float closure = 0.0f;
  std::string_view phone;
  std::span<const float> coeffs;
};

constexpr auto kFrameFields = std::make_tuple(
    Required(
        "stream", [](auto& p, const auto& m) { PackValue(p, m.stream); },
        [](const Reader& r, const char* k, auto& m) { m.stream = r.Str(k); }),
    Required(
        "seq", [](auto& p, const auto& m) { PackValue(p, m.seq); },
        [](const Reader& r, const char* k, auto& m) { m.seq = r.Int(k); }),
    Required(
        "t_media", [](auto& p, const auto& m) { PackValue(p, m.t_media); },
        [](const Reader& r, const char* k, auto& m) { m.t_media = r.Num(k); }),
    Required(
        "t_capture_ns", [](auto& p, const auto& m) { PackValue(p, m.t_capture_ns); },
        [](const Reader& r, const char* k, auto& m) { m.t_capture_ns = r.Int(k); }),
    Required(
        "t_publish_ns", [](auto& p, const auto& m) { PackValue(p, m.t_publish_ns); },
        [](const Reader& r, const char* k, auto& m) { m.t_publish_ns = r.Int(k); }),
    Optional(
        "degraded", [](auto& p, const auto& m) { PackValue(p, m.degraded); },
        [](const Reader& r, const char* k, auto& m) { m.degraded = r.Convert<bool>(k); }),
    Optional(
        "closure", [](auto& p, const auto& m) { PackValue(p, m.closure); },
        [](const Reader& r, const char* k, auto& m) {
          const double w = r.Num(k);
          if (!(w >= 0.0 && w <= 1.0))
            throw DecodeError(ErrorKind::kInvalid, "frame: 'closure' is not in [0, 1]");
          m.closure = static_cast<float>(w);
        }),
    When(
        "phone", [](const auto& m) { return !m.phone.empty(); },
        [](auto& p, const auto& m) { PackValue(p, m.phone); },
        [](const Reader& r, const char* k, auto& m) {
          m.phone = r.Str(k);
          if (m.phone.empty() || m.phone.size() > 32)
            throw DecodeError(ErrorKind::kInvalid, "frame: 'phone' must be a phoneme name of 1 to 32 bytes");
        }),
    Required(
        "coeffs",
        [](auto& p, const auto& m) {
          p.pack_array(static_cast<std::uint32_t>(m.coeffs.size()));
          for (float c : m.coeffs) p.pack_float(c);
        },
        [](const Reader& r, const char* k, auto& m) { m.coeffs = r.Convert<std::vector<float>>(k); }));

struct RefusedView {
  std::string_view stream, reason;
};

constexpr auto kRefusedFields =
    std::make_tuple(Required(
                        "stream", [](auto& p, const auto& m) { PackValue(p, m.stream); },
                        [](const Reader& r, const char*, auto& m) { m.stream = StreamField(r, "refused"); }),
                    Required(
                        "reason", [](auto& p, const auto& m) { PackValue(p, m.reason); },
                        [](const Reader& r, const char* k, auto& m) { m.reason = r.Str(k); }));

std::string Topic(std::string_view prefix, std::string_view stream) {
  std::string t(prefix);
  t.append(stream);
  return t;
}

}  // namespace

std::span<const char> FrameEncoder::Encode(std::string_view stream, std::int64_t seq, double t_media,
                                           std::int64_t t_capture_ns, std::int64_t t_publish_ns,
                                           bool degraded, std::span<const float> coeffs, float closure,
                                           std::string_view phone) {
  buf_.clear();
  msgpack::packer<MsgBuffer> p(buf_);
  PackMessage(p, "frame", kFrameFields,
              FrameView{stream, seq, t_media, t_capture_ns, t_publish_ns, degraded, closure, phone, coeffs});
  return buf_.view();
}

FrameMsg DecodeFrame(std::span<const std::uint8_t> bytes) {
  const msgpack::object_handle h = Parse(bytes, "frame");
  return Guard([&] {
    const Reader r(h.get(), "frame");
    if (Header(r, "frame", false) != "frame") throw DecodeError(ErrorKind::kUnknownType, "not a frame");
    FrameMsg f;
    ReadFields(r, kFrameFields, f);
    return f;
  });
}

std::string FrameTopic(std::string_view stream) { return Topic("frame.", stream); }

std::string StatusTopic(std::string_view stream) { return Topic("status.", stream); }

std::string RefusedTopic(std::string_view stream) { return Topic(kRefusedTopicPrefix, stream); }

std::span<const char> EncodeRefused(std::string_view stream, std::string_view reason, MsgBuffer* out) {
  out->clear();
  msgpack::packer<MsgBuffer> p(*out);
  PackMessage(p, "refused", kRefusedFields, RefusedView{stream, reason});
  return out->view();
}

RefusedMsg DecodeRefused(std::span<const std::uint8_t> bytes) {
  const msgpack::object_handle h = Parse(bytes, "refused");
  return Guard([&] {
    const Reader r(h.get(), "refused");
    if (const std::string type = Header(r, "refused", false); type != "refused") {
      throw DecodeError(ErrorKind::kInvalid, "refused: type is '" + type + "', not 'refused'");
    }
    RefusedMsg m;
    ReadFields(r, kRefusedFields, m);
    return m;
  });
}

}  // namespace speechmesh::protocol
