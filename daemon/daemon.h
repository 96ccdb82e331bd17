// speechmeshd as an object: its sockets and threads (docs/architecture.md: the inference threads and
// their forwarder, ingest, control, spares, recognisers, VMC output) and the configured local source, with
// start, reload (SIGHUP) and an orderly stop (SIGINT/SIGTERM).
#pragma once

#include <atomic>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>
#include <zmq.hpp>

#include "daemon/config.h"
#include "daemon/engine.h"
#include "daemon/ingest.h"
#include "daemon/log.h"
#include "daemon/recognition.h"
#include "daemon/sources.h"

namespace speechmesh::daemon {

class VmcOutput;

// The daemon's configuration as the command line built it: the file (optional), then --set
// assignments and the named overrides, in that order. Reload builds it again the same way.
struct ConfigRecipe {
  std::string file;
  std::vector<std::string> settings;  // "section.key=value"
  DaemonConfig Build() const;         // throws speechmesh::Error naming the key or line
};

class Daemon {
 public:
  // Loads the model, binds every socket and builds the source. Throws speechmesh::Error.
  explicit Daemon(ConfigRecipe recipe);
  ~Daemon();
  // Starts the threads.
  void Start();
  // SIGHUP: a new config and model; on any error the old ones keep serving. Returns the error or "".
  std::string Reload();
  // Stops the sources and ingest, publishes every frame owed, closes the sockets.
  void Stop();
  Engine& engine() { return *engine_; }
  const DaemonConfig& config() const { return config_; }

 private:
  void ControlLoop();
  void ForwardFrames();
  std::string HandleControl(std::span<const std::uint8_t> bytes);
  void ConfigureSocket(zmq::socket_t& s, int max_message_bytes);

  ConfigRecipe recipe_;
  DaemonConfig config_;
  RateLimitedLog log_;
  zmq::context_t ctx_;
  zmq::socket_t pub_, pull_, rep_;
  // With more than one inference thread: each puts its messages into its own outbox, and the forwarder
  // thread sends them on pub_ (with one, the thread publishes on pub_ itself).
  std::unique_ptr<Outboxes> outboxes_;
  std::atomic<bool> forward_stop_{false};
  std::thread forward_thread_;
  std::unique_ptr<RecognizerPool> recognizers_;  // before engine_: outlives the streams' readers
  std::unique_ptr<Engine> engine_;
  std::unique_ptr<Ingest> ingest_;
  std::unique_ptr<Source> source_;
  TtsSource* tts_ = nullptr;
  std::atomic<bool> stop_io_{false};
  std::thread engine_thread_, ingest_thread_, control_thread_, spares_thread_;
  bool network_recognized_ = false;  // network streams' labels may come from a recogniser (their spares')
  std::unique_ptr<VmcOutput> vmc_;   // [vmc] enabled
  bool started_ = false, stopped_ = false;
};

// `speechmeshd --curve-keypair`: a new CURVE key pair, Z85-encoded.
std::pair<std::string, std::string> CurveKeypair();
// The public key of a Z85 secret key (what clients need).
std::string CurvePublicKey(const std::string& secret);

}  // namespace speechmesh::daemon
