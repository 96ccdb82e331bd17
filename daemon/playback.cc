#include "daemon/playback.h"

#include <fcntl.h>
#include <poll.h>
#include <portaudio.h>
#include <spdlog/spdlog.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <memory>
#include <thread>

#include "core/base/error.h"
#include "core/speech/audio.h"
#include "daemon/child_process.h"
#include "platform/spsc_ring.h"

namespace speechmesh::daemon {
namespace {

// What the real-time callback shares with the helper's main thread.
struct Shared {
  Shared(std::size_t capacity, std::size_t delay) : queue(capacity, delay) {}
  VoiceQueue queue;
  std::atomic<std::int64_t> last_callback_ns{0};
  // What the callbacks see of the way to the air: outputBufferDacTime - currentTime, seconds (0 until
  // a callback has said). On JACK it holds the server's playback latency, which the stream's info leaves
  // out.
  std::atomic<double> dac_lead_s{0.0};
};

// The real-time callback: plays what is queued, silence for the rest. No allocation, lock, log or Pa_*
// call.
int Callback(const void*, void* output, unsigned long frames, const PaStreamCallbackTimeInfo* time,
             PaStreamCallbackFlags, void* user) {
  auto* sh = static_cast<Shared*>(user);
  if (time != nullptr && time->outputBufferDacTime > 0.0) {
    const double lead = time->outputBufferDacTime - time->currentTime;
    if (lead > 0.0 && lead < 2.0) sh->dac_lead_s.store(lead, std::memory_order_relaxed);
  }
  sh->queue.Pull(std::span<float>(static_cast<float*>(output), frames));
  sh->last_callback_ns.store(MonotonicNs(), std::memory_order_release);
  return paContinue;
}

// Writes at most this many bytes at once: a pipe takes a write of up to PIPE_BUF whole or not at all,
// so a piece is either queued or dropped, never split.
constexpr std::size_t kPieceFloats = PIPE_BUF / sizeof(float);

}  // namespace

double VoiceDelayMs(double face_delay_ms, double block_ms, double output_latency_ms) {
  return std::max(0.0, face_delay_ms - std::max(0.0, block_ms) - std::max(0.0, output_latency_ms));
}

VoiceQueue::VoiceQueue(std::size_t capacity, std::size_t delay_samples)
    : ring_(capacity + delay_samples), max_delay_(delay_samples), delay_(delay_samples) {}

bool VoiceQueue::WillDelay() const {
  return delay_ > 0 && dry_.load(std::memory_order_acquire) && ring_.size() == 0;
}

std::size_t VoiceQueue::room() const {
  // Always leaves room for the delay: the consumer may run the queue dry between this and the Push.
  const std::size_t free = ring_.free_space();
  return free > delay_ ? free - delay_ : 0;
}

std::size_t VoiceQueue::Push(std::span<const float> samples) {
  const std::size_t n = std::min(room(), samples.size());
  if (n == 0) return 0;
  if (WillDelay()) {
    static constexpr float kZeros[256] = {};
    for (std::size_t left = delay_; left > 0;) {
      const std::size_t k = std::min(left, std::size(kZeros));
      ring_.Push(std::span<const float>(kZeros, k));
      left -= k;
    }
  }
  dry_.store(false, std::memory_order_release);
  ring_.Push(samples.first(n));
  return n;
}

std::size_t VoiceQueue::Pull(std::span<float> out) {
  const std::size_t got = ring_.Pop(out);
  std::fill(out.begin() + static_cast<std::ptrdiff_t>(got), out.end(), 0.0f);
  if (got < out.size()) dry_.store(true, std::memory_order_release);
  return got;
}

int RunPlaybackHelper(const PlaybackOptions& o, int in_fd, int out_fd) {
  std::string name;
  const PaStreamParameters device = HelperDevice(false, o.device, out_fd, &name);
  // A device that does not take the voice's rate (a JACK server at 48 kHz, say) gets it resampled.
  const int rate = HelperRate(false, device, o.sample_rate);
  const double ratio = static_cast<double>(rate) / static_cast<double>(o.sample_rate);
  std::unique_ptr<Resampler> resampler;
  if (rate != o.sample_rate) resampler = std::make_unique<Resampler>(o.sample_rate, rate);
  Shared shared(static_cast<std::size_t>(rate) * 2,
                static_cast<std::size_t>(o.delay_ms * static_cast<double>(rate) / 1000.0));
  shared.last_callback_ns.store(MonotonicNs());
  const int block = std::max(16, static_cast<int>(std::lround(o.block_frames * ratio)));
  PaStream* pa = OpenHelperStream(false, device, name + " at " + std::to_string(rate) + " Hz", rate, block,
                                  Callback, &shared, out_fd);
  // The device's block and its output latency are part of the voice's way to the air: off the delay. The
  // latency is the larger of what the stream's info reports and what its callbacks last saw (set again
  // before every read from the pipe, so each utterance that starts on a dry queue gets the latest).
  const PaStreamInfo* info = Pa_GetStreamInfo(pa);
  const double info_latency_s = info != nullptr ? info->outputLatency : 0.0;
  const auto set_delay = [&] {
    const double latency_s = std::max(info_latency_s, shared.dac_lead_s.load(std::memory_order_relaxed));
    const double delay_ms = VoiceDelayMs(o.delay_ms, 1000.0 * block / rate, 1000.0 * latency_s);
    shared.queue.SetDelay(static_cast<std::size_t>(delay_ms * static_cast<double>(rate) / 1000.0));
  };
  set_delay();
  std::vector<std::byte> bytes(64 * 1024);
  std::vector<float> samples(bytes.size() / sizeof(float));
  std::vector<float> converted(static_cast<std::size_t>(static_cast<double>(samples.size()) * ratio) + 256);
  std::size_t carry = 0;  // bytes of an incomplete sample
  bool input_over = false;
  const std::int64_t drain_ns = 2'000'000'000;
  std::int64_t over_at = 0;
  for (;;) {
    set_delay();  // before the room is read: what is read below then fits whatever the delay
    // Takes from the pipe only what the queue has room for (in the voice's samples, with a margin for
    // the resampler): a full queue holds the daemon back, and the daemon drops (and counts) what the
    // pipe then refuses.
    const double room_samples = static_cast<double>(shared.queue.room()) / ratio - (resampler ? 64.0 : 0.0);
    const std::size_t room = room_samples > 0 ? static_cast<std::size_t>(room_samples) * sizeof(float) : 0;
    if (!input_over && room > carry + sizeof(float)) {
      pollfd pfd{in_fd, POLLIN, 0};
      ::poll(&pfd, 1, 5);
      if (pfd.revents & (POLLIN | POLLHUP | POLLERR)) {
        const std::size_t want = std::min(bytes.size(), room) - carry;
        const ssize_t n = ::read(in_fd, bytes.data() + carry, want);
        if (n == 0 || (n < 0 && errno != EINTR && errno != EAGAIN)) {
          input_over = true;
          over_at = MonotonicNs();
        } else if (n > 0) {
          const std::size_t have = carry + static_cast<std::size_t>(n);
          const std::size_t whole = have / sizeof(float);
          std::memcpy(samples.data(), bytes.data(), whole * sizeof(float));
          std::span<const float> in(samples.data(), whole);
          if (resampler) in = ResampleChunk(*resampler, in, converted);
          shared.queue.Push(in);
          carry = have - whole * sizeof(float);
          std::memmove(bytes.data(), bytes.data() + whole * sizeof(float), carry);
        }
      }
    } else {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    // The daemon is done with us: play what is queued (at most 2 s), then go.
    if (input_over && (shared.queue.empty() || MonotonicNs() - over_at > drain_ns)) std::_Exit(0);
    HelperCheckAlive(pa, shared.last_callback_ns.load(std::memory_order_acquire), o.stall_ms, name,
                     "asking for audio", out_fd);
  }
}

// ---- VoiceOutput --------------------------------------------------------------------------------------

VoiceOutput::VoiceOutput(const DaemonConfig& config, Stream* stream, double delay_ms)
    : config_(config),
      stream_(stream),
      delay_ms_(delay_ms),
      buf_(4096),
      backoff_ms_(config.tts_output_retry_initial_ms) {
  if (config_.tts_output_device != "none") Start();
}

VoiceOutput::~VoiceOutput() {
  // End of input: the helper plays what it has queued and exits; it is killed if it does not soon.
  if (to_helper_ >= 0) ::close(to_helper_);
  for (int i = 0; i < 20 && pid_ > 0; ++i) {
    if (::waitpid(pid_, nullptr, WNOHANG) == pid_) {
      pid_ = -1;
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  KillChild(&pid_);
  if (from_helper_ >= 0) ::close(from_helper_);
}

void VoiceOutput::Start() {
  int in[2], out[2];
  if (::pipe2(in, O_CLOEXEC) != 0 || ::pipe2(out, O_CLOEXEC) != 0) {
    Fail(std::string("pipe: ") + std::strerror(errno));
    return;
  }
  // A small pipe (a quarter of a second of voice) so a helper that stops reading is noticed soon.
  ::fcntl(in[1], F_SETPIPE_SZ, 16384);
  ::fcntl(in[1], F_SETFL, O_NONBLOCK);
  ::fcntl(out[0], F_SETFL, O_NONBLOCK);
  const std::string program =
      config_.tts_playback_command.empty() ? SelfExecutable() : config_.tts_playback_command;
  const std::string failure =
      SpawnChild({program, "--playback-helper", "--device", config_.tts_output_device, "--rate", "16000",
                  "--block", "320", "--stall-ms", std::to_string(config_.tts_output_stall_ms), "--delay-ms",
                  std::to_string(delay_ms_)},
                 in[0], out[1], &pid_);
  ::close(in[0]);
  ::close(out[1]);
  to_helper_ = in[1];
  from_helper_ = out[0];
  started_ns_ = MonotonicNs();
  full_since_ns_ = 0;
  opened_ = false;
  reader_ = CaptureReader();
  if (!failure.empty()) Fail("the playback helper: " + failure);
}

void VoiceOutput::Fail(const std::string& why) {
  KillChild(&pid_);
  if (to_helper_ >= 0) ::close(to_helper_);
  if (from_helper_ >= 0) ::close(from_helper_);
  to_helper_ = from_helper_ = -1;
  opened_ = false;
  stream_->counters().device_errors.fetch_add(1, std::memory_order_relaxed);
  retry_at_ns_ = MonotonicNs() + static_cast<std::int64_t>(backoff_ms_ * 1e6);
  spdlog::error("stream '{}': voice output: {}; the voice is not played, retrying in {:.0f} ms",
                stream_->id(), why, backoff_ms_);
  backoff_ms_ = std::min(backoff_ms_ * 2, config_.tts_output_retry_max_ms);
}

void VoiceOutput::Poll() {
  if (config_.tts_output_device == "none") return;
  const std::int64_t now = MonotonicNs();
  if (pid_ <= 0) {
    if (now >= retry_at_ns_) Start();
    return;
  }
  bool ended = false;
  try {
    for (;;) {
      const ssize_t n = ::read(from_helper_, buf_.data(), buf_.size());
      if (n > 0) {
        reader_.Feed(std::span<const std::byte>(buf_.data(), static_cast<std::size_t>(n)));
        continue;
      }
      if (n < 0 && errno == EINTR) continue;
      ended = !(n < 0 && errno == EAGAIN);
      break;
    }
    CaptureRecord kind;
    std::span<const std::byte> payload;
    while (reader_.Next(&kind, &payload)) {
      const std::string_view text(reinterpret_cast<const char*>(payload.data()), payload.size());
      if (kind == CaptureRecord::kOpened) {
        opened_ = true;
        backoff_ms_ = config_.tts_output_retry_initial_ms;
        spdlog::info("stream '{}': playing the voice on '{}' (helper pid {})", stream_->id(), text,
                     static_cast<long>(pid_));
      } else if (kind == CaptureRecord::kError) {
        Fail(std::string(text));
        return;
      }
    }
  } catch (const std::exception& e) {
    Fail(e.what());
    return;
  }
  if (ended) {
    // Its last words (an error record) were read above; this is a helper that ended without any.
    Fail(opened_ ? "the playback helper ended without a word (crashed?): device lost"
                 : "the playback helper ended before opening a device");
    return;
  }
  const double open_limit_ms = config_.tts_output_stall_ms + 5000.0;
  if (!opened_ && static_cast<double>(now - started_ns_) / 1e6 > open_limit_ms) {
    Fail("the playback helper did not open a device within " +
         std::to_string(static_cast<int>(open_limit_ms)) + " ms");
  } else if (full_since_ns_ > 0 &&
             static_cast<double>(now - full_since_ns_) / 1e6 > config_.tts_output_stall_ms) {
    Fail("the playback helper took no audio for " +
         std::to_string(static_cast<int>(static_cast<double>(now - full_since_ns_) / 1e6)) +
         " ms (stopped answering): device lost");
  }
}

void VoiceOutput::Write(std::span<const float> samples) {
  if (config_.tts_output_device == "none") return;
  Poll();
  std::size_t at = 0;
  while (opened_ && at < samples.size()) {
    const std::size_t n = std::min(kPieceFloats, samples.size() - at);
    const ssize_t w = ::write(to_helper_, samples.data() + at, n * sizeof(float));
    if (w < 0 && errno == EINTR) continue;
    if (w < 0 && errno == EAGAIN) {
      if (full_since_ns_ == 0) full_since_ns_ = MonotonicNs();
      break;
    }
    if (w < 0) {
      Fail(std::string("the playback helper went away: ") + std::strerror(errno));
      break;
    }
    full_since_ns_ = 0;
    at += n;
  }
  if (at < samples.size())
    stream_->counters().voice_dropped.fetch_add(static_cast<std::int64_t>(samples.size() - at),
                                                std::memory_order_relaxed);
}

}  // namespace speechmesh::daemon
