// Phoneme labels as a stream, and the two phonemic features built from them:
//  - S, the smoothed phoneme vector of the paper: for every labelled occurrence i of phoneme p over
//    [b_i, e_i], c_i = (b_i + e_i) / 2, h_i = ((e_i - b_i) + J) / 2 and
//    w_i(t) = exp(-1/2 ((t - c_i) / (sigma h_i))^2) for |t - c_i| <= h_i, else 0;
//    S_p(t) = max over the occurrences of p of w_i(t). Defaults J = 280 ms, sigma = 0.4.
//  - P, the categorical baseline (Kim et al. 2015): the phoneme at each of a set of times around t,
//    one-hot encoded.
//
// Events arrive in time order, possibly with their end unknown until the next one starts, plus a
// watermark: "no event starting before T will arrive". A frame's S is given as soon as every occurrence
// that can influence it is known (an occurrence influences t iff b - J/2 <= t <= e + J/2), so the values
// equal those computed with all labels known. The offline path is this object fed the whole label file.
//
// Not thread-safe. Push(), SetWatermark(), Spv(), PhoneAt() and Prune() never allocate: the occurrence
// store is a ring sized at construction; Push() reports kFull instead of growing.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "core/base/time.h"
#include "core/speech/phonemes.h"

namespace speechmesh {

struct SpvConfig {
  double extra_ms = 280.0;  // J: added to each phoneme's duration to form its window
  double sigma = 0.4;       // Gaussian width relative to the half window
  // Label look-ahead cut: < 0 (the default, the paper's S) uses every occurrence whole; >= 0 computes S(t)
  // from the labels known up to t + future_ms only (occurrences starting later are ignored, one running
  // past it is cut there), to match a context window whose future is cut to the same extent.
  double future_ms = -1.0;
  void Validate() const;  // throws speechmesh::Error naming the field
};

inline constexpr Micros kUnknownEnd = -1;

struct PhonemeEvent {
  Micros start = 0;
  Micros end = kUnknownEnd;  // kUnknownEnd: ends where the next event starts
  PhoneId phone = 0;
};

class LabelStream {
 public:
  enum class Status {
    kOk,
    kUnknownPhone,     // phone id outside the inventory
    kBadTime,          // negative start, or end before start
    kBeforeWatermark,  // starts before the watermark already promised
    kOutOfOrder,       // starts before the previous event started
    kOverlap,          // starts before the previous event's known end
    kFull,             // the occurrence store is full (prune, or size it larger)
  };

  LabelStream(const SpvConfig& config, int num_phones, PhoneId silence, std::size_t capacity = 1024);

  // Adds an event. A gap between the previous event's end and this start is filled with silence, as the
  // file readers do. Closes a previous event whose end was unknown.
  Status Push(const PhonemeEvent& event);
  // Gives the end of the newest event when it was pushed with an unknown end.
  Status CloseOpen(Micros end);
  // No event starting before `t` will arrive. Never moves backwards.
  void SetWatermark(Micros t);
  // All labels are in: the watermark moves to the end of time. An open event is closed at the watermark
  // it had reached.
  void Finish();
  void Reset();

  Micros watermark() const { return watermark_; }
  // The labels are final before this time: the watermark, or the end of the newest event when that is
  // later (an event starting before it would overlap and be rejected).
  Micros known_until() const { return open_ ? watermark_ : std::max(watermark_, last_end_); }
  // Whether S(t) is final: every occurrence with b - J/2 <= t is known with its end.
  bool SpvReady(Micros t) const;
  // S(t) is final exactly when t + J/2 < SpvLimit(): the watermark, or the start of an open event.
  // With a label look-ahead cut shorter than J/2 (SpvConfig::future_ms, see spv_cut_us()), exactly when
  // t + the cut < known_until(): what starts later is ignored, and an open event is cut there.
  Micros SpvLimit() const;
  // The cut in microseconds when it is shorter than J/2, else -1 (the whole windows count).
  Micros spv_cut_us() const { return cut_us_; }
  // Whether the phoneme at t is final.
  bool PhoneReady(Micros t) const { return t < known_until(); }
  // S(t) into `out` (num_phones values). Call only when SpvReady(t), or the value may still change.
  void Spv(Micros t, std::span<float> out) const;
  // The phoneme at t (start <= t < end); silence where nothing is labelled.
  PhoneId PhoneAt(Micros t) const;
  // Drops the oldest occurrences that end before `before`. Callers pass the earliest time they will still
  // ask PhoneAt() about, or for S the earliest frame time minus J/2.
  void Prune(Micros before);
  Micros extra_us() const { return extra_us_; }

  // How far beyond t the labels must be known for S(t): J/2, plus the rest of the phoneme in progress.
  Micros spv_lookahead() const { return half_extra_us_; }
  std::size_t size() const { return count_; }
  std::size_t capacity() const { return ring_.size(); }
  int num_phones() const { return num_phones_; }
  const SpvConfig& config() const { return config_; }

 private:
  struct Occurrence {
    Micros start;
    Micros end;  // kUnknownEnd while open
    PhoneId phone;
  };
  const Occurrence& At(std::size_t i) const { return ring_[(head_ + i) % ring_.size()]; }
  Occurrence& At(std::size_t i) { return ring_[(head_ + i) % ring_.size()]; }
  Status Append(Micros start, Micros end, PhoneId phone);

  SpvConfig config_;
  int num_phones_;
  PhoneId silence_;
  Micros extra_us_;
  Micros half_extra_us_;
  Micros cut_us_;
  std::vector<Occurrence> ring_;
  std::size_t head_ = 0;
  std::size_t count_ = 0;
  Micros watermark_ = 0;
  Micros last_start_ = -1;
  Micros last_end_ = 0;  // end of the newest closed event (0 before any)
  bool open_ = false;
};

// The window weight of one occurrence at time t (0 outside its window): the formula above, shared by the
// stream and by anything that needs a single weight.
double SpvWeight(Micros start, Micros end, Micros t, Micros extra_us, double sigma);

}  // namespace speechmesh
