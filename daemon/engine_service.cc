// One stream's service on its inference thread: segments, labels, frames, and what is published (engine.h).
#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <bit>
#include <thread>

#include "core/base/error.h"
#include "core/base/random.h"
#include "core/model/model_io.h"
#include "daemon/engine.h"
#include "platform/config_paths.h"
#include "platform/thread_name.h"

namespace speechmesh::daemon {
namespace {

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

}  // namespace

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
  ++w.win_frames;
  if (t_pub - t_cap > late_ns_) ++w.win_late;
  TickAdmissionWindow(w, t_pub, true);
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
  // daemon.cost_factor: as if the machine were that much slower. Each frame costs (factor - 1) x the
  // frame cost measured at load more (a busy wait): a fixed amount, so that the rehearsed cost does not
  // move with how long this one frame happened to take.
  const double factor = cost_factor_.load(std::memory_order_relaxed);
  const auto extra_ns =
      factor > 1.0 ? static_cast<std::int64_t>((factor - 1.0) * w.current->frame_cost_us * 1e3) : 0;
  for (;;) {
    if (!e.synth->Next(&f)) break;
    if (extra_ns > 0) {
      const std::int64_t until = MonotonicNs() + extra_ns;
      while (MonotonicNs() < until) {
      }
    }
    Publish(w, s, f.coeffs, f.degraded, false, f.closure, f.phone);
  }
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
    // A decision is taken once the audio it was made on is in, so that a frame it forces has its audio.
    if (c.kind == CommandKind::kWatermark && c.b > consumed_us) break;
    s.recognized_ring().Pop(&c);
    did = true;
    if (e.producer_labels) continue;
    const std::int64_t origin_us = e.segment_origin * 125 / 2;
    if (c.kind == CommandKind::kLabel) {
      if (c.b - origin_us <= 0) continue;  // a previous segment's
      PushLabel(s, {std::max<Micros>(0, c.a - origin_us), c.b - origin_us, static_cast<PhoneId>(c.phone)},
                true);
    } else if (c.kind == CommandKind::kWatermark) {
      const std::int64_t mark = c.a - origin_us;
      const std::int64_t heard = c.b - origin_us;
      if (mark > 0) {
        e.watermark_us = mark;
        e.synth->SetLabelWatermark(std::max<Micros>(0, mark - e.label_shift_us));
      }
      if (heard > 0) {
        e.synth->SetLabelHeard(std::max<Micros>(0, heard - e.label_shift_us));
        // The frames this decision forces, before the next decision's labels (live_synthesis.h).
        Drain(w, s);
      }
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

}  // namespace speechmesh::daemon
