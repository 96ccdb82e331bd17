// The tts source's voice on a PortAudio output, played in a child process (`speechmeshd
// --playback-helper`) for the reason capture runs in one (daemon/capture.h): a sound server that dies
// can leave PortAudio blocked for ever, and only a process can always be stopped.
//
// The daemon writes the voice to the helper's stdin as raw float32 samples (16 kHz mono, native byte
// order) as it analyses them, never blocking: a piece the pipe does not take is dropped and counted. The
// helper reads them into a VoiceQueue its PortAudio callback plays from, which delays each utterance by
// the model's look-ahead so that the voice is heard when its frames are published, and reports on stdout
// in the capture helper's records: 'O' opened (the device's name), 'E' error (then it exits).
#pragma once

#include <sys/types.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "daemon/capture.h"
#include "daemon/config.h"
#include "daemon/stream.h"
#include "platform/spsc_ring.h"

namespace speechmesh::daemon {

// The helper's queue of samples to play: the PortAudio callback pulls, the main thread pushes. When the
// callback has run it dry (between utterances), the next samples are preceded by `delay_samples` of
// silence, so each utterance is heard that long after it went into the analysis, when its frames are
// published; samples that follow one another without the queue running dry get no delay, so utterances
// said back to back stay in step with their frames. Preallocated and lock-free: Pull never allocates,
// locks or blocks.
class VoiceQueue {
 public:
  // Holds `capacity` samples beyond the delay.
  VoiceQueue(std::size_t capacity, std::size_t delay_samples);
  // Producer: how many samples Push takes now, whatever the consumer does meanwhile (room is always
  // kept for a delay), until SetDelay raises the delay.
  std::size_t room() const;
  // Producer: queues the first min(room(), size) samples, after the delay if the queue ran dry;
  // returns how many it took.
  std::size_t Push(std::span<const float> samples);
  // Consumer: fills `out`, with silence for what is not queued; returns how many were queued samples.
  std::size_t Pull(std::span<float> out);
  // Consumer: whether anything is queued.
  bool empty() const { return ring_.size() == 0; }
  // Producer: the delay of the next utterance that starts on a dry queue, at most the one constructed
  // with (VoiceDelayMs).
  void SetDelay(std::size_t delay_samples) { delay_ = std::min(max_delay_, delay_samples); }

 private:
  bool WillDelay() const;
  SpscRing<float> ring_;
  std::size_t max_delay_;
  std::size_t delay_;
  std::atomic<bool> dry_{true};
};

// The queue's delay that puts an utterance's first sample on the air `face_delay_ms` after it went into the
// analysis, when its first frame is published: a device that plays blocks of `block_ms` takes the queued
// samples at its next block (a block later at most) and plays them `output_latency_ms` after that (what
// PortAudio reports for the stream, or its callbacks' outputBufferDacTime - currentTime when that is
// larger, as on JACK), so both come off the face's delay (never below 0).
double VoiceDelayMs(double face_delay_ms, double block_ms, double output_latency_ms);

struct PlaybackOptions {
  std::string device;  // a name or part of one; "" or "default" = the default output
  int sample_rate = 16000;
  int block_frames = 320;
  double stall_ms = 500.0;
  double delay_ms = 0.0;  // from the voice's analysis to its frames' publication (the face's delay)
};

// The helper's main: opens the device, plays what `in_fd` delivers until it closes (then what is queued,
// exit status 0), reports to `out_fd`; no device (an 'E' record, status 2), a device that stops asking
// for audio ('E', status 3).
int RunPlaybackHelper(const PlaybackOptions& options, int in_fd, int out_fd);

// The daemon's side: keeps one playback helper running for the tts source's stream, restarts it after a
// failure, and feeds it. Owned by the source's thread; never blocks for longer than a poll of 0 ms.
class VoiceOutput {
 public:
  // `stream` gets the counters: device_errors per failure, voice_dropped per sample not played. The
  // voice is delayed by `delay_ms` after each pause.
  VoiceOutput(const DaemonConfig& config, Stream* stream, double delay_ms);
  ~VoiceOutput();
  VoiceOutput(const VoiceOutput&) = delete;
  VoiceOutput& operator=(const VoiceOutput&) = delete;

  // Reads the helper's records, notices its failure, starts a new one when the retry time has come.
  void Poll();
  // Queues `samples` (16 kHz) for playing; what the helper cannot take now is dropped and counted.
  void Write(std::span<const float> samples);

 private:
  void Start();
  void Fail(const std::string& why);
  DaemonConfig config_;
  Stream* stream_;
  double delay_ms_;
  pid_t pid_ = -1;
  int to_helper_ = -1, from_helper_ = -1;
  bool opened_ = false;
  CaptureReader reader_;
  std::vector<std::byte> buf_;
  double backoff_ms_;
  std::int64_t retry_at_ns_ = 0, started_ns_ = 0, full_since_ns_ = 0;
};

}  // namespace speechmesh::daemon
