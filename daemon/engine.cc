#include "daemon/engine.h"

#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <bit>
#include <thread>

#include "core/base/error.h"
#include "core/base/random.h"
#include "core/model/model_io.h"
#include "daemon/thread_name.h"
#include "platform/config_paths.h"

namespace speechmesh::daemon {

std::shared_ptr<const LoadedModel> LoadServingModel(const DaemonConfig& config) {
  if (config.model.empty()) throw Error("no model: set daemon.model in the config or pass --model PATH");
  auto m = std::make_shared<LoadedModel>(LoadInventory(config.inventory));
  m->path = config.model;
  m->model = LoadModel(config.model);
  CheckInventory(m->model, m->inventory);
  m->sha256 = ModelChecksum(config.model);
  m->options.post = config.post;
  m->options.smoother_frames = config.smoother_frames;
  m->options.max_label_wait_ms = config.max_label_wait_ms;
  m->options.label_capacity = static_cast<std::size_t>(config.label_capacity);
  m->options.Validate();
  m->recognized_options = m->options;
  m->recognized_options.max_label_wait_ms = config.recognizer_label_wait_ms;
  if (m->model.features.mfcc.sample_rate != 16000) {
    throw Error("model '" + config.model + "': the daemon runs 16 kHz models, this one is " +
                std::to_string(m->model.features.mfcc.sample_rate) + " Hz");
  }
  m->fresh = std::make_unique<FrameSynthesizer>(m->model, m->inventory, m->options);
  m->fresh_recognized = std::make_unique<FrameSynthesizer>(m->model, m->inventory, m->recognized_options);
  // The look-ahead follows from the model and the options: ask a synthesizer.
  m->lookahead_ms = static_cast<double>(m->fresh->lookahead_us()) / 1000.0;
  {
    // What one frame costs here (features, regressor, post-processing), as it does among many streams:
    // 16 probe synthesizers take turns hop by hop over 1.5 s of noise each, without labels, so that each
    // frame finds the caches as cold as a loaded daemon leaves them (one synthesizer alone runs warm and
    // measured up to 1.4x less). The median of three passes.
    constexpr int kProbes = 16;
    std::vector<float> noise(24000);
    Rng rng(12345);
    for (float& v : noise) v = static_cast<float>(rng.Uniform(-0.1, 0.1));
    const auto hop = static_cast<std::size_t>(m->model.features.mfcc.hop_samples());
    std::vector<double> passes;
    for (int pass = 0; pass < 3; ++pass) {
      std::vector<std::unique_ptr<FrameSynthesizer>> probes;
      for (int i = 0; i < kProbes; ++i) {
        probes.push_back(std::make_unique<FrameSynthesizer>(m->model, m->inventory, m->options));
        probes.back()->LabelsFinished();
      }
      SynthFrame f;
      std::int64_t frames = 0;
      const std::int64_t t0 = MonotonicNs();
      for (std::size_t at = 0; at < noise.size(); at += hop) {
        const auto chunk = std::span<const float>(noise).subspan(at, std::min(hop, noise.size() - at));
        for (auto& p : probes) {
          p->AcceptWaveform(chunk);
          while (p->Next(&f)) ++frames;
        }
      }
      for (auto& p : probes) {
        p->InputFinished();
        while (p->Next(&f)) ++frames;
      }
      passes.push_back(static_cast<double>(MonotonicNs() - t0) / 1e3 /
                       static_cast<double>(std::max<std::int64_t>(1, frames)));
    }
    std::sort(passes.begin(), passes.end());
    m->frame_cost_us = passes[1];
  }
  protocol::ModelInfo info;
  const PcaModel& pca = m->model.pca;
  info.dim = pca.dim();
  info.fps = m->model.visual_fps;
  info.vertices = pca.size() / 3;
  info.mean.assign(pca.mean().data(), pca.mean().data() + pca.mean().size());
  info.basis.resize(static_cast<std::size_t>(pca.size()) * static_cast<std::size_t>(pca.dim()));
  for (int r = 0; r < pca.size(); ++r) {
    for (int c = 0; c < pca.dim(); ++c) {
      info.basis[static_cast<std::size_t>(r) * static_cast<std::size_t>(pca.dim()) +
                 static_cast<std::size_t>(c)] = pca.basis()(r, c);
    }
  }
  info.faces = m->model.faces;
  const Landmarks& l = m->model.landmarks;
  for (const auto& [name, v] : {std::pair<std::string, int>{"upper_lip", l.upper_lip},
                                {"lower_lip", l.lower_lip},
                                {"mouth_left", l.mouth_left},
                                {"mouth_right", l.mouth_right},
                                {"chin", l.chin}}) {
    if (v >= 0) info.landmarks.emplace_back(name, v);
  }
  for (const auto& [name, v] : l.extra) info.landmarks.emplace_back(name, v);
  info.sha256 = m->sha256;
  info.feature_set = m->model.feature_set;
  info.lookahead_ms = m->lookahead_ms;
  info.neutral.assign(m->model.neutral.data(), m->model.neutral.data() + m->model.neutral.size());
  info.channels = m->model.channels;
  m->model_reply = protocol::EncodeModelReply(info);
  return m;
}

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
  capacity_.store(CapacityFor(*latest_));
  spare_model_ = latest_;
  start_ns_ = MonotonicNs();
}

std::int64_t Engine::CapacityFor(const LoadedModel& m) const {
  std::int64_t c = config_.capacity;
  if (c <= 0) {
    const double budget_us =
        config_.max_load * static_cast<double>(workers_.size()) * static_cast<double>(hop_us_);
    c = static_cast<std::int64_t>(budget_us / std::max(1e-3, m.frame_cost_us));
  }
  return std::clamp<std::int64_t>(c, 1, config_.max_streams);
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
  if (const std::int64_t cap = capacity_.load(std::memory_order_relaxed); admitted_.load() >= cap) {
    if (why != nullptr) {
      *why = "the daemon is at capacity: " + std::to_string(cap) + " streams admitted (daemon.capacity" +
             (config_.capacity > 0 ? ")" : ", measured from the model's cost per frame)");
    }
    return nullptr;
  }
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
    const std::int64_t admissible = capacity_.load(std::memory_order_relaxed) - admitted_.load();
    const std::size_t want = std::min({static_cast<std::size_t>(config_.spare_streams), room,
                                       static_cast<std::size_t>(std::max<std::int64_t>(0, admissible))});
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

void Engine::SetModel(std::shared_ptr<const LoadedModel> model) {
  const std::shared_ptr<const LoadedModel> next = model;
  {
    std::lock_guard<std::mutex> lock(mu_);
    latest_ = std::move(model);
    capacity_.store(CapacityFor(*latest_));
    model_generation_.fetch_add(1, std::memory_order_release);
  }
  {
    // The spares of the old model go; new ones are built with this one.
    std::lock_guard<std::mutex> lock(spares_mu_);
    spare_model_ = next;
    spares_.clear();
  }
  spares_cv_.notify_all();
  Wake();
}

std::shared_ptr<const LoadedModel> Engine::model() const {
  std::lock_guard<std::mutex> lock(mu_);
  return latest_;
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

// When the audio at sample `pos` (consumed_samples counting) arrived; 0 when no longer known.
std::int64_t ArrivalOf(Stream::EngineState& e, std::int64_t pos) {
  while (e.arrivals_count > 0) {
    const Stream::EngineState::Arrival& a = e.arrivals[e.arrivals_head];
    if (a.end > pos) return a.ns;
    if (e.arrivals_count == 1) return 0;  // not arrived yet (a flushed tail): unknown
    e.arrivals_head = (e.arrivals_head + 1) % e.arrivals.size();
    --e.arrivals_count;
  }
  return 0;
}

void Engine::Publish(Worker& w, Stream& s, std::span<const float> coeffs, bool degraded, bool neutral,
                     float closure, PhoneId phone) {
  Stream::EngineState& e = s.engine();
  StreamCounters& c = s.counters();
  const std::int64_t seq = e.seq++;
  const double t_media = static_cast<double>(seq * hop_us_) / 1e6;
  const std::int64_t t_pub = MonotonicNs();
  const std::int64_t t_cap = e.last_arrival_ns > 0 ? e.last_arrival_ns : t_pub;
  // The phoneme's name is the inventory's own string: no copy.
  const std::string_view phone_name = phone >= 0 && phone < w.current->inventory.size()
                                          ? std::string_view(w.current->inventory.Name(phone))
                                          : std::string_view();
  const auto payload =
      w.encoder.Encode(s.id(), seq, t_media, t_cap, t_pub, degraded, coeffs, closure, phone_name);
  if (!Send(w, e.frame_topic, payload)) c.dropped.fetch_add(1, std::memory_order_relaxed);
  e.latency.Add(t_pub - t_cap);
  if (!neutral) {
    const std::int64_t pos = e.frame0_pos + (seq - e.segment_base) * hop_samples_;
    if (const std::int64_t arrived = ArrivalOf(e, pos); arrived > 0) e.e2e.Add(t_pub - arrived);
  }
  c.frames.fetch_add(1, std::memory_order_relaxed);
  if (degraded) c.degraded.fetch_add(1, std::memory_order_relaxed);
  c.t_media_us.store(seq * hop_us_, std::memory_order_relaxed);
}

void Engine::Drain(Worker& w, Stream& s) {
  Stream::EngineState& e = s.engine();
  SynthFrame f;
  while (e.synth->Next(&f)) Publish(w, s, f.coeffs, f.degraded, false, f.closure, f.phone);
}

void Engine::FinishSegment(Worker& w, Stream& s) {
  Stream::EngineState& e = s.engine();
  if (e.ended) return;
  e.synth->InputFinished();
  e.synth->LabelsFinished();
  Drain(w, s);
  e.ended = true;
}

void Engine::StartSegment(Worker& w, Stream& s, bool restart) {
  Stream::EngineState& e = s.engine();
  FinishSegment(w, s);
  if (e.model.get() != w.current.get()) {
    e.synth = w.current->NewSynth(e.recognized);
    e.model = w.current;
  } else {
    e.synth->Reset();
  }
  if (restart) {
    e.seq = 0;
    e.latency.Reset();
    e.e2e.Reset();
  }
  e.segment_base = e.seq;
  e.segment_origin = e.consumed_samples;
  e.frame0_pos = e.consumed_samples;
  e.label_shift_us = 0;
  e.skip_samples = 0;
  e.samples_in_segment = 0;
  e.watermark_us = -1;
  e.recent_count = 0;
  e.ended = false;
  if (!e.admitted) {  // it speaks again after its end
    e.admitted = true;
    admitted_.fetch_add(1);
  }
  s.counters().active.store(true, std::memory_order_relaxed);
}

void Engine::PushLabel(Stream& s, PhonemeEvent ev, bool remember) {
  Stream::EngineState& e = s.engine();
  if (remember) {
    e.recent[(e.recent_head + e.recent_count) % e.recent.size()] = ev;
    if (e.recent_count < e.recent.size()) {
      ++e.recent_count;
    } else {
      e.recent_head = (e.recent_head + 1) % e.recent.size();
    }
  }
  ev.start -= e.label_shift_us;
  if (ev.end != kUnknownEnd) {
    ev.end -= e.label_shift_us;
    if (ev.end <= 0) return;
  }
  ev.start = std::max<Micros>(0, ev.start);
  if (e.synth->PushLabel(ev) != LabelStream::Status::kOk) {
    s.counters().labels_rejected.fetch_add(1, std::memory_order_relaxed);
  }
}

// A reloaded model takes over between two frames: the old synthesizer publishes the frames it owes
// (their future context zero-padded), the new one starts at the next frame boundary, the labels it
// needs are sent to it again, and seq and media time run on without a gap.
void Engine::TakeOverModel(Worker& w, Stream& s) {
  Stream::EngineState& e = s.engine();
  if (e.ended) {
    e.synth = w.current->NewSynth(e.recognized);
    e.model = w.current;
    return;
  }
  const std::int64_t old_base = e.segment_base;
  const std::int64_t consumed = e.samples_in_segment;
  FinishSegment(w, s);  // the old synthesizer runs the old model, which e.model keeps alive until here
  e.synth = w.current->NewSynth(e.recognized);
  e.model = w.current;
  e.ended = false;
  const std::int64_t frames_done = e.seq - old_base;  // 1 + floor(consumed / hop)
  e.skip_samples = frames_done * hop_samples_ - consumed;
  e.segment_base = e.seq;
  e.frame0_pos = e.consumed_samples + e.skip_samples;
  e.label_shift_us += frames_done * hop_us_;
  e.samples_in_segment = 0;
  for (std::size_t i = 0; i < e.recent_count; ++i)
    PushLabel(s, e.recent[(e.recent_head + i) % e.recent.size()], false);
  if (e.watermark_us >= 0) e.synth->SetLabelWatermark(std::max<Micros>(0, e.watermark_us - e.label_shift_us));
}

// A stream moved here from another daemon (by a proxy) starts at media sample `origin`, not at 0: its
// frames go on with the seq and media times they had there. Frame k of the synthesizer is published as
// seq ceil(origin / hop) + k, and the samples before that frame boundary are skipped, as at a reload.
// The network's labels (media times) move by the frames before it; recognised ones (stream positions,
// from 0 here) are counted from the origin as if the stream's earlier audio had been consumed here.
// Only before the stream's first audio: later, it is ignored.
void Engine::SetOrigin(Stream& s, std::int64_t origin) {
  Stream::EngineState& e = s.engine();
  if (origin <= 0 || e.samples_in_segment > 0 || e.skip_samples > 0 || e.seq != e.segment_base) return;
  const std::int64_t frames = (origin + hop_samples_ - 1) / hop_samples_;
  e.synth->Reset();
  e.seq = frames;
  e.segment_base = frames;
  e.skip_samples = frames * hop_samples_ - origin;
  e.frame0_pos = e.consumed_samples + e.skip_samples;
  e.segment_origin = e.consumed_samples - origin;
  e.label_shift_us = frames * hop_us_;
  for (std::size_t i = 0; i < e.recent_count; ++i)
    PushLabel(s, e.recent[(e.recent_head + i) % e.recent.size()], false);
  if (e.watermark_us >= 0) e.synth->SetLabelWatermark(std::max<Micros>(0, e.watermark_us - e.label_shift_us));
}

// Recognised labels come in stream positions (samples over every segment, as the source pushed them):
// each is taken once the audio it starts in has been consumed, so that it lands in its own segment, and
// moved to the segment's times. A stream whose source sends labels itself ignores them.
bool Engine::DrainRecognized(Worker& w, Stream& s) {
  Stream::EngineState& e = s.engine();
  bool did = false;
  Command c;
  while (s.recognized_ring().Peek(&c)) {
    const std::int64_t consumed_us = e.consumed_samples * 125 / 2;
    // Not before its audio, and not between segments: a label that comes before its segment has started
    // waits for it (the start of a stream).
    if (c.a > consumed_us || e.ended) break;
    s.recognized_ring().Pop(&c);
    did = true;
    if (e.producer_labels) continue;
    const std::int64_t origin_us = e.segment_origin * 125 / 2;
    if (c.kind == CommandKind::kLabel) {
      if (c.b - origin_us <= 0) continue;  // a previous segment's
      PushLabel(s, {std::max<Micros>(0, c.a - origin_us), c.b - origin_us, static_cast<PhoneId>(c.phone)},
                true);
    } else if (c.kind == CommandKind::kWatermark) {
      const std::int64_t w = c.a - origin_us;
      if (w <= 0) continue;
      e.watermark_us = w;
      e.synth->SetLabelWatermark(std::max<Micros>(0, w - e.label_shift_us));
    }
  }
  if (did) Drain(w, s);
  return did;
}

bool Engine::Service(Worker& w, Stream& s, bool* more) {
  Stream::EngineState& e = s.engine();
  if (e.model.get() != w.current.get()) TakeOverModel(w, s);
  bool did = false;
  *more = true;  // until its input runs out within the bound
  // A bounded amount of work per visit keeps the streams fair.
  for (int step = 0; step < 512; ++step) {
    did |= DrainRecognized(w, s);
    if (e.pending_audio > 0) {
      const auto take = static_cast<std::size_t>(std::min<std::int64_t>(e.pending_audio, hop_samples_));
      const std::size_t got = s.sample_ring().Pop(std::span<float>(w.scratch.data(), take));
      e.pending_audio -= static_cast<std::int64_t>(got);
      e.consumed_samples += static_cast<std::int64_t>(got);
      if (got < take) e.pending_audio = 0;  // cannot happen: samples are pushed before their command
      std::size_t from = 0;
      if (e.skip_samples > 0) {
        from =
            static_cast<std::size_t>(std::min<std::int64_t>(e.skip_samples, static_cast<std::int64_t>(got)));
        e.skip_samples -= static_cast<std::int64_t>(from);
      }
      if (from < got) {
        e.synth->AcceptWaveform(std::span<const float>(w.scratch.data() + from, got - from));
        e.samples_in_segment += static_cast<std::int64_t>(got - from);
        Drain(w, s);
      }
      did = true;
      continue;
    }
    Command c;
    if (!s.command_ring().Pop(&c)) {
      *more = false;
      break;
    }
    did = true;
    e.last_arrival_ns = std::max(e.last_arrival_ns, c.arrival_ns);
    switch (c.kind) {
      case CommandKind::kAudio: {
        if (e.ended) StartSegment(w, s, false);
        e.pending_audio = c.count;
        const std::size_t n = e.arrivals.size();
        e.arrivals[(e.arrivals_head + e.arrivals_count) % n] = {e.consumed_samples + c.count, c.arrival_ns};
        if (e.arrivals_count < n) {
          ++e.arrivals_count;
        } else {
          e.arrivals_head = (e.arrivals_head + 1) % n;
        }
        break;
      }
      case CommandKind::kLabel:
        if (e.ended) StartSegment(w, s, false);
        e.producer_labels = true;
        PushLabel(s, {c.a, c.b, static_cast<PhoneId>(c.phone)}, true);
        Drain(w, s);
        break;
      case CommandKind::kWatermark:
        if (e.ended) StartSegment(w, s, false);
        e.producer_labels = true;
        e.watermark_us = c.a;
        e.synth->SetLabelWatermark(std::max<Micros>(0, c.a - e.label_shift_us));
        Drain(w, s);
        break;
      case CommandKind::kEnd:
        FinishSegment(w, s);
        if (c.count == 1) {
          s.counters().active.store(false, std::memory_order_relaxed);
          if (e.admitted) {
            e.admitted = false;
            admitted_.fetch_sub(1);
          }
        }
        break;
      case CommandKind::kSegment:
        StartSegment(w, s, false);
        break;
      case CommandKind::kRestart:
        StartSegment(w, s, true);
        break;
      case CommandKind::kOrigin:
        if (e.ended) StartSegment(w, s, false);
        SetOrigin(s, c.a);
        break;
      case CommandKind::kNeutral:
        FinishSegment(w, s);
        for (std::int32_t i = 0; i < c.count; ++i) Publish(w, s, neutral_, false, true);
        break;
    }
  }
  return did;
}

bool Engine::PostRefusal(std::string_view id, std::string_view reason) {
  Notice n;
  n.id_len = static_cast<std::uint8_t>(std::min<std::size_t>(id.size(), sizeof n.id));
  n.reason_len = static_cast<std::uint8_t>(std::min<std::size_t>(reason.size(), sizeof n.reason));
  std::copy_n(id.data(), n.id_len, n.id);
  std::copy_n(reason.data(), n.reason_len, n.reason);
  if (!notices_.Push(n)) return false;
  workers_.front()->wake.Notify();
  return true;
}

void Engine::PublishNotices(Worker& w) {
  Notice n;
  while (notices_.Pop(&n)) {
    if (w.pub == nullptr && w.outboxes == nullptr) continue;
    // The topic built here, not by protocol::RefusedTopic(), which allocates.
    constexpr std::string_view prefix = protocol::kRefusedTopicPrefix;
    char topic[prefix.size() + sizeof n.id];
    std::copy_n(prefix.data(), prefix.size(), topic);
    std::copy_n(n.id, n.id_len, topic + prefix.size());
    const auto payload = protocol::EncodeRefused({n.id, n.id_len}, {n.reason, n.reason_len}, &w.status_buf);
    (void)Send(w, {topic, prefix.size() + n.id_len}, payload);
  }
}

void Engine::PublishStatus(Worker& w, Stream& s) {
  Stream::EngineState& e = s.engine();
  StreamCounters& c = s.counters();
  c.latency_p50_ns.store(e.latency.Percentile(50), std::memory_order_relaxed);
  c.latency_p99_ns.store(e.latency.Percentile(99), std::memory_order_relaxed);
  c.latency_max_ns.store(e.latency.max(), std::memory_order_relaxed);
  c.e2e_p50_ns.store(e.e2e.Percentile(50), std::memory_order_relaxed);
  c.e2e_p99_ns.store(e.e2e.Percentile(99), std::memory_order_relaxed);
  c.e2e_max_ns.store(e.e2e.max(), std::memory_order_relaxed);
  protocol::StreamStatus& st = e.status;
  c.CopyTo(&st);  // into the preallocated status: no allocation on the engine thread
  const auto payload = protocol::EncodeStreamStatus(st, &w.status_buf);
  (void)Send(w, e.status_topic, payload);
}

bool Engine::Send(Worker& w, std::string_view topic, std::span<const char> payload) {
  if (w.outboxes != nullptr) {
    const bool put = w.outboxes->Put(w.index, topic, payload);
    w.put |= put;
    return put;
  }
  if (w.pub == nullptr) return false;
  // PUB never blocks: a subscriber at its high-water mark loses the message, not the daemon.
  if (!w.pub->send(zmq::const_buffer(topic.data(), topic.size()),
                   zmq::send_flags::sndmore | zmq::send_flags::dontwait)) {
    return false;
  }
  return w.pub->send(zmq::const_buffer(payload.data(), payload.size()), zmq::send_flags::dontwait)
      .has_value();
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
  d.frame_cost_us = model()->frame_cost_us;
  d.inference_load = Load();
  const std::size_t n = stream_count();
  for (std::size_t i = 0; i < n; ++i) d.streams.push_back(slots_[i]->Snapshot());
  return d;
}

}  // namespace speechmesh::daemon
