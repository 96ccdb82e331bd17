#include "daemon/engine.h"

#include <algorithm>

#include "core/base/error.h"
#include "core/model/model_io.h"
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
  {
    // The look-ahead follows from the model and the options: ask a synthesizer.
    FrameSynthesizer probe(m->model, m->inventory, m->options);
    m->lookahead_ms = static_cast<double>(probe.lookahead_us()) / 1000.0;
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
  m->model_reply = protocol::EncodeModelReply(info);
  return m;
}

Engine::Engine(const DaemonConfig& config, std::shared_ptr<const LoadedModel> model, zmq::socket_t* pub)
    : config_(config), pub_(pub), current_(std::move(model)) {
  slots_.resize(static_cast<std::size_t>(config.max_streams));
  hop_samples_ = current_->model.features.mfcc.hop_samples();
  hop_us_ = MillisToMicros(current_->model.features.mfcc.hop_ms);
  scratch_.resize(static_cast<std::size_t>(hop_samples_));
  const Eigen::VectorXf& n = current_->model.neutral;
  neutral_.assign(n.data(), n.data() + n.size());
  start_ns_ = MonotonicNs();
}

std::unique_ptr<FrameSynthesizer> Engine::MakeSynth(const Stream& s) const {
  const Stream::EngineState& e = s.engine();
  return std::make_unique<FrameSynthesizer>(current_->model, current_->inventory,
                                            e.recognized ? current_->recognized_options : current_->options);
}

Stream* Engine::AddStream(const std::string& id, const std::string& source, bool recognized) {
  std::lock_guard<std::mutex> lock(mu_);
  const std::size_t n = count_.load(std::memory_order_relaxed);
  for (std::size_t i = 0; i < n; ++i) {
    if (slots_[i]->id() == id) return nullptr;
  }
  if (n >= slots_.size()) {
    streams_refused.fetch_add(1, std::memory_order_relaxed);
    return nullptr;
  }
  const auto ring_samples = static_cast<std::size_t>(config_.ring_seconds * 16000.0);
  auto s = std::make_unique<Stream>(id, source, ring_samples, 4096);
  // The synthesizer is built here, off the inference thread; the inference thread rebuilds it only if
  // the model changed in between.
  const std::shared_ptr<const LoadedModel> m = pending_ ? pending_ : current_;
  s->engine().recognized = recognized;
  s->engine().synth = std::make_unique<FrameSynthesizer>(m->model, m->inventory,
                                                         recognized ? m->recognized_options : m->options);
  s->engine().model = m;
  s->engine().ended = true;  // the first input starts the first segment
  slots_[n] = std::move(s);
  count_.store(n + 1, std::memory_order_release);
  return slots_[n].get();
}

Stream* Engine::FindStream(const std::string& id) const {
  const std::size_t n = count_.load(std::memory_order_acquire);
  for (std::size_t i = 0; i < n; ++i) {
    if (slots_[i]->id() == id) return slots_[i].get();
  }
  return nullptr;
}

void Engine::SetModel(std::shared_ptr<const LoadedModel> model) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    pending_ = std::move(model);
    model_pending_.store(true, std::memory_order_release);
  }
  Wake();
}

std::shared_ptr<const LoadedModel> Engine::model() const {
  std::lock_guard<std::mutex> lock(mu_);
  return pending_ ? pending_ : current_;
}

void Engine::Wake() {
  wake_.fetch_add(1, std::memory_order_release);
  wake_.notify_one();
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

void Engine::Publish(Stream& s, std::span<const float> coeffs, bool degraded, bool neutral, float closure) {
  Stream::EngineState& e = s.engine();
  StreamCounters& c = s.counters();
  const std::int64_t seq = e.seq++;
  const double t_media = static_cast<double>(seq * hop_us_) / 1e6;
  const std::int64_t t_pub = MonotonicNs();
  const std::int64_t t_cap = e.last_arrival_ns > 0 ? e.last_arrival_ns : t_pub;
  const auto payload = encoder_.Encode(s.id(), seq, t_media, t_cap, t_pub, degraded, coeffs, closure);
  bool sent = false;
  if (pub_ != nullptr) {
    // PUB never blocks: a subscriber at its high-water mark loses the message, not the daemon.
    if (pub_->send(zmq::buffer(e.frame_topic), zmq::send_flags::sndmore | zmq::send_flags::dontwait)) {
      sent = pub_->send(zmq::const_buffer(payload.data(), payload.size()), zmq::send_flags::dontwait)
                 .has_value();
    }
  }
  if (!sent) c.dropped.fetch_add(1, std::memory_order_relaxed);
  e.latency.Add(t_pub - t_cap);
  if (!neutral) {
    const std::int64_t pos = e.frame0_pos + (seq - e.segment_base) * hop_samples_;
    if (const std::int64_t arrived = ArrivalOf(e, pos); arrived > 0) e.e2e.Add(t_pub - arrived);
  }
  c.frames.fetch_add(1, std::memory_order_relaxed);
  if (degraded) c.degraded.fetch_add(1, std::memory_order_relaxed);
  c.t_media_us.store(seq * hop_us_, std::memory_order_relaxed);
}

void Engine::Drain(Stream& s) {
  Stream::EngineState& e = s.engine();
  SynthFrame f;
  while (e.synth->Next(&f)) Publish(s, f.coeffs, f.degraded, false, f.closure);
}

void Engine::FinishSegment(Stream& s) {
  Stream::EngineState& e = s.engine();
  if (e.ended) return;
  e.synth->InputFinished();
  e.synth->LabelsFinished();
  Drain(s);
  e.ended = true;
}

void Engine::StartSegment(Stream& s, bool restart) {
  Stream::EngineState& e = s.engine();
  FinishSegment(s);
  if (e.model.get() != current_.get()) {
    e.synth = MakeSynth(s);
    e.model = current_;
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
void Engine::TakeOverModel(Stream& s) {
  Stream::EngineState& e = s.engine();
  if (e.ended) {
    e.synth = MakeSynth(s);
    e.model = current_;
    return;
  }
  const std::int64_t old_base = e.segment_base;
  const std::int64_t consumed = e.samples_in_segment;
  FinishSegment(s);  // the old synthesizer runs the old model, which e.model keeps alive until here
  e.synth = MakeSynth(s);
  e.model = current_;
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

// Recognised labels come in stream positions (samples over every segment, as the source pushed them):
// each is taken once the audio it starts in has been consumed, so that it lands in its own segment, and
// moved to the segment's times. A stream whose source sends labels itself ignores them.
bool Engine::DrainRecognized(Stream& s) {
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
  if (did) Drain(s);
  return did;
}

bool Engine::Service(Stream& s) {
  Stream::EngineState& e = s.engine();
  if (e.model.get() != current_.get()) TakeOverModel(s);
  bool did = false;
  // A bounded amount of work per visit keeps the streams fair.
  for (int step = 0; step < 512; ++step) {
    did |= DrainRecognized(s);
    if (e.pending_audio > 0) {
      const auto take = static_cast<std::size_t>(std::min<std::int64_t>(e.pending_audio, hop_samples_));
      const std::size_t got = s.sample_ring().Pop(std::span<float>(scratch_.data(), take));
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
        e.synth->AcceptWaveform(std::span<const float>(scratch_.data() + from, got - from));
        e.samples_in_segment += static_cast<std::int64_t>(got - from);
        Drain(s);
      }
      did = true;
      continue;
    }
    Command c;
    if (!s.command_ring().Pop(&c)) break;
    did = true;
    e.last_arrival_ns = std::max(e.last_arrival_ns, c.arrival_ns);
    switch (c.kind) {
      case CommandKind::kAudio: {
        if (e.ended) StartSegment(s, false);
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
        if (e.ended) StartSegment(s, false);
        e.producer_labels = true;
        PushLabel(s, {c.a, c.b, static_cast<PhoneId>(c.phone)}, true);
        Drain(s);
        break;
      case CommandKind::kWatermark:
        if (e.ended) StartSegment(s, false);
        e.producer_labels = true;
        e.watermark_us = c.a;
        e.synth->SetLabelWatermark(std::max<Micros>(0, c.a - e.label_shift_us));
        Drain(s);
        break;
      case CommandKind::kEnd:
        FinishSegment(s);
        if (c.count == 1) s.counters().active.store(false, std::memory_order_relaxed);
        break;
      case CommandKind::kSegment:
        StartSegment(s, false);
        break;
      case CommandKind::kRestart:
        StartSegment(s, true);
        break;
      case CommandKind::kNeutral:
        FinishSegment(s);
        for (std::int32_t i = 0; i < c.count; ++i) Publish(s, neutral_, false, true);
        break;
    }
  }
  return did;
}

void Engine::PublishStatus(Stream& s) {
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
  const auto payload = protocol::EncodeStreamStatus(st, &status_buf_);
  if (pub_ != nullptr &&
      pub_->send(zmq::buffer(e.status_topic), zmq::send_flags::sndmore | zmq::send_flags::dontwait)) {
    (void)pub_->send(zmq::const_buffer(payload.data(), payload.size()), zmq::send_flags::dontwait);
  }
}

void Engine::Run() {
  const auto interval_ns = static_cast<std::int64_t>(config_.status_interval_ms * 1e6);
  std::int64_t next_status = MonotonicNs() + interval_ns;
  for (;;) {
    const std::uint32_t seen = wake_.load(std::memory_order_acquire);
    const bool stopping = stop_.load(std::memory_order_acquire);
    if (model_pending_.load(std::memory_order_acquire)) {
      std::lock_guard<std::mutex> lock(mu_);  // only on a reload
      current_ = std::move(pending_);
      pending_.reset();
      model_pending_.store(false, std::memory_order_release);
    }
    bool did = false;
    const std::size_t n = count_.load(std::memory_order_acquire);
    for (std::size_t i = 0; i < n; ++i) did |= Service(*slots_[i]);
    const std::int64_t now = MonotonicNs();
    if (now >= next_status) {
      for (std::size_t i = 0; i < n; ++i) PublishStatus(*slots_[i]);
      next_status = now + interval_ns;
    }
    if (stopping && !did) {
      // Everything accepted has been consumed: publish the frames still owed, then stop.
      for (std::size_t i = 0; i < n; ++i) {
        FinishSegment(*slots_[i]);
        PublishStatus(*slots_[i]);
      }
      return;
    }
    if (!did) wake_.wait(seen, std::memory_order_acquire);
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
  const std::size_t n = stream_count();
  for (std::size_t i = 0; i < n; ++i) d.streams.push_back(slots_[i]->Snapshot());
  return d;
}

}  // namespace speechmesh::daemon
