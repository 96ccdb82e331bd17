#include "core/model/stream_synth.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "core/base/error.h"

namespace speechmesh {

void StreamOptions::Validate() const {
  if (smoother_frames < -1 || smoother_frames > 50) {
    throw Error("stream option smoother_frames = " + std::to_string(smoother_frames) +
                ": must be within 0..50 (-1: the model's)");
  }
  if (!std::isfinite(heard_label_wait_ms) || heard_label_wait_ms > 60000.0) {
    throw Error("stream option heard_label_wait_ms = " + std::to_string(heard_label_wait_ms) +
                ": must be below 60000 (negative: off)");
  }
  if (!std::isfinite(max_label_wait_ms) || max_label_wait_ms > 60000.0) {
    throw Error("stream option max_label_wait_ms = " + std::to_string(max_label_wait_ms) +
                ": must be below 60000 (negative: wait forever)");
  }
  if (label_capacity < 16) throw Error("stream option label_capacity: must be at least 16");
  if (mfcc_retain_frames < 64) throw Error("stream option mfcc_retain_frames: must be at least 64");
}

namespace {

const StreamOptions& Validated(const StreamOptions& o) {
  o.Validate();
  return o;
}

}  // namespace

FrameSynthesizer::FrameSynthesizer(const FaceModel& model, const PhonemeInventory& inventory,
                                   const StreamOptions& options)
    : model_(&model),
      inventory_(&inventory),
      options_(Validated(options)),
      uses_labels_(model.needs_labels()),
      bilabial_(options.post && model.needs_labels()),
      dim_(model.pca.dim()),
      half_(options.post ? (options.smoother_frames >= 0 ? options.smoother_frames : model.smoother_frames)
                         : 0),
      close_ctx_(bilabial_ ? 1 : 0),
      raw_frames_(2 * static_cast<std::int64_t>(half_) + 4),
      base_frames_(5),
      wait_frames_(
          options.max_label_wait_ms < 0.0
              ? -1
              : static_cast<std::int64_t>(std::ceil(options.max_label_wait_ms / model.features.mfcc.hop_ms))),
      heard_wait_us_(options.heard_label_wait_ms < 0.0 ? -1
                                                       : FeatureLookahead(model.features).labels_us +
                                                             MillisToMicros(options.heard_label_wait_ms)),
      hop_us_(MillisToMicros(model.features.mfcc.hop_ms)),
      features_(model.features, inventory.size(), inventory.silence(), options.mfcc_retain_frames,
                options.label_capacity),
      closer_(model.pca, model.lips(), model.closed_lip, model.rest_lip, model.bilabial),
      x_(static_cast<std::size_t>(features_.dim()), 0.0f),
      raw_(static_cast<std::size_t>(raw_frames_ * dim_), 0.0f),
      base_(static_cast<std::size_t>(base_frames_ * dim_), 0.0f),
      degraded_(static_cast<std::size_t>(raw_frames_), 0),
      out_(static_cast<std::size_t>(dim_), 0.0f),
      pending_(options.label_capacity) {
  CheckInventory(model, inventory);
  if (model.regressor == nullptr) throw Error("stream: the model has no regressor");
  if (model.regressor->input_dim() != features_.dim() || model.regressor->output_dim() != dim_) {
    throw Error("stream: the model's regressor does not fit its features (" +
                std::to_string(model.regressor->input_dim()) + " inputs, features give " +
                std::to_string(features_.dim()) + ")");
  }
  if (options.post && model.lowpass.dim() != dim_) {
    throw Error("stream: the model's low-pass has " + std::to_string(model.lowpass.dim()) +
                " parameters, not " + std::to_string(dim_));
  }
  if (options.post) smoother_ = FirSmoother(model.lowpass.cutoff_hz(), model.visual_fps, half_);
}

void FrameSynthesizer::Reset() {
  features_.Reset();
  std::fill(raw_.begin(), raw_.end(), 0.0f);
  std::fill(base_.begin(), base_.end(), 0.0f);
  std::fill(degraded_.begin(), degraded_.end(), 0);
  pending_head_ = pending_count_ = 0;
  next_feature_ = next_filtered_ = next_out_ = 0;
  heard_us_ = -1;
  audio_done_ = labels_done_ = false;
  counters_ = {};
}

void FrameSynthesizer::AcceptWaveform(std::span<const float> samples) {
  if (!audio_done_) features_.AcceptWaveform(samples);
}

void FrameSynthesizer::PushBilabial(const PhonemeEvent& e) {
  if (pending_count_ > 0) {
    PendingBilabial& back = pending_[(pending_head_ + pending_count_ - 1) % pending_.size()];
    if (back.end == kUnknownEnd) back.end = e.start;
  }
  if (!inventory_->IsBilabial(e.phone)) return;
  if (pending_count_ == pending_.size()) {
    ++counters_.labels_rejected;
    return;
  }
  const PendingBilabial p{e.start, e.end, IsBilabialStop(*inventory_, e.phone)};
  const ClosureSpan span = HoldSpan(p.start, p.end, p.stop, hop_us_, model_->bilabial);
  ++counters_.bilabials;
  if (span.first - model_->bilabial.spread_frames < next_out_) ++counters_.bilabials_late;
  pending_[(pending_head_ + pending_count_) % pending_.size()] = p;
  ++pending_count_;
}

LabelStream::Status FrameSynthesizer::PushLabel(const PhonemeEvent& event) {
  if (!uses_labels_) return LabelStream::Status::kOk;
  const LabelStream::Status st = features_.PushLabel(event);
  if (st != LabelStream::Status::kOk) {
    ++counters_.labels_rejected;
    return st;
  }
  if (bilabial_) PushBilabial(event);
  return st;
}

void FrameSynthesizer::SetLabelWatermark(Micros t) {
  if (uses_labels_) features_.SetLabelWatermark(t);
}

void FrameSynthesizer::SetLabelHeard(Micros t) { heard_us_ = std::max(heard_us_, t); }

void FrameSynthesizer::InputFinished() {
  audio_done_ = true;
  features_.InputFinished();
}

void FrameSynthesizer::LabelsFinished() {
  labels_done_ = true;
  features_.LabelsFinished();
  if (pending_count_ > 0) {
    PendingBilabial& back = pending_[(pending_head_ + pending_count_ - 1) % pending_.size()];
    if (back.end == kUnknownEnd) back.end = features_.labels().watermark();
  }
}

Micros FrameSynthesizer::audio_lookahead_us() const {
  return std::max<Micros>(0, features_.layout().audio_lookahead_us) + (half_ + close_ctx_) * hop_us_;
}

Micros FrameSynthesizer::lookahead_us() const { return StreamLookahead(*model_, options_); }

Micros StreamLookahead(const FaceModel& model, const StreamOptions& options) {
  const Lookahead la = FeatureLookahead(model.features);
  const bool labels = model.needs_labels();
  const int half = options.smoother_frames >= 0 ? options.smoother_frames : model.smoother_frames;
  const int post_frames = options.post ? half + (labels ? 1 : 0) : 0;
  return std::max(la.audio_us, labels ? la.labels_us : 0) +
         post_frames * MillisToMicros(model.features.mfcc.hop_ms);
}

double LiveLatencyMs(const FaceModel& model, const StreamOptions& options) {
  if (!model.live.enabled() || !model.needs_labels()) return 0.0;
  const Lookahead la = FeatureLookahead(model.features);
  const double hop = model.features.mfcc.hop_ms;
  const int half = options.smoother_frames >= 0 ? options.smoother_frames : model.smoother_frames;
  const int post_frames = options.post ? half + 1 : 0;
  const double need = std::max(static_cast<double>(la.audio_us) / 1000.0,
                               static_cast<double>(la.labels_us) / 1000.0 + model.live.label_wait_ms);
  // The recogniser decides at block boundaries, the frames' deadlines fall on the hop's grid: a deadline
  // waits at most a block less their common step for the next decision.
  const auto block_us = static_cast<std::int64_t>(std::llround(model.live.block_ms * 1000.0));
  const std::int64_t step_us = std::gcd(block_us, MillisToMicros(hop));
  return need + post_frames * hop + static_cast<double>(block_us - step_us) / 1000.0;
}

bool FrameSynthesizer::Done() const {
  const std::int64_t total = features_.total_frames();
  return total >= 0 && next_out_ >= total;
}

bool FrameSynthesizer::ComputeNext() {
  const std::int64_t total = features_.total_frames();
  if (total >= 0 && next_feature_ >= total) return false;
  const std::int64_t k = next_feature_;
  bool degraded = false;
  FeatureStream::FrameStatus st = features_.ComputeFrame(k, x_);
  if (st == FeatureStream::FrameStatus::kNotReady && uses_labels_ && !labels_done_) {
    const bool waited = wait_frames_ >= 0 && features_.audio_end_frame() > k + wait_frames_;
    const bool heard = heard_wait_us_ >= 0 && heard_us_ >= k * hop_us_ + heard_wait_us_;
    if (waited || heard || audio_done_) {
      st = features_.ComputeFrame(k, x_, /*force=*/true);
      degraded = st != FeatureStream::FrameStatus::kNotReady;
    }
  }
  if (st == FeatureStream::FrameStatus::kNotReady) return false;
  if (st == FeatureStream::FrameStatus::kLost) {
    // The audio of this frame is gone (a chunk larger than the MFCC history): keep the previous features.
    ++counters_.lost;
    degraded = true;
  }
  model_->regressor->Predict(x_, {Raw(k), static_cast<std::size_t>(dim_)});
  degraded_[Index(k, raw_frames_)] = degraded ? 1 : 0;
  if (degraded) ++counters_.degraded;
  ++next_feature_;
  return true;
}

void FrameSynthesizer::FilterNext() {
  const std::int64_t j = next_filtered_;
  if (half_ == 0) {
    std::copy(Raw(j), Raw(j) + dim_, Base(j));
  } else {
    // Held ends: frames before 0 are frame 0; past the end (known once all are in), the last frame.
    const std::int64_t last = next_feature_ - 1;
    auto row = [&](std::int64_t i) {
      return static_cast<const float*>(Raw(std::clamp<std::int64_t>(i, 0, last)));
    };
    smoother_.Apply(j, row, Base(j));
  }
  ++next_filtered_;
}

float FrameSynthesizer::ClosureWeight(std::int64_t k) {
  const int ramp = model_->bilabial.spread_frames;
  // Drop the labels this and every later frame are past.
  while (pending_count_ > 0) {
    const PendingBilabial& p = pending_[pending_head_];
    if (p.end == kUnknownEnd || HoldSpan(p.start, p.end, p.stop, hop_us_, model_->bilabial).last + ramp >= k)
      break;
    pending_head_ = (pending_head_ + 1) % pending_.size();
    --pending_count_;
  }
  float w = 0.0f;
  for (std::size_t i = 0; i < pending_count_; ++i) {
    const PendingBilabial& p = pending_[(pending_head_ + i) % pending_.size()];
    const ClosureSpan span = HoldSpan(p.start, p.end, p.stop, hop_us_, model_->bilabial);
    if (span.first - ramp > k) break;  // labels come in time order: the rest start later still
    w = std::max(w, HoldWeight(k, span, ramp));
  }
  return w;
}

void FrameSynthesizer::Release(std::int64_t k) {
  const float* cur = Base(k);
  const float w = bilabial_ ? ClosureWeight(k) : 0.0f;
  closure_out_ = w;
  if (w > 0.0f) {
    const std::int64_t last = next_filtered_ - 1;
    const Eigen::Map<const Eigen::VectorXf> prev(Base(std::max<std::int64_t>(k - 1, 0)), dim_);
    const Eigen::Map<const Eigen::VectorXf> next(Base(std::min<std::int64_t>(k + 1, last)), dim_);
    closer_.CloseFrame(prev, Eigen::Map<const Eigen::VectorXf>(cur, dim_), next, w,
                       Eigen::Map<Eigen::VectorXf>(out_.data(), dim_));
  } else {
    std::copy(cur, cur + dim_, out_.begin());
  }
}

bool FrameSynthesizer::Next(SynthFrame* frame) {
  for (;;) {
    const std::int64_t total = features_.total_frames();
    const bool all_computed = total >= 0 && next_feature_ >= total;
    const bool all_filtered = all_computed && next_filtered_ >= next_feature_;
    if (next_out_ < next_filtered_ && (next_filtered_ > next_out_ + close_ctx_ || all_filtered)) {
      Release(next_out_);
      frame->index = next_out_;
      frame->coeffs = out_;
      frame->degraded = degraded_[Index(next_out_, raw_frames_)] != 0;
      frame->closure = closure_out_;
      frame->phone = uses_labels_ ? features_.labels().PhoneAt(next_out_ * hop_us_) : -1;
      ++next_out_;
      ++counters_.frames;
      return true;
    }
    if (next_filtered_ < next_feature_ && (next_feature_ > next_filtered_ + half_ || all_computed)) {
      FilterNext();
      continue;
    }
    if (!ComputeNext()) return false;
  }
}

Tracks SynthesizeStreaming(const FaceModel& model, std::span<const float> audio, const LabelSequence* labels,
                           const PhonemeInventory& inventory, const StreamOptions& options) {
  StreamOptions o = options;
  o.max_label_wait_ms = -1.0;  // every label is known: never degrade
  FrameSynthesizer synth(model, inventory, o);
  const std::int64_t total = 1 + static_cast<std::int64_t>(audio.size()) / model.features.mfcc.hop_samples();
  std::size_t next_label = 0;
  const std::size_t n_labels = labels != nullptr && synth.uses_labels() ? labels->labels.size() : 0;
  auto push_labels = [&] { FeedLabels(labels, n_labels, &next_label, synth); };
  SynthFrame f;
  // A frame is a row: collect them row-major.
  Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> rows(total, synth.dim());
  auto drain_rows = [&] {
    bool any = false;
    while (synth.Next(&f)) {
      if (f.index >= total) throw Error("stream: frame " + std::to_string(f.index) + " past the end");
      std::copy(f.coeffs.begin(), f.coeffs.end(), rows.row(f.index).data());
      any = true;
    }
    return any;
  };
  const std::size_t chunk = 64 * static_cast<std::size_t>(model.features.mfcc.hop_samples());
  for (std::size_t at = 0; at < audio.size(); at += chunk) {
    synth.AcceptWaveform(audio.subspan(at, std::min(chunk, audio.size() - at)));
    push_labels();
    drain_rows();
  }
  synth.InputFinished();
  while (!synth.Done()) {
    const std::size_t before = next_label;
    push_labels();
    if (!drain_rows() && next_label == before) {
      throw Error("stream: stalled at frame " + std::to_string(synth.frames_out()) + " of " +
                  std::to_string(total));
    }
  }
  return Tracks(rows);
}

}  // namespace speechmesh
