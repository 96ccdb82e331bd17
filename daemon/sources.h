// The local sources, each one stream and one producer thread:
//  - FileSource: replays an audio file and its labels at real-time pace, faster, or as fast as the
//    queue takes them; each phoneme event goes `label_lead_ms` ahead of the audio that reaches it.
//  - TtsSource: speaks the texts of "say" requests with espeak-ng or flite (voices/tts.h) and streams
//    their audio and phoneme events like a file at real-time pace; between utterances it publishes
//    neutral frames. With tts.output_device it also plays the voice, delayed by the model's look-ahead
//    so that voice and face leave together, through a playback helper process (daemon/playback.h) it
//    restarts after a failure.
//  - MicSource: PortAudio capture in a child process (daemon/capture.h: `speechmeshd --capture-helper`,
//    or mic.capture_command). The helper's audio callback only copies into a preallocated ring; the
//    source thread reads the helper's records, resamples and feeds the stream. A device that vanishes
//    (the helper reports it, dies, or sends no audio for mic.stall_ms) is reported, the helper is
//    killed, the face goes neutral, and a new helper is started with exponential backoff until the
//    device is back. A helper stuck inside PortAudio is killed like any other.
#pragma once

#include <atomic>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "daemon/engine.h"
#include "daemon/playback.h"

namespace speechmesh::daemon {

class Source {
 public:
  virtual ~Source() = default;
  virtual void Start() = 0;
  // Stops producing (the stream's input ends) and joins the thread.
  virtual void Stop() = 0;
};

class FileSource final : public Source {
 public:
  FileSource(const DaemonConfig& config, Engine* engine, Stream* stream);
  ~FileSource() override { Stop(); }
  void Start() override;
  void Stop() override;

 private:
  void Run();
  DaemonConfig config_;
  Engine* engine_;
  Stream* stream_;
  std::vector<float> audio_;
  LabelSequence labels_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

class TtsSource final : public Source {
 public:
  TtsSource(const DaemonConfig& config, Engine* engine, Stream* stream);
  ~TtsSource() override { Stop(); }
  void Start() override;
  void Stop() override;
  // Queues a text; returns "" or the reason it was refused. Thread-safe.
  std::string Say(const std::string& text, const std::string& voice);

 private:
  void Run();
  void Speak(const std::string& text, const std::string& voice);
  DaemonConfig config_;
  Engine* engine_;
  Stream* stream_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::pair<std::string, std::string>> queue_;
  std::atomic<bool> stop_{false};
  std::unique_ptr<VoiceOutput> voice_;  // the source thread's; null when tts.output_device = "none"
  std::thread thread_;
};

class MicSource final : public Source {
 public:
  MicSource(const DaemonConfig& config, Engine* engine, Stream* stream);
  ~MicSource() override;
  void Start() override;
  void Stop() override;

 private:
  void Run();
  DaemonConfig config_;
  Engine* engine_;
  Stream* stream_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

// Lists PortAudio's devices (for `speechmeshd --list-devices`).
std::string ListAudioDevices();

}  // namespace speechmesh::daemon
