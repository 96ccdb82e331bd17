#include "daemon/sources.h"

#include <fcntl.h>
#include <poll.h>
#include <portaudio.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <sstream>

#include "core/base/error.h"
#include "core/speech/audio.h"
#include "core/speech/labels.h"
#include "daemon/capture.h"
#include "daemon/child_process.h"
#include "daemon/playback.h"
#include "platform/thread_name.h"
#include "voices/tts.h"

namespace speechmesh::daemon {
namespace {

using Clock = std::chrono::steady_clock;
constexpr std::size_t kHop = 320;

// Waits until the stream's queues have room (the engine drains them), or `stop`.
bool WaitRoom(Stream* s, Engine* engine, std::size_t samples, const std::atomic<bool>& stop) {
  while (s->free_samples() < samples || s->free_commands() < 4) {
    if (stop.load()) return false;
    engine->Wake();
    std::this_thread::sleep_for(std::chrono::microseconds(500));
  }
  return true;
}

void Push(Stream* s, Engine* engine, Command c, const std::atomic<bool>& stop) {
  c.arrival_ns = MonotonicNs();
  if (WaitRoom(s, engine, 0, stop)) s->PushCommand(c);
}

// Called per 20 ms chunk while an utterance is fed; returns false to stop.
using ChunkHook = std::function<bool(std::span<const float> chunk)>;

// Feeds one utterance: 20 ms chunks of 16 kHz audio, each label `lead_ms` before the audio reaches it,
// paced at `speed` x real time (0: as fast as the queue takes it), then kEnd (of the stream too when
// `stream_over`).
void FeedUtterance(Stream* s, Engine* engine, std::span<const float> audio, const LabelSequence* labels,
                   double speed, double lead_ms, bool stream_over, const std::atomic<bool>& stop,
                   const ChunkHook& hook = {}) {
  const auto t0 = Clock::now();
  std::size_t next_label = 0;
  const std::size_t n_labels = labels != nullptr ? labels->labels.size() : 0;
  const auto lead = MillisToMicros(lead_ms);
  for (std::size_t at = 0; at < audio.size() && !stop.load(); at += kHop) {
    const std::size_t n = std::min(kHop, audio.size() - at);
    const auto chunk_end_us = static_cast<Micros>((at + n) * 1000000 / 16000);
    bool pushed_label = false;
    while (next_label < n_labels && labels->labels[next_label].start <= chunk_end_us + lead) {
      const PhoneLabel& l = labels->labels[next_label++];
      Command c;
      c.kind = CommandKind::kLabel;
      c.a = l.start;
      c.b = l.end;
      c.phone = l.phone;
      Push(s, engine, c, stop);
      pushed_label = true;
    }
    if (pushed_label) {
      Command w;
      w.kind = CommandKind::kWatermark;
      w.a = next_label < n_labels ? labels->labels[next_label].start : labels->labels.back().end;
      Push(s, engine, w, stop);
    }
    if (hook && !hook(audio.subspan(at, n))) break;
    if (!WaitRoom(s, engine, n, stop)) break;
    s->PushAudio(audio.subspan(at, n), MonotonicNs());
    engine->Wake();
    if (speed > 0.0) {
      const auto due = t0 + std::chrono::duration_cast<Clock::duration>(
                                std::chrono::duration<double>(static_cast<double>(at + n) / 16000.0 / speed));
      std::this_thread::sleep_until(due);
    }
  }
  if (!s->FlushRecognizer(engine->config().recognizer_flush_ms)) {
    spdlog::warn("stream '{}': the recogniser's last labels did not come in time", s->id());
  }
  Command e;
  e.kind = CommandKind::kEnd;
  e.count = stream_over ? 1 : 0;
  Push(s, engine, e, stop);
  engine->Wake();
}

}  // namespace

// ---- FileSource ---------------------------------------------------------------------------------------

FileSource::FileSource(const DaemonConfig& config, Engine* engine, Stream* stream)
    : config_(config), engine_(engine), stream_(stream) {
  if (config.file_audio.empty()) throw Error("source 'file': set file.audio to the audio file to replay");
  audio_ = ReadAudioFile(config.file_audio).samples;
  const auto model = engine->model();
  if (stream->recognizer_feed() != nullptr) {
    // Recognised labels: the file's own (if any) are not used.
  } else if (model->model.needs_labels()) {
    if (config.file_labels.empty()) {
      throw Error("source 'file': the model is an '" + model->model.feature_set +
                  "' model and needs phoneme labels: set file.labels, or recognizer.mode = auto");
    }
    labels_ = ReadLabelFile(config.file_labels, model->inventory);
  } else if (!config.file_labels.empty()) {
    labels_ = ReadLabelFile(config.file_labels, model->inventory);
  }
}

void FileSource::Start() {
  thread_ = std::thread([this] { Run(); });
}

void FileSource::Stop() {
  stop_.store(true);
  if (thread_.joinable()) thread_.join();
}

void FileSource::Run() {
  NameThisThread("sm-file");
  bool first = true;
  do {
    if (!first) {
      Command r;
      r.kind = CommandKind::kRestart;
      Push(stream_, engine_, r, stop_);
    }
    first = false;
    spdlog::info(
        "stream '{}': replaying '{}' ({:.2f} s) at {}", stream_->id(), config_.file_audio,
        static_cast<double>(audio_.size()) / 16000.0,
        config_.file_speed > 0 ? std::to_string(config_.file_speed) + "x" : std::string("full speed"));
    FeedUtterance(stream_, engine_, audio_, labels_.labels.empty() ? nullptr : &labels_, config_.file_speed,
                  config_.file_label_lead_ms, /*stream_over=*/!config_.file_loop, stop_);
  } while (config_.file_loop && !stop_.load());
}

// ---- TtsSource ----------------------------------------------------------------------------------------

TtsSource::TtsSource(const DaemonConfig& config, Engine* engine, Stream* stream)
    : config_(config), engine_(engine), stream_(stream) {
  TtsVoiceEngine check(VoiceSpec::Parse(config.tts_voice));  // fails early on a missing voice
}

void TtsSource::Start() {
  thread_ = std::thread([this] { Run(); });
}

void TtsSource::Stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_.store(true);
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

std::string TtsSource::Say(const std::string& text, const std::string& voice) {
  if (text.empty()) return "say: the text is empty";
  std::lock_guard<std::mutex> lock(mu_);
  if (queue_.size() >= 64) return "say: 64 texts are already waiting";
  queue_.emplace_back(text, voice);
  cv_.notify_all();
  return "";
}

void TtsSource::Speak(const std::string& text, const std::string& voice) {
  TtsResult r;
  LabelSequence labels;
  try {
    TtsVoiceEngine tts(VoiceSpec::Parse(voice.empty() ? config_.tts_voice : voice));
    r = tts.Synthesize(text, TtsVoice{});
    labels = LabelsFromTts(r, engine_->model()->inventory, {}, "say request");
  } catch (const std::exception& e) {
    spdlog::error("stream '{}': say: {}", stream_->id(), e.what());
    return;
  }
  const std::vector<float> audio = Resample(r.samples, r.sample_rate, 16000);
  // Label times are in the utterance's own time base, as are the samples.
  Command seg;
  seg.kind = CommandKind::kSegment;
  Push(stream_, engine_, seg, stop_);
  spdlog::info("stream '{}': saying \"{}\" ({:.2f} s, {} phonemes)", stream_->id(), text.substr(0, 80),
               static_cast<double>(audio.size()) / 16000.0, labels.labels.size());
  ChunkHook hook;
  if (voice_) {
    // Each 20 ms chunk goes to the voice output as it goes into the analysis, paced by this thread's
    // clock (the helper never holds it back); the helper delays it by the look-ahead.
    hook = [this](std::span<const float> chunk) {
      voice_->Write(chunk);
      return true;
    };
  }
  FeedUtterance(stream_, engine_, audio, &labels, 1.0, 500.0, /*stream_over=*/false, stop_, hook);
}

void TtsSource::Run() {
  NameThisThread("sm-tts");
  if (config_.tts_output_device != "none") {
    const double delay_ms =
        config_.tts_output_delay_ms >= 0 ? config_.tts_output_delay_ms : engine_->model()->lookahead_ms;
    voice_ = std::make_unique<VoiceOutput>(config_, stream_, delay_ms);
  }
  auto next_idle = Clock::now();
  const auto idle_period = config_.tts_idle_fps > 0
                               ? std::chrono::duration_cast<Clock::duration>(
                                     std::chrono::duration<double>(1.0 / config_.tts_idle_fps))
                               : Clock::duration::zero();
  while (!stop_.load()) {
    std::pair<std::string, std::string> job;
    {
      std::unique_lock<std::mutex> lock(mu_);
      auto until = idle_period.count() > 0 ? next_idle : Clock::now() + std::chrono::milliseconds(100);
      if (voice_) until = std::min(until, Clock::now() + std::chrono::milliseconds(50));
      cv_.wait_until(lock, until, [&] { return stop_.load() || !queue_.empty(); });
      if (stop_.load()) break;
      if (!queue_.empty()) {
        job = std::move(queue_.front());
        queue_.pop_front();
      }
    }
    if (voice_) voice_->Poll();  // notices a failed output and reopens it while idle
    if (!job.first.empty()) {
      Speak(job.first, job.second);
      next_idle = Clock::now();
      continue;
    }
    if (idle_period.count() > 0 && Clock::now() >= next_idle) {
      // One neutral frame per period of wall time: the face rests between utterances.
      Command c;
      c.kind = CommandKind::kNeutral;
      c.count = 1;
      Push(stream_, engine_, c, stop_);
      engine_->Wake();
      next_idle += idle_period;
      if (Clock::now() - next_idle > std::chrono::seconds(1)) next_idle = Clock::now();
    }
  }
  voice_.reset();  // the helper plays what it has queued (briefly) and goes
}

// ---- MicSource ----------------------------------------------------------------------------------------

namespace {

// The capture helper as a child process: its stdout is the read end of a pipe.
struct Helper {
  pid_t pid = -1;
  int fd = -1;
  void Kill() {
    KillChild(&pid);
    if (fd >= 0) ::close(fd);
    fd = -1;
  }
};

// Starts the helper, or returns the reason it could not be started.
std::string SpawnHelper(const DaemonConfig& c, Helper* h) {
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) return std::string("pipe: ") + std::strerror(errno);
  const std::string program = c.mic_capture_command.empty() ? SelfExecutable() : c.mic_capture_command;
  const std::string failure = SpawnChild(
      {program, "--capture-helper", "--device", c.mic_device, "--rate", std::to_string(c.mic_sample_rate),
       "--block", std::to_string(c.mic_block_frames), "--stall-ms", std::to_string(c.mic_stall_ms)},
      -1, fds[1], &h->pid);
  ::close(fds[1]);
  if (!failure.empty()) {
    ::close(fds[0]);
    return "the capture helper: " + failure;
  }
  h->fd = fds[0];
  return "";
}

}  // namespace

MicSource::MicSource(const DaemonConfig& config, Engine* engine, Stream* stream)
    : config_(config), engine_(engine), stream_(stream) {}

MicSource::~MicSource() { Stop(); }

void MicSource::Start() {
  thread_ = std::thread([this] { Run(); });
}

void MicSource::Stop() {
  stop_.store(true);
  if (thread_.joinable()) thread_.join();
}

void MicSource::Run() {
  NameThisThread("sm-mic");
  using Ms = std::chrono::duration<double, std::milli>;
  auto backoff = Ms(config_.mic_retry_initial_ms);
  std::unique_ptr<Resampler> resampler;
  if (config_.mic_sample_rate != 16000)
    resampler = std::make_unique<Resampler>(config_.mic_sample_rate, 16000);
  std::vector<float> samples(static_cast<std::size_t>(config_.mic_sample_rate)), out(16000 + 64);
  std::vector<std::byte> chunk(64 * 1024);
  auto neutral = [&] {
    stream_->FlushRecognizer(config_.recognizer_flush_ms);  // the labels of the audio before the gap
    Command c;
    c.kind = CommandKind::kNeutral;
    c.count = 1;
    Push(stream_, engine_, c, stop_);
    engine_->Wake();
  };
  auto neutral_frames = [&](Ms span) {
    // No device: neutral frames at 50 fps for `span`.
    const auto end = Clock::now() + std::chrono::duration_cast<Clock::duration>(span);
    auto next = Clock::now();
    while (!stop_.load() && Clock::now() < end) {
      neutral();
      next += std::chrono::milliseconds(20);
      std::this_thread::sleep_until(next);
    }
  };
  // How long a starting helper may take to open its device before it is given up on.
  const auto open_timeout = Ms(config_.mic_stall_ms + 5000.0);
  while (!stop_.load()) {
    Helper helper;
    std::string failure = SpawnHelper(config_, &helper);
    bool opened = false;
    std::int64_t reported_overflows = 0, reported_dropped = 0;
    if (failure.empty()) {
      CaptureReader reader;
      const auto started = Clock::now();
      auto last_audio = started, next_neutral = started;
      try {
        while (!stop_.load()) {
          pollfd pfd{helper.fd, POLLIN, 0};
          ::poll(&pfd, 1, 10);
          const auto now = Clock::now();
          if (pfd.revents & (POLLIN | POLLHUP | POLLERR)) {
            const ssize_t n = ::read(helper.fd, chunk.data(), chunk.size());
            if (n < 0 && errno == EINTR) continue;
            if (n <= 0) {
              if (failure.empty())
                failure = opened ? "the capture helper ended without a word (crashed?): device lost"
                                 : "the capture helper ended before opening a device";
              break;
            }
            reader.Feed(std::span<const std::byte>(chunk.data(), static_cast<std::size_t>(n)));
          }
          CaptureRecord kind;
          std::span<const std::byte> payload;
          while (reader.Next(&kind, &payload)) {
            if (kind == CaptureRecord::kOpened) {
              opened = true;
              last_audio = now;
              backoff = Ms(config_.mic_retry_initial_ms);
              spdlog::info("stream '{}': capturing from '{}' at {} Hz, {} samples per block (helper pid {})",
                           stream_->id(),
                           std::string_view(reinterpret_cast<const char*>(payload.data()), payload.size()),
                           config_.mic_sample_rate, config_.mic_block_frames, static_cast<long>(helper.pid));
            } else if (kind == CaptureRecord::kError) {
              failure.assign(reinterpret_cast<const char*>(payload.data()), payload.size());
            } else if (kind == CaptureRecord::kOverflow && payload.size() == 2 * sizeof(std::int64_t)) {
              std::int64_t totals[2];
              std::memcpy(totals, payload.data(), sizeof totals);
              stream_->counters().overruns.fetch_add(
                  totals[0] - reported_overflows + totals[1] - reported_dropped, std::memory_order_relaxed);
              if (totals[0] != reported_overflows)
                spdlog::warn("stream '{}': microphone input overflow ({} so far)", stream_->id(), totals[0]);
              reported_overflows = totals[0];
              reported_dropped = totals[1];
            } else if (kind == CaptureRecord::kAudio && opened && payload.size() >= sizeof(std::int64_t)) {
              std::int64_t captured_ns;
              std::memcpy(&captured_ns, payload.data(), sizeof captured_ns);
              const std::size_t count =
                  std::min((payload.size() - sizeof captured_ns) / sizeof(float), samples.size());
              std::memcpy(samples.data(), payload.data() + sizeof captured_ns, count * sizeof(float));
              last_audio = now;
              std::span<const float> in(samples.data(), count), feed = in;
              if (resampler) feed = ResampleChunk(*resampler, in, out);
              stream_->PushAudio(
                  feed, captured_ns);  // a live device is not held back: a full queue counts overruns
              engine_->Wake();
            }
          }
          if (!opened) {
            // Opening: the face stays neutral meanwhile, and a helper that never answers is given up on.
            if (now >= next_neutral) {
              neutral();
              next_neutral += std::chrono::milliseconds(20);
            }
            if (now - started > open_timeout) {
              failure = "the capture helper did not open a device within " +
                        std::to_string(static_cast<int>(open_timeout.count())) + " ms";
              break;
            }
          } else if (const Ms silent = now - last_audio; silent.count() > config_.mic_stall_ms) {
            failure = "no audio for " + std::to_string(static_cast<int>(silent.count())) +
                      " ms (the capture helper stopped answering): device lost";
            break;
          }
        }
      } catch (const std::exception& e) {
        failure = e.what();
      }
    }
    helper.Kill();
    if (stop_.load()) break;
    if (opened) {
      Command end;
      end.kind = CommandKind::kEnd;
      Push(stream_, engine_, end, stop_);
    }
    stream_->counters().device_errors.fetch_add(1, std::memory_order_relaxed);
    spdlog::error("stream '{}': microphone: {}; neutral face, retrying in {:.0f} ms", stream_->id(), failure,
                  backoff.count());
    neutral_frames(backoff);
    if (!opened) backoff = std::min(backoff * 2, Ms(config_.mic_retry_max_ms));
  }
}

std::string ListAudioDevices() {
  std::ostringstream out;
  if (Pa_Initialize() != paNoError) return "PortAudio could not be initialised\n";
  const int n = Pa_GetDeviceCount();
  if (n <= 0) out << "no audio devices\n";
  for (int i = 0; i < n; ++i) {
    const PaDeviceInfo* d = Pa_GetDeviceInfo(i);
    if (d == nullptr) continue;
    out << i << ": " << d->name << " (" << d->maxInputChannels << " in, " << d->maxOutputChannels << " out, "
        << d->defaultSampleRate << " Hz)" << (i == Pa_GetDefaultInputDevice() ? " [default input]" : "")
        << (i == Pa_GetDefaultOutputDevice() ? " [default output]" : "") << "\n";
  }
  Pa_Terminate();
  return out.str();
}

}  // namespace speechmesh::daemon
