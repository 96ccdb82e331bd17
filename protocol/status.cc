// The status family: one stream's status (published on status.<stream>) and the daemon's (the reply to
// a status request, every stream's status inside).
#include "protocol/messages.h"
#include "protocol/wire.h"

namespace speechmesh::protocol {
namespace {

using namespace wire;
using S = StreamStatus;

constexpr auto kStreamFields = std::make_tuple(
    Value<&S::stream>("stream"), Value<&S::source>("source"), Value<&S::frames>("frames"),
    Value<&S::overruns>("overruns"), Value<&S::degraded>("degraded"), Value<&S::dropped>("dropped"),
    Value<&S::protocol_errors>("protocol_errors"), Value<&S::labels_rejected>("labels_rejected"),
    Value<&S::device_errors>("device_errors"), Value<&S::voice_dropped>("voice_dropped", true),
    Value<&S::t_media>("t_media"),
    Nested("latency_us", std::make_tuple(Value<&S::latency_p50_us>("p50"), Value<&S::latency_p99_us>("p99"),
                                         Value<&S::latency_max_us>("max"))),
    Value<&S::active>("active"),
    // Absent from daemons before the end-to-end latency and the recogniser.
    Nested("e2e_latency_ms",
           std::make_tuple(Value<&S::e2e_p50_ms>("p50"), Value<&S::e2e_p99_ms>("p99"),
                           Value<&S::e2e_max_ms>("max")),
           true),
    Value<&S::labels>("labels", true),
    Nested("recognizer",
           std::make_tuple(Value<&S::recognizer_lag_p50_ms>("lag_p50_ms"),
                           Value<&S::recognizer_lag_p99_ms>("lag_p99_ms"), Value<&S::recognizer_rtf>("rtf"),
                           Value<&S::recognizer_dropped>("dropped")),
           true));

using D = DaemonStatus;

constexpr auto kDaemonFields = std::make_tuple(
    Value<&D::version>("version"), Value<&D::model_sha256>("model_sha256"), Value<&D::uptime_s>("uptime_s"),
    Value<&D::protocol_errors>("protocol_errors"), Value<&D::reloads>("reloads"),
    Value<&D::reload_failures>("reload_failures"),
    // Absent from daemons before the capacity work.
    Value<&D::streams_refused>("streams_refused", true), Value<&D::capacity>("capacity", true),
    Value<&D::frame_cost_us>("frame_cost_us", true), Value<&D::spare_streams>("spare_streams", true),
    // Absent from daemons before admission by measured load.
    Value<&D::capacity_estimate>("capacity_estimate", true), Value<&D::admission>("admission", true),
    Value<&D::streams_shed>("streams_shed", true),
    Optional(
        "inference_load", [](auto& p, const D& s) { p.pack(s.inference_load); },
        [](const Reader& r, const char* k, D& s) {
          const msgpack::object& load = r.Get(k);
          if (load.type != msgpack::type::ARRAY || load.via.array.size > 1024) {
            throw DecodeError(ErrorKind::kMalformed,
                              "status reply: 'inference_load' is not an array of numbers");
          }
          for (std::uint32_t i = 0; i < load.via.array.size; ++i) {
            double v = 0.0;
            if (!NumberOf(load.via.array.ptr[i], &v))
              throw DecodeError(ErrorKind::kMalformed,
                                "status reply: 'inference_load' is not an array of numbers");
            s.inference_load.push_back(v);
          }
        }),
    When(
        "live_latency_ms", [](const D& s) { return s.live_latency_ms > 0.0; },
        [](auto& p, const D& s) { p.pack(s.live_latency_ms); },
        [](const Reader& r, const char* k, D& s) { s.live_latency_ms = r.Num(k); }),
    // A proxy's: the daemons behind it.
    When(
        "daemons", [](const D& s) { return s.daemons > 0; }, [](auto& p, const D& s) { p.pack(s.daemons); },
        [](const Reader& r, const char* k, D& s) { s.daemons = r.Int(k); }),
    When(
        "daemons_up", [](const D& s) { return s.daemons > 0; },
        [](auto& p, const D& s) { p.pack(s.daemons_up); },
        [](const Reader& r, const char* k, D& s) { s.daemons_up = r.Int(k); }),
    Required(
        "streams",
        [](auto& p, const D& s) {
          p.pack_array(static_cast<std::uint32_t>(s.streams.size()));
          for (const auto& st : s.streams) PackMap(p, kStreamFields, st);
        },
        [](const Reader& r, const char* k, D& s) {
          const msgpack::object& arr = r.Get(k);
          if (arr.type != msgpack::type::ARRAY)
            throw DecodeError(ErrorKind::kMalformed, "status reply: 'streams'");
          for (std::uint32_t i = 0; i < arr.via.array.size; ++i) {
            StreamStatus st;
            ReadFields(Reader(arr.via.array.ptr[i], "status reply: stream"), kStreamFields, st);
            s.streams.push_back(std::move(st));
          }
        }));

}  // namespace

std::string EncodeStreamStatus(const StreamStatus& s) { return EncodeMessage("status", kStreamFields, s); }

std::span<const char> EncodeStreamStatus(const StreamStatus& s, MsgBuffer* out) {
  out->clear();
  msgpack::packer<MsgBuffer> p(*out);
  PackMessage(p, "status", kStreamFields, s);
  return out->view();
}

StreamStatus DecodeStreamStatus(std::span<const std::uint8_t> bytes) {
  const msgpack::object_handle h = Parse(bytes, "status");
  return Guard([&] {
    const Reader r(h.get(), "status");
    Header(r, "status", false);
    StreamStatus s;
    ReadFields(r, kStreamFields, s);
    return s;
  });
}

std::string EncodeDaemonStatus(const DaemonStatus& s) { return EncodeMessage("status", kDaemonFields, s); }

DaemonStatus DecodeDaemonStatus(std::span<const std::uint8_t> bytes) {
  const msgpack::object_handle h = Parse(bytes, "status reply");
  return Guard([&] {
    const Reader r(h.get(), "status reply");
    if (Header(r, "status reply", false) != "status")
      throw DecodeError(ErrorKind::kUnknownType, "not a status reply");
    DaemonStatus s;
    ReadFields(r, kDaemonFields, s);
    return s;
  });
}

}  // namespace speechmesh::protocol
