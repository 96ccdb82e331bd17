#include "daemon/capture.h"

#include <portaudio.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <thread>

#include "core/base/error.h"
#include "daemon/stream.h"
#include "platform/spsc_ring.h"

namespace speechmesh::daemon {
namespace {

bool WriteAll(int fd, const std::byte* p, std::size_t n) {
  while (n > 0) {
    const ssize_t w = ::write(fd, p, n);
    if (w < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    p += w;
    n -= static_cast<std::size_t>(w);
  }
  return true;
}

std::uint32_t ReadLe32(const std::byte* p) {
  return static_cast<std::uint32_t>(p[0]) | static_cast<std::uint32_t>(p[1]) << 8 |
         static_cast<std::uint32_t>(p[2]) << 16 | static_cast<std::uint32_t>(p[3]) << 24;
}

bool KnownKind(std::byte b) {
  const auto k = static_cast<CaptureRecord>(b);
  return k == CaptureRecord::kOpened || k == CaptureRecord::kAudio || k == CaptureRecord::kOverflow ||
         k == CaptureRecord::kError;
}

// What the real-time callback shares with the helper's main thread.
struct Shared {
  explicit Shared(std::size_t capacity) : ring(capacity) {}
  SpscRing<float> ring;
  std::atomic<std::int64_t> last_callback_ns{0};
  std::atomic<std::int64_t> overflows{0};  // PortAudio's input-overflow flags
  std::atomic<std::int64_t> dropped{0};    // samples the full ring refused
};

// The real-time callback: copies, counts, returns. No allocation, lock, log or Pa_* call.
int Callback(const void* input, void*, unsigned long frames, const PaStreamCallbackTimeInfo*,
             PaStreamCallbackFlags flags, void* user) {
  auto* sh = static_cast<Shared*>(user);
  if (flags & paInputOverflow) sh->overflows.fetch_add(1, std::memory_order_relaxed);
  if (input != nullptr && !sh->ring.Push(std::span<const float>(static_cast<const float*>(input), frames))) {
    sh->dropped.fetch_add(static_cast<std::int64_t>(frames), std::memory_order_relaxed);
  }
  sh->last_callback_ns.store(MonotonicNs(), std::memory_order_release);
  return paContinue;
}

}  // namespace

bool WriteCaptureRecord(int fd, CaptureRecord kind, std::span<const std::byte> payload) {
  if (payload.size() > kMaxCapturePayload) return false;
  const auto n = static_cast<std::uint32_t>(payload.size());
  const std::byte header[5] = {static_cast<std::byte>(kind), static_cast<std::byte>(n & 0xff),
                               static_cast<std::byte>((n >> 8) & 0xff),
                               static_cast<std::byte>((n >> 16) & 0xff), static_cast<std::byte>(n >> 24)};
  return WriteAll(fd, header, sizeof header) && WriteAll(fd, payload.data(), payload.size());
}

bool WriteCaptureText(int fd, CaptureRecord kind, std::string_view text) {
  return WriteCaptureRecord(fd, kind, std::as_bytes(std::span<const char>(text.data(), text.size())));
}

CaptureReader::CaptureReader() : buf_(64 * 1024) {}

void CaptureReader::Feed(std::span<const std::byte> bytes) {
  if (begin_ > 0 && begin_ == end_) begin_ = end_ = 0;
  if (end_ + bytes.size() > buf_.size()) {
    // Move the unread rest to the front; grow only when a record is larger than the buffer.
    std::memmove(buf_.data(), buf_.data() + begin_, end_ - begin_);
    end_ -= begin_;
    begin_ = 0;
    if (end_ + bytes.size() > buf_.size()) buf_.resize(end_ + bytes.size());
  }
  std::memcpy(buf_.data() + end_, bytes.data(), bytes.size());
  end_ += bytes.size();
}

bool CaptureReader::Next(CaptureRecord* kind, std::span<const std::byte>* payload) {
  if (end_ - begin_ < 5) return false;
  const std::byte* h = buf_.data() + begin_;
  if (!KnownKind(h[0]))
    throw Error("capture helper: unknown record kind " + std::to_string(static_cast<int>(h[0])));
  const std::uint32_t n = ReadLe32(h + 1);
  if (n > kMaxCapturePayload)
    throw Error("capture helper: a record of " + std::to_string(n) + " bytes (at most " +
                std::to_string(kMaxCapturePayload) + ")");
  if (end_ - begin_ < 5 + static_cast<std::size_t>(n)) return false;
  *kind = static_cast<CaptureRecord>(h[0]);
  *payload = std::span<const std::byte>(h + 5, n);
  begin_ += 5 + n;
  return true;
}

int FindAudioDevice(const std::string& name, bool input) {
  if (name.empty() || name == "default")
    return input ? Pa_GetDefaultInputDevice() : Pa_GetDefaultOutputDevice();
  const int n = Pa_GetDeviceCount();
  for (int i = 0; i < n; ++i) {
    const PaDeviceInfo* d = Pa_GetDeviceInfo(i);
    if (d == nullptr) continue;
    if ((input ? d->maxInputChannels : d->maxOutputChannels) <= 0) continue;
    if (std::string(d->name).find(name) != std::string::npos) return i;
  }
  return paNoDevice;
}

void HelperFail(int fd, const std::string& message, int status) {
  WriteCaptureText(fd, CaptureRecord::kError, message);
  std::_Exit(status);
}

PaStreamParameters HelperDevice(bool input, const std::string& device, int fd, std::string* name) {
  if (const PaError e = Pa_Initialize(); e != paNoError)
    HelperFail(fd, std::string("PortAudio: ") + Pa_GetErrorText(e), 2);
  const char* what = input ? "input" : "output";
  PaStreamParameters p{};
  p.device = FindAudioDevice(device, input);
  if (p.device == paNoDevice)
    HelperFail(fd,
               device.empty() || device == "default"
                   ? std::string("no audio ") + what + " device (PortAudio found none)"
                   : std::string("no audio ") + what + " device matching '" + device + "'",
               2);
  *name = Pa_GetDeviceInfo(p.device)->name;
  p.channelCount = 1;
  p.sampleFormat = paFloat32;
  p.suggestedLatency = input ? Pa_GetDeviceInfo(p.device)->defaultLowInputLatency
                             : Pa_GetDeviceInfo(p.device)->defaultLowOutputLatency;
  return p;
}

int HelperRate(bool input, const PaStreamParameters& p, int wanted) {
  if (Pa_IsFormatSupported(input ? &p : nullptr, input ? nullptr : &p, wanted) == paFormatIsSupported)
    return wanted;
  return static_cast<int>(std::lround(Pa_GetDeviceInfo(p.device)->defaultSampleRate));
}

PaStream* OpenHelperStream(bool input, const PaStreamParameters& p, const std::string& name, int sample_rate,
                           int block_frames, PaStreamCallback* callback, void* user, int fd) {
  PaStream* pa = nullptr;
  if (const PaError e = Pa_OpenStream(&pa, input ? &p : nullptr, input ? nullptr : &p, sample_rate,
                                      static_cast<unsigned long>(block_frames), paNoFlag, callback, user);
      e != paNoError)
    HelperFail(
        fd, "cannot open '" + name + "' at " + std::to_string(sample_rate) + " Hz: " + Pa_GetErrorText(e), 2);
  if (const PaError e = Pa_StartStream(pa); e != paNoError)
    HelperFail(fd, "cannot start '" + name + "': " + Pa_GetErrorText(e), 2);
  if (!WriteCaptureText(fd, CaptureRecord::kOpened, name)) std::_Exit(0);  // the daemon is gone
  return pa;
}

void HelperCheckAlive(PaStream* pa, std::int64_t last_callback_ns, double stall_ms, const std::string& name,
                      const char* what, int fd) {
  const double silent_ms = static_cast<double>(MonotonicNs() - last_callback_ns) / 1e6;
  if (Pa_IsStreamActive(pa) == 1 && silent_ms <= stall_ms) return;
  char text[200];
  std::snprintf(text, sizeof text, "'%s' stopped %s (%.0f ms without a callback)", name.c_str(), what,
                silent_ms);
  HelperFail(fd, text, 3);
}

std::span<const float> ResampleChunk(Resampler& resampler, std::span<const float> in, std::span<float> out) {
  std::size_t consumed = 0, produced = 0;
  while (consumed < in.size() && produced < out.size()) {
    const auto r = resampler.Process(in.subspan(consumed), out.subspan(produced), false);
    consumed += r.consumed;
    produced += r.produced;
    if (r.consumed == 0 && r.produced == 0) break;
  }
  return out.first(produced);
}

int RunCaptureHelper(const CaptureOptions& o, int fd) {
  Shared shared(static_cast<std::size_t>(o.sample_rate) * 2);
  shared.last_callback_ns.store(MonotonicNs());
  std::string name;
  const PaStreamParameters device = HelperDevice(true, o.device, fd, &name);
  PaStream* pa = OpenHelperStream(true, device, name, o.sample_rate, o.block_frames, Callback, &shared, fd);
  // Audio records: the capture time, then what the ring holds, at most 100 ms of samples (about 5 ms per
  // record at this loop's pace; more only after the helper was held up).
  const std::size_t most = static_cast<std::size_t>(o.sample_rate) / 10;
  std::vector<std::byte> record(sizeof(std::int64_t) + most * sizeof(float));
  std::vector<float> samples(most);
  std::int64_t reported_overflows = 0, reported_dropped = 0;
  for (;;) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
    const std::int64_t at = shared.last_callback_ns.load(std::memory_order_acquire);
    const std::size_t got = shared.ring.Pop(samples);
    if (got > 0) {
      std::memcpy(record.data(), &at, sizeof at);
      std::memcpy(record.data() + sizeof at, samples.data(), got * sizeof(float));
      if (!WriteCaptureRecord(fd, CaptureRecord::kAudio,
                              std::span<const std::byte>(record.data(), sizeof at + got * sizeof(float))))
        std::_Exit(0);  // the daemon is gone
    }
    const std::int64_t ov = shared.overflows.load(), dr = shared.dropped.load();
    if (ov != reported_overflows || dr != reported_dropped) {
      const std::int64_t totals[2] = {ov, dr};
      if (!WriteCaptureRecord(fd, CaptureRecord::kOverflow,
                              std::as_bytes(std::span<const std::int64_t>(totals))))
        std::_Exit(0);
      reported_overflows = ov;
      reported_dropped = dr;
    }
    HelperCheckAlive(pa, at, o.stall_ms, name, "delivering audio", fd);
  }
}

}  // namespace speechmesh::daemon
