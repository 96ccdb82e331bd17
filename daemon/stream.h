// One stream of the daemon: its input queues (filled by exactly one source thread), its counters (read
// by anyone), and the state the inference thread keeps for it.
//
// Threading: the Push*() side belongs to one producer thread (the stream's source), the engine side
// (everything under "engine-owned") to the inference thread; the counters are atomics anyone may read.
// Nothing here allocates after construction, except Engine::Service() when a reloaded model takes over.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/model/stream_synth.h"
#include "platform/clock.h"
#include "platform/spsc_ring.h"
#include "protocol/messages.h"

namespace speechmesh::daemon {

enum class CommandKind : std::uint8_t {
  kAudio,      // `count` samples are in the sample ring
  kLabel,      // a phoneme event [a, b) in microseconds of the segment
  kWatermark,  // no event will start before a
  kEnd,        // the input of this segment is over: flush its frames; count = 1: the stream is over too
  kSegment,    // a new segment: fresh analysis, times from 0 again, seq continues
  kRestart,    // a new incarnation of the stream: fresh analysis, seq from 0
  kNeutral,    // `count` neutral frames (idle between utterances, a lost device)
  kOrigin,     // before a stream's first audio: its media time starts at sample a (16 kHz), not at 0
};

struct Command {
  CommandKind kind = CommandKind::kAudio;
  std::int32_t count = 0;
  std::int32_t phone = 0;
  std::int64_t a = 0;
  std::int64_t b = 0;
  std::int64_t arrival_ns = 0;
};

// Where a stream's phoneme labels come from (status: labels).
enum class LabelSource : std::uint8_t { kNone, kNetwork, kFile, kTts, kRecognized };
const char* LabelSourceName(LabelSource s);

class RecognizerFeed;

struct StreamCounters {
  std::atomic<std::int64_t> frames{0};
  std::atomic<std::int64_t> overruns{0};  // samples refused by the full ring
  std::atomic<std::int64_t> degraded{0};
  std::atomic<std::int64_t> dropped{0};  // frames the publisher refused
  std::atomic<std::int64_t> protocol_errors{0};
  std::atomic<std::int64_t> labels_rejected{0};
  std::atomic<std::int64_t> device_errors{0};
  std::atomic<std::int64_t> voice_dropped{0};  // tts voice samples not played (no device, or a full pipe)
  std::atomic<std::int64_t> queue_full{0};     // commands refused by the full command ring
  std::atomic<std::int64_t> t_media_us{0};
  std::atomic<std::int64_t> latency_p50_ns{0}, latency_p99_ns{0}, latency_max_ns{0};
  // From the arrival of the audio at a frame's own time to its publication: the look-ahead, label waits
  // and processing together.
  std::atomic<std::int64_t> e2e_p50_ns{0}, e2e_p99_ns{0}, e2e_max_ns{0};
  std::atomic<bool> active{true};
  std::atomic<LabelSource> labels{LabelSource::kNone};
  std::atomic<const RecognizerFeed*> recognizer{nullptr};  // its lag and real-time factor, when recognised
  // The counters into a status message's fields (all but its stream and source); does not allocate.
  void CopyTo(protocol::StreamStatus* s) const;
};

// Latency histogram of a stream's frames, log-linear like HdrHistogram: a bin per `unit_ns` below 32
// units, then 32 bins per octave, so that a bin is at most 1/32 of its values wide (3 %); 640 bins reach
// 2^24 units (16.7 s of 1 us units), larger values fall in the last. 2.5 KiB inside the stream: it costs a
// new stream no allocation, and a percentile reads 640 bins. Percentile() answers the upper edge of the
// bin the percentile falls in (capped at the maximum, which is kept exactly), so never less than the exact
// percentile and at most a bin's width above it. Engine-owned; no allocation per sample.
class LatencyHistogram {
 public:
  static constexpr int kSubBits = 5;  // 32 bins an octave
  static constexpr std::size_t kBins = 640;
  explicit LatencyHistogram(std::int64_t unit_ns = 1000) : unit_ns_(unit_ns) {}
  void Add(std::int64_t ns);
  std::int64_t Percentile(double p) const;  // ns; 0 when empty
  std::int64_t max() const { return max_; }
  std::int64_t count() const { return count_; }
  void Reset();
  // The bin of `units`, and the upper edge (exclusive, in units) of bin b.
  static std::size_t BinOf(std::uint64_t units);
  static std::uint64_t UpperEdge(std::size_t b);

 private:
  std::int64_t unit_ns_;
  std::array<std::uint32_t, kBins> bins_{};
  std::int64_t count_ = 0;
  std::int64_t max_ = 0;
};

class Stream {
 public:
  // The rings hold ring_samples samples, ring_commands commands and kRecognizedRing recognised labels
  // (each rounded up to a power of two less one; they are mapped and touched here, see SpscRing).
  Stream(std::string id, std::string source, std::size_t ring_samples, std::size_t ring_commands);
  // A spare stream (Engine::RunSpares): every buffer, and no id until Assign().
  Stream(std::size_t ring_samples, std::size_t ring_commands);
  // Names a spare stream, before any other thread has it.
  void Assign(std::string id, std::string source);
  // A recogniser pushes a label or a watermark per chunk it decodes, and the inference thread takes them
  // every tick: 1,023 is many seconds of speech.
  static constexpr std::size_t kRecognizedRing = 1023;

  const std::string& id() const { return id_; }
  const std::string& source() const { return source_; }
  StreamCounters& counters() { return counters_; }
  const StreamCounters& counters() const { return counters_; }
  protocol::StreamStatus Snapshot() const;  // allocates: for the control thread

  // ---- producer side (one thread) ----
  // All samples or none (an overrun, counted). 16 kHz mono.
  bool PushAudio(std::span<const float> samples, std::int64_t arrival_ns);
  bool PushCommand(const Command& c);
  std::size_t free_samples() const { return samples_.free_space(); }
  std::size_t free_commands() const { return commands_.free_space(); }
  // Hands every accepted sample to `feed` too (nullptr: none), with its position in the stream.
  void SetRecognizer(RecognizerFeed* feed);
  RecognizerFeed* recognizer_feed() const { return tap_; }
  // The recognised labels of everything pushed so far are in (see RecognizerFeed::Flush); true without one.
  bool FlushRecognizer(double timeout_ms);
  // Recognised labels and watermarks, in stream positions: filled by the recogniser thread.
  SpscRing<Command>& recognized_ring() { return recognized_; }
  // Tells the stream's inference thread that it has input (any producer, after its push; PushAudio and
  // PushCommand do it themselves). The thread then visits this stream, not all of its streams.
  void MarkReady() {
    if (ready_word_ != nullptr) ready_word_->fetch_or(ready_bit_, std::memory_order_release);
  }
  // Its bit among the inference thread's (Engine::AddStream, before any producer has the stream).
  void SetReadyBit(std::atomic<std::uint64_t>* word, std::uint64_t bit) {
    ready_word_ = word;
    ready_bit_ = bit;
  }

  // ---- engine-owned ----
  SpscRing<float>& sample_ring() { return samples_; }
  SpscRing<Command>& command_ring() { return commands_; }
  struct EngineState {
    std::unique_ptr<FrameSynthesizer> synth;
    std::shared_ptr<const void> model;  // the model the synthesizer runs (kept alive by this)
    std::int64_t seq = 0;               // next seq to publish
    bool admitted = true;               // counted in the engine's admitted streams (until its end)
    std::int64_t segment_base = 0;      // seq of the segment's frame 0
    std::int64_t label_shift_us = 0;    // subtracted from label times (a reload started a new segment)
    std::int64_t skip_samples = 0;      // samples dropped to realign after a reload
    std::int64_t pending_audio = 0;     // samples of the current kAudio command not yet consumed
    std::int64_t samples_in_segment = 0;
    std::int64_t last_arrival_ns = 0;
    std::int64_t consumed_samples = 0;  // taken from the sample ring, over every segment
    std::int64_t segment_origin = 0;    // consumed_samples when the segment started
    std::int64_t frame0_pos = 0;        // consumed_samples at frame segment_base's time (for e2e)
    bool producer_labels = false;       // the source sent labels: recognised ones are ignored
    bool recognized = false;            // built with the model's recognized_options
    std::int64_t watermark_us = -1;
    bool ended = false;
    LatencyHistogram latency;
    LatencyHistogram e2e;
    // When the audio arrived: per audio command, the consumed_samples after it and its arrival time.
    struct Arrival {
      std::int64_t end = 0;
      std::int64_t ns = 0;
    };
    std::vector<Arrival> arrivals;
    std::size_t arrivals_head = 0, arrivals_count = 0;
    protocol::StreamStatus status;  // strings set once; numbers refreshed per status message
    std::string frame_topic, status_topic;
    // Recent labels (segment times), re-sent to a synthesizer that takes over after a reload.
    std::vector<PhonemeEvent> recent;
    std::size_t recent_head = 0, recent_count = 0;
  };
  EngineState& engine() { return engine_; }
  const EngineState& engine() const { return engine_; }

 private:
  std::string id_;
  std::string source_;
  SpscRing<float> samples_;
  SpscRing<Command> commands_;
  SpscRing<Command> recognized_;
  std::atomic<std::uint64_t>* ready_word_ = nullptr;
  std::uint64_t ready_bit_ = 0;
  RecognizerFeed* tap_ = nullptr;    // producer-owned
  std::int64_t pushed_samples_ = 0;  // producer-owned: samples accepted
  StreamCounters counters_;
  EngineState engine_;
};

}  // namespace speechmesh::daemon
