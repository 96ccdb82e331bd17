#include "core/speech/label_stream.h"

#include <algorithm>
#include <cmath>

#include "core/base/error.h"

namespace speechmesh {

void SpvConfig::Validate() const {
  if (!(extra_ms >= 0.0 && extra_ms <= 10000.0)) throw Error("spv.extra_ms: must be in [0, 10000] ms");
  if (!(sigma > 0.0 && sigma <= 10.0)) throw Error("spv.sigma: must be in (0, 10]");
  if (!(future_ms <= 10000.0)) throw Error("spv.future_ms: must be at most 10000 ms (< 0: no cut)");
}

double SpvWeight(Micros start, Micros end, Micros t, Micros extra_us, double sigma) {
  const double c = (static_cast<double>(start) + static_cast<double>(end)) / 2.0;
  const double h = (static_cast<double>(end - start) + static_cast<double>(extra_us)) / 2.0;
  const double d = static_cast<double>(t) - c;
  if (std::abs(d) > h || h <= 0.0) return 0.0;
  const double z = d / (sigma * h);
  return std::exp(-0.5 * z * z);
}

LabelStream::LabelStream(const SpvConfig& config, int num_phones, PhoneId silence, std::size_t capacity)
    : config_(config),
      num_phones_(num_phones),
      silence_(silence),
      extra_us_(MillisToMicros(config.extra_ms)),
      half_extra_us_((MillisToMicros(config.extra_ms) + 1) / 2),
      cut_us_(config.future_ms >= 0.0 && MillisToMicros(config.future_ms) < half_extra_us_
                  ? MillisToMicros(config.future_ms)
                  : -1),
      ring_(std::max<std::size_t>(capacity, 2)) {
  config_.Validate();
  if (num_phones <= 0) throw Error("label stream: the inventory is empty");
  if (silence < 0 || silence >= num_phones) throw Error("label stream: silence is not in the inventory");
}

void LabelStream::Reset() {
  head_ = 0;
  count_ = 0;
  watermark_ = 0;
  last_start_ = -1;
  last_end_ = 0;
  open_ = false;
}

LabelStream::Status LabelStream::Append(Micros start, Micros end, PhoneId phone) {
  if (count_ == ring_.size()) return Status::kFull;
  At(count_) = {start, end, phone};
  ++count_;
  return Status::kOk;
}

LabelStream::Status LabelStream::Push(const PhonemeEvent& e) {
  if (e.phone < 0 || e.phone >= num_phones_) return Status::kUnknownPhone;
  if (e.start < 0 || (e.end != kUnknownEnd && e.end < e.start)) return Status::kBadTime;
  if (e.start < watermark_) return Status::kBeforeWatermark;
  if (e.start < last_start_) return Status::kOutOfOrder;
  if (!open_ && e.start < last_end_) return Status::kOverlap;
  // Room for a gap filler and the event itself.
  const bool gap = !open_ && e.start > last_end_;
  if (count_ + (gap ? 2 : 1) > ring_.size()) return Status::kFull;
  if (open_) {
    At(count_ - 1).end = e.start;
    open_ = false;
  } else if (gap) {
    Append(last_end_, e.start, silence_);
  }
  Append(e.start, e.end, e.phone);
  last_start_ = e.start;
  if (e.end == kUnknownEnd) {
    open_ = true;
  } else {
    last_end_ = e.end;
  }
  return Status::kOk;
}

LabelStream::Status LabelStream::CloseOpen(Micros end) {
  if (!open_) return Status::kOverlap;
  Occurrence& o = At(count_ - 1);
  if (end < o.start) return Status::kBadTime;
  o.end = end;
  last_end_ = end;
  open_ = false;
  return Status::kOk;
}

void LabelStream::SetWatermark(Micros t) { watermark_ = std::max(watermark_, t); }

void LabelStream::Finish() {
  if (open_) CloseOpen(std::max(watermark_, At(count_ - 1).start));
  watermark_ = kForever;
}

Micros LabelStream::SpvLimit() const {
  return open_ ? std::min(watermark_, At(count_ - 1).start) : known_until();
}

bool LabelStream::SpvReady(Micros t) const {
  // A cut shorter than J/2: what starts past t + cut is ignored and an open event that runs past it (it
  // runs at least to the watermark) is cut there, so only the labels up to t + cut count.
  if (cut_us_ >= 0) return t + cut_us_ < known_until();
  // Occurrences that can still arrive start at or after the watermark; one starting at b influences t iff
  // b - J/2 <= t. The open occurrence's window is not known until it ends.
  const double reach = static_cast<double>(t) + static_cast<double>(extra_us_) / 2.0;
  if (!(reach < static_cast<double>(known_until()))) return false;
  if (open_ && !(reach < static_cast<double>(At(count_ - 1).start))) return false;
  return true;
}

void LabelStream::Spv(Micros t, std::span<float> out) const {
  std::fill(out.begin(), out.end(), 0.0f);
  const double half = static_cast<double>(extra_us_) / 2.0;
  for (std::size_t i = 0; i < count_; ++i) {
    const Occurrence& o = At(i);
    if (static_cast<double>(o.start) - half > static_cast<double>(t)) break;  // sorted by start
    Micros end = o.end;
    if (config_.future_ms >= 0.0) {
      const Micros horizon = t + MillisToMicros(config_.future_ms);
      if (o.start > horizon) break;
      // An open event runs at least to the watermark: past the horizon, its cut end is known.
      if (end == kUnknownEnd && watermark_ > horizon) end = horizon;
      if (end == kUnknownEnd) break;
      end = std::min(end, horizon);
    }
    if (end == kUnknownEnd) break;
    const auto w = static_cast<float>(SpvWeight(o.start, end, t, extra_us_, config_.sigma));
    float& slot = out[static_cast<std::size_t>(o.phone)];
    slot = std::max(slot, w);
  }
}

PhoneId LabelStream::PhoneAt(Micros t) const {
  for (std::size_t i = count_; i-- > 0;) {
    const Occurrence& o = At(i);
    if (o.start <= t) {
      if (o.end == kUnknownEnd || t < o.end) return o.phone;
      return silence_;
    }
  }
  return silence_;
}

void LabelStream::Prune(Micros before) {
  while (count_ > 0) {
    const Occurrence& o = At(0);
    if (o.end == kUnknownEnd || o.end >= before) break;
    head_ = (head_ + 1) % ring_.size();
    --count_;
  }
}

}  // namespace speechmesh
