// Recognised labels for streams whose input brings none (a microphone, a file without labels, network audio
// without phoneme messages), computed off the inference thread.
//
// A RecognizerFeed taps a stream's audio: Stream::PushAudio() hands it every sample the stream accepted,
// with the sample's position in the stream (counted over all its segments). The feed copies them into a
// preallocated ring; a recogniser thread of the pool decodes them (recognizers/phone_recognizer.h) and
// pushes each final phone segment and watermark, in stream positions, into the stream's recognised-label
// ring, which the inference thread reads beside its command ring (daemon/engine.cc converts positions to
// the segment's times). The inference thread never waits on a recogniser: a frame whose labels are late is
// computed without them after recognizer.label_wait_ms and counted degraded. A feed whose ring is full
// drops the audio (counted) and its recogniser restarts at the next sample it gets.
//
// Threading: the feed's Push/Flush side belongs to the stream's producer thread; each feed is served by one
// recogniser thread; the counters are atomics anyone may read. Attach() allocates a feed and returns at
// once; the decoder (a large load) is loaded by the recogniser thread (the pool keeps one loaded ahead),
// while the feed's ring (4 s) holds the audio. Never call Attach() on the inference thread.
#pragma once

#include <atomic>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "core/speech/phonemes.h"
#include "platform/spsc_ring.h"
#include "platform/wake_word.h"
#include "recognizers/phone_recognizer.h"

namespace speechmesh::daemon {

class Stream;
class RecognizerPool;

class RecognizerFeed {
 public:
  // ---- producer side (the stream's source thread) ----
  // Samples at stream position `pos` (16 kHz). Never blocks; a full ring drops them (counted).
  void Push(std::span<const float> samples, std::int64_t pos);
  // Waits until everything pushed so far is decoded and its labels, to the end of the audio, are in the
  // stream's recognised-label ring (the input ended: the recogniser flushes and starts afresh), or until
  // the recogniser has made no progress for `timeout_ms`. Returns false then.
  bool Flush(double timeout_ms);
  // The stream no longer needs recognition (its labels come from elsewhere now): the recogniser stops.
  void Detach();

  std::atomic<std::int64_t> dropped_samples{0};
  std::atomic<std::int64_t> lag_p50_us{0}, lag_p99_us{0};  // audio received - final labels, last few s
  std::atomic<std::int64_t> rtf_milli{0};                  // decoding CPU time per audio time, x1000
  std::atomic<bool> failed{false};                         // the decoder failed: no more labels

 private:
  friend class RecognizerPool;
  struct Chunk {
    std::int64_t pos = 0;
    std::int32_t count = 0;
    bool flush = false;
  };
  RecognizerFeed(Stream* stream, std::unique_ptr<PhoneRecognizer> rec, const PhonemeInventory& inventory,
                 std::size_t ring_samples);
  // The recogniser thread: decodes what is queued; returns whether it did anything.
  bool Serve();

  Stream* stream_;
  std::unique_ptr<PhoneRecognizer> rec_;
  std::vector<PhoneId> symbol_cache_ids_;
  std::vector<std::string> symbol_cache_;
  const PhonemeInventory* inventory_;
  SpscRing<float> samples_;
  SpscRing<Chunk> chunks_;
  RecognizerPool* pool_ = nullptr;
  std::atomic<bool> detached_{false};
  std::atomic<std::int64_t> flush_requested_{0}, flush_done_{0};
  std::atomic<std::int64_t> decoded_{0};  // samples decoded: the recogniser's progress, for Flush()
  // recogniser-thread state
  std::int64_t origin_ = -1;  // stream position of the recogniser's sample 0
  std::int64_t next_pos_ = 0;
  std::int64_t received_ = 0;  // stream position of the last sample decoded
  Micros last_decided_ = 0;    // the recogniser's decided_until() last sent on
  std::vector<float> scratch_;
  std::vector<RecognizedPhone> phones_;
  std::vector<std::int64_t> lags_;
  std::size_t lag_head_ = 0;
  std::int64_t last_lag_publish_ = 0;
  double audio_s_ = 0.0, cpu_before_ = 0.0;
};

class RecognizerPool {
 public:
  // `wake_engine` is called (from recogniser threads) when labels are ready for the inference thread.
  RecognizerPool(const RecognizerConfig& config, const PhonemeInventory& inventory,
                 std::function<void()> wake_engine);
  ~RecognizerPool();
  // A recogniser for `stream` (nullptr when recognizer.max_streams are in use). Thread-safe; does not wait
  // for a decoder to load. The constructor loads the first (throws speechmesh::Error naming the model file
  // when it cannot).
  RecognizerFeed* Attach(Stream* stream);
  void Wake();
  void Stop();
  const RecognizerConfig& config() const { return config_; }
  std::atomic<std::int64_t> refused{0};  // streams that found no free recogniser

 private:
  friend class RecognizerFeed;
  std::unique_ptr<PhoneRecognizer> TakeRecognizer();  // the spare, or a new one
  std::function<void()> wake_engine_;
  std::unique_ptr<PhoneRecognizer> spare_;  // under mu_
  void Run(std::size_t worker);
  RecognizerConfig config_;
  const PhonemeInventory& inventory_;
  std::mutex mu_;  // guards feeds_ being added; never taken by the inference thread
  std::vector<std::unique_ptr<RecognizerFeed>> feeds_;
  std::atomic<std::size_t> count_{0};
  WakeWord wake_;
  std::atomic<bool> stop_{false};
  std::vector<std::thread> threads_;
};

}  // namespace speechmesh::daemon
