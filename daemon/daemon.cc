#include "daemon/daemon.h"

#include <pthread.h>
#include <sched.h>
#include <sys/resource.h>
#include <unistd.h>
#include <zmq.h>

#include <algorithm>
#include <cerrno>
#include <cstring>

#include "core/base/error.h"
#include "core/base/text.h"
#include "daemon/control_router.h"
#include "daemon/vmc_output.h"
#include "platform/thread_name.h"
#include "recognizers/live_synthesis.h"

namespace speechmesh::daemon {

DaemonConfig ConfigRecipe::Build() const {
  DaemonConfig c;
  if (!file.empty()) {
    const std::string text = ReadFileBytes(file, "config");
    DaemonConfigSchema().ApplyToml(text, file, &c);
  }
  for (const std::string& s : settings) DaemonConfigSchema().ApplySetting(s, &c);
  CheckSecurity(c);
  return c;
}

std::pair<std::string, std::string> CurveKeypair() {
  char pub[41] = {}, sec[41] = {};
  if (zmq_curve_keypair(pub, sec) != 0) throw Error("CURVE is not available in this libzmq");
  return {pub, sec};
}

std::string CurvePublicKey(const std::string& secret) {
  char pub[41] = {};
  if (secret.size() != 40 || zmq_curve_public(pub, secret.c_str()) != 0) {
    throw Error("not a Z85 CURVE secret key (40 characters)");
  }
  return pub;
}

void Daemon::ConfigureSocket(zmq::socket_t& s, int max_message_bytes) {
  s.set(zmq::sockopt::linger, config_.linger_ms);
  if (max_message_bytes > 0) s.set(zmq::sockopt::maxmsgsize, static_cast<std::int64_t>(max_message_bytes));
  if (!config_.curve_secret_key.empty()) {
    s.set(zmq::sockopt::curve_server, 1);
    s.set(zmq::sockopt::curve_secretkey, config_.curve_secret_key);
  }
}

Daemon::Daemon(ConfigRecipe recipe) : recipe_(std::move(recipe)), config_(recipe_.Build()), ctx_(1) {
  SetUpLogging(config_.log_level);
  // stream.realtime_priority: the inference threads run at SCHED_FIFO (Engine::Run sets them). Tried
  // here on a thread of its own, so that a refusal is said once, at start. Only the inference threads: the
  // forwarder, ingest and ZeroMQ's I/O thread at SCHED_FIFO too would starve what else shares the cores.
  if (config_.realtime_priority > 0) {
    int refused = 0;
    std::thread probe([&] { refused = Engine::SetRealtime(pthread_self(), config_.realtime_priority); });
    probe.join();
    if (refused != 0) {
      spdlog::warn(
          "stream.realtime_priority = {}: not permitted ({}); the inference threads run at normal priority",
          config_.realtime_priority, std::strerror(refused));
      config_.realtime_priority = 0;
    } else {
      spdlog::info("inference threads at SCHED_FIFO priority {}", config_.realtime_priority);
    }
  }
  pub_ = zmq::socket_t(ctx_, zmq::socket_type::pub);
  pull_ = zmq::socket_t(ctx_, zmq::socket_type::pull);
  rep_ = zmq::socket_t(ctx_, zmq::socket_type::router);
  auto model = LoadServingModel(config_);
  spdlog::info("model '{}' ({}, D = {}, sha256 {}), look-ahead {:.0f} ms", config_.model,
               model->model.feature_set, model->model.pca.dim(), model->sha256.substr(0, 16),
               model->lookahead_ms);
  const int threads = config_.inference_threads > 0
                          ? config_.inference_threads
                          : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  ConfigureSocket(pub_, 0);
  pub_.set(zmq::sockopt::sndhwm, config_.publish_hwm);
  ConfigureSocket(pull_, config_.ingest_max_message_bytes);
  ConfigureSocket(rep_, config_.control_max_message_bytes);
  const std::pair<zmq::socket_t*, const std::string*> binds[] = {
      {&pub_, &config_.publish}, {&pull_, &config_.ingest}, {&rep_, &config_.control}};
  for (const auto& [sock, ep] : binds) {
    try {
      sock->bind(*ep);
    } catch (const zmq::error_t& e) {
      throw Error("cannot bind '" + *ep + "': " + e.what());
    }
  }
  if (threads == 1) {
    engine_ = std::make_unique<Engine>(config_, model, std::vector<zmq::socket_t*>{&pub_});
  } else {
    // Each inference thread's messages go through its own outbox to the forwarder, which sends them on
    // pub_. It holds as many messages as the public socket's queue (publish.hwm) or 8 a stream, whichever
    // is more, at 512 bytes each (a frame is about 200), so that a forwarder starved for a while (an
    // overloaded machine) delays frames before it drops them, as the socket does.
    const auto messages = static_cast<std::size_t>(std::max(config_.publish_hwm, 8 * config_.max_streams));
    const std::size_t bytes = std::max<std::size_t>(std::size_t{1} << 20, messages * 512);
    outboxes_ = std::make_unique<Outboxes>(static_cast<std::size_t>(threads), bytes, 65536);
    engine_ = std::make_unique<Engine>(config_, model, std::vector<zmq::socket_t*>{}, outboxes_.get());
  }
  if (config_.capacity > 0) {
    spdlog::info("{} inference thread{}; capacity {} streams (daemon.capacity; one frame costs {:.1f} us)",
                 threads, threads == 1 ? "" : "s", engine_->capacity(), model->frame_cost_us);
  } else {
    spdlog::info(
        "{} inference thread{}; admission by measured load: {} streams at first, estimated room {} (one "
        "frame "
        "costs {:.1f} us)",
        threads, threads == 1 ? "" : "s", engine_->capacity(), engine_->capacity_estimate(),
        model->frame_cost_us * config_.cost_factor);
  }
  // Recognised labels: for a model that uses labels, on every source that brings none (or on all when
  // the mode or the model says so).
  const bool uses_labels = model->model.needs_labels();
  const bool recognize_all = config_.recognizer_mode == "always" ||
                             (config_.recognizer_mode == "auto" && model->model.label_source == "recognized");
  if (config_.recognizer_mode != "off" && uses_labels) {  // a c model needs no labels: no decoder loaded
    Engine* engine = engine_.get();
    // A live-budget model brings the recogniser settings it was made for.
    RecognizerConfig rc = config_.recognizer;
    ApplyLiveTiming(model->model, &rc);
    if (model->model.live.enabled()) {
      spdlog::info(
          "live-budget model: recognizer stability {:.0f} ms, block {:.0f} ms (the model's); a frame waits "
          "for its labels until the recogniser has heard {:.0f} ms past them; mouth to face at most {:.0f} "
          "ms",
          rc.stability_ms, rc.block_ms, model->model.live.label_wait_ms, model->live_latency_ms);
    }
    recognizers_ = std::make_unique<RecognizerPool>(rc, model->inventory, [engine] { engine->Wake(); });
  }
  std::string reserved;
  if (config_.source != "network") {
    if (!protocol::ValidStreamId(config_.stream)) {
      throw Error("config 'source.stream' = '" + config_.stream + "': 1-64 characters of A-Z a-z 0-9 _ . -");
    }
    reserved = config_.stream;
    const bool has_labels =
        config_.source == "tts" || (config_.source == "file" && !config_.file_labels.empty());
    const bool recognize =
        recognizers_ && uses_labels && config_.source != "tts" && (recognize_all || !has_labels);
    Stream* s = engine_->AddStream(config_.stream, config_.source, recognize);
    if (recognize) {
      RecognizerFeed* feed = recognizers_->Attach(s);
      if (feed == nullptr) throw Error("recognizer.max_streams = 0: no recogniser for the local source");
      s->SetRecognizer(feed);
      spdlog::info("stream '{}': labels from the phone recogniser ({})", config_.stream,
                   config_.recognizer.engine);
    } else if (has_labels) {
      s->counters().labels.store(config_.source == "tts" ? LabelSource::kTts : LabelSource::kFile);
    }
    if (config_.source == "file") {
      source_ = std::make_unique<FileSource>(config_, engine_.get(), s);
    } else if (config_.source == "tts") {
      auto t = std::make_unique<TtsSource>(config_, engine_.get(), s);
      tts_ = t.get();
      source_ = std::move(t);
    } else {
      if (uses_labels && !recognize) {
        spdlog::warn(
            "source 'mic' with an '{}' model and recognizer.mode = off: no phoneme events arrive from a "
            "microphone, so every frame is computed without labels (degraded)",
            model->model.feature_set);
      }
      source_ = std::make_unique<MicSource>(config_, engine_.get(), s);
    }
  }
  ingest_ = std::make_unique<Ingest>(config_, engine_.get(), &pull_, reserved, &log_,
                                     uses_labels ? recognizers_.get() : nullptr, recognize_all);
  network_recognized_ = uses_labels && recognizers_ != nullptr;
  spdlog::info("publishing on {}, ingest on {}, control on {}, source {}{}", config_.publish, config_.ingest,
               config_.control, config_.source, config_.curve_secret_key.empty() ? "" : ", CURVE on");
}

Daemon::~Daemon() { Stop(); }

void Daemon::Start() {
  if (started_) return;
  started_ = true;
  if (outboxes_)
    forward_thread_ = std::thread([this] {
      NameThisThread("sm-forward");
      ForwardFrames();
    });
  engine_thread_ = std::thread([this] { engine_->Run(); });  // sets its threads' priority itself
  ingest_thread_ = std::thread([this] {
    NameThisThread("sm-ingest");
    ingest_->Run(stop_io_);
  });
  control_thread_ = std::thread([this] {
    NameThisThread("sm-control");
    ControlLoop();
  });
  // With measured admission the spares are built for the producers waiting for room too.
  if (config_.spare_streams > 0 || engine_->measured_admission()) {
    spares_thread_ = std::thread([this] {
      NameThisThread("sm-spares");
      // The lowest priority (nice 19, still scheduled under load: it only ever holds the spares' lock,
      // which a stream's admission never waits for).
      if (setpriority(PRIO_PROCESS, static_cast<id_t>(gettid()), 19) != 0)
        spdlog::debug("spare streams: nice 19 refused: {}", std::strerror(errno));
      engine_->RunSpares(network_recognized_);
    });
  }
  if (config_.vmc_enabled) {
    vmc_ = std::make_unique<VmcOutput>(config_);
    vmc_->Start();
  }
  if (source_) source_->Start();
}

void Daemon::Stop() {
  if (!started_ || stopped_) return;
  stopped_ = true;
  if (source_) source_->Stop();
  stop_io_.store(true);
  if (ingest_thread_.joinable()) ingest_thread_.join();
  if (control_thread_.joinable()) control_thread_.join();
  engine_->StopSpares();
  if (spares_thread_.joinable()) spares_thread_.join();
  if (recognizers_) recognizers_->Stop();
  engine_->RequestStop();
  if (engine_thread_.joinable()) engine_thread_.join();
  // Every inference thread has sent its last frame into the forwarder: it passes them all on, then stops.
  forward_stop_.store(true, std::memory_order_release);
  if (outboxes_) outboxes_->Notify();
  if (forward_thread_.joinable()) forward_thread_.join();
  if (vmc_) vmc_->Stop();
  pub_.close();
  pull_.close();
  rep_.close();
  spdlog::info("stopped");
  spdlog::default_logger()->flush();
}

std::string Daemon::Reload() {
  try {
    DaemonConfig next = recipe_.Build();
    // A reload applies the model, the stream options it runs with, and the log level; every other key
    // (endpoints, sources, devices, queue sizes) is read at start only.
    static const char* const kLive[] = {
        "daemon.model",           "daemon.inventory",         "daemon.log_level",      "stream.post",
        "stream.smoother_frames", "stream.max_label_wait_ms", "stream.label_capacity", "daemon.cost_factor"};
    std::string later;
    for (const std::string& key : DaemonConfigSchema().Changed(config_, next)) {
      if (std::find(std::begin(kLive), std::end(kLive), key) == std::end(kLive))
        later += (later.empty() ? "" : ", ") + key;
    }
    auto model = LoadServingModel(next);
    const auto current = engine_->model();
    if (model->model.inventory != current->model.inventory) {
      throw Error("the new model's phoneme inventory differs from the running one: restart the daemon");
    }
    if (model->model.pca.dim() != current->model.pca.dim()) {
      spdlog::warn("reload: the new model has D = {} (was {}): clients must fetch it again",
                   model->model.pca.dim(), current->model.pca.dim());
    }
    engine_->SetCostFactor(next.cost_factor);
    engine_->SetModel(model);
    engine_->reloads.fetch_add(1);
    spdlog::set_level(spdlog::level::from_str(next.log_level));
    spdlog::info("reload: model '{}' (sha256 {}) takes over", next.model, model->sha256.substr(0, 16));
    if (!later.empty()) spdlog::warn("reload: changes to {} take effect at the next start", later);
    return "";
  } catch (const std::exception& e) {
    engine_->reload_failures.fetch_add(1);
    spdlog::error("reload rejected, the running model keeps serving: {}", e.what());
    return e.what();
  }
}

std::string Daemon::HandleControl(std::span<const std::uint8_t> bytes) {
  protocol::ControlRequest req;
  try {
    req = protocol::DecodeControl(bytes);
  } catch (const protocol::DecodeError& e) {
    engine_->protocol_errors.fetch_add(1);
    log_.Warn(std::string("control: ") + std::string(protocol::ErrorKindName(e.kind())) + ": " + e.what());
    return protocol::EncodeError(e.what());
  }
  if (std::holds_alternative<protocol::ModelRequest>(req)) return engine_->model()->model_reply;
  if (std::holds_alternative<protocol::StatusRequest>(req))
    return protocol::EncodeDaemonStatus(engine_->Status());
  const auto& say = std::get<protocol::SayRequest>(req);
  if (tts_ == nullptr) {
    return protocol::EncodeError("say: this daemon's source is '" + config_.source +
                                 "'; say needs source.type = tts");
  }
  const std::string err = tts_->Say(say.text, say.voice);
  return err.empty() ? protocol::EncodeOk("say") : protocol::EncodeError(err);
}

// The inference threads' messages, in the order each thread put them into its outbox, onto the public PUB
// socket (which drops a message for a subscriber at its high-water mark, and never blocks). It sleeps
// until a thread has put messages; it stops once stopping and every outbox is empty.
void Daemon::ForwardFrames() {
  auto send = [this](std::string_view topic, std::span<const std::uint8_t> payload) {
    if (pub_.send(zmq::const_buffer(topic.data(), topic.size()),
                  zmq::send_flags::sndmore | zmq::send_flags::dontwait)) {
      (void)pub_.send(zmq::const_buffer(payload.data(), payload.size()), zmq::send_flags::dontwait);
    }
  };
  for (;;) {
    const std::uint32_t seen = outboxes_->wake_count();
    const bool stopping = forward_stop_.load(std::memory_order_acquire);
    if (outboxes_->Take(send) > 0) continue;
    if (stopping) return;
    outboxes_->Wait(seen);
  }
}

// The control endpoint (daemon/control_router.h): every well-formed request from any REQ client gets
// exactly one reply.
void Daemon::ControlLoop() {
  ServeRequests(
      rep_, stop_io_, [this](std::span<const std::uint8_t> body) { return HandleControl(body); },
      [this](const std::string& what) {
        engine_->protocol_errors.fetch_add(1);
        log_.Warn("control: " + what + ": dropped");
      });
}

}  // namespace speechmesh::daemon
