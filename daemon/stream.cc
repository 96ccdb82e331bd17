#include "daemon/stream.h"

#include <algorithm>
#include <bit>
#include <cmath>

#include "daemon/recognition.h"

namespace speechmesh::daemon {

std::size_t LatencyHistogram::BinOf(std::uint64_t units) {
  constexpr std::uint64_t sub = 1u << kSubBits;
  if (units < sub) return static_cast<std::size_t>(units);
  // units >> k lies in [sub, 2 sub): k is the octave above the first.
  const auto k = static_cast<std::uint64_t>(std::bit_width(units)) - (kSubBits + 1);
  const std::uint64_t b = sub + sub * k + ((units >> k) - sub);
  return static_cast<std::size_t>(std::min<std::uint64_t>(b, kBins - 1));
}

std::uint64_t LatencyHistogram::UpperEdge(std::size_t b) {
  constexpr std::uint64_t sub = 1u << kSubBits;
  if (b < sub) return b + 1;
  const std::uint64_t k = (b - sub) / sub;
  const std::uint64_t m = sub + (b - sub) % sub;
  return (m + 1) << k;
}

void LatencyHistogram::Add(std::int64_t ns) {
  ns = std::max<std::int64_t>(0, ns);
  ++bins_[BinOf(static_cast<std::uint64_t>(ns / unit_ns_))];
  ++count_;
  max_ = std::max(max_, ns);
}

std::int64_t LatencyHistogram::Percentile(double p) const {
  if (count_ == 0) return 0;
  const auto want = std::max<std::int64_t>(
      1, static_cast<std::int64_t>(std::ceil(p / 100.0 * static_cast<double>(count_))));
  std::int64_t seen = 0;
  for (std::size_t i = 0; i < bins_.size(); ++i) {
    seen += bins_[i];
    if (seen < want) continue;
    // The last bin holds everything beyond it too: its answer is the maximum.
    if (i == kBins - 1) return max_;
    return std::min<std::int64_t>(static_cast<std::int64_t>(UpperEdge(i)) * unit_ns_, max_);
  }
  return max_;
}

void LatencyHistogram::Reset() {
  bins_.fill(0u);
  count_ = max_ = 0;
}

Stream::Stream(std::string id, std::string source, std::size_t ring_samples, std::size_t ring_commands)
    : Stream(ring_samples, ring_commands) {
  Assign(std::move(id), std::move(source));
}

Stream::Stream(std::size_t ring_samples, std::size_t ring_commands)
    : samples_(ring_samples), commands_(ring_commands), recognized_(kRecognizedRing) {
  engine_.recent.resize(256);
  engine_.arrivals.resize(1024);
}

void Stream::Assign(std::string id, std::string source) {
  id_ = std::move(id);
  source_ = std::move(source);
  engine_.status.stream = id_;
  engine_.status.source = source_;
  engine_.frame_topic = protocol::FrameTopic(id_);
  engine_.status_topic = protocol::StatusTopic(id_);
}

bool Stream::PushAudio(std::span<const float> samples, std::int64_t arrival_ns) {
  if (samples.empty()) return true;
  if (commands_.free_space() == 0) {
    counters_.overruns.fetch_add(static_cast<std::int64_t>(samples.size()), std::memory_order_relaxed);
    counters_.queue_full.fetch_add(1, std::memory_order_relaxed);
    return false;
  }
  if (!samples_.Push(samples)) {
    counters_.overruns.fetch_add(static_cast<std::int64_t>(samples.size()), std::memory_order_relaxed);
    return false;
  }
  Command c;
  c.kind = CommandKind::kAudio;
  c.count = static_cast<std::int32_t>(samples.size());
  c.arrival_ns = arrival_ns;
  commands_.Push(c);  // room was checked above and only this thread pushes
  MarkReady();
  if (tap_ != nullptr) tap_->Push(samples, pushed_samples_);
  pushed_samples_ += static_cast<std::int64_t>(samples.size());
  return true;
}

void Stream::SetRecognizer(RecognizerFeed* feed) {
  tap_ = feed;
  counters_.recognizer.store(feed, std::memory_order_release);
  if (feed != nullptr) counters_.labels.store(LabelSource::kRecognized, std::memory_order_relaxed);
}

bool Stream::FlushRecognizer(double timeout_ms) { return tap_ == nullptr || tap_->Flush(timeout_ms); }

const char* LabelSourceName(LabelSource s) {
  switch (s) {
    case LabelSource::kNetwork:
      return "network";
    case LabelSource::kFile:
      return "file";
    case LabelSource::kTts:
      return "tts";
    case LabelSource::kRecognized:
      return "recognized";
    case LabelSource::kNone:
      break;
  }
  return "none";
}

bool Stream::PushCommand(const Command& c) {
  if (commands_.Push(c)) {
    MarkReady();
    return true;
  }
  counters_.queue_full.fetch_add(1, std::memory_order_relaxed);
  return false;
}

void StreamCounters::CopyTo(protocol::StreamStatus* s) const {
  s->frames = frames.load(std::memory_order_relaxed);
  s->overruns = overruns.load(std::memory_order_relaxed);
  s->degraded = degraded.load(std::memory_order_relaxed);
  s->dropped = dropped.load(std::memory_order_relaxed);
  s->protocol_errors = protocol_errors.load(std::memory_order_relaxed);
  s->labels_rejected = labels_rejected.load(std::memory_order_relaxed);
  s->device_errors = device_errors.load(std::memory_order_relaxed);
  s->voice_dropped = voice_dropped.load(std::memory_order_relaxed);
  s->t_media = static_cast<double>(t_media_us.load(std::memory_order_relaxed)) / 1e6;
  s->latency_p50_us = static_cast<double>(latency_p50_ns.load(std::memory_order_relaxed)) / 1e3;
  s->latency_p99_us = static_cast<double>(latency_p99_ns.load(std::memory_order_relaxed)) / 1e3;
  s->latency_max_us = static_cast<double>(latency_max_ns.load(std::memory_order_relaxed)) / 1e3;
  s->active = active.load(std::memory_order_relaxed);
  s->e2e_p50_ms = static_cast<double>(e2e_p50_ns.load(std::memory_order_relaxed)) / 1e6;
  s->e2e_p99_ms = static_cast<double>(e2e_p99_ns.load(std::memory_order_relaxed)) / 1e6;
  s->e2e_max_ms = static_cast<double>(e2e_max_ns.load(std::memory_order_relaxed)) / 1e6;
  s->labels = LabelSourceName(labels.load(std::memory_order_relaxed));  // short: no allocation
  if (const RecognizerFeed* f = recognizer.load(std::memory_order_acquire)) {
    s->recognizer_lag_p50_ms = static_cast<double>(f->lag_p50_us.load(std::memory_order_relaxed)) / 1e3;
    s->recognizer_lag_p99_ms = static_cast<double>(f->lag_p99_us.load(std::memory_order_relaxed)) / 1e3;
    s->recognizer_rtf = static_cast<double>(f->rtf_milli.load(std::memory_order_relaxed)) / 1e3;
    s->recognizer_dropped = f->dropped_samples.load(std::memory_order_relaxed);
  }
}

protocol::StreamStatus Stream::Snapshot() const {
  protocol::StreamStatus s;
  s.stream = id_;
  s.source = source_;
  counters_.CopyTo(&s);
  return s;
}

}  // namespace speechmesh::daemon
