// The ingest family (PULL: a producer -> the daemon): audio, phonemes, end.
#include <cmath>
#include <cstring>

#include "protocol/messages.h"
#include "protocol/wire.h"

namespace speechmesh::protocol {
namespace {

using namespace wire;

// What EncodeAudio packs: an AudioMsg whose samples are borrowed.
struct AudioView {
  std::string_view stream;
  int sample_rate = 0;
  std::int64_t seq = 0;
  std::span<const std::int16_t> pcm;
  double t0 = -1.0;
};
// What DecodeIngest reads into: an AudioMsg and its bound on samples.
struct AudioIn : AudioMsg {
  std::size_t max_pcm_samples = 0;
};

constexpr auto kAudioFields = std::make_tuple(
    Required(
        "stream", [](auto& p, const auto& m) { PackValue(p, m.stream); },
        [](const Reader& r, const char*, auto& m) { m.stream = StreamField(r, "audio"); }),
    Required(
        "sample_rate", [](auto& p, const auto& m) { PackValue(p, m.sample_rate); },
        [](const Reader& r, const char* k, auto& m) {
          const std::int64_t rate = r.Int(k);
          if (rate < 8000 || rate > 192000) {
            throw DecodeError(ErrorKind::kInvalid,
                              "audio: 'sample_rate' " + std::to_string(rate) + " Hz is outside 8000..192000");
          }
          m.sample_rate = static_cast<int>(rate);
        }),
    Required(
        "seq", [](auto& p, const auto& m) { PackValue(p, m.seq); },
        [](const Reader& r, const char* k, auto& m) {
          m.seq = r.Int(k);
          if (m.seq < 0) throw DecodeError(ErrorKind::kInvalid, "audio: 'seq' must be >= 0");
        }),
    Required(
        "pcm", [](auto& p, const auto& m) { Bin(p, m.pcm.data(), m.pcm.size()); },
        [](const Reader& r, const char* k, auto& m) {
          const msgpack::object& pcm = r.Get(k);
          if (pcm.type != msgpack::type::BIN)
            throw DecodeError(ErrorKind::kMalformed, "audio: 'pcm' is not binary");
          if (pcm.via.bin.size % 2 != 0) {
            throw DecodeError(ErrorKind::kMalformed,
                              "audio: 'pcm' has an odd number of bytes (s16le expected)");
          }
          if (pcm.via.bin.size / 2 > m.max_pcm_samples) {
            throw DecodeError(ErrorKind::kOversized, "audio: " + std::to_string(pcm.via.bin.size / 2) +
                                                         " samples in one chunk (at most " +
                                                         std::to_string(m.max_pcm_samples) + ")");
          }
          m.pcm.resize(pcm.via.bin.size / 2);
          // s16le on the wire; this code assumes a little-endian host, as Debian's amd64 and arm64 are.
          if (!m.pcm.empty()) std::memcpy(m.pcm.data(), pcm.via.bin.ptr, pcm.via.bin.size);
        }),
    When(
        "t0", [](const auto& m) { return m.t0 >= 0.0; }, [](auto& p, const auto& m) { PackValue(p, m.t0); },
        [](const Reader& r, const char* k, auto& m) { m.t0 = FiniteTime(r, k, "audio"); }));

constexpr auto kPhonemesFields = std::make_tuple(
    Required(
        "stream", [](auto& p, const PhonemesMsg& m) { PackValue(p, m.stream); },
        [](const Reader& r, const char*, PhonemesMsg& m) { m.stream = StreamField(r, "phonemes"); }),
    Required(
        "events",
        [](auto& p, const PhonemesMsg& m) {
          p.pack_array(static_cast<std::uint32_t>(m.events.size()));
          for (const auto& e : m.events) {
            p.pack_array(3);
            p.pack(e.phoneme);
            p.pack(e.start);
            p.pack(e.end);
          }
        },
        [](const Reader& r, const char* k, PhonemesMsg& m) {
          const msgpack::object& ev = r.Get(k);
          if (ev.type != msgpack::type::ARRAY)
            throw DecodeError(ErrorKind::kMalformed, "phonemes: 'events' is not an array");
          if (ev.via.array.size > kMaxPhonemeEvents) {
            throw DecodeError(ErrorKind::kOversized, "phonemes: " + std::to_string(ev.via.array.size) +
                                                         " events in one message (at most " +
                                                         std::to_string(kMaxPhonemeEvents) + ")");
          }
          m.events.reserve(ev.via.array.size);
          for (std::uint32_t i = 0; i < ev.via.array.size; ++i) {
            const msgpack::object& e = ev.via.array.ptr[i];
            const std::string where = "phonemes: event " + std::to_string(i);
            if (e.type != msgpack::type::ARRAY || e.via.array.size != 3 ||
                e.via.array.ptr[0].type != msgpack::type::STR) {
              throw DecodeError(ErrorKind::kMalformed, where + " is not [phoneme, start, end]");
            }
            PhonemeEventMsg pe;
            pe.phoneme = e.via.array.ptr[0].as<std::string>();
            auto time = [&](const msgpack::object& o) {
              double v = 0.0;
              if (!NumberOf(o, &v))
                throw DecodeError(ErrorKind::kMalformed, where + ": start and end must be numbers");
              if (!std::isfinite(v) || v > 1e7)
                throw DecodeError(ErrorKind::kInvalid, where + ": time out of range");
              return v;
            };
            pe.start = time(e.via.array.ptr[1]);
            pe.end = time(e.via.array.ptr[2]);
            if (pe.end < pe.start) throw DecodeError(ErrorKind::kInvalid, where + ": ends before it starts");
            m.events.push_back(std::move(pe));
          }
        }),
    When(
        "watermark", [](const PhonemesMsg& m) { return m.watermark >= 0.0; },
        [](auto& p, const PhonemesMsg& m) { PackValue(p, m.watermark); },
        [](const Reader& r, const char* k, PhonemesMsg& m) { m.watermark = FiniteTime(r, k, "phonemes"); }));

constexpr auto kEndFields = std::make_tuple(Required(
    "stream", [](auto& p, const EndMsg& m) { PackValue(p, m.stream); },
    [](const Reader& r, const char*, EndMsg& m) { m.stream = StreamField(r, "end"); }));

}  // namespace

IngestMsg DecodeIngest(std::span<const std::uint8_t> bytes, std::size_t max_pcm_samples) {
  const msgpack::object_handle h = Parse(bytes, "ingest message");
  return Guard([&]() -> IngestMsg {
    const Reader r(h.get(), "ingest message");
    const std::string type = Header(r, "ingest message", false);
    if (type == "audio") {
      AudioIn m;
      m.max_pcm_samples = max_pcm_samples;
      ReadFields(r, kAudioFields, m);
      return static_cast<AudioMsg&&>(std::move(m));
    }
    if (type == "phonemes") {
      PhonemesMsg m;
      ReadFields(r, kPhonemesFields, m);
      return m;
    }
    if (type == "end") {
      EndMsg m;
      ReadFields(r, kEndFields, m);
      return m;
    }
    throw DecodeError(ErrorKind::kUnknownType, "ingest message: unknown type '" + type.substr(0, 32) + "'");
  });
}

std::string EncodeAudio(std::string_view stream, int sample_rate, std::int64_t seq,
                        std::span<const std::int16_t> pcm, double t0) {
  return EncodeMessage("audio", kAudioFields, AudioView{stream, sample_rate, seq, pcm, t0});
}

std::string EncodeAudio(const AudioMsg& m) {
  return EncodeAudio(m.stream, m.sample_rate, m.seq, m.pcm, m.t0);
}

std::string EncodePhonemes(const PhonemesMsg& m) { return EncodeMessage("phonemes", kPhonemesFields, m); }

std::string EncodeEnd(std::string_view stream) {
  return EncodeMessage("end", kEndFields, EndMsg{std::string(stream)});
}

}  // namespace speechmesh::protocol
