#include "daemon/sources.h"

#include <portaudio.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <sstream>

#include "core/audio.h"
#include "core/error.h"
#include "core/labels.h"
#include "tools/tts/espeak_tts.h"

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
  if (model->model.needs_labels()) {
    if (config.file_labels.empty()) {
      throw Error("source 'file': the model is an '" + model->model.feature_set +
                  "' model and needs phoneme labels: set file.labels");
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
  EspeakTts check(config.tts_voice);  // fails early on a missing voice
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

namespace {

// A PortAudio output for the voice (blocking writes pace the feed). Null when disabled or unavailable.
struct Playback {
  PaStream* stream = nullptr;
  bool initialised = false;
  ~Playback() {
    if (stream != nullptr) {
      Pa_StopStream(stream);
      Pa_CloseStream(stream);
    }
    if (initialised) Pa_Terminate();
  }
};

PaDeviceIndex FindDevice(const std::string& name, bool input) {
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

}  // namespace

void TtsSource::Speak(const std::string& text, const std::string& voice) {
  TtsVoice v;
  v.name = voice.empty() ? config_.tts_voice : voice;
  TtsResult r;
  LabelSequence labels;
  try {
    EspeakTts tts(v.name);
    r = tts.Synthesize(text, v);
    labels = LabelsFromTts(r, engine_->model()->inventory, {}, "say request");
  } catch (const std::exception& e) {
    spdlog::error("stream '{}': say: {}", stream_->id(), e.what());
    return;
  }
  const std::vector<float> audio = Resample(r.samples, r.sample_rate, 16000);
  // Label times are in the utterance's own time base, as are the samples.
  Playback out;
  if (config_.tts_output_device != "none") {
    if (Pa_Initialize() == paNoError) {
      out.initialised = true;
      PaStreamParameters p{};
      p.device = FindDevice(config_.tts_output_device, false);
      if (p.device != paNoDevice) {
        p.channelCount = 1;
        p.sampleFormat = paFloat32;
        p.suggestedLatency = Pa_GetDeviceInfo(p.device)->defaultLowOutputLatency;
        if (Pa_OpenStream(&out.stream, nullptr, &p, 16000, kHop, paNoFlag, nullptr, nullptr) != paNoError ||
            Pa_StartStream(out.stream) != paNoError) {
          out.stream = nullptr;
        }
      }
    }
    if (out.stream == nullptr) {
      spdlog::warn("stream '{}': tts output device '{}' unavailable: the voice is not played", stream_->id(),
                   config_.tts_output_device);
    }
  }
  Command seg;
  seg.kind = CommandKind::kSegment;
  Push(stream_, engine_, seg, stop_);
  spdlog::info("stream '{}': saying \"{}\" ({:.2f} s, {} phonemes)", stream_->id(), text.substr(0, 80),
               static_cast<double>(audio.size()) / 16000.0, labels.labels.size());
  ChunkHook hook;
  if (out.stream != nullptr) {
    // The blocking write paces the feed: the voice and the face leave together.
    hook = [&](std::span<const float> chunk) {
      Pa_WriteStream(out.stream, chunk.data(), static_cast<unsigned long>(chunk.size()));
      return !stop_.load();
    };
  }
  FeedUtterance(stream_, engine_, audio, &labels, out.stream != nullptr ? 0.0 : 1.0, 500.0,
                /*stream_over=*/false, stop_, hook);
}

void TtsSource::Run() {
  auto next_idle = Clock::now();
  const auto idle_period = config_.tts_idle_fps > 0
                               ? std::chrono::duration_cast<Clock::duration>(
                                     std::chrono::duration<double>(1.0 / config_.tts_idle_fps))
                               : Clock::duration::zero();
  while (!stop_.load()) {
    std::pair<std::string, std::string> job;
    {
      std::unique_lock<std::mutex> lock(mu_);
      const auto until = idle_period.count() > 0 ? next_idle : Clock::now() + std::chrono::milliseconds(100);
      cv_.wait_until(lock, until, [&] { return stop_.load() || !queue_.empty(); });
      if (stop_.load()) break;
      if (!queue_.empty()) {
        job = std::move(queue_.front());
        queue_.pop_front();
      }
    }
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
}

// ---- MicSource ----------------------------------------------------------------------------------------

struct MicSource::Shared {
  explicit Shared(std::size_t capacity) : ring(capacity) {}
  SpscRing<float> ring;
  std::atomic<std::int64_t> last_callback_ns{0};
  std::atomic<std::int64_t> overflows{0};  // PortAudio's input-overflow flags
  std::atomic<std::int64_t> dropped{0};    // samples the full ring refused
};

namespace {

// The real-time callback: copies, counts, returns. No allocation, lock, log or Pa_* call.
int MicCallback(const void* input, void*, unsigned long frames, const PaStreamCallbackTimeInfo*,
                PaStreamCallbackFlags flags, void* user) {
  auto* sh = static_cast<MicSource::Shared*>(user);
  if (flags & paInputOverflow) sh->overflows.fetch_add(1, std::memory_order_relaxed);
  if (input != nullptr && !sh->ring.Push(std::span<const float>(static_cast<const float*>(input), frames))) {
    sh->dropped.fetch_add(static_cast<std::int64_t>(frames), std::memory_order_relaxed);
  }
  sh->last_callback_ns.store(MonotonicNs(), std::memory_order_release);
  return paContinue;
}

}  // namespace

MicSource::MicSource(const DaemonConfig& config, Engine* engine, Stream* stream)
    : config_(config),
      engine_(engine),
      stream_(stream),
      shared_(std::make_unique<Shared>(static_cast<std::size_t>(config.mic_sample_rate) * 2)) {}

MicSource::~MicSource() { Stop(); }

void MicSource::Start() {
  thread_ = std::thread([this] { Run(); });
}

void MicSource::Stop() {
  stop_.store(true);
  if (thread_.joinable()) thread_.join();
}

void MicSource::Run() {
  auto backoff = std::chrono::duration<double, std::milli>(config_.mic_retry_initial_ms);
  std::unique_ptr<Resampler> resampler;
  if (config_.mic_sample_rate != 16000)
    resampler = std::make_unique<Resampler>(config_.mic_sample_rate, 16000);
  std::vector<float> raw(static_cast<std::size_t>(config_.mic_sample_rate)), out(16000 + 64);
  auto neutral_frames = [&](std::chrono::duration<double, std::milli> span) {
    // The device is gone: neutral frames at 50 fps for `span`, then try again.
    const auto end = Clock::now() + std::chrono::duration_cast<Clock::duration>(span);
    auto next = Clock::now();
    while (!stop_.load() && Clock::now() < end) {
      Command c;
      c.kind = CommandKind::kNeutral;
      c.count = 1;
      Push(stream_, engine_, c, stop_);
      engine_->Wake();
      next += std::chrono::milliseconds(20);
      std::this_thread::sleep_until(next);
    }
  };
  while (!stop_.load()) {
    PaStream* pa = nullptr;
    std::string failure;
    if (const PaError e = Pa_Initialize(); e != paNoError) {
      failure = std::string("PortAudio: ") + Pa_GetErrorText(e);
    } else {
      PaStreamParameters p{};
      p.device = FindDevice(config_.mic_device, true);
      if (p.device == paNoDevice) {
        failure = config_.mic_device.empty() ? "no audio input device (PortAudio found none)"
                                             : "no audio input device matching '" + config_.mic_device + "'";
      } else {
        p.channelCount = 1;
        p.sampleFormat = paFloat32;
        p.suggestedLatency = Pa_GetDeviceInfo(p.device)->defaultLowInputLatency;
        const PaError oe = Pa_OpenStream(&pa, &p, nullptr, config_.mic_sample_rate,
                                         static_cast<unsigned long>(config_.mic_block_frames), paNoFlag,
                                         MicCallback, shared_.get());
        if (oe != paNoError) {
          failure =
              std::string("cannot open '") + Pa_GetDeviceInfo(p.device)->name + "': " + Pa_GetErrorText(oe);
          pa = nullptr;
        } else if (const PaError se = Pa_StartStream(pa); se != paNoError) {
          failure =
              std::string("cannot start '") + Pa_GetDeviceInfo(p.device)->name + "': " + Pa_GetErrorText(se);
          Pa_CloseStream(pa);
          pa = nullptr;
        } else {
          spdlog::info("stream '{}': capturing from '{}' at {} Hz, {} samples per block", stream_->id(),
                       Pa_GetDeviceInfo(p.device)->name, config_.mic_sample_rate, config_.mic_block_frames);
        }
      }
    }
    if (pa == nullptr) {
      Pa_Terminate();
      stream_->counters().device_errors.fetch_add(1, std::memory_order_relaxed);
      spdlog::error("stream '{}': microphone: {}; neutral face, retrying in {:.0f} ms", stream_->id(),
                    failure, backoff.count());
      neutral_frames(backoff);
      backoff = std::min(backoff * 2, std::chrono::duration<double, std::milli>(config_.mic_retry_max_ms));
      continue;
    }
    backoff = std::chrono::duration<double, std::milli>(config_.mic_retry_initial_ms);
    shared_->last_callback_ns.store(MonotonicNs());
    std::int64_t reported_overflows = 0, reported_dropped = 0;
    while (!stop_.load()) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
      const std::size_t got = shared_->ring.Pop(raw);
      if (got > 0) {
        std::span<const float> in(raw.data(), got);
        std::span<const float> samples = in;
        if (resampler) {
          std::size_t consumed = 0, produced = 0;
          while (consumed < in.size()) {
            const auto r =
                resampler->Process(in.subspan(consumed), std::span<float>(out).subspan(produced), false);
            consumed += r.consumed;
            produced += r.produced;
            if (r.consumed == 0 && r.produced == 0) break;
          }
          samples = std::span<const float>(out.data(), produced);
        }
        stream_->PushAudio(samples, shared_->last_callback_ns.load(std::memory_order_acquire));
        engine_->Wake();
      }
      const std::int64_t ov = shared_->overflows.load(), dr = shared_->dropped.load();
      if (dr != reported_dropped) {
        stream_->counters().overruns.fetch_add(dr - reported_dropped, std::memory_order_relaxed);
        reported_dropped = dr;
      }
      if (ov != reported_overflows) {
        stream_->counters().overruns.fetch_add(ov - reported_overflows, std::memory_order_relaxed);
        spdlog::warn("stream '{}': microphone input overflow ({} so far)", stream_->id(), ov);
        reported_overflows = ov;
      }
      const double silent_ms =
          static_cast<double>(MonotonicNs() - shared_->last_callback_ns.load(std::memory_order_acquire)) /
          1e6;
      if (Pa_IsStreamActive(pa) != 1 || silent_ms > config_.mic_stall_ms) {
        stream_->counters().device_errors.fetch_add(1, std::memory_order_relaxed);
        spdlog::error(
            "stream '{}': the microphone stopped delivering audio ({:.0f} ms without a callback): "
            "device lost; neutral face, reopening",
            stream_->id(), silent_ms);
        break;
      }
    }
    Command end;
    end.kind = CommandKind::kEnd;
    Push(stream_, engine_, end, stop_);
    // Closing a stream whose server died can block inside PortAudio (its JACK host waits for a callback
    // that never comes): tear down on a helper thread while this one keeps the face neutral.
    auto torn = std::make_shared<std::atomic<bool>>(false);
    std::thread teardown([pa, torn] {
      Pa_AbortStream(pa);
      Pa_CloseStream(pa);
      Pa_Terminate();
      torn->store(true);
    });
    while (!torn->load() && !stop_.load()) neutral_frames(std::chrono::milliseconds(100));
    if (torn->load()) {
      teardown.join();
    } else {
      teardown.detach();  // stopping: the process exits without waiting for PortAudio
      break;
    }
    if (!stop_.load()) neutral_frames(backoff);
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
