#include "protocol/messages.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <msgpack.hpp>

#include "core/base/error.h"
#include "core/base/msgpack_map.h"

namespace speechmesh::protocol {
namespace {

using msgpack_map::Bin;
using msgpack_map::Key;
using msgpack_map::Reader;
using Packer = msgpack::packer<msgpack::sbuffer>;

// Bounds on what one message may hold: no array, map or string beyond these is even built.
// (and none may claim more elements than the message has bytes).
msgpack::unpack_limit Limits(std::size_t size) {
  const auto n = static_cast<std::size_t>(std::min<std::size_t>(size, 1u << 26));
  return msgpack::unpack_limit(/*array=*/std::min<std::size_t>(n, 1u << 20), /*map=*/64,
                               /*str=*/std::min<std::size_t>(n, 1u << 16), /*bin=*/n, /*ext=*/0, /*depth=*/8);
}

msgpack::object_handle Parse(std::span<const std::uint8_t> bytes, const char* what) {
  if (bytes.empty()) throw DecodeError(ErrorKind::kMalformed, std::string(what) + ": empty message");
  std::size_t off = 0;
  bool referenced = false;
  msgpack::object_handle h;
  try {
    h = msgpack::unpack(reinterpret_cast<const char*>(bytes.data()), bytes.size(), off, referenced, nullptr,
                        nullptr, Limits(bytes.size()));
  } catch (const msgpack::size_overflow& e) {
    throw DecodeError(ErrorKind::kOversized, std::string(what) + ": a field is too large (" + e.what() + ")");
  } catch (const std::exception& e) {
    throw DecodeError(ErrorKind::kMalformed, std::string(what) + ": not msgpack (" + e.what() + ")");
  }
  if (off != bytes.size()) {
    throw DecodeError(ErrorKind::kMalformed, std::string(what) + ": " + std::to_string(bytes.size() - off) +
                                                 " bytes after the message");
  }
  if (h.get().type != msgpack::type::MAP) {
    throw DecodeError(ErrorKind::kMalformed, std::string(what) + ": not a map");
  }
  return h;
}

// The version and type of a message; `version_optional` lets control requests leave "v" out.
std::string Header(const Reader& r, const char* what, bool version_optional) {
  if (r.Has("v") || !version_optional) {
    const std::int64_t v = r.Int("v");
    if (v != kVersion) {
      throw DecodeError(ErrorKind::kVersion, std::string(what) + ": protocol version " + std::to_string(v) +
                                                 " (this daemon speaks 1)");
    }
  }
  return r.Str("type");
}

template <typename F>
auto Guard(const char* what, F&& f) {
  try {
    return f();
  } catch (const DecodeError&) {
    throw;
  } catch (const std::exception& e) {
    throw DecodeError(ErrorKind::kMalformed, std::string(e.what()));
  }
  (void)what;
}

std::string StreamField(const Reader& r, const char* what) {
  std::string s = r.Str("stream");
  if (!ValidStreamId(s)) {
    throw DecodeError(ErrorKind::kInvalid,
                      std::string(what) + ": 'stream' must be 1-64 characters of A-Z a-z 0-9 _ . - (got " +
                          std::to_string(s.size()) + " characters)");
  }
  return s;
}

double FiniteTime(const Reader& r, const char* key, const char* what) {
  const double t = r.Num(key);
  if (!std::isfinite(t) || t < 0.0 || t > 1e7) {
    throw DecodeError(ErrorKind::kInvalid,
                      std::string(what) + ": '" + key + "' must be a time in seconds >= 0");
  }
  return t;
}

void PackHeader(Packer& p, std::uint32_t fields, std::string_view type) {
  p.pack_map(fields + 2);
  Key(p, "v");
  p.pack(kVersion);
  Key(p, "type");
  p.pack(std::string(type));
}

std::string Done(const msgpack::sbuffer& b) { return {b.data(), b.size()}; }

}  // namespace

std::string_view ErrorKindName(ErrorKind kind) {
  switch (kind) {
    case ErrorKind::kMalformed:
      return "malformed";
    case ErrorKind::kVersion:
      return "version";
    case ErrorKind::kUnknownType:
      return "unknown-type";
    case ErrorKind::kOversized:
      return "oversized";
    case ErrorKind::kInvalid:
      return "invalid";
  }
  return "?";
}

bool ValidStreamId(std::string_view id) {
  if (id.empty() || id.size() > kMaxStreamIdLength) return false;
  for (char c : id) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' ||
                    c == '.' || c == '-';
    if (!ok) return false;
  }
  return true;
}

IngestMsg DecodeIngest(std::span<const std::uint8_t> bytes, std::size_t max_pcm_samples) {
  const msgpack::object_handle h = Parse(bytes, "ingest message");
  return Guard("ingest message", [&]() -> IngestMsg {
    const Reader r(h.get(), "ingest message");
    const std::string type = Header(r, "ingest message", false);
    if (type == "audio") {
      AudioMsg m;
      m.stream = StreamField(r, "audio");
      const std::int64_t rate = r.Int("sample_rate");
      if (rate < 8000 || rate > 192000) {
        throw DecodeError(ErrorKind::kInvalid,
                          "audio: 'sample_rate' " + std::to_string(rate) + " Hz is outside 8000..192000");
      }
      m.sample_rate = static_cast<int>(rate);
      m.seq = r.Int("seq");
      if (m.seq < 0) throw DecodeError(ErrorKind::kInvalid, "audio: 'seq' must be >= 0");
      const msgpack::object& pcm = r.Get("pcm");
      if (pcm.type != msgpack::type::BIN)
        throw DecodeError(ErrorKind::kMalformed, "audio: 'pcm' is not binary");
      if (pcm.via.bin.size % 2 != 0) {
        throw DecodeError(ErrorKind::kMalformed, "audio: 'pcm' has an odd number of bytes (s16le expected)");
      }
      if (pcm.via.bin.size / 2 > max_pcm_samples) {
        throw DecodeError(ErrorKind::kOversized, "audio: " + std::to_string(pcm.via.bin.size / 2) +
                                                     " samples in one chunk (at most " +
                                                     std::to_string(max_pcm_samples) + ")");
      }
      m.pcm.resize(pcm.via.bin.size / 2);
      // s16le on the wire; this code assumes a little-endian host, as Debian's amd64 and arm64 are.
      if (!m.pcm.empty()) std::memcpy(m.pcm.data(), pcm.via.bin.ptr, pcm.via.bin.size);
      if (r.Has("t0")) m.t0 = FiniteTime(r, "t0", "audio");
      return m;
    }
    if (type == "phonemes") {
      PhonemesMsg m;
      m.stream = StreamField(r, "phonemes");
      const msgpack::object& ev = r.Get("events");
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
        auto num = [&](const msgpack::object& o) {
          double v = 0.0;
          if (o.type == msgpack::type::FLOAT32 || o.type == msgpack::type::FLOAT64) {
            v = o.via.f64;
          } else if (o.type == msgpack::type::POSITIVE_INTEGER) {
            v = static_cast<double>(o.via.u64);
          } else {
            throw DecodeError(ErrorKind::kMalformed, where + ": start and end must be numbers");
          }
          if (!std::isfinite(v) || v > 1e7)
            throw DecodeError(ErrorKind::kInvalid, where + ": time out of range");
          return v;
        };
        pe.start = num(e.via.array.ptr[1]);
        pe.end = num(e.via.array.ptr[2]);
        if (pe.end < pe.start) throw DecodeError(ErrorKind::kInvalid, where + ": ends before it starts");
        m.events.push_back(std::move(pe));
      }
      if (r.Has("watermark")) m.watermark = FiniteTime(r, "watermark", "phonemes");
      return m;
    }
    if (type == "end") return EndMsg{StreamField(r, "end")};
    throw DecodeError(ErrorKind::kUnknownType, "ingest message: unknown type '" + type.substr(0, 32) + "'");
  });
}

std::string EncodeAudio(std::string_view stream, int sample_rate, std::int64_t seq,
                        std::span<const std::int16_t> pcm, double t0) {
  msgpack::sbuffer b;
  Packer p(b);
  PackHeader(p, t0 >= 0.0 ? 5 : 4, "audio");
  Key(p, "stream");
  p.pack(std::string(stream));
  Key(p, "sample_rate");
  p.pack(sample_rate);
  Key(p, "seq");
  p.pack(seq);
  Key(p, "pcm");
  Bin(p, pcm.data(), pcm.size());
  if (t0 >= 0.0) {
    Key(p, "t0");
    p.pack(t0);
  }
  return Done(b);
}

std::string EncodeAudio(const AudioMsg& m) {
  return EncodeAudio(m.stream, m.sample_rate, m.seq, m.pcm, m.t0);
}

std::string EncodePhonemes(const PhonemesMsg& m) {
  msgpack::sbuffer b;
  Packer p(b);
  PackHeader(p, m.watermark >= 0.0 ? 3 : 2, "phonemes");
  Key(p, "stream");
  p.pack(m.stream);
  Key(p, "events");
  p.pack_array(static_cast<std::uint32_t>(m.events.size()));
  for (const auto& e : m.events) {
    p.pack_array(3);
    p.pack(e.phoneme);
    p.pack(e.start);
    p.pack(e.end);
  }
  if (m.watermark >= 0.0) {
    Key(p, "watermark");
    p.pack(m.watermark);
  }
  return Done(b);
}

std::string EncodeEnd(std::string_view stream) {
  msgpack::sbuffer b;
  Packer p(b);
  PackHeader(p, 1, "end");
  Key(p, "stream");
  p.pack(std::string(stream));
  return Done(b);
}

ControlRequest DecodeControl(std::span<const std::uint8_t> bytes) {
  const msgpack::object_handle h = Parse(bytes, "control request");
  return Guard("control request", [&]() -> ControlRequest {
    const Reader r(h.get(), "control request");
    const std::string type = Header(r, "control request", true);
    if (type == "model") return ModelRequest{};
    if (type == "status") return StatusRequest{};
    if (type == "say") {
      SayRequest s;
      s.text = r.Str("text");
      if (s.text.size() > kMaxTextLength) {
        throw DecodeError(ErrorKind::kOversized, "say: text of " + std::to_string(s.text.size()) +
                                                     " bytes (at most " + std::to_string(kMaxTextLength) +
                                                     ")");
      }
      if (r.Has("voice")) s.voice = r.Str("voice");
      if (s.voice.size() > 64) throw DecodeError(ErrorKind::kInvalid, "say: 'voice' is longer than 64 bytes");
      return s;
    }
    throw DecodeError(ErrorKind::kUnknownType, "control request: unknown type '" + type.substr(0, 32) + "'");
  });
}

std::string EncodeModelRequest() {
  msgpack::sbuffer b;
  Packer p(b);
  PackHeader(p, 0, "model");
  return Done(b);
}

std::string EncodeStatusRequest() {
  msgpack::sbuffer b;
  Packer p(b);
  PackHeader(p, 0, "status");
  return Done(b);
}

std::string EncodeSay(std::string_view text, std::string_view voice) {
  msgpack::sbuffer b;
  Packer p(b);
  PackHeader(p, voice.empty() ? 1 : 2, "say");
  Key(p, "text");
  p.pack(std::string(text));
  if (!voice.empty()) {
    Key(p, "voice");
    p.pack(std::string(voice));
  }
  return Done(b);
}

std::string EncodeModelReply(const ModelInfo& m) {
  msgpack::sbuffer b;
  Packer p(b);
  PackHeader(p, (m.neutral.empty() ? 10 : 11) + (m.channels.empty() ? 0 : 1), "model");
  Key(p, "D");
  p.pack(m.dim);
  Key(p, "fps");
  p.pack(m.fps);
  Key(p, "vertices");
  p.pack(m.vertices);
  Key(p, "mean");
  Bin(p, m.mean.data(), m.mean.size());
  Key(p, "basis");
  Bin(p, m.basis.data(), m.basis.size());
  Key(p, "faces");
  Bin(p, m.faces.empty() ? nullptr : m.faces.front().data(), 3 * m.faces.size());
  Key(p, "landmarks");
  p.pack_map(static_cast<std::uint32_t>(m.landmarks.size()));
  for (const auto& [name, v] : m.landmarks) {
    p.pack(name);
    p.pack(v);
  }
  Key(p, "sha256");
  p.pack(m.sha256);
  Key(p, "feature_set");
  p.pack(m.feature_set);
  Key(p, "lookahead_ms");
  p.pack(m.lookahead_ms);
  if (!m.neutral.empty()) {
    Key(p, "neutral");
    Bin(p, m.neutral.data(), m.neutral.size());
  }
  if (!m.channels.empty()) {
    Key(p, "channels");
    p.pack(m.channels);
  }
  return Done(b);
}

ModelInfo DecodeModelReply(std::span<const std::uint8_t> bytes) {
  const msgpack::object_handle h = Parse(bytes, "model reply");
  return Guard("model reply", [&] {
    const Reader r(h.get(), "model reply");
    if (Header(r, "model reply", false) != "model")
      throw DecodeError(ErrorKind::kUnknownType, "not a model reply");
    ModelInfo m;
    m.dim = static_cast<int>(r.Int("D"));
    m.fps = r.Num("fps");
    m.vertices = static_cast<int>(r.Int("vertices"));
    if (m.dim <= 0 || m.vertices <= 0) throw DecodeError(ErrorKind::kInvalid, "model reply: empty model");
    m.mean = r.BinVec<float>("mean", 3 * static_cast<std::size_t>(m.vertices));
    m.basis =
        r.BinVec<float>("basis", 3 * static_cast<std::size_t>(m.vertices) * static_cast<std::size_t>(m.dim));
    const std::vector<int> f = r.BinVec<int>("faces");
    if (f.size() % 3 != 0) throw DecodeError(ErrorKind::kMalformed, "model reply: 'faces' is not triangles");
    for (std::size_t i = 0; i < f.size(); i += 3) m.faces.push_back({f[i], f[i + 1], f[i + 2]});
    const msgpack::object& lm = r.Get("landmarks");
    if (lm.type != msgpack::type::MAP)
      throw DecodeError(ErrorKind::kMalformed, "model reply: 'landmarks' is not a map");
    for (std::uint32_t i = 0; i < lm.via.map.size; ++i) {
      m.landmarks.emplace_back(lm.via.map.ptr[i].key.as<std::string>(), lm.via.map.ptr[i].val.as<int>());
    }
    m.sha256 = r.Str("sha256");
    m.feature_set = r.Str("feature_set");
    m.lookahead_ms = r.Num("lookahead_ms");
    if (r.Has("neutral")) m.neutral = r.BinVec<float>("neutral", static_cast<std::size_t>(m.dim));
    if (r.Has("channels")) {
      m.channels = r.Convert<std::vector<std::string>>("channels");
      if (m.channels.size() != static_cast<std::size_t>(m.vertices))
        throw DecodeError(ErrorKind::kInvalid,
                          "model reply: 'channels' names " + std::to_string(m.channels.size()) +
                              " weights, the model has " + std::to_string(m.vertices) + " points");
    }
    return m;
  });
}

std::string EncodeError(std::string_view message) {
  msgpack::sbuffer b;
  Packer p(b);
  PackHeader(p, 1, "error");
  Key(p, "error");
  p.pack(std::string(message));
  return Done(b);
}

ReplyHeader DecodeReplyHeader(std::span<const std::uint8_t> bytes) {
  const msgpack::object_handle h = Parse(bytes, "reply");
  return Guard("reply", [&] {
    const Reader r(h.get(), "reply");
    ReplyHeader out;
    out.type = Header(r, "reply", false);
    if (out.type == "error") out.error = r.Str("error");
    return out;
  });
}

std::string EncodeOk(std::string_view what) {
  msgpack::sbuffer b;
  Packer p(b);
  PackHeader(p, 1, "ok");
  Key(p, "what");
  p.pack(std::string(what));
  return Done(b);
}

void MsgBuffer::write(const char* data, std::size_t n) {
  if (n == 0) return;
  if (size_ + n > buf_.size()) buf_.resize(std::max(2 * buf_.size(), size_ + n));
  std::memcpy(buf_.data() + size_, data, n);
  size_ += n;
}

std::span<const char> FrameEncoder::Encode(std::string_view stream, std::int64_t seq, double t_media,
                                           std::int64_t t_capture_ns, std::int64_t t_publish_ns,
                                           bool degraded, std::span<const float> coeffs, float closure,
                                           std::string_view phone) {
  buf_.clear();
  msgpack::packer<MsgBuffer> p(buf_);
  p.pack_map(phone.empty() ? 10 : 11);
  Key(p, "v");
  p.pack(kVersion);
  Key(p, "type");
  Key(p, "frame");  // a str, like a key
  Key(p, "stream");
  Key(p, stream);
  Key(p, "seq");
  p.pack(seq);
  Key(p, "t_media");
  p.pack(t_media);
  Key(p, "t_capture_ns");
  p.pack(t_capture_ns);
  Key(p, "t_publish_ns");
  p.pack(t_publish_ns);
  Key(p, "degraded");
  p.pack(degraded);
  Key(p, "closure");
  p.pack_float(closure);
  if (!phone.empty()) {
    Key(p, "phone");
    Key(p, phone);  // a str, like a key
  }
  Key(p, "coeffs");
  p.pack_array(static_cast<std::uint32_t>(coeffs.size()));
  for (float c : coeffs) p.pack_float(c);
  return buf_.view();
}

FrameMsg DecodeFrame(std::span<const std::uint8_t> bytes) {
  const msgpack::object_handle h = Parse(bytes, "frame");
  return Guard("frame", [&] {
    const Reader r(h.get(), "frame");
    if (Header(r, "frame", false) != "frame") throw DecodeError(ErrorKind::kUnknownType, "not a frame");
    FrameMsg f;
    f.stream = r.Str("stream");
    f.seq = r.Int("seq");
    f.t_media = r.Num("t_media");
    f.t_capture_ns = r.Int("t_capture_ns");
    f.t_publish_ns = r.Int("t_publish_ns");
    if (r.Has("degraded")) f.degraded = r.Convert<bool>("degraded");
    if (r.Has("closure")) {
      const double w = r.Num("closure");
      if (!(w >= 0.0 && w <= 1.0))
        throw DecodeError(ErrorKind::kInvalid, "frame: 'closure' is not in [0, 1]");
      f.closure = static_cast<float>(w);
    }
    if (r.Has("phone")) {
      f.phone = r.Str("phone");
      if (f.phone.empty() || f.phone.size() > 32)
        throw DecodeError(ErrorKind::kInvalid, "frame: 'phone' must be a phoneme name of 1 to 32 bytes");
    }
    f.coeffs = r.Convert<std::vector<float>>("coeffs");
    return f;
  });
}

std::string FrameTopic(std::string_view stream) {
  std::string t = "frame.";
  t.append(stream);
  return t;
}

std::string StatusTopic(std::string_view stream) {
  std::string t = "status.";
  t.append(stream);
  return t;
}

std::string RefusedTopic(std::string_view stream) {
  std::string t(kRefusedTopicPrefix);
  t.append(stream);
  return t;
}

std::span<const char> EncodeRefused(std::string_view stream, std::string_view reason, MsgBuffer* out) {
  out->clear();
  msgpack::packer<MsgBuffer> p(*out);
  p.pack_map(4);
  Key(p, "v");
  p.pack(kVersion);
  Key(p, "type");
  Key(p, "refused");
  Key(p, "stream");
  p.pack_str(static_cast<std::uint32_t>(stream.size()));
  p.pack_str_body(stream.data(), static_cast<std::uint32_t>(stream.size()));
  Key(p, "reason");
  p.pack_str(static_cast<std::uint32_t>(reason.size()));
  p.pack_str_body(reason.data(), static_cast<std::uint32_t>(reason.size()));
  return out->view();
}

RefusedMsg DecodeRefused(std::span<const std::uint8_t> bytes) {
  const msgpack::object_handle h = Parse(bytes, "refused");
  return Guard("refused", [&] {
    const Reader r(h.get(), "refused");
    if (const std::string type = Header(r, "refused", false); type != "refused") {
      throw DecodeError(ErrorKind::kInvalid, "refused: type is '" + type + "', not 'refused'");
    }
    RefusedMsg m;
    m.stream = StreamField(r, "refused");
    m.reason = r.Str("reason");
    return m;
  });
}

namespace {

template <typename P>
void PackStreamStatus(P& p, const StreamStatus& s) {
  Key(p, "stream");
  Key(p, s.stream);
  Key(p, "source");
  Key(p, s.source);
  Key(p, "frames");
  p.pack(s.frames);
  Key(p, "overruns");
  p.pack(s.overruns);
  Key(p, "degraded");
  p.pack(s.degraded);
  Key(p, "dropped");
  p.pack(s.dropped);
  Key(p, "protocol_errors");
  p.pack(s.protocol_errors);
  Key(p, "labels_rejected");
  p.pack(s.labels_rejected);
  Key(p, "device_errors");
  p.pack(s.device_errors);
  Key(p, "voice_dropped");
  p.pack(s.voice_dropped);
  Key(p, "t_media");
  p.pack(s.t_media);
  Key(p, "latency_us");
  p.pack_map(3);
  Key(p, "p50");
  p.pack(s.latency_p50_us);
  Key(p, "p99");
  p.pack(s.latency_p99_us);
  Key(p, "max");
  p.pack(s.latency_max_us);
  Key(p, "active");
  p.pack(s.active);
  Key(p, "e2e_latency_ms");
  p.pack_map(3);
  Key(p, "p50");
  p.pack(s.e2e_p50_ms);
  Key(p, "p99");
  p.pack(s.e2e_p99_ms);
  Key(p, "max");
  p.pack(s.e2e_max_ms);
  Key(p, "labels");
  Key(p, s.labels);
  Key(p, "recognizer");
  p.pack_map(4);
  Key(p, "lag_p50_ms");
  p.pack(s.recognizer_lag_p50_ms);
  Key(p, "lag_p99_ms");
  p.pack(s.recognizer_lag_p99_ms);
  Key(p, "rtf");
  p.pack(s.recognizer_rtf);
  Key(p, "dropped");
  p.pack(s.recognizer_dropped);
}
constexpr std::uint32_t kStreamStatusFields = 16;

StreamStatus ReadStreamStatus(const Reader& r) {
  StreamStatus s;
  s.stream = r.Str("stream");
  s.source = r.Str("source");
  s.frames = r.Int("frames");
  s.overruns = r.Int("overruns");
  s.degraded = r.Int("degraded");
  s.dropped = r.Int("dropped");
  s.protocol_errors = r.Int("protocol_errors");
  s.labels_rejected = r.Int("labels_rejected");
  s.device_errors = r.Int("device_errors");
  if (r.Has("voice_dropped")) s.voice_dropped = r.Int("voice_dropped");
  s.t_media = r.Num("t_media");
  const Reader l = r.Sub("latency_us");
  s.latency_p50_us = l.Num("p50");
  s.latency_p99_us = l.Num("p99");
  s.latency_max_us = l.Num("max");
  s.active = r.Convert<bool>("active");
  // Absent from daemons before the recogniser.
  if (r.Has("labels")) s.labels = r.Str("labels");
  if (r.Has("e2e_latency_ms")) {
    const Reader g = r.Sub("e2e_latency_ms");
    s.e2e_p50_ms = g.Num("p50");
    s.e2e_p99_ms = g.Num("p99");
    s.e2e_max_ms = g.Num("max");
  }
  if (r.Has("recognizer")) {
    const Reader g = r.Sub("recognizer");
    s.recognizer_lag_p50_ms = g.Num("lag_p50_ms");
    s.recognizer_lag_p99_ms = g.Num("lag_p99_ms");
    s.recognizer_rtf = g.Num("rtf");
    s.recognizer_dropped = g.Int("dropped");
  }
  return s;
}

}  // namespace

std::string EncodeStreamStatus(const StreamStatus& s) {
  msgpack::sbuffer b;
  Packer p(b);
  PackHeader(p, kStreamStatusFields, "status");
  PackStreamStatus(p, s);
  return Done(b);
}

std::span<const char> EncodeStreamStatus(const StreamStatus& s, MsgBuffer* out) {
  out->clear();
  msgpack::packer<MsgBuffer> p(*out);
  p.pack_map(kStreamStatusFields + 2);
  Key(p, "v");
  p.pack(kVersion);
  Key(p, "type");
  Key(p, "status");
  PackStreamStatus(p, s);
  return out->view();
}

StreamStatus DecodeStreamStatus(std::span<const std::uint8_t> bytes) {
  const msgpack::object_handle h = Parse(bytes, "status");
  return Guard("status", [&] {
    const Reader r(h.get(), "status");
    Header(r, "status", false);
    return ReadStreamStatus(r);
  });
}

std::string EncodeDaemonStatus(const DaemonStatus& s) {
  msgpack::sbuffer b;
  Packer p(b);
  PackHeader(p, s.daemons > 0 ? 14 : 12, "status");
  Key(p, "version");
  p.pack(s.version);
  Key(p, "model_sha256");
  p.pack(s.model_sha256);
  Key(p, "uptime_s");
  p.pack(s.uptime_s);
  Key(p, "protocol_errors");
  p.pack(s.protocol_errors);
  Key(p, "reloads");
  p.pack(s.reloads);
  Key(p, "reload_failures");
  p.pack(s.reload_failures);
  Key(p, "streams_refused");
  p.pack(s.streams_refused);
  Key(p, "capacity");
  p.pack(s.capacity);
  Key(p, "frame_cost_us");
  p.pack(s.frame_cost_us);
  Key(p, "spare_streams");
  p.pack(s.spare_streams);
  Key(p, "inference_load");
  p.pack(s.inference_load);
  if (s.daemons > 0) {
    Key(p, "daemons");
    p.pack(s.daemons);
    Key(p, "daemons_up");
    p.pack(s.daemons_up);
  }
  Key(p, "streams");
  p.pack_array(static_cast<std::uint32_t>(s.streams.size()));
  for (const auto& st : s.streams) {
    p.pack_map(kStreamStatusFields);
    PackStreamStatus(p, st);
  }
  return Done(b);
}

DaemonStatus DecodeDaemonStatus(std::span<const std::uint8_t> bytes) {
  const msgpack::object_handle h = Parse(bytes, "status reply");
  return Guard("status reply", [&] {
    const Reader r(h.get(), "status reply");
    if (Header(r, "status reply", false) != "status")
      throw DecodeError(ErrorKind::kUnknownType, "not a status reply");
    DaemonStatus s;
    s.version = r.Str("version");
    s.model_sha256 = r.Str("model_sha256");
    s.uptime_s = r.Num("uptime_s");
    s.protocol_errors = r.Int("protocol_errors");
    s.reloads = r.Int("reloads");
    s.reload_failures = r.Int("reload_failures");
    // Keys a daemon before the capacity work does not send.
    if (r.Has("streams_refused")) s.streams_refused = r.Int("streams_refused");
    if (r.Has("capacity")) s.capacity = r.Int("capacity");
    if (r.Has("frame_cost_us")) s.frame_cost_us = r.Num("frame_cost_us");
    if (r.Has("spare_streams")) s.spare_streams = r.Int("spare_streams");
    if (r.Has("inference_load")) {
      const msgpack::object& load = r.Get("inference_load");
      if (load.type != msgpack::type::ARRAY || load.via.array.size > 1024) {
        throw DecodeError(ErrorKind::kMalformed, "status reply: 'inference_load' is not an array of numbers");
      }
      for (std::uint32_t i = 0; i < load.via.array.size; ++i) {
        const msgpack::object& v = load.via.array.ptr[i];
        if (v.type == msgpack::type::FLOAT64 || v.type == msgpack::type::FLOAT32) {
          s.inference_load.push_back(v.via.f64);
        } else if (v.type == msgpack::type::POSITIVE_INTEGER) {
          s.inference_load.push_back(static_cast<double>(v.via.u64));
        } else {
          throw DecodeError(ErrorKind::kMalformed,
                            "status reply: 'inference_load' is not an array of numbers");
        }
      }
    }
    if (r.Has("daemons")) s.daemons = r.Int("daemons");
    if (r.Has("daemons_up")) s.daemons_up = r.Int("daemons_up");
    const msgpack::object& arr = r.Get("streams");
    if (arr.type != msgpack::type::ARRAY) throw DecodeError(ErrorKind::kMalformed, "status reply: 'streams'");
    for (std::uint32_t i = 0; i < arr.via.array.size; ++i) {
      s.streams.push_back(ReadStreamStatus(Reader(arr.via.array.ptr[i], "status reply: stream")));
    }
    return s;
  });
}

// ---- Web gateway -------------------------------------------------------------------------------------

ViewerSubscribe DecodeViewerRequest(std::span<const std::uint8_t> bytes) {
  if (bytes.size() > kMaxViewerMessageBytes) {
    throw DecodeError(ErrorKind::kOversized, "viewer request: " + std::to_string(bytes.size()) +
                                                 " bytes (at most " + std::to_string(kMaxViewerMessageBytes) +
                                                 ")");
  }
  const msgpack::object_handle h = Parse(bytes, "viewer request");
  return Guard("viewer request", [&] {
    const Reader r(h.get(), "viewer request");
    const std::string type = Header(r, "viewer request", true);
    if (type != "subscribe") {
      throw DecodeError(ErrorKind::kUnknownType, "viewer request: unknown type '" + type.substr(0, 32) + "'");
    }
    const msgpack::object& arr = r.Get("streams");
    if (arr.type != msgpack::type::ARRAY) {
      throw DecodeError(ErrorKind::kMalformed, "subscribe: 'streams' is not an array");
    }
    if (arr.via.array.size > kMaxViewerStreams) {
      throw DecodeError(ErrorKind::kOversized, "subscribe: " + std::to_string(arr.via.array.size) +
                                                   " streams (at most " + std::to_string(kMaxViewerStreams) +
                                                   ")");
    }
    ViewerSubscribe s;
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
        throw DecodeError(ErrorKind::kInvalid,
                          "subscribe: a stream must be 1-64 characters of A-Z a-z 0-9 _ . - or \"*\" (got " +
                              std::to_string(name.size()) + " characters)");
      }
      if (std::find(s.streams.begin(), s.streams.end(), name) == s.streams.end()) s.streams.push_back(name);
    }
    return s;
  });
}

std::string EncodeViewerSubscribe(const ViewerSubscribe& s, std::string_view type) {
  msgpack::sbuffer b;
  Packer p(b);
  PackHeader(p, 1, type);
  Key(p, "streams");
  p.pack_array(static_cast<std::uint32_t>(s.streams.size() + (s.all ? 1 : 0)));
  if (s.all) p.pack(std::string("*"));
  for (const auto& n : s.streams) p.pack(n);
  return Done(b);
}

std::string EncodeViewerStreams(const std::vector<ViewerStream>& streams, std::string_view model_sha256) {
  msgpack::sbuffer b;
  Packer p(b);
  PackHeader(p, 2, "streams");
  Key(p, "streams");
  p.pack_array(static_cast<std::uint32_t>(streams.size()));
  for (const auto& st : streams) {
    p.pack_map(4);
    Key(p, "stream");
    p.pack(st.stream);
    Key(p, "source");
    p.pack(st.source);
    Key(p, "labels");
    p.pack(st.labels);
    Key(p, "active");
    p.pack(st.active);
  }
  Key(p, "model_sha256");
  p.pack(std::string(model_sha256));
  return Done(b);
}

std::vector<ViewerStream> DecodeViewerStreams(std::span<const std::uint8_t> bytes) {
  const msgpack::object_handle h = Parse(bytes, "streams message");
  return Guard("streams message", [&] {
    const Reader r(h.get(), "streams message");
    if (Header(r, "streams message", false) != "streams")
      throw DecodeError(ErrorKind::kUnknownType, "not a streams message");
    const msgpack::object& arr = r.Get("streams");
    if (arr.type != msgpack::type::ARRAY)
      throw DecodeError(ErrorKind::kMalformed, "streams message: 'streams'");
    std::vector<ViewerStream> out;
    for (std::uint32_t i = 0; i < arr.via.array.size; ++i) {
      const Reader e(arr.via.array.ptr[i], "streams message: stream");
      ViewerStream st;
      st.stream = e.Str("stream");
      st.source = e.Str("source");
      st.labels = e.Str("labels");
      st.active = e.Convert<bool>("active");
      out.push_back(std::move(st));
    }
    return out;
  });
}

std::string EncodeViewerGateway(std::int64_t clock_ns, std::int64_t dropped) {
  msgpack::sbuffer b;
  Packer p(b);
  PackHeader(p, 2, "gateway");
  Key(p, "clock_ns");
  p.pack(clock_ns);
  Key(p, "dropped");
  p.pack(dropped);
  return Done(b);
}

}  // namespace speechmesh::protocol
