// The inference thread: it drains every stream's queues into that stream's FrameSynthesizer and
// publishes each frame on the PUB socket the moment it is ready, plus a status.<stream> message every
// status interval. It never blocks on a peer (PUB sends are non-blocking; a refused frame is counted as
// dropped), never locks on the frame path, logs nothing itself, and allocates only when a stream's
// synthesizer is (re)built: a new stream or a reloaded model.
//
// Threading: Run() is the inference thread. AddStream(), FindStream(), SetModel(), Wake(), RequestStop()
// and the getters may be called from any thread.
#pragma once

#include <atomic>
#include <memory>
#include <mutex>
#include <string>
#include <vector>
#include <zmq.hpp>

#include "core/model/face_model.h"
#include "core/model/stream_synth.h"
#include "daemon/config.h"
#include "daemon/stream.h"
#include "protocol/messages.h"

namespace speechmesh::daemon {

// A model ready to serve: the model, its inventory, its checksum and the control reply describing it.
struct LoadedModel {
  explicit LoadedModel(PhonemeInventory inv) : inventory(std::move(inv)) {}
  std::string path;
  FaceModel model;
  PhonemeInventory inventory;
  std::string sha256;
  std::string model_reply;  // the encoded answer to {"type":"model"}
  StreamOptions options;
  StreamOptions recognized_options;  // for streams with recognised labels: their longer label wait
  double lookahead_ms = 0.0;
};
// Loads and checks the configured model and inventory. Throws speechmesh::Error naming the file.
std::shared_ptr<const LoadedModel> LoadServingModel(const DaemonConfig& config);

class Engine {
 public:
  // `pub` is used only by the inference thread once Run() starts.
  Engine(const DaemonConfig& config, std::shared_ptr<const LoadedModel> model, zmq::socket_t* pub);

  // A new stream (nullptr when max_streams are in use or the id exists). Allocates; thread-safe.
  // `recognized`: its labels will come from a recogniser (the longer label wait).
  Stream* AddStream(const std::string& id, const std::string& source, bool recognized = false);
  Stream* FindStream(const std::string& id) const;
  std::size_t stream_count() const { return count_.load(std::memory_order_acquire); }
  Stream* stream(std::size_t i) const { return slots_[i].get(); }

  // Hands a new model over; the inference thread switches every stream to it between two frames.
  void SetModel(std::shared_ptr<const LoadedModel> model);
  std::shared_ptr<const LoadedModel> model() const;
  const DaemonConfig& config() const { return config_; }

  void Wake();
  void RequestStop();
  // The inference thread: returns after RequestStop(), once every frame owed has been published.
  void Run();

  protocol::DaemonStatus Status() const;
  std::atomic<std::int64_t> reloads{0}, reload_failures{0};
  std::atomic<std::int64_t> protocol_errors{0};  // messages that named no usable stream
  std::atomic<std::int64_t> streams_refused{0};

 private:
  bool Service(Stream& s);
  void Drain(Stream& s);
  bool DrainRecognized(Stream& s);
  void FinishSegment(Stream& s);
  void StartSegment(Stream& s, bool restart);
  void Publish(Stream& s, std::span<const float> coeffs, bool degraded, bool neutral, float closure = 0.0f);
  void PublishStatus(Stream& s);
  void TakeOverModel(Stream& s);
  void PushLabel(Stream& s, PhonemeEvent ev, bool remember);
  std::unique_ptr<FrameSynthesizer> MakeSynth(const Stream& s) const;

  DaemonConfig config_;
  zmq::socket_t* pub_;
  mutable std::mutex mu_;  // guards streams being added and the pending model; never taken per frame
  std::shared_ptr<const LoadedModel> current_;  // the inference thread's model
  std::shared_ptr<const LoadedModel> pending_;  // under mu_
  std::atomic<bool> model_pending_{false};
  std::vector<std::unique_ptr<Stream>> slots_;
  std::atomic<std::size_t> count_{0};
  std::atomic<std::uint32_t> wake_{0};
  std::atomic<bool> stop_{false};
  protocol::FrameEncoder encoder_;
  protocol::MsgBuffer status_buf_;
  std::vector<float> scratch_;
  std::vector<float> neutral_;
  std::int64_t hop_us_ = 20000;
  std::int64_t hop_samples_ = 320;
  std::int64_t start_ns_ = 0;
};

}  // namespace speechmesh::daemon
