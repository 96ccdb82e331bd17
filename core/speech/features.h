// The speech features of the paper, per 50 fps visual frame k at t_k = k * hop (20 ms):
//  - C: the MFCC frames whose windows lie inside the context window around t_k (default 320 ms, i.e.
//    frames centred at t_k + 20 i ms, i = -7..+7: 15 x 13 values), flattened in time order. Frames
//    before the start and after the end of the audio are computed on zero padding. With norm.mode set,
//    each MFCC frame is normalised causally as it is computed (core/speech/cmvn.h).
//  - S: the smoothed phoneme vector at t_k (core/speech/label_stream.h).
//  - P: the one-hot phoneme at each of the context's frame times (15 x inventory size).
//  - X = [C, S].
//
// FeatureStream is the streaming builder; ComputeFeatures() is the offline path and runs the very same
// object, so the two agree exactly.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/base/error.h"
#include "core/base/matrix.h"
#include "core/speech/cmvn.h"
#include "core/speech/label_stream.h"
#include "core/speech/labels.h"
#include "core/speech/mfcc.h"

namespace speechmesh {

// The context window around t_k, as past and future extents (asymmetric allowed; future 0 gives zero
// look-ahead).
struct ContextConfig {
  double past_ms = 160.0;
  double future_ms = 160.0;
};

// Which MFCC frames (offsets from the current one) the context holds, and what latency that implies.
struct ContextLayout {
  int first_offset = 0;  // i_min
  int last_offset = 0;   // i_max
  int frames() const { return last_offset - first_offset + 1; }
  // Audio needed beyond t_k: the end of the last window, i_max * hop + window / 2 (>= 0).
  Micros audio_lookahead_us = 0;
};
// Throws speechmesh::Error if the window holds no MFCC frame.
ContextLayout MakeContextLayout(const ContextConfig& context, const MfccConfig& mfcc);

enum class FeatureSet { kX, kP, kC, kS };
// "x", "p", "c", "s" (also "spv"); throws speechmesh::Error for other names.
FeatureSet ParseFeatureSet(std::string_view name);
std::string_view FeatureSetName(FeatureSet set);
bool NeedsLabels(FeatureSet set);

struct FeatureConfig {
  MfccConfig mfcc;
  NormConfig norm;  // applied to C's MFCC frames as they are computed (core/speech/cmvn.h)
  ContextConfig context;
  SpvConfig spv;
  FeatureSet set = FeatureSet::kX;
  void Validate() const;
};

// How far beyond t_k a frame's inputs reach: the latency a setting implies.
struct Lookahead {
  Micros audio_us = 0;   // audio needed beyond t_k
  Micros labels_us = 0;  // labels needed beyond t_k (for S: plus the rest of the phoneme in progress)
};
Lookahead FeatureLookahead(const FeatureConfig& config);

// Column names for a feature set: C "c<i>@<offset ms>", S the phoneme names, P "<phone>@<offset ms>".
std::vector<std::string> FeatureNames(const FeatureConfig& config, const PhonemeInventory& inventory);
int FeatureDim(const FeatureConfig& config, int num_phones);

// Streaming feature builder. Feed audio and phoneme events as they come; read frames in increasing order
// once ready. Not thread-safe. AcceptWaveform(), PushLabel(), SetLabelWatermark(), ComputeFrame() never
// allocate. A chunk of audio larger than mfcc_retain_frames * hop loses frames not yet read.
class FeatureStream {
 public:
  enum class FrameStatus { kOk, kNotReady, kLost };

  FeatureStream(const FeatureConfig& config, int num_phones, PhoneId silence,
                std::size_t mfcc_retain_frames = 512, std::size_t label_capacity = 1024);

  void AcceptWaveform(std::span<const float> samples);
  LabelStream::Status PushLabel(const PhonemeEvent& event) { return labels_.Push(event); }
  LabelStream::Status CloseLabel(Micros end) { return labels_.CloseOpen(end); }
  void SetLabelWatermark(Micros t) { labels_.SetWatermark(t); }
  // The audio has ended: pads it so the last frames get their future context. The number of frames is
  // then 1 + floor(samples / hop).
  void InputFinished();
  // All labels are in.
  void LabelsFinished() { labels_.Finish(); }

  // One past the newest frame whose inputs are all in (a lower bound while the input is live).
  std::int64_t end_frame() const;
  // Total frames once the audio has ended, -1 before.
  std::int64_t total_frames() const { return total_frames_; }
  // One past the newest frame whose audio is all in (labels aside).
  std::int64_t audio_end_frame() const;
  // Writes frame k (dim() values). Frames must be asked in non-decreasing order. With `force`, a frame
  // whose audio is in is computed from the labels known so far (the streaming "degraded" frame: later
  // labels can no longer change it).
  FrameStatus ComputeFrame(std::int64_t k, std::span<float> out, bool force = false);

  int dim() const { return dim_; }
  const ContextLayout& layout() const { return layout_; }
  const FeatureConfig& config() const { return config_; }
  const MfccStream& mfcc() const { return mfcc_; }
  const LabelStream& labels() const { return labels_; }
  void Reset();

 private:
  bool AudioReady(std::int64_t k) const;
  Micros FrameTime(std::int64_t k) const { return k * hop_us_; }

  FeatureConfig config_;
  ContextLayout layout_;
  int num_phones_;
  int dim_;
  Micros hop_us_;
  MfccStream mfcc_;
  LabelStream labels_;
  std::int64_t total_frames_ = -1;
};

// Streams the labels [*next, count) of a whole sequence (none if `labels` is null) into `sink` (a
// FeatureStream or a FrameSynthesizer) as far as it takes them, then sets its watermark at the next label's
// start, or tells it the labels are finished. Throws speechmesh::Error naming the label that cannot be
// streamed.
template <typename Sink>
void FeedLabels(const LabelSequence* labels, std::size_t count, std::size_t* next, Sink& sink) {
  if (labels == nullptr) count = 0;
  while (*next < count) {
    const PhoneLabel& l = labels->labels[*next];
    const LabelStream::Status st = sink.PushLabel({l.start, l.end, l.phone});
    if (st == LabelStream::Status::kFull) break;
    if (st != LabelStream::Status::kOk) {
      throw Error("labels '" + labels->source + "': label " + std::to_string(*next + 1) +
                  " cannot be streamed (unsorted or overlapping)");
    }
    ++*next;
  }
  if (*next < count) {
    sink.SetLabelWatermark(labels->labels[*next].start);
  } else {
    sink.LabelsFinished();
  }
}

// Offline features of a whole utterance: one row per frame 0 .. floor(samples / hop). `labels` may be
// null for the sets that need none (C).
FeatureMatrix ComputeFeatures(std::span<const float> audio, const LabelSequence* labels,
                              const FeatureConfig& config, const PhonemeInventory& inventory);

// Offline S or P alone at the frame times 0 .. num_frames - 1 (runs the same LabelStream).
FeatureMatrix ComputeSpv(const LabelSequence& labels, std::int64_t num_frames, const FeatureConfig& config,
                         const PhonemeInventory& inventory);

}  // namespace speechmesh
