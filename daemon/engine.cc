#include "daemon/engine.h"

#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <bit>
#include <cstdio>
#include <ctime>
#include <thread>

#include "core/base/error.h"
#include "core/base/random.h"
#include "core/model/model_io.h"
#include "platform/config_paths.h"
#include "platform/thread_name.h"

namespace speechmesh::daemon {
namespace {

// The machine's CPU ticks since boot, all cores (the first line of /proc/stat): busy (all but idle and
// iowait) and total (user to steal). False when /proc/stat cannot be read.
bool MachineCpuTicks(std::int64_t* busy, std::int64_t* total) {
  std::FILE* f = std::fopen("/proc/stat", "r");
  if (f == nullptr) return false;
  long long v[8] = {};
  const int got = std::fscanf(f, "cpu %lld %lld %lld %lld %lld %lld %lld %lld", &v[0], &v[1], &v[2], &v[3],
                              &v[4], &v[5], &v[6], &v[7]);
  std::fclose(f);
  if (got < 4) return false;
  *total = 0;
  for (const long long x : v) *total += x;
  *busy = *total - v[3] - v[4];
  return true;
}

}  // namespace

Engine::Engine(const DaemonConfig& config, std::shared_ptr<const LoadedModel> model,
               std::vector<zmq::socket_t*> pubs, Outboxes* outboxes)
    : config_(config), latest_(std::move(model)) {
  if (outboxes != nullptr) pubs.assign(outboxes->size(), nullptr);
  if (pubs.empty()) throw Error("engine: no inference thread (no PUB socket)");
  slots_.resize(static_cast<std::size_t>(config.max_streams));
  hop_samples_ = latest_->model.features.mfcc.hop_samples();
  hop_us_ = MillisToMicros(latest_->model.features.mfcc.hop_ms);
  const std::size_t per_worker = (slots_.size() + pubs.size() - 1) / pubs.size();
  for (zmq::socket_t* pub : pubs) {
    auto w = std::make_unique<Worker>();
    w->pub = pub;
    w->outboxes = outboxes;
    w->index = workers_.size();
    w->ready_words = (per_worker + 63) / 64;
    w->ready = std::make_unique<std::atomic<std::uint64_t>[]>(w->ready_words);
    for (std::size_t i = 0; i < w->ready_words; ++i) w->ready[i].store(0, std::memory_order_relaxed);
    w->scratch.resize(static_cast<std::size_t>(hop_samples_));
    w->current = latest_;
    workers_.push_back(std::move(w));
  }
  const Eigen::VectorXf& n = latest_->model.neutral;
  neutral_.assign(n.data(), n.data() + n.size());
  late_ns_ = static_cast<std::int64_t>(config.late_ms * 1e6);
  cost_factor_.store(std::max(1.0, config.cost_factor));
  estimate_.store(CapacityFor(*latest_));
  room_.store(estimate_.load());
  // Measured: a cold daemon admits its first step, then what its threads measure (UpdateAdmission()).
  capacity_.store(measured_admission() ? std::min<std::int64_t>(estimate_.load(), AdmissionRule{}.step)
                                       : estimate_.load());
  spare_model_ = latest_;
  start_ns_ = MonotonicNs();
  next_decision_ns_ = start_ns_ + 1000000000;
}

Stream* Engine::AddStream(const std::string& id, const std::string& source, bool recognized,
                          std::string* why) {
  std::lock_guard<std::mutex> lock(mu_);
  const std::size_t n = count_.load(std::memory_order_relaxed);
  for (std::size_t i = 0; i < n; ++i) {
    if (slots_[i]->id() == id) {
      if (why != nullptr) *why = "the id is in use";
      return nullptr;
    }
  }
  if (n >= slots_.size()) {
    if (why != nullptr) *why = std::to_string(slots_.size()) + " streams exist (daemon.max_streams)";
    return nullptr;
  }
  if (!HasRoom(why)) return nullptr;
  admitted_.fetch_add(1);
  const std::shared_ptr<const LoadedModel> m = latest_;
  std::unique_ptr<Stream> s;
  if (std::unique_lock<std::mutex> spare(spares_mu_, std::try_to_lock); spare.owns_lock()) {
    for (auto it = spares_.rbegin(); it != spares_.rend(); ++it) {
      if ((*it)->engine().recognized != recognized || (*it)->engine().model != m) continue;
      s = std::move(*it);
      spares_.erase(std::next(it).base());
      break;
    }
    if (s != nullptr) spares_cv_.notify_one();
  }
  // Without a spare, the stream is built here (still off the inference thread, which rebuilds the
  // synthesizer only if the model changed in between).
  if (s == nullptr) s = NewStream(m, recognized);
  s->Assign(id, source);
  const std::size_t local = n / workers_.size();
  s->SetReadyBit(&workers_[n % workers_.size()]->ready[local / 64], std::uint64_t{1} << (local % 64));
  slots_[n] = std::move(s);
  count_.store(n + 1, std::memory_order_release);
  return slots_[n].get();
}

std::string Engine::CapacityReason(std::int64_t cap) const {
  std::string why = "the daemon is at capacity: " + std::to_string(cap) + " streams admitted (";
  if (!measured_admission()) return why + "daemon.capacity)";
  if (!last_measured_.load()) return why + "measured: the load-time estimate, or its first step)";
  char figures[260];
  std::snprintf(figures, sizeof figures,
                "measured: a stream takes %.2f %% of an inference thread, the busiest is %.0f %% busy, "
                "the daemon uses %.0f %% of its cores, the machine's are %.0f %% busy, %.1f %% of frames "
                "late; daemon.max_busy %.0f %%)",
                100.0 * last_cost_.load(), 100.0 * last_busy_.load(), 100.0 * last_process_.load(),
                100.0 * last_machine_.load(), 100.0 * last_late_.load(), 100.0 * config_.max_busy);
  return why + figures;
}

bool Engine::HasRoom(std::string* why) const {
  const std::int64_t cap = capacity_.load(std::memory_order_relaxed);
  if (admitted_.load() < cap) return true;
  if (why != nullptr) *why = CapacityReason(cap);
  return false;
}

void Engine::CloseAdmissionWindow(Worker& w, std::int64_t now) {
  const std::int64_t elapsed = std::max<std::int64_t>(1, now - w.win_start);
  w.adm_busy.store(static_cast<double>(w.win_busy_ns) / static_cast<double>(elapsed),
                   std::memory_order_relaxed);
  w.adm_seconds.store(static_cast<double>(elapsed) / 1e9, std::memory_order_relaxed);
  w.adm_frames.store(w.win_frames, std::memory_order_relaxed);
  w.adm_late.store(w.win_late, std::memory_order_relaxed);
  w.adm_end_ns.store(now, std::memory_order_relaxed);
  w.adm_seq.fetch_add(1, std::memory_order_release);
  w.win_start = now;
  w.win_busy_ns = w.win_frames = w.win_late = 0;
}

void Engine::TickAdmissionWindow(Worker& w, std::int64_t now, bool busy) {
  if (busy) w.win_busy_ns += now - w.pass_start;
  w.pass_start = now;
  if (now - w.win_start >= 1000000000) CloseAdmissionWindow(w, now);
}

bool Engine::UpdateAdmission(std::int64_t now, std::int64_t waiting, std::vector<Stream*>* shed,
                             std::string* why) {
  if (!AdmissionDue(now)) return false;
  next_decision_ns_ = now + 1000000000;
  waiting_.store(waiting, std::memory_order_relaxed);
  const std::size_t n = count_.load(std::memory_order_acquire);
  std::vector<WorkerWindow> windows(workers_.size());
  for (std::size_t k = 0; k < workers_.size(); ++k) {
    Worker& w = *workers_[k];
    WorkerWindow& win = windows[k];
    const std::uint64_t seq = w.adm_seq.load(std::memory_order_acquire);
    win.fresh = seq != w.adm_seen;
    w.adm_seen = seq;
    // A thread that has slept through its window (no input) closes none: idle, not its old figures.
    if (now - w.adm_end_ns.load(std::memory_order_relaxed) <= 2000000000) {
      win.seconds = w.adm_seconds.load(std::memory_order_relaxed);
      win.busy = w.adm_busy.load(std::memory_order_relaxed);
      win.frames = w.adm_frames.load(std::memory_order_relaxed);
      win.late = w.adm_late.load(std::memory_order_relaxed);
    }
    for (std::size_t i = k; i < n; i += workers_.size())
      win.streams += slots_[i]->counters().active.load(std::memory_order_relaxed) ? 1 : 0;
  }
  AdmissionRule rule;
  rule.max_busy = config_.max_busy;
  rule.max_machine_busy = config_.max_machine_busy;
  rule.fps = 1e6 / static_cast<double>(hop_us_);
  ProcessWindow process;
  {
    timespec cpu{};
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &cpu);
    const std::int64_t cpu_ns = static_cast<std::int64_t>(cpu.tv_sec) * 1000000000 + cpu.tv_nsec;
    if (last_cpu_ns_ > 0 && now > last_decision_ns_)
      process.cpu_cores =
          static_cast<double>(cpu_ns - last_cpu_ns_) / static_cast<double>(now - last_decision_ns_);
    last_cpu_ns_ = cpu_ns;
    last_decision_ns_ = now;
    cpu_set_t set;
    CPU_ZERO(&set);
    process.cores = sched_getaffinity(0, sizeof set, &set) == 0 ? CPU_COUNT(&set) : 1;
    // The machine's: what is not idle of every core since the last decision (0 where /proc is not).
    std::int64_t busy = 0, total = 0;
    if (MachineCpuTicks(&busy, &total) && last_machine_total_ > 0 && total > last_machine_total_)
      process.machine_share =
          static_cast<double>(busy - last_machine_busy_) / static_cast<double>(total - last_machine_total_);
    last_machine_busy_ = busy;
    last_machine_total_ = total;
  }
  const AdmissionDecision d =
      DecideAdmission(rule, windows, process, admitted_.load(), static_cast<std::int64_t>(spares()),
                      estimate_.load(), config_.max_streams, &admission_state_);
  last_cost_.store(d.cost);
  last_process_.store(d.process_share);
  last_machine_.store(d.machine_share);
  last_busy_.store(d.busy);
  last_late_.store(d.late_share);
  last_measured_.store(d.measured);
  capacity_.store(d.capacity);
  room_.store(d.room);
  spares_cv_.notify_one();  // the spare streams follow the room
  for (std::size_t k = 0; k < d.shed.size(); ++k) {
    std::int64_t left = d.shed[k];
    // The thread's newest active streams: the highest slots it owns.
    for (std::size_t i = n; i-- > 0 && left > 0;) {
      if (i % workers_.size() != k || !slots_[i]->counters().active.load(std::memory_order_relaxed)) continue;
      shed->push_back(slots_[i].get());
      --left;
    }
  }
  if (!shed->empty() && why != nullptr) {
    char text[320];
    std::snprintf(text, sizeof text,
                  "shed: the inference threads fell behind (the busiest %.0f %% busy, the daemon using %.0f "
                  "%% of its cores, the machine's %.0f %% busy, %.1f %% of frames more than %.0f ms late; a "
                  "stream takes %.2f %% of a thread): the newest streams go",
                  100.0 * d.busy, 100.0 * d.process_share, 100.0 * d.machine_share, 100.0 * d.late_share,
                  config_.late_ms, 100.0 * d.cost);
    *why = text;
  }
  return true;
}

std::unique_ptr<Stream> Engine::NewStream(const std::shared_ptr<const LoadedModel>& m,
                                          bool recognized) const {
  const auto ring_samples = static_cast<std::size_t>(config_.ring_seconds * 16000.0);
  // 4,095 commands (4,096 slots, 128 KiB): an audio message or a phoneme event each, seconds of input.
  auto s = std::make_unique<Stream>(ring_samples, 4095);
  s->engine().recognized = recognized;
  s->engine().synth = m->NewSynth(recognized);
  s->engine().model = m;
  s->engine().ended = true;  // the first input starts the first segment
  return s;
}

void Engine::RunSpares(bool recognized) {
  std::unique_lock<std::mutex> lock(spares_mu_);
  while (!spares_stop_) {
    // No more than could be admitted: under daemon.max_streams and under the capacity.
    const std::size_t room = slots_.size() - std::min(slots_.size(), count_.load(std::memory_order_acquire));
    // With measured admission, for the room measured (the capacity only steps towards it, and the
    // steps come from these spares).
    const std::int64_t admissible = (measured_admission() ? room_.load(std::memory_order_relaxed)
                                                          : capacity_.load(std::memory_order_relaxed)) -
                                    admitted_.load();
    // As many as daemon.spare_streams, or as the producers waiting for room, whichever is more.
    const std::size_t ahead = static_cast<std::size_t>(
        std::max<std::int64_t>(config_.spare_streams, waiting_.load(std::memory_order_relaxed)));
    const std::size_t want =
        std::min({ahead, room, static_cast<std::size_t>(std::max<std::int64_t>(0, admissible))});
    if (spares_.size() >= want) {
      // Woken when a spare is taken, the model changes or the daemon stops; the timeout catches streams
      // added without a spare (room changes).
      spares_cv_.wait_for(lock, std::chrono::milliseconds(200));
      continue;
    }
    const std::shared_ptr<const LoadedModel> m = spare_model_;
    lock.unlock();
    std::unique_ptr<Stream> s = NewStream(m, recognized);
    lock.lock();
    if (m == spare_model_) spares_.push_back(std::move(s));  // else a reload came in between: drop it
  }
  spares_.clear();
}

void Engine::StopSpares() {
  {
    std::lock_guard<std::mutex> lock(spares_mu_);
    spares_stop_ = true;
  }
  spares_cv_.notify_all();
}

std::size_t Engine::spares() const {
  std::lock_guard<std::mutex> lock(spares_mu_);
  return spares_.size();
}

Stream* Engine::FindStream(const std::string& id) const {
  const std::size_t n = count_.load(std::memory_order_acquire);
  for (std::size_t i = 0; i < n; ++i) {
    if (slots_[i]->id() == id) return slots_[i].get();
  }
  return nullptr;
}

void Engine::Wake() {
  for (const auto& w : workers_) {
    w->visit_all.store(true, std::memory_order_relaxed);
    w->wake.Notify();
  }
}

void Engine::WakeReady() {
  for (const auto& w : workers_) {
    bool any = false;
    for (std::size_t i = 0; i < w->ready_words && !any; ++i)
      any = w->ready[i].load(std::memory_order_relaxed) != 0;
    if (!any) continue;
    w->wake.Notify();
  }
}

std::vector<double> Engine::Load() const {
  std::vector<double> out;
  for (const auto& w : workers_) out.push_back(w->load.load(std::memory_order_relaxed));
  return out;
}

void Engine::RequestStop() {
  stop_.store(true, std::memory_order_release);
  Wake();
}

int Engine::SetRealtime(pthread_t thread, int priority) {
  sched_param sp{};
  sp.sched_priority = priority;
  return pthread_setschedparam(thread, SCHED_FIFO, &sp);
}

void Engine::Run() {
  // stream.realtime_priority: this thread first, so that the others start at it too (and are set to it).
  if (config_.realtime_priority > 0) {
    (void)SetRealtime(pthread_self(), config_.realtime_priority);  // the daemon checked it is permitted
  }
  int policy = SCHED_OTHER;
  sched_param sp{};
  const bool have_policy = pthread_getschedparam(pthread_self(), &policy, &sp) == 0;
  std::vector<std::thread> others;
  for (std::size_t k = 1; k < workers_.size(); ++k) {
    others.emplace_back([this, k] { RunWorker(k); });
    if (have_policy && policy != SCHED_OTHER)
      (void)pthread_setschedparam(others.back().native_handle(), policy, &sp);
  }
  RunWorker(0);
  for (std::thread& t : others) t.join();
}

void Engine::RunWorker(std::size_t k) {
  NameThisThread("sm-infer-" + std::to_string(k));
  Worker& w = *workers_[k];
  const std::size_t stride = workers_.size();
  const auto interval_ns = static_cast<std::int64_t>(config_.status_interval_ms * 1e6);
  // The status messages of a status interval are spread over it, in stream order, rather than all sent
  // at its end: at a thousand streams, sending them at once would hold every frame due meanwhile.
  std::int64_t window_start = MonotonicNs(), busy_ns = 0;
  w.win_start = window_start;
  std::size_t status_sent = 0;  // of this thread's streams, in this window
  for (;;) {
    const std::uint32_t seen = w.wake.count();
    const bool stopping = stop_.load(std::memory_order_acquire);
    if (const std::uint64_t g = model_generation_.load(std::memory_order_acquire); g != w.model_generation) {
      std::lock_guard<std::mutex> lock(mu_);  // only on a reload
      w.current = latest_;
      w.model_generation = g;
    }
    const std::int64_t t0 = MonotonicNs();
    w.pass_start = t0;
    bool did = false;
    const std::size_t n = count_.load(std::memory_order_acquire);
    if (k == 0) PublishNotices(w);
    // The streams marked ready, or all of them when woken for all. Their bits are taken before they are
    // visited, so that input pushed meanwhile marks them again for the next pass.
    const bool all = w.visit_all.exchange(false, std::memory_order_acq_rel);
    for (std::size_t word = 0; word < w.ready_words; ++word) {
      std::uint64_t bits = w.ready[word].exchange(0, std::memory_order_acquire);
      if (all) bits = ~std::uint64_t{0};
      while (bits != 0) {
        const int b = std::countr_zero(bits);
        bits &= bits - 1;
        const std::size_t i = k + (word * 64 + static_cast<std::size_t>(b)) * stride;
        if (i >= n) break;  // bits above the streams this thread has (when visiting all)
        bool more = false;
        did |= Service(w, *slots_[i], &more);
        if (more) w.ready[word].fetch_or(std::uint64_t{1} << b, std::memory_order_relaxed);
      }
    }
    const std::int64_t now = MonotonicNs();
    if (did) busy_ns += now - t0;
    TickAdmissionWindow(w, now, did);
    const std::size_t owned = n > k ? (n - k + stride - 1) / stride : 0;
    const std::int64_t elapsed = now - window_start;
    const auto due = elapsed >= interval_ns ? owned
                                            : static_cast<std::size_t>(static_cast<double>(owned) *
                                                                       static_cast<double>(elapsed) /
                                                                       static_cast<double>(interval_ns));
    for (; status_sent < std::min(due, owned); ++status_sent)
      PublishStatus(w, *slots_[k + status_sent * stride]);
    if (elapsed >= interval_ns) {
      w.load.store(static_cast<double>(busy_ns) / static_cast<double>(std::max<std::int64_t>(1, elapsed)),
                   std::memory_order_relaxed);
      window_start = now;
      busy_ns = 0;
      status_sent = 0;
    }
    if (stopping && !did) {
      // Everything accepted has been consumed: publish the frames still owed, then stop.
      for (std::size_t i = k; i < n; i += stride) {
        FinishSegment(w, *slots_[i]);
        PublishStatus(w, *slots_[i]);
      }
      if (w.outboxes != nullptr) w.outboxes->Notify();
      return;
    }
    if (w.put) {  // once per pass, not per message
      w.put = false;
      w.outboxes->Notify();
    }
    if (!did) w.wake.Wait(seen);
  }
}

protocol::DaemonStatus Engine::Status() const {
  protocol::DaemonStatus d;
  d.version = SPEECHMESH_VERSION;
  d.model_sha256 = model()->sha256;
  d.uptime_s = static_cast<double>(MonotonicNs() - start_ns_) / 1e9;
  d.protocol_errors = protocol_errors.load();
  d.reloads = reloads.load();
  d.reload_failures = reload_failures.load();
  d.streams_refused = streams_refused.load();
  d.spare_streams = static_cast<std::int64_t>(spares());
  d.capacity = capacity();
  d.capacity_estimate = capacity_estimate();
  d.admission = measured_admission() ? "measured" : "fixed";
  d.streams_shed = streams_shed.load();
  d.frame_cost_us = model()->frame_cost_us * cost_factor_.load();
  d.live_latency_ms = model()->live_latency_ms;
  d.inference_load = Load();
  const std::size_t n = stream_count();
  for (std::size_t i = 0; i < n; ++i) d.streams.push_back(slots_[i]->Snapshot());
  return d;
}

}  // namespace speechmesh::daemon
