#include "core/speech/features.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "core/base/error.h"

namespace speechmesh {
namespace {

// ceil(a / b) for b > 0.
std::int64_t CeilDiv(std::int64_t a, std::int64_t b) { return a >= 0 ? (a + b - 1) / b : -((-a) / b); }
std::int64_t FloorDiv(std::int64_t a, std::int64_t b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

std::string OffsetName(Micros us) {
  const auto ms = static_cast<long long>(std::llround(static_cast<double>(us) / 1000.0));
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%+lld", ms);
  return ms == 0 ? std::string("0") : std::string(buf);
}

}  // namespace

ContextLayout MakeContextLayout(const ContextConfig& context, const MfccConfig& mfcc) {
  if (!(context.past_ms >= 0.0) || !(context.future_ms >= -1e6) || !std::isfinite(context.past_ms) ||
      !std::isfinite(context.future_ms)) {
    throw Error("context: past_ms must be >= 0 and both extents finite");
  }
  const Micros hop = MillisToMicros(mfcc.hop_ms);
  const Micros half = MillisToMicros(mfcc.window_ms) / 2;
  ContextLayout l;
  // A frame at offset i has its window [t + i hop - half, t + i hop + half]; it must lie inside
  // [t - past, t + future].
  l.first_offset = static_cast<int>(CeilDiv(half - MillisToMicros(context.past_ms), hop));
  l.last_offset = static_cast<int>(FloorDiv(MillisToMicros(context.future_ms) - half, hop));
  if (l.first_offset > l.last_offset) {
    throw Error("context: a window of past " + std::to_string(context.past_ms) + " ms and future " +
                std::to_string(context.future_ms) + " ms holds no " + std::to_string(mfcc.window_ms) +
                " ms MFCC frame");
  }
  l.audio_lookahead_us = std::max<Micros>(0, l.last_offset * hop + half);
  return l;
}

FeatureSet ParseFeatureSet(std::string_view name) {
  if (name == "x") return FeatureSet::kX;
  if (name == "p") return FeatureSet::kP;
  if (name == "c") return FeatureSet::kC;
  if (name == "s" || name == "spv") return FeatureSet::kS;
  throw Error("unknown feature set '" + std::string(name) + "' (expected x, p, c or s)");
}

std::string_view FeatureSetName(FeatureSet set) {
  switch (set) {
    case FeatureSet::kX:
      return "x";
    case FeatureSet::kP:
      return "p";
    case FeatureSet::kC:
      return "c";
    case FeatureSet::kS:
      return "s";
  }
  return "x";
}

bool NeedsLabels(FeatureSet set) { return set != FeatureSet::kC; }

void FeatureConfig::Validate() const {
  mfcc.Validate();
  norm.Validate(mfcc.num_ceps);
  spv.Validate();
  MakeContextLayout(context, mfcc);
}

Lookahead FeatureLookahead(const FeatureConfig& config) {
  const ContextLayout l = MakeContextLayout(config.context, config.mfcc);
  Lookahead la;
  const bool c = config.set == FeatureSet::kX || config.set == FeatureSet::kC;
  if (c) la.audio_us = l.audio_lookahead_us;
  if (config.set == FeatureSet::kX || config.set == FeatureSet::kS) {
    la.labels_us = (MillisToMicros(config.spv.extra_ms) + 1) / 2;
    if (config.spv.future_ms >= 0.0)
      la.labels_us = std::min(la.labels_us, MillisToMicros(config.spv.future_ms));
  } else if (config.set == FeatureSet::kP) {
    la.labels_us = std::max<Micros>(0, l.last_offset * MillisToMicros(config.mfcc.hop_ms));
  }
  return la;
}

int FeatureDim(const FeatureConfig& config, int num_phones) {
  const ContextLayout l = MakeContextLayout(config.context, config.mfcc);
  const int c = l.frames() * config.mfcc.num_ceps;
  switch (config.set) {
    case FeatureSet::kX:
      return c + num_phones;
    case FeatureSet::kC:
      return c;
    case FeatureSet::kS:
      return num_phones;
    case FeatureSet::kP:
      return l.frames() * num_phones;
  }
  return c;
}

std::vector<std::string> FeatureNames(const FeatureConfig& config, const PhonemeInventory& inventory) {
  const ContextLayout l = MakeContextLayout(config.context, config.mfcc);
  const Micros hop = MillisToMicros(config.mfcc.hop_ms);
  std::vector<std::string> names;
  if (config.set == FeatureSet::kX || config.set == FeatureSet::kC) {
    for (int i = l.first_offset; i <= l.last_offset; ++i) {
      std::string at = "@";
      at += OffsetName(i * hop);
      for (int c = 0; c < config.mfcc.num_ceps; ++c) {
        std::string name = "c";
        name += std::to_string(c);
        name += at;
        names.push_back(std::move(name));
      }
    }
  }
  if (config.set == FeatureSet::kX || config.set == FeatureSet::kS) {
    for (const auto& n : inventory.names()) names.push_back(n);
  }
  if (config.set == FeatureSet::kP) {
    for (int i = l.first_offset; i <= l.last_offset; ++i) {
      std::string at = "@";
      at += OffsetName(i * hop);
      for (const auto& n : inventory.names()) names.push_back(n + at);
    }
  }
  return names;
}

FeatureStream::FeatureStream(const FeatureConfig& config, int num_phones, PhoneId silence,
                             std::size_t mfcc_retain_frames, std::size_t label_capacity)
    : config_(config),
      layout_(MakeContextLayout(config.context, config.mfcc)),
      num_phones_(num_phones),
      dim_(FeatureDim(config, num_phones)),
      hop_us_(MillisToMicros(config.mfcc.hop_ms)),
      mfcc_(config.mfcc, std::min(0, layout_.first_offset),
            std::max<std::size_t>(mfcc_retain_frames, static_cast<std::size_t>(layout_.frames()) + 1),
            &config.norm),
      labels_(config.spv, num_phones, silence, label_capacity) {
  config_.Validate();
  const Micros hop_samples_us = static_cast<Micros>(config.mfcc.hop_samples()) * kMicrosPerSecond;
  if (hop_samples_us != hop_us_ * config.mfcc.sample_rate) {
    throw Error("mfcc.hop_ms: " + std::to_string(config.mfcc.hop_ms) +
                " ms is not a whole number of samples at " + std::to_string(config.mfcc.sample_rate) + " Hz");
  }
}

void FeatureStream::Reset() {
  mfcc_.Reset();
  labels_.Reset();
  total_frames_ = -1;
}

void FeatureStream::AcceptWaveform(std::span<const float> samples) { mfcc_.AcceptWaveform(samples); }

void FeatureStream::InputFinished() {
  if (total_frames_ >= 0) return;
  total_frames_ = 1 + mfcc_.samples_accepted() / config_.mfcc.hop_samples();
  mfcc_.InputFinished(std::max(0, layout_.last_offset));
}

bool FeatureStream::AudioReady(std::int64_t k) const { return k + layout_.last_offset < mfcc_.end_frame(); }

std::int64_t FeatureStream::audio_end_frame() const {
  std::int64_t end = std::max<std::int64_t>(0, mfcc_.end_frame() - layout_.last_offset);
  if (total_frames_ >= 0) end = std::min(end, total_frames_);
  return end;
}

std::int64_t FeatureStream::end_frame() const {
  std::int64_t end = audio_end_frame();
  if ((config_.set == FeatureSet::kX || config_.set == FeatureSet::kS) && labels_.spv_cut_us() >= 0) {
    // A label look-ahead cut: frame k is ready when t_k + cut < known_until (LabelStream::SpvReady).
    const std::int64_t num = labels_.known_until() - labels_.spv_cut_us();
    end = std::min(end, num <= 0 ? 0 : CeilDiv(num, hop_us_));
  } else if (config_.set == FeatureSet::kX || config_.set == FeatureSet::kS) {
    // Frame k is ready when 2 t_k + J < 2 limit.
    const std::int64_t num = 2 * labels_.SpvLimit() - labels_.extra_us();
    end = std::min(end, num <= 0 ? 0 : CeilDiv(num, 2 * hop_us_));
  } else if (config_.set == FeatureSet::kP) {
    const std::int64_t num = labels_.known_until() - layout_.last_offset * hop_us_;
    end = std::min(end, num <= 0 ? 0 : CeilDiv(num, hop_us_));
  }
  return end;
}

FeatureStream::FrameStatus FeatureStream::ComputeFrame(std::int64_t k, std::span<float> out, bool force) {
  if (k < 0 || k >= (force ? audio_end_frame() : end_frame())) return FrameStatus::kNotReady;
  const bool want_c = config_.set == FeatureSet::kX || config_.set == FeatureSet::kC;
  if (want_c && k + layout_.first_offset < mfcc_.oldest_retained_frame()) return FrameStatus::kLost;
  const Micros t = FrameTime(k);
  std::size_t at = 0;
  if (want_c) {
    const auto nc = static_cast<std::size_t>(config_.mfcc.num_ceps);
    for (int i = layout_.first_offset; i <= layout_.last_offset; ++i) {
      const auto f = mfcc_.Frame(k + i);
      std::copy(f.begin(), f.end(), out.begin() + static_cast<std::ptrdiff_t>(at));
      at += nc;
    }
  }
  const auto np = static_cast<std::size_t>(num_phones_);
  if (config_.set == FeatureSet::kX || config_.set == FeatureSet::kS) {
    labels_.Spv(t, out.subspan(at, np));
    at += np;
  }
  if (config_.set == FeatureSet::kP) {
    for (int i = layout_.first_offset; i <= layout_.last_offset; ++i) {
      auto slot = out.subspan(at, np);
      std::fill(slot.begin(), slot.end(), 0.0f);
      slot[static_cast<std::size_t>(labels_.PhoneAt(t + i * hop_us_))] = 1.0f;
      at += np;
    }
  }
  // Later frames reach back at most J/2 (S) or -first_offset hops (P).
  const Micros reach = std::max<Micros>(labels_.extra_us() / 2 + 1, -layout_.first_offset * hop_us_);
  labels_.Prune(t - reach);
  return FrameStatus::kOk;
}

FeatureMatrix ComputeFeatures(std::span<const float> audio, const LabelSequence* labels,
                              const FeatureConfig& config, const PhonemeInventory& inventory) {
  if (NeedsLabels(config.set) && labels == nullptr) {
    throw Error("features: feature set '" + std::string(FeatureSetName(config.set)) +
                "' needs phoneme labels");
  }
  FeatureStream fs(config, inventory.size(), inventory.silence());
  const std::int64_t total = 1 + static_cast<std::int64_t>(audio.size()) / config.mfcc.hop_samples();
  FeatureMatrix out(total, fs.dim());
  std::int64_t next_frame = 0;
  std::size_t next_label = 0;
  const std::size_t n_labels = labels != nullptr && NeedsLabels(config.set) ? labels->labels.size() : 0;

  auto push_labels = [&] { FeedLabels(labels, n_labels, &next_label, fs); };
  auto drain = [&] {
    for (; next_frame < fs.end_frame() && next_frame < total; ++next_frame) {
      if (fs.ComputeFrame(next_frame, {out.row(next_frame).data(), static_cast<std::size_t>(fs.dim())}) !=
          FeatureStream::FrameStatus::kOk) {
        throw Error("features: frame " + std::to_string(next_frame) + " could not be computed");
      }
    }
  };

  const std::size_t chunk = 64 * static_cast<std::size_t>(config.mfcc.hop_samples());
  for (std::size_t at = 0; at < audio.size(); at += chunk) {
    fs.AcceptWaveform(audio.subspan(at, std::min(chunk, audio.size() - at)));
    push_labels();
    drain();
  }
  fs.InputFinished();
  while (next_frame < total) {
    const std::size_t labels_before = next_label;
    const std::int64_t frames_before = next_frame;
    push_labels();
    drain();
    if (next_frame == frames_before && next_label == labels_before) {
      throw Error("features: stalled at frame " + std::to_string(next_frame) + " of " +
                  std::to_string(total));
    }
  }
  return out;
}

FeatureMatrix ComputeSpv(const LabelSequence& labels, std::int64_t num_frames, const FeatureConfig& config,
                         const PhonemeInventory& inventory) {
  LabelStream ls(config.spv, inventory.size(), inventory.silence(), 2 * labels.labels.size() + 2);
  for (const auto& l : labels.labels) {
    if (ls.Push({l.start, l.end, l.phone}) != LabelStream::Status::kOk) {
      throw Error("labels '" + labels.source + "': unsorted or overlapping labels");
    }
  }
  ls.Finish();
  const Micros hop = MillisToMicros(config.mfcc.hop_ms);
  FeatureMatrix out(num_frames, inventory.size());
  for (std::int64_t k = 0; k < num_frames; ++k) {
    ls.Spv(k * hop, {out.row(k).data(), static_cast<std::size_t>(inventory.size())});
  }
  return out;
}

}  // namespace speechmesh
