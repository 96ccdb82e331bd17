#include "core/model/stream_synth.h"

#include <algorithm>
#include <cmath>

#include "core/base/error.h"

namespace speechmesh {

void StreamOptions::Validate() const {
  if (bilabial_delay_frames < 0 || bilabial_delay_frames > 100) {
    throw Error("stream option bilabial_delay_frames = " + std::to_string(bilabial_delay_frames) +
                ": must be within 0..100");
  }
  if (!std::isfinite(max_label_wait_ms) || max_label_wait_ms > 60000.0) {
    throw Error("stream option max_label_wait_ms = " + std::to_string(max_label_wait_ms) +
                ": must be below 60000 (negative: wait forever)");
  }
  if (label_capacity < 16) throw Error("stream option label_capacity: must be at least 16");
  if (mfcc_retain_frames < 64) throw Error("stream option mfcc_retain_frames: must be at least 64");
}

FrameSynthesizer::FrameSynthesizer(const FaceModel& model, const PhonemeInventory& inventory,
                                   const StreamOptions& options)
    : model_(&model),
      inventory_(&inventory),
      options_(options),
      uses_labels_(model.needs_labels()),
      bilabial_(options.post && model.needs_labels()),
      dim_(model.pca.dim()),
      delay_(bilabial_ ? options.bilabial_delay_frames : 0),
      window_(delay_ + std::max(0, model.bilabial.spread_frames) + 2),
      wait_frames_(
          options.max_label_wait_ms < 0.0
              ? -1
              : static_cast<std::int64_t>(std::ceil(options.max_label_wait_ms / model.features.mfcc.hop_ms))),
      features_(model.features, inventory.size(), inventory.silence(), options.mfcc_retain_frames,
                options.label_capacity),
      lowpass_(model.lowpass),
      closer_(model.pca, model.lips(), model.closed_lip, model.rest_lip, model.bilabial),
      x_(static_cast<std::size_t>(features_.dim()), 0.0f),
      y_(static_cast<std::size_t>(dim_), 0.0f),
      ring_(static_cast<std::size_t>(window_ * dim_), 0.0f),
      degraded_(static_cast<std::size_t>(window_), 0),
      out_(static_cast<std::size_t>(dim_), 0.0f),
      pending_(options.label_capacity) {
  options_.Validate();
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
}

void FrameSynthesizer::Reset() {
  features_.Reset();
  lowpass_ = LowPassBank::Causal(model_->lowpass);
  std::fill(ring_.begin(), ring_.end(), 0.0f);
  std::fill(degraded_.begin(), degraded_.end(), 0);
  pending_head_ = pending_count_ = 0;
  next_feature_ = next_out_ = 0;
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
  pending_[(pending_head_ + pending_count_) % pending_.size()] = {e.start, e.end};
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
  const Micros hop = MillisToMicros(model_->features.mfcc.hop_ms);
  return std::max<Micros>(0, features_.layout().audio_lookahead_us) + delay_ * hop;
}

Micros FrameSynthesizer::lookahead_us() const {
  const Lookahead la = FeatureLookahead(model_->features);
  const Micros hop = MillisToMicros(model_->features.mfcc.hop_ms);
  return std::max(la.audio_us, uses_labels_ ? la.labels_us : 0) + delay_ * hop;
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
    if (waited || audio_done_) {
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
  model_->regressor->Predict(x_, y_);
  if (options_.post) lowpass_.Process(y_);
  float* slot = Slot(k);
  for (int d = 0; d < dim_; ++d) slot[d] += y_[static_cast<std::size_t>(d)];
  degraded_[static_cast<std::size_t>(k % window_)] = degraded ? 1 : 0;
  if (degraded) ++counters_.degraded;
  ++next_feature_;
  return true;
}

void FrameSynthesizer::CloseBilabials(bool before_release) {
  const double fps = model_->visual_fps;
  const int search = model_->bilabial.search_frames;
  const int spread = model_->bilabial.spread_frames;
  const std::int64_t total = features_.total_frames();
  const bool all_in = total >= 0 && next_feature_ >= total;
  auto row = [&](int t) { return Eigen::Map<Eigen::VectorXf>(Slot(t), dim_); };
  auto add = [&](int t, float w, const Eigen::VectorXf& delta) {
    if (t < next_out_ || t >= next_out_ + window_ || (total >= 0 && t >= total)) return;
    Eigen::Map<Eigen::VectorXf>(Slot(t), dim_) += w * delta;
  };
  while (pending_count_ > 0) {
    const PendingBilabial& p = pending_[pending_head_];
    const std::int64_t first = std::max<std::int64_t>(
        1, static_cast<std::int64_t>(std::floor(MicrosToSeconds(p.start) * fps)) - search);
    std::int64_t last = p.end == kUnknownEnd
                            ? next_feature_ - 2
                            : static_cast<std::int64_t>(std::ceil(MicrosToSeconds(p.end) * fps)) + search;
    if (total >= 0) last = std::min(last, total - 2);
    if (std::max<std::int64_t>(0, first - spread) < next_out_) {
      ++counters_.bilabials_late;
    } else {
      const bool complete = p.end != kUnknownEnd && last <= next_feature_ - 2;
      const bool due = before_release && first - spread <= next_out_;
      if (!complete && !due && !all_in) break;
      const std::int64_t lo = std::max(first, next_out_ + 1);
      const std::int64_t hi = std::min(last, next_feature_ - 2);
      if (hi < last) ++counters_.bilabials_truncated;
      ++counters_.bilabials;
      closer_.Close(static_cast<int>(lo), static_cast<int>(hi), row, add);
    }
    pending_head_ = (pending_head_ + 1) % pending_.size();
    --pending_count_;
  }
}

bool FrameSynthesizer::Next(SynthFrame* frame) {
  for (;;) {
    const std::int64_t total = features_.total_frames();
    const bool all_in = total >= 0 && next_feature_ >= total;
    if (next_feature_ - next_out_ > delay_ || (all_in && next_out_ < next_feature_)) {
      if (bilabial_) CloseBilabials(/*before_release=*/true);
      float* slot = Slot(next_out_);
      std::copy(slot, slot + dim_, out_.begin());
      std::fill(slot, slot + dim_, 0.0f);
      frame->index = next_out_;
      frame->coeffs = out_;
      frame->degraded = degraded_[static_cast<std::size_t>(next_out_ % window_)] != 0;
      ++next_out_;
      ++counters_.frames;
      return true;
    }
    if (!ComputeNext()) return false;
    if (bilabial_) CloseBilabials(/*before_release=*/false);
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
