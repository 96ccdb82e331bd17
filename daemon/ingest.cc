#include "daemon/ingest.h"

#include <chrono>
#include <cmath>
#include <thread>

namespace speechmesh::daemon {

std::optional<PhoneId> MapPhoneme(const PhonemeInventory& inventory, std::string_view symbol) {
  if (auto id = inventory.Find(symbol)) return id;
  for (const SymbolSet& set : inventory.symbol_sets()) {
    if (auto id = inventory.Map(symbol, &set)) return id;
  }
  return std::nullopt;
}

Ingest::Ingest(const DaemonConfig& config, Engine* engine, zmq::socket_t* pull, std::string reserved,
               RateLimitedLog* log, RecognizerPool* recognizers, bool recognize_all)
    : config_(config),
      engine_(engine),
      pull_(pull),
      reserved_(std::move(reserved)),
      log_(log),
      recognizers_(recognizers),
      recognize_all_(recognize_all) {}

void Ingest::Error(Stream* s, const std::string& what) {
  if (s != nullptr) {
    s->counters().protocol_errors.fetch_add(1, std::memory_order_relaxed);
  } else {
    engine_->protocol_errors.fetch_add(1, std::memory_order_relaxed);
  }
  log_->Warn("ingest: " + what);
}

void Ingest::Refuse(const std::string& id, const std::string& why, std::int64_t now, bool count) {
  // Counted once per id; the set is bounded. Its producer is told why on refused.<id> at once and at each
  // try after (once a second while it keeps sending), so a producer that subscribes late still hears it.
  if (refused_.size() >= 65536) refused_.clear();
  const auto [r, fresh] = refused_.insert_or_assign(id, now);
  if (fresh && count) engine_->streams_refused.fetch_add(1, std::memory_order_relaxed);
  if (!engine_->PostRefusal(id, why)) {
    log_->Warn("stream '" + id +
               "': its refusal could not be queued for its producer (64 pending); it is sent at the next "
               "try, a second on");
  }
}

Ingest::Peer* Ingest::PeerFor(const std::string& id, bool audio, std::string* why, bool* report) {
  *report = true;
  const std::int64_t now = MonotonicNs();
  // A refused id is tried again once a second, not at each of its messages: a producer that keeps
  // sending to a full daemon costs it little, and is admitted within a second of room appearing.
  const auto recently_refused = [&] {
    const auto r = refused_.find(id);
    return r != refused_.end() && now - r->second < 1000000000;
  };
  auto it = peers_.find(id);
  if (it != peers_.end()) {
    Peer& p = it->second;
    if (!p.shed) return &p;
    if (recently_refused()) {
      *report = false;
      return nullptr;
    }
    if (!engine_->HasRoom(why)) {
      Refuse(id, *why, now);
      return nullptr;
    }
    // Room again: it comes back as a new incarnation (Restart(), re-admitted by the engine).
    p.shed = false;
    refused_.erase(id);
    if (WantsRecognizer(audio) &&
        p.stream->counters().labels.load(std::memory_order_relaxed) != LabelSource::kNetwork)
      AttachRecognizer(id, p.stream);
    spdlog::info("stream '{}': admitted again after it was shed", id);
    return &p;
  }
  if (id == reserved_) {
    *why = "it belongs to the local " + config_.source + " source";
    return nullptr;
  }
  if (recently_refused()) {
    *report = false;
    return nullptr;
  }
  Stream* s = engine_->AddStream(id, "network", recognizers_ != nullptr, why);
  if (s == nullptr) {
    Refuse(id, *why, now);
    return nullptr;
  }
  refused_.erase(id);
  Peer& p = peers_[id];
  p.stream = s;
  if (WantsRecognizer(audio)) AttachRecognizer(id, s);
  spdlog::info("stream '{}': new network stream{}", id,
               s->recognizer_feed() ? " (labels recognised until it sends phonemes)" : "");
  return &p;
}

void Ingest::AttachRecognizer(const std::string& id, Stream* s) {
  if (recognizers_ == nullptr) return;
  RecognizerFeed* feed = nullptr;
  try {
    feed = recognizers_->Attach(s);
  } catch (const speechmesh::Error& e) {
    log_->Warn("stream '" + id + "': no recogniser: " + e.what());
  }
  if (feed == nullptr) NoFreeRecognizer(id, MonotonicNs());
  s->SetRecognizer(feed);
}

void Ingest::Admit(std::int64_t now) {
  if (!engine_->AdmissionDue(now)) return;
  // The producers refused in the last two seconds: they ask again once a second.
  std::int64_t waiting = 0;
  for (const auto& [id, tried] : refused_) waiting += now - tried < 2000000000 ? 1 : 0;
  std::vector<Stream*> shed;
  std::string why;
  if (!engine_->UpdateAdmission(now, waiting, &shed, &why) || shed.empty()) return;
  std::string names;
  int count = 0;
  for (Stream* s : shed) {
    const auto it = peers_.find(s->id());
    if (it == peers_.end() || it->second.ended) continue;  // a local source's stream, or one that ended
    Peer& p = it->second;
    // Ended as its producer would end it: what it sent is consumed and its frames published, then it
    // leaves the admitted streams; its later messages are refused until there is room.
    if (RecognizerFeed* feed = s->recognizer_feed()) {
      feed->Detach();
      s->SetRecognizer(nullptr);
    }
    Command c;
    c.kind = CommandKind::kEnd;
    c.count = 1;
    c.arrival_ns = now;
    if (!WaitForRoom(s, 0, 1) || !s->PushCommand(c)) continue;  // its queue stays full: tried next time
    p.ended = true;
    p.shed = true;
    Refuse(s->id(), why, now, false);  // counted as shed, not refused
    engine_->streams_shed.fetch_add(1, std::memory_order_relaxed);
    if (count < 3) names += (count ? ", '" : "'") + s->id() + "'";
    ++count;
  }
  if (count > 0) {
    spdlog::warn("{} stream{} shed ({}{}): {}", count, count == 1 ? "" : "s", names, count > 3 ? ", ..." : "",
                 why);
  }
}

void Ingest::NoFreeRecognizer(const std::string& id, std::int64_t now) {
  if (unrecognized_since_ns_ != 0) {
    ++unrecognized_pending_;
    return;
  }
  unrecognized_since_ns_ = now;
  spdlog::warn(
      "stream '{}': no free recogniser (recognizer.max_streams = {}): its labels must come from the "
      "network (more such streams are counted, once a second)",
      id, recognizers_->config().max_streams);
}

void Ingest::ReportUnrecognized(std::int64_t now) {
  if (unrecognized_since_ns_ == 0 || now - unrecognized_since_ns_ < 1000000000LL) return;
  if (unrecognized_pending_ == 0) {
    unrecognized_since_ns_ = 0;  // a quiet second: the next one is named again
    return;
  }
  spdlog::warn(
      "{} more network streams found no free recogniser in {:.1f} s (recognizer.max_streams = {}): "
      "their labels must come from the network",
      unrecognized_pending_, static_cast<double>(now - unrecognized_since_ns_) / 1e9,
      recognizers_->config().max_streams);
  unrecognized_pending_ = 0;
  unrecognized_since_ns_ = now;
}

bool Ingest::WaitForRoom(Stream* s, std::size_t samples, std::size_t commands) {
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::duration<double, std::milli>(config_.ingest_block_ms);
  while (s->free_samples() < samples || s->free_commands() < commands) {
    if (stop_->load() || std::chrono::steady_clock::now() >= deadline) return false;
    engine_->Wake();
    std::this_thread::sleep_for(std::chrono::microseconds(500));
  }
  return true;
}

void Ingest::Restart(Peer& p) {
  // A stream that ended and speaks again is a new incarnation: seq and media time from 0.
  Command c;
  c.kind = CommandKind::kRestart;
  c.arrival_ns = MonotonicNs();
  WaitForRoom(p.stream, 0, 1);
  p.stream->PushCommand(c);
  p.ended = false;
  p.last_seq = -1;
  p.samples = 0;
  if (p.resampler) p.resampler->Reset();
}

void Ingest::Handle(std::span<const std::uint8_t> bytes) {
  const std::int64_t arrival = MonotonicNs();
  protocol::IngestMsg msg;
  try {
    msg = protocol::DecodeIngest(bytes, static_cast<std::size_t>(config_.ingest_max_chunk_samples));
  } catch (const protocol::DecodeError& e) {
    // The stream a bad message meant cannot be trusted from it: counted globally.
    Error(nullptr, std::string(protocol::ErrorKindName(e.kind())) + ": " + e.what());
    return;
  }
  const std::string& id = std::visit([](const auto& m) -> const std::string& { return m.stream; }, msg);
  std::string why;
  bool report = true;
  Peer* p = PeerFor(id, std::holds_alternative<protocol::AudioMsg>(msg), &why, &report);
  if (p == nullptr) {
    if (report) {
      Error(nullptr, "stream '" + id + "' refused: " + why);
    } else {
      engine_->protocol_errors.fetch_add(1, std::memory_order_relaxed);  // refused again: logged at its try
    }
    return;
  }
  Stream* s = p->stream;
  if (auto* a = std::get_if<protocol::AudioMsg>(&msg)) {
    if (p->ended) Restart(*p);
    if (a->seq <= p->last_seq) {
      Error(s, "stream '" + id + "': audio seq " + std::to_string(a->seq) + " after " +
                   std::to_string(p->last_seq) + " (out of order or duplicated): dropped");
      return;
    }
    if (p->last_seq >= 0 && a->seq != p->last_seq + 1) {
      Error(s, "stream '" + id + "': audio seq jumps from " + std::to_string(p->last_seq) + " to " +
                   std::to_string(a->seq) + " (chunks lost on the way)");
    }
    if (a->t0 > 0.0 && p->last_seq < 0 && p->samples == 0) {
      // A stream that started elsewhere (a proxy moved it here): its media time goes on from t0.
      Command c;
      c.kind = CommandKind::kOrigin;
      c.a = static_cast<std::int64_t>(std::llround(a->t0 * 16000.0));
      c.arrival_ns = arrival;
      if (!WaitForRoom(s, 0, 1) || !s->PushCommand(c)) {
        Error(s, "stream '" + id + "': no room for its start time t0: it starts at 0");
      }
    }
    p->last_seq = a->seq;
    p->in.resize(a->pcm.size());
    for (std::size_t i = 0; i < a->pcm.size(); ++i) p->in[i] = static_cast<float>(a->pcm[i]) / 32768.0f;
    std::span<const float> samples = p->in;
    if (a->sample_rate != 16000) {
      if (!p->resampler || p->rate != a->sample_rate) {
        p->resampler = std::make_unique<Resampler>(a->sample_rate, 16000);
        p->rate = a->sample_rate;
      }
      p->out.resize(
          static_cast<std::size_t>(std::ceil(static_cast<double>(p->in.size()) * 16000.0 / a->sample_rate)) +
          64);
      std::size_t produced = 0, consumed = 0;
      while (consumed < p->in.size()) {
        const auto r = p->resampler->Process(std::span<const float>(p->in).subspan(consumed),
                                             std::span<float>(p->out).subspan(produced), false);
        consumed += r.consumed;
        produced += r.produced;
        if (r.consumed == 0 && r.produced == 0) break;
        if (produced == p->out.size()) p->out.resize(p->out.size() * 2);
      }
      samples = std::span<const float>(p->out).first(produced);
    }
    if (!WaitForRoom(s, samples.size(), 1)) {
      s->counters().overruns.fetch_add(static_cast<std::int64_t>(samples.size()), std::memory_order_relaxed);
      log_->Warn("stream '" + id + "': queue full for " + std::to_string(config_.ingest_block_ms) +
                 " ms: audio dropped (overrun)");
      return;
    }
    s->PushAudio(samples, arrival);
    p->samples += static_cast<std::int64_t>(samples.size());
  } else if (auto* ph = std::get_if<protocol::PhonemesMsg>(&msg)) {
    if (p->ended) Restart(*p);
    if (RecognizerFeed* feed = s->recognizer_feed()) {
      if (recognize_all_) return;  // the model wants recognised labels: the network's are not used
      // Labels from the network from now on: the recogniser's are no longer needed.
      feed->Detach();
      s->SetRecognizer(nullptr);
    }
    s->counters().labels.store(LabelSource::kNetwork, std::memory_order_relaxed);
    const auto model = engine_->model();
    for (const auto& ev : ph->events) {
      const auto phone = MapPhoneme(model->inventory, ev.phoneme);
      if (!phone) {
        Error(s, "stream '" + id + "': unknown phoneme '" + ev.phoneme.substr(0, 16) + "': event dropped");
        continue;
      }
      Command c;
      c.kind = CommandKind::kLabel;
      c.a = static_cast<std::int64_t>(std::llround(ev.start * 1e6));
      c.b = static_cast<std::int64_t>(std::llround(ev.end * 1e6));
      c.phone = *phone;
      c.arrival_ns = arrival;
      if (!WaitForRoom(s, 0, 1) || !s->PushCommand(c)) {
        s->counters().labels_rejected.fetch_add(1, std::memory_order_relaxed);
      }
    }
    if (ph->watermark >= 0.0) {
      Command c;
      c.kind = CommandKind::kWatermark;
      c.a = static_cast<std::int64_t>(std::llround(ph->watermark * 1e6));
      c.arrival_ns = arrival;
      if (WaitForRoom(s, 0, 1)) s->PushCommand(c);
    }
  } else {
    // The recogniser's last labels first (it flushes what it holds), then the end.
    if (!s->FlushRecognizer(config_.recognizer_flush_ms)) {
      log_->Warn("stream '" + id + "': the recogniser's last labels did not come in time");
    }
    Command c;
    c.kind = CommandKind::kEnd;
    c.count = 1;  // the stream is over
    c.arrival_ns = arrival;
    if (WaitForRoom(s, 0, 1)) s->PushCommand(c);
    p->ended = true;
  }
}

void Ingest::Run(const std::atomic<bool>& stop) {
  stop_ = &stop;
  zmq::message_t m;
  int since_wake = 0;
  while (!stop.load()) {
    zmq::pollitem_t items[] = {{static_cast<void*>(*pull_), 0, ZMQ_POLLIN, 0}};
    zmq::poll(items, 1, std::chrono::milliseconds(50));
    if (recognizers_ != nullptr) ReportUnrecognized(MonotonicNs());
    Admit(MonotonicNs());
    if (!(items[0].revents & ZMQ_POLLIN)) continue;
    // Drain what is there, then poll again.
    while (!stop.load()) {
      const auto got = pull_->recv(m, zmq::recv_flags::dontwait);
      if (!got) break;
      messages_.fetch_add(1, std::memory_order_relaxed);
      if (m.more()) {
        // One frame per message: a multi-part message is malformed; drop every part.
        Error(nullptr, "a multi-part message (the protocol sends one part)");
        while (m.more() && pull_->recv(m, zmq::recv_flags::dontwait)) {
        }
        continue;
      }
      Handle({static_cast<const std::uint8_t*>(m.data()), m.size()});
      // The inference threads are woken once per batch drained (a wake is a system call), and at least
      // every 16 messages so that a long burst does not wait for its end.
      if (++since_wake >= 16) {
        engine_->WakeReady();
        since_wake = 0;
        Admit(MonotonicNs());  // a long burst does not hold admission's second either
      }
    }
    if (since_wake > 0) engine_->WakeReady();
    since_wake = 0;
  }
}

}  // namespace speechmesh::daemon
