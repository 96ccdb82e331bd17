// The speechmesh wire protocol, version 1 (docs/protocol.md describes every field).
// Every message is a msgpack map with "v" (the major version) and "type"; unknown keys are ignored and a
// different major version is rejected.
//
// Decoding is strict and never trusts the peer: every field is type-checked, sizes are bounded, and a
// failure is a DecodeError naming the field and the kind of error (so the daemon can count it).
// Encoding of a frame writes into a caller-owned FrameEncoder buffer that is reused: after the first
// frame of a given size it does not allocate. Functions are thread-safe; objects are not.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

namespace speechmesh::protocol {

inline constexpr int kVersion = 1;
inline constexpr std::size_t kMaxStreamIdLength = 64;
inline constexpr std::size_t kMaxPhonemeEvents = 4096;  // per phonemes message
inline constexpr std::size_t kMaxTextLength = 4096;     // per say request

enum class ErrorKind {
  kMalformed,  // not msgpack, not a map, a field missing or of the wrong type, trailing bytes
  kVersion,    // "v" is not 1
  kUnknownType,
  kOversized,  // a field over its bound (pcm, events, text)
  kInvalid,    // well-formed but wrong: a bad stream id, a sample rate out of range, a time < 0
};
std::string_view ErrorKindName(ErrorKind kind);

class DecodeError : public std::runtime_error {
 public:
  DecodeError(ErrorKind kind, const std::string& what) : std::runtime_error(what), kind_(kind) {}
  ErrorKind kind() const { return kind_; }

 private:
  ErrorKind kind_;
};

// A stream id: 1..64 characters of [A-Za-z0-9_.-]. It names a stream and a topic, never a file.
bool ValidStreamId(std::string_view id);

// ---- Ingest (PULL): client -> daemon -----------------------------------------------------------------

struct AudioMsg {
  std::string stream;
  int sample_rate = 16000;
  std::int64_t seq = 0;
  std::vector<std::int16_t> pcm;  // mono
  // Media time (s) of the first sample, or < 0 when absent: read on a stream's first audio only, where it
  // starts the stream there instead of at 0 (a proxy that moves a live stream to another daemon).
  double t0 = -1.0;
};
struct PhonemeEventMsg {
  std::string phoneme;
  double start = 0.0;  // seconds of media time
  double end = 0.0;
};
struct PhonemesMsg {
  std::string stream;
  std::vector<PhonemeEventMsg> events;
  double watermark = -1.0;  // seconds; < 0 when absent
};
struct EndMsg {
  std::string stream;
};
using IngestMsg = std::variant<AudioMsg, PhonemesMsg, EndMsg>;

// Throws DecodeError. `max_pcm_samples` bounds one audio chunk.
IngestMsg DecodeIngest(std::span<const std::uint8_t> bytes, std::size_t max_pcm_samples = 48000);

std::string EncodeAudio(const AudioMsg& m);
std::string EncodeAudio(std::string_view stream, int sample_rate, std::int64_t seq,
                        std::span<const std::int16_t> pcm, double t0 = -1.0);
std::string EncodePhonemes(const PhonemesMsg& m);
std::string EncodeEnd(std::string_view stream);

// ---- Control (REQ/REP) -------------------------------------------------------------------------------

struct ModelRequest {};
struct StatusRequest {};
struct SayRequest {
  std::string text;
  std::string voice;  // "" for the configured voice
};
using ControlRequest = std::variant<ModelRequest, StatusRequest, SayRequest>;
// "v" may be left out of a request (it means 1); a different one is rejected. Throws DecodeError.
ControlRequest DecodeControl(std::span<const std::uint8_t> bytes);
std::string EncodeModelRequest();
std::string EncodeStatusRequest();
std::string EncodeSay(std::string_view text, std::string_view voice = {});

// The face model as a client needs it to build vertices: vertex = mean + basis * coeffs.
struct ModelInfo {
  int dim = 0;
  double fps = 50.0;
  int vertices = 0;
  std::vector<float> mean;                // 3N: x0 y0 z0 x1 ...
  std::vector<float> basis;               // 3N x D, row-major
  std::vector<std::array<int, 3>> faces;  // triangles
  std::vector<std::pair<std::string, int>> landmarks;
  std::string sha256;
  std::string feature_set;
  double lookahead_ms = 0.0;
  // A live-budget model's bound on mouth-to-face latency, its recogniser included (0: not a live model;
  // absent then, and from older daemons).
  double live_latency_ms = 0.0;
  // A blendshape model's weight names (point k's x is weight k); empty for a mesh model and older daemons.
  std::vector<std::string> channels;
  std::vector<float>
      neutral;  // D: the coefficients of the model's neutral (silent) face; empty from older daemons
};
std::string EncodeModelReply(const ModelInfo& m);
ModelInfo DecodeModelReply(std::span<const std::uint8_t> bytes);  // throws DecodeError

// {"v":1, "type":"error", "error": text} answers a request that could not be served, and
// {"v":1, "type":"ok", ...} a say request that was accepted.
std::string EncodeError(std::string_view message);
std::string EncodeOk(std::string_view what);
// The type of any reply and, for an error, its text. Throws DecodeError.
struct ReplyHeader {
  std::string type;
  std::string error;
};
ReplyHeader DecodeReplyHeader(std::span<const std::uint8_t> bytes);

// ---- Publish (PUB): daemon -> clients ----------------------------------------------------------------

struct FrameMsg {
  std::string stream;
  std::int64_t seq = 0;
  double t_media = 0.0;
  std::int64_t t_capture_ns = 0;
  std::int64_t t_publish_ns = 0;
  bool degraded = false;
  float closure = 0.0f;  // the bilabial rule's weight (0 when absent: an older daemon)
  std::string phone;     // the phoneme labelled at t_media (inventory name); empty when absent
  std::vector<float> coeffs;
};
FrameMsg DecodeFrame(std::span<const std::uint8_t> bytes);  // throws DecodeError

// A reusable output buffer (the msgpack writer interface): no allocation once it has grown to a
// message's size.
class MsgBuffer {
 public:
  MsgBuffer() : buf_(1024) {}
  void write(const char* data, std::size_t n);
  void clear() { size_ = 0; }
  std::span<const char> view() const { return {buf_.data(), size_}; }

 private:
  std::vector<char> buf_;
  std::size_t size_ = 0;
};

// Reusable encoder for the hot path: Encode() writes the frame payload into its buffer and returns a
// view of it, valid until the next call.
class FrameEncoder {
 public:
  std::span<const char> Encode(std::string_view stream, std::int64_t seq, double t_media,
                               std::int64_t t_capture_ns, std::int64_t t_publish_ns, bool degraded,
                               std::span<const float> coeffs, float closure = 0.0f,
                               std::string_view phone = {});

 private:
  MsgBuffer buf_;
};
std::string FrameTopic(std::string_view stream);    // "frame.<stream>"
std::string StatusTopic(std::string_view stream);   // "status.<stream>"
std::string RefusedTopic(std::string_view stream);  // "refused.<stream>"
inline constexpr std::string_view kRefusedTopicPrefix = "refused.";

// What the daemon publishes on refused.<stream> when it refuses a producer's stream (ingest is one-way:
// this is how a producer hears why): {"v":1, "type":"refused", "stream":..., "reason":...}. Sent at the
// first refused message and again at most once a second while the producer keeps sending.
struct RefusedMsg {
  std::string stream;
  std::string reason;
};
// Into `out` (no allocation once it has grown): a view valid until its next use.
std::span<const char> EncodeRefused(std::string_view stream, std::string_view reason, MsgBuffer* out);
RefusedMsg DecodeRefused(std::span<const std::uint8_t> bytes);  // throws DecodeError

// Per-stream counters and latency, published every second on status.<stream> and answered to
// {"type":"status"} (one entry per stream).
struct StreamStatus {
  std::string stream;
  std::string source;  // mic | file | network | tts
  std::int64_t frames = 0;
  std::int64_t overruns = 0;  // audio samples lost in the ring
  std::int64_t degraded = 0;
  std::int64_t dropped = 0;  // frames not sent (the publisher refused them)
  std::int64_t protocol_errors = 0;
  std::int64_t labels_rejected = 0;
  std::int64_t device_errors = 0;
  std::int64_t voice_dropped = 0;  // tts: voice samples not played
  double t_media = 0.0;
  double latency_p50_us = 0.0, latency_p99_us = 0.0, latency_max_us = 0.0;  // t_publish - t_capture
  bool active = true;
  // Audio at the frame's own time arrived -> the frame published: look-ahead, label waits, processing.
  double e2e_p50_ms = 0.0, e2e_p99_ms = 0.0, e2e_max_ms = 0.0;
  std::string labels = "none";  // network | file | tts | recognized | none
  // Recognised streams: how far the final labels are behind the audio (p50, p99 over the last few
  // seconds), the recogniser's CPU time per audio time, and the audio it could not take.
  double recognizer_lag_p50_ms = 0.0, recognizer_lag_p99_ms = 0.0, recognizer_rtf = 0.0;
  std::int64_t recognizer_dropped = 0;
};
struct DaemonStatus {
  std::string version;
  std::string model_sha256;
  double uptime_s = 0.0;
  std::int64_t protocol_errors = 0;  // ingest and control, all streams
  std::int64_t reloads = 0, reload_failures = 0;
  std::int64_t streams_refused = 0;    // new streams turned away (daemon.max_streams, daemon.capacity)
  std::int64_t capacity = 0;           // streams the daemon admits at once, now
  std::int64_t capacity_estimate = 0;  // the load-time estimate of it (measured admission starts from it)
  std::string admission = "fixed";     // "fixed" (daemon.capacity) or "measured" (by measured load)
  std::int64_t streams_shed = 0;       // admitted streams ended because their inference thread fell behind
  double frame_cost_us =
      0.0;  // one frame's synthesis with the serving model, measured at its load (x cost_factor)
  std::int64_t spare_streams = 0;      // streams built ahead, ready to be named (daemon.spare_streams)
  std::vector<double> inference_load;  // per inference thread: share of wall time spent working (0..1)
  double live_latency_ms = 0.0;        // the serving model's live bound (ModelInfo::live_latency_ms); 0: none
  // A proxy's reply (speechmesh proxy): the daemons behind it and how many answered; 0 from a daemon.
  std::int64_t daemons = 0, daemons_up = 0;
  std::vector<StreamStatus> streams;
};
std::string EncodeStreamStatus(const StreamStatus& s);
// The same into a reused buffer (no allocation once it has grown).
std::span<const char> EncodeStreamStatus(const StreamStatus& s, MsgBuffer* out);
StreamStatus DecodeStreamStatus(std::span<const std::uint8_t> bytes);
std::string EncodeDaemonStatus(const DaemonStatus& s);
DaemonStatus DecodeDaemonStatus(std::span<const std::uint8_t> bytes);

inline std::span<const std::uint8_t> Bytes(std::string_view s) {
  return {reinterpret_cast<const std::uint8_t*>(s.data()), s.size()};
}

// ---- Web gateway (WebSocket, binary messages): `speechmesh web` <-> the viewer page ----------------------
// The gateway forwards the daemon's `model` reply and `frame` payloads verbatim, and adds these two. The page
// sends one request, `subscribe`, which replaces its subscription. docs/protocol.md describes them.

inline constexpr std::size_t kMaxViewerStreams = 16;         // names in one subscribe
inline constexpr std::size_t kMaxViewerMessageBytes = 4096;  // a page's message, bounded by the gateway

struct ViewerSubscribe {
  bool all = false;                  // ["*"]: every stream
  std::vector<std::string> streams;  // valid stream ids, without duplicates
};
// {"v":1, "type":"subscribe", "streams":[name...]}; "v" may be left out. Throws DecodeError.
ViewerSubscribe DecodeViewerRequest(std::span<const std::uint8_t> bytes);
// The page's request, or (type "subscribed") the gateway's answer: the subscription now in force.
std::string EncodeViewerSubscribe(const ViewerSubscribe& s, std::string_view type = "subscribe");

struct ViewerStream {
  std::string stream, source, labels;
  bool active = true;
};
// {"v":1, "type":"streams", "streams":[{stream, source, labels, active}], "model_sha256":str}
std::string EncodeViewerStreams(const std::vector<ViewerStream>& streams, std::string_view model_sha256);
std::vector<ViewerStream> DecodeViewerStreams(std::span<const std::uint8_t> bytes);  // throws DecodeError
// {"v":1, "type":"gateway", "clock_ns":int (the gateway's CLOCK_MONOTONIC), "dropped":int (frames this
// page lost because its queue was full)}
std::string EncodeViewerGateway(std::int64_t clock_ns, std::int64_t dropped);

}  // namespace speechmesh::protocol
