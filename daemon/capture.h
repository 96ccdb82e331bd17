// Microphone capture in a child process. PortAudio runs in `speechmeshd --capture-helper`, never in the
// daemon: a host API whose server dies can block inside PortAudio for ever (JACK's waits for a callback
// that never comes) or crash, and only a process can always be stopped. The helper writes records to a
// pipe; the daemon's MicSource reads them, kills the helper when the device is lost or the helper stops
// answering, and starts a new one.
//
// A record is a 1-byte kind, a 4-byte little-endian payload length, and the payload:
//   'O' opened:   the device's name (text)
//   'A' audio:    int64 capture time (CLOCK_MONOTONIC ns, the callback's) + float32 samples, mono
//   'V' overflow: int64 PortAudio input-overflow flags so far + int64 samples dropped so far (totals)
//   'E' error:    a message (text); the helper exits after it
#pragma once

#include <portaudio.h>

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/speech/audio.h"

namespace speechmesh::daemon {

enum class CaptureRecord : std::uint8_t { kOpened = 'O', kAudio = 'A', kOverflow = 'V', kError = 'E' };

// The largest payload a record may carry (a second of 192 kHz audio with room to spare).
constexpr std::uint32_t kMaxCapturePayload = 1u << 20;

// Writes one whole record; false when the reader is gone (EPIPE) or on another write error.
bool WriteCaptureRecord(int fd, CaptureRecord kind, std::span<const std::byte> payload);
bool WriteCaptureText(int fd, CaptureRecord kind, std::string_view text);

// Splits the helper's byte stream into records. Preallocated: Feed never allocates once the buffer
// has grown to its largest record.
class CaptureReader {
 public:
  CaptureReader();
  // Appends bytes read from the pipe.
  void Feed(std::span<const std::byte> bytes);
  // The next whole record, or false. Throws speechmesh::Error on an unknown kind or an oversized length
  // (the stream cannot be resynchronised after that).
  bool Next(CaptureRecord* kind, std::span<const std::byte>* payload);

 private:
  std::vector<std::byte> buf_;
  std::size_t begin_ = 0, end_ = 0;
};

// PortAudio's device index for a name or part of one ("" or "default": the default device), or
// paNoDevice. PortAudio must be initialised.
int FindAudioDevice(const std::string& name, bool input);

// For a helper process: writes an 'E' record to `fd` and ends the process with `status` (no
// Pa_Terminate: with a dead server it may never return).
[[noreturn]] void HelperFail(int fd, const std::string& message, int status);

// For a helper process: initialises PortAudio and finds the named device (an input or an output): the
// parameters of a mono float32 stream on it at low latency, and its name. HelperFail (status 2) when
// there is none.
PaStreamParameters HelperDevice(bool input, const std::string& device, int fd, std::string* name);

// `wanted` if the device takes that rate, else the device's own default rate.
int HelperRate(bool input, const PaStreamParameters& device, int wanted);

// For a helper process: HelperFail (status 3) when the stream has stopped, or its callback has not run
// for `stall_ms`; `what` says what it stopped doing ("delivering audio").
void HelperCheckAlive(PaStream* stream, std::int64_t last_callback_ns, double stall_ms,
                      const std::string& name, const char* what, int fd);

// Resamples one chunk of a stream through `resampler` into `out` (as much as it holds); returns the
// samples written.
std::span<const float> ResampleChunk(Resampler& resampler, std::span<const float> in, std::span<float> out);

// For a helper process: opens and starts the stream with `callback`, and writes the 'O' record with
// `name` to `fd`. HelperFail (status 2) when it does not open.
PaStream* OpenHelperStream(bool input, const PaStreamParameters& device, const std::string& name,
                           int sample_rate, int block_frames, PaStreamCallback* callback, void* user, int fd);

struct CaptureOptions {
  std::string device;  // a name or part of one; "" = the default input
  int sample_rate = 16000;
  int block_frames = 320;
  double stall_ms = 500.0;
};

// The helper's main: opens the device, streams records to `fd` until the device stops delivering (an 'E'
// record, exit status 3), no device can be opened ('E', status 2), or the reader goes away (status 0).
int RunCaptureHelper(const CaptureOptions& options, int fd);

}  // namespace speechmesh::daemon
