#include "daemon/stream.h"

#include <time.h>

#include <algorithm>
#include <cmath>

namespace speechmesh::daemon {

std::int64_t MonotonicNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

void LatencyHistogram::Add(std::int64_t ns) {
  ns = std::max<std::int64_t>(0, ns);
  const auto bin = static_cast<std::size_t>(std::min<std::int64_t>(ns / kBinNs, kBins - 1));
  ++bins_[bin];
  ++count_;
  max_ = std::max(max_, ns);
}

std::int64_t LatencyHistogram::Percentile(double p) const {
  if (count_ == 0) return 0;
  const auto want = static_cast<std::int64_t>(std::ceil(p / 100.0 * static_cast<double>(count_)));
  std::int64_t seen = 0;
  for (std::size_t i = 0; i < kBins; ++i) {
    seen += bins_[i];
    if (seen >= want) return std::min<std::int64_t>(static_cast<std::int64_t>(i + 1) * kBinNs, max_);
  }
  return max_;
}

void LatencyHistogram::Reset() {
  std::fill(bins_.begin(), bins_.end(), 0u);
  count_ = max_ = 0;
}

Stream::Stream(std::string id, std::string source, std::size_t ring_samples, std::size_t ring_commands)
    : id_(std::move(id)), source_(std::move(source)), samples_(ring_samples), commands_(ring_commands) {
  engine_.status.stream = id_;
  engine_.status.source = source_;
  engine_.frame_topic = protocol::FrameTopic(id_);
  engine_.status_topic = protocol::StatusTopic(id_);
  engine_.recent.resize(256);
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
  return true;
}

bool Stream::PushCommand(const Command& c) {
  if (commands_.Push(c)) return true;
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
}

protocol::StreamStatus Stream::Snapshot() const {
  protocol::StreamStatus s;
  s.stream = id_;
  s.source = source_;
  counters_.CopyTo(&s);
  return s;
}

}  // namespace speechmesh::daemon
