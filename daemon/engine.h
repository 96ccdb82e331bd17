// The inference threads (daemon.inference_threads of them, default one per core): each drains its own
// share of the streams' queues into each stream's FrameSynthesizer and publishes each frame the moment it
// is ready (on the PUB socket with one thread, into its outbox for the daemon's forwarder with more), plus
// a status.<stream> message every status interval (spread over it). Stream i belongs to thread i mod
// threads for its whole life, so its frames stay in order. A thread visits the streams its producers have
// marked ready since its last pass, and all of its streams when woken with Wake(). A thread never blocks on
// a peer (sends are non-blocking; a refused frame is counted as dropped), never locks on the frame path,
// logs nothing itself, and allocates only when a stream's synthesizer is (re)built: a new stream or a
// reloaded model. Each thread measures its load: the share of wall time it spent working, over the last
// status interval; and, for admission (daemon/admission.h), over the last second: that share, its frames
// and how many of them were late (published more than daemon.late_ms after their input arrived).
//
// Threading: Run() runs the inference threads (it starts all but the first, which is the calling
// thread, and returns when all have stopped). AddStream(), FindStream(), SetModel(), Wake(),
// RequestStop() and the getters may be called from any thread.
#pragma once

#include <pthread.h>

#include <atomic>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>
#include <zmq.hpp>

#include "core/model/face_model.h"
#include "core/model/stream_synth.h"
#include "daemon/admission.h"
#include "daemon/config.h"
#include "daemon/stream.h"
#include "platform/outbox.h"
#include "platform/spsc_ring.h"
#include "platform/wake_word.h"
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
  double live_latency_ms = 0.0;  // a live-budget model's mouth-to-face bound (LiveLatencyMs); 0: none
  double frame_cost_us = 0.0;    // one frame's synthesis on this machine, measured at load
  // Fresh synthesizers of this model, with `options` and with `recognized_options`: a stream's own is a
  // copy of one (FrameSynthesizer's copy shares the MFCC tables instead of computing them again).
  std::unique_ptr<const FrameSynthesizer> fresh, fresh_recognized;
  std::unique_ptr<FrameSynthesizer> NewSynth(bool recognized) const {
    return std::make_unique<FrameSynthesizer>(recognized ? *fresh_recognized : *fresh);
  }
};
// Loads and checks the configured model and inventory. Throws speechmesh::Error naming the file.
std::shared_ptr<const LoadedModel> LoadServingModel(const DaemonConfig& config);

class Engine {
 public:
  // One PUB socket per inference thread (their number is pubs.size(); a null socket publishes nothing,
  // for tests), each used only by its thread once Run() starts; or, with `outboxes`, one inference thread
  // per outbox, whose messages the caller's forwarder sends (pubs is then ignored).
  Engine(const DaemonConfig& config, std::shared_ptr<const LoadedModel> model,
         std::vector<zmq::socket_t*> pubs, Outboxes* outboxes = nullptr);

  // A new stream, or nullptr when the id exists, max_streams streams exist, or `capacity()` streams are
  // admitted (then `why`, if given, says which; the caller counts it in streams_refused, once per id). A
  // stream is admitted until its producer ends it; one that speaks again after its end is admitted again
  // without the check. Allocates; thread-safe. `recognized`: its labels will come from a recogniser (the
  // longer label wait).
  Stream* AddStream(const std::string& id, const std::string& source, bool recognized = false,
                    std::string* why = nullptr);
  Stream* FindStream(const std::string& id) const;
  // Builds spare streams (every buffer mapped, the synthesizer copied) until daemon.spare_streams are
  // ready, so that AddStream() only names one: run by a thread of its own at the lowest priority (a new
  // stream's buffers take page faults, which many talkers joining at once would otherwise put on the
  // ingest thread, ahead of every other stream's audio). `recognized`: the
  // flavour to build (AddStream() builds a stream of the other itself). Returns after StopSpares().
  void RunSpares(bool recognized);
  void StopSpares();
  std::size_t spares() const;
  std::size_t stream_count() const { return count_.load(std::memory_order_acquire); }
  Stream* stream(std::size_t i) const { return slots_[i].get(); }

  // Hands a new model over; the inference thread switches every stream to it between two frames.
  void SetModel(std::shared_ptr<const LoadedModel> model);
  std::shared_ptr<const LoadedModel> model() const;
  const DaemonConfig& config() const { return config_; }

  // Every inference thread visits all of its streams (the clock, a reload, a new stream, a stop).
  void Wake();
  // Only the threads with a stream marked ready (Stream::MarkReady) wake, and visit only those streams:
  // the ingest thread's wake after each batch of messages.
  void WakeReady();
  void RequestStop();
  // The inference threads: returns after RequestStop(), once every frame owed has been published.
  void Run();
  // Sets SCHED_FIFO at `priority` on a thread; 0 or the error number.
  static int SetRealtime(pthread_t thread, int priority);
  int threads() const { return static_cast<int>(workers_.size()); }
  // Streams admitted at once: daemon.capacity when set; else measured (daemon/admission.h): first the
  // estimate below, then what UpdateAdmission() decides from the threads' last second.
  std::int64_t capacity() const { return capacity_.load(std::memory_order_relaxed); }
  // The load-time estimate: max_load x threads x one hop / the model's frame cost (x daemon.cost_factor).
  std::int64_t capacity_estimate() const { return estimate_.load(std::memory_order_relaxed); }
  bool measured_admission() const { return config_.capacity <= 0; }
  // Admission by measured load, run by the thread that admits (ingest) every few tens of milliseconds:
  // once a second it decides the capacity from every inference thread's last window, and, when a thread
  // has fallen behind, appends the streams to shed (each thread's newest active ones) to *shed, with
  // *why saying why. True when it decided. Nothing with a fixed daemon.capacity. Allocates (the ingest
  // thread may). `waiting`: the producers refused lately that keep asking; the spare streams are built
  // for them too (beyond daemon.spare_streams, up to the room), so that the steps towards the room are
  // not held by the spares.
  bool UpdateAdmission(std::int64_t now_ns, std::int64_t waiting, std::vector<Stream*>* shed,
                       std::string* why);
  // Whether UpdateAdmission() decides at now_ns (measured admission, once a second).
  bool AdmissionDue(std::int64_t now_ns) const { return measured_admission() && now_ns >= next_decision_ns_; }
  // Whether one more stream may be admitted now (a shed one that asks again); `why` says why not.
  bool HasRoom(std::string* why) const;
  // The test knob of daemon.cost_factor: each frame's synthesis is made to take this many times the frame
  // cost measured at load (a busy wait of factor - 1 times it after each frame), as on a slower machine.
  // Takes effect at the next frame.
  void SetCostFactor(double f) { cost_factor_.store(std::max(1.0, f), std::memory_order_relaxed); }
  std::int64_t admitted() const { return admitted_.load(std::memory_order_relaxed); }
  // Each thread's share of wall time spent working over the last status interval (0..1).
  std::vector<double> Load() const;

  protocol::DaemonStatus Status() const;
  std::atomic<std::int64_t> reloads{0}, reload_failures{0};
  std::atomic<std::int64_t> protocol_errors{0};  // messages that named no usable stream
  std::atomic<std::int64_t> streams_refused{0};  // distinct stream ids refused (max_streams, capacity)
  std::atomic<std::int64_t> streams_shed{0};     // admitted streams ended because their thread fell behind
  // Tells the producer of a refused stream why, on refused.<id>: queued here and published by the first
  // inference thread (on its socket, so that the message reaches the frames' subscribers, behind a proxy
  // too). Called by one thread (ingest); false when the queue (64 notices) is full.
  bool PostRefusal(std::string_view id, std::string_view reason);

 private:
  // One inference thread's own state: nothing in it is shared with another thread but `wake` and `load`.
  struct Worker {
    zmq::socket_t* pub = nullptr;
    Outboxes* outboxes = nullptr;  // instead of pub: this thread's is outboxes->Put(index, ...)
    std::size_t index = 0;
    bool put = false;  // messages put since the forwarder was last notified
    protocol::FrameEncoder encoder;
    protocol::MsgBuffer status_buf;
    std::vector<float> scratch;
    std::shared_ptr<const LoadedModel> current;  // the model this thread serves
    std::uint64_t model_generation = 0;
    WakeWord wake;
    std::atomic<bool> visit_all{true};
    // One bit per stream of this thread (its i-th stream: bit i % 64 of word i / 64), set by the
    // stream's producers when they push, taken by this thread.
    std::unique_ptr<std::atomic<std::uint64_t>[]> ready;
    std::size_t ready_words = 0;
    std::atomic<double> load{0.0};
    // The admission window (one second): counted by this thread, published at its end.
    std::int64_t win_start = 0, win_busy_ns = 0, win_frames = 0, win_late = 0;
    std::int64_t pass_start = 0;  // since when its time is not counted: the pass's start or its last frame
    std::atomic<double> adm_busy{0.0}, adm_seconds{1.0};
    std::atomic<std::int64_t> adm_frames{0}, adm_late{0}, adm_end_ns{0};
    std::atomic<std::uint64_t> adm_seq{0};
    std::uint64_t adm_seen = 0;  // read by UpdateAdmission()'s thread only
  };
  void CloseAdmissionWindow(Worker& w, std::int64_t now);
  // Counts the time since w.pass_start as busy (if `busy`) and closes the window once it is a second
  // long: at the end of each pass, and at each frame published, since one pass of a thread far behind
  // may take seconds and admission must see that thread most of all.
  void TickAdmissionWindow(Worker& w, std::int64_t now, bool busy);
  std::string CapacityReason(std::int64_t cap) const;
  void RunWorker(std::size_t k);
  // Consumes up to a bounded amount of the stream's input; true if it did anything, *more if input is
  // left (then the stream is marked ready again).
  bool Service(Worker& w, Stream& s, bool* more);
  void Drain(Worker& w, Stream& s);
  bool DrainRecognized(Worker& w, Stream& s);
  void FinishSegment(Worker& w, Stream& s);
  void StartSegment(Worker& w, Stream& s, bool restart);
  void Publish(Worker& w, Stream& s, std::span<const float> coeffs, bool degraded, bool neutral,
               float closure = 0.0f, PhoneId phone = -1);
  void PublishStatus(Worker& w, Stream& s);
  // One message on the thread's socket or into its outbox; false if refused (never blocks).
  static bool Send(Worker& w, std::string_view topic, std::span<const char> payload);
  void PublishNotices(Worker& w);
  void TakeOverModel(Worker& w, Stream& s);
  void SetOrigin(Stream& s, std::int64_t origin_samples);
  void PushLabel(Stream& s, PhonemeEvent ev, bool remember);
  std::int64_t CapacityFor(const LoadedModel& m) const;
  std::unique_ptr<Stream> NewStream(const std::shared_ptr<const LoadedModel>& m, bool recognized) const;

  DaemonConfig config_;
  mutable std::mutex mu_;  // guards streams being added and the latest model; never taken per frame
  std::shared_ptr<const LoadedModel> latest_;  // under mu_: the model new streams and threads take
  std::atomic<std::uint64_t> model_generation_{0};
  std::vector<std::unique_ptr<Worker>> workers_;
  std::vector<std::unique_ptr<Stream>> slots_;
  std::atomic<std::size_t> count_{0};
  std::atomic<std::int64_t> capacity_{0}, admitted_{0}, estimate_{0};
  // Measured admission: the room its last decision measured (the capacity grows towards it in steps, and
  // the spare streams are built for it).
  std::atomic<std::int64_t> room_{0};
  std::atomic<double> cost_factor_{1.0};
  // UpdateAdmission()'s, on its thread; the last decision's figures are read by the status too.
  AdmissionState admission_state_;
  std::int64_t next_decision_ns_ = 0;
  std::int64_t last_decision_ns_ = 0, last_cpu_ns_ = 0;  // the process's CPU time at the last decision
  std::int64_t last_machine_busy_ = 0, last_machine_total_ = 0;  // /proc/stat's ticks at the last decision
  std::atomic<std::int64_t> waiting_{0};                         // UpdateAdmission()'s `waiting`
  std::atomic<double> last_cost_{0.0}, last_busy_{0.0}, last_late_{0.0}, last_process_{0.0},
      last_machine_{0.0};
  std::atomic<bool> last_measured_{false};
  std::int64_t late_ns_ = 5000000;
  // The spare streams. AddStream() only tries this lock, so that the spare thread, which runs at the
  // lowest priority, never holds up a stream's admission.
  mutable std::mutex spares_mu_;
  std::condition_variable spares_cv_;
  std::vector<std::unique_ptr<Stream>> spares_;     // under spares_mu_
  std::shared_ptr<const LoadedModel> spare_model_;  // under spares_mu_: what spares are built with
  bool spares_stop_ = false;                        // under spares_mu_
  std::atomic<bool> stop_{false};
  std::vector<float> neutral_;
  std::int64_t hop_us_ = 20000;
  std::int64_t hop_samples_ = 320;
  std::int64_t start_ns_ = 0;
  struct Notice {
    std::uint8_t id_len = 0;
    std::uint8_t reason_len = 0;
    char id[64];
    char reason[255];
  };
  SpscRing<Notice> notices_{64};
};

}  // namespace speechmesh::daemon
