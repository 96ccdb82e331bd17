// Streaming synthesis: audio and phoneme events in, face parameters out, one 50 fps frame at a time.
// The chain of the paper's synthesis with a bounded look-ahead: features (core/speech/features.h) -> the
// regressor -> the linear-phase FIR low-pass (FirSmoother, half-length L = smoother_frames) -> the
// bilabial constraint by the hold rule (core/face/visual.h), the same sums the whole-track path computes.
//
// Frame j is filtered once the regressor has given frame j + L, and closed (which needs its neighbours
// j - 1 and j + 1 filtered) and released once frame j + L + 1 is in: the post-processing delays every
// frame by L + 1 frames (L for a "c" model, which is not closed), counted in lookahead_us(). It does not
// delay the motion: the FIR is symmetric. A p/b/m label whose frames were already released when it
// arrived is counted as late and closes only the frames still held.
//
// Labels may lag the audio: once the audio runs `max_label_wait_ms` (media time) past what a frame
// needs, the frame is computed from the labels known and flagged degraded; the output never stalls on
// labels. A "c" model ignores labels. For labels from a phone recogniser the wait can also be counted on
// the recogniser's progress (`heard_label_wait_ms`, SetLabelHeard()): frame k is then computed from the
// labels known once the recogniser has heard t_k + the label look-ahead + that wait, a rule that depends on
// the input alone, not on when the recogniser's thread ran (a live-budget model's, FaceModel::live).
//
// `speechmesh synth --causal` runs this very object over a whole file, and so does the daemon on live
// input, so the two agree. Not thread-safe. After construction, AcceptWaveform(), PushLabel(),
// SetLabelWatermark() and Next() do not allocate.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "core/model/face_model.h"

namespace speechmesh {

struct StreamOptions {
  bool post = true;          // FIR low-pass and bilabial constraint
  int smoother_frames = -1;  // L, the FIR's half-length (0..50); -1: the model's (FaceModel::smoother_frames)
  double max_label_wait_ms = 200;   // media time the audio may run ahead of the labels; < 0: wait forever
  double heard_label_wait_ms = -1;  // the same on the label source's heard time (SetLabelHeard); < 0: off
  std::size_t label_capacity = 1024;
  std::size_t mfcc_retain_frames = 512;
  void Validate() const;  // throws speechmesh::Error naming the field
};

struct SynthFrame {
  std::int64_t index = 0;         // frame k at t_k = k * 20 ms
  std::span<const float> coeffs;  // D values, valid until the next call
  bool degraded = false;          // computed before its labels were all in
  float closure = 0.0f;           // the bilabial rule's weight on it: 1 held shut at a p/b/m, 0 untouched
  PhoneId phone = -1;             // the phoneme labelled at t_k (silence where none is); -1: the model
                                  // uses no labels
};

struct StreamCounters {
  std::int64_t frames = 0;
  std::int64_t degraded = 0;
  std::int64_t lost = 0;  // frames whose audio left the MFCC history before they were computed
  std::int64_t bilabials = 0;
  std::int64_t bilabials_late = 0;  // arrived after some of their frames were released
  std::int64_t labels_rejected = 0;
};

class FrameSynthesizer {
 public:
  // `model` and `inventory` must outlive the object.
  FrameSynthesizer(const FaceModel& model, const PhonemeInventory& inventory,
                   const StreamOptions& options = {});
  // A copy goes on from the same state, for the same model: so a copy of a fresh synthesizer is a fresh
  // one, made without recomputing the MFCC tables (it shares them: see MfccComputer). The daemon builds
  // each new stream's synthesizer this way from one made with the model.
  FrameSynthesizer(const FrameSynthesizer&) = default;
  FrameSynthesizer& operator=(const FrameSynthesizer&) = delete;

  // 16 kHz mono samples; at most mfcc_retain_frames hops per call between calls of Next().
  void AcceptWaveform(std::span<const float> samples);
  LabelStream::Status PushLabel(const PhonemeEvent& event);
  void SetLabelWatermark(Micros t);
  // The label source (a recogniser) has decided its labels on the audio up to `t`: what it has not sent
  // for before t is still undecided there. Never moves backwards.
  void SetLabelHeard(Micros t);
  void InputFinished();   // the audio has ended
  void LabelsFinished();  // every label is in
  // The next output frame, or false when none is ready yet (or all are out).
  bool Next(SynthFrame* frame);
  // Whether every frame of a finished input has been released.
  bool Done() const;
  void Reset();

  int dim() const { return dim_; }
  std::int64_t frames_out() const { return next_out_; }
  const StreamCounters& counters() const { return counters_; }
  // Algorithmic latency: how far beyond t_k the input must reach before frame k is released.
  Micros lookahead_us() const;
  Micros audio_lookahead_us() const;
  const StreamOptions& options() const { return options_; }
  bool uses_labels() const { return uses_labels_; }

 private:
  struct PendingBilabial {
    Micros start;
    Micros end;  // kUnknownEnd until the next event
    bool stop;
  };
  static std::size_t Index(std::int64_t k, std::int64_t size) { return static_cast<std::size_t>(k % size); }
  float* Raw(std::int64_t k) { return raw_.data() + Index(k, raw_frames_) * dim_; }
  float* Base(std::int64_t k) { return base_.data() + Index(k, base_frames_) * dim_; }
  bool ComputeNext();
  void FilterNext();
  void Release(std::int64_t k);
  float ClosureWeight(std::int64_t k);
  void PushBilabial(const PhonemeEvent& e);

  const FaceModel* model_;
  const PhonemeInventory* inventory_;
  StreamOptions options_;
  bool uses_labels_;
  bool bilabial_;
  int dim_;
  int half_;       // L: the FIR's half-length (0 without post-processing)
  int close_ctx_;  // 1 when frames are closed (they need their next neighbour), else 0
  std::int64_t raw_frames_;
  std::int64_t base_frames_;
  std::int64_t wait_frames_;
  Micros heard_wait_us_;  // < 0: off; else label look-ahead + heard_label_wait_ms
  Micros heard_us_ = -1;
  Micros hop_us_;
  FeatureStream features_;
  FirSmoother smoother_;
  LipCloser closer_;
  float closure_out_ = 0.0f;  // the released frame's closure weight
  std::vector<float> x_;
  std::vector<float> raw_;      // raw_frames_ regressor outputs
  std::vector<float> base_;     // base_frames_ filtered frames
  std::vector<char> degraded_;  // per raw ring slot
  std::vector<float> out_;
  std::vector<PendingBilabial> pending_;  // ring of bilabial labels not yet passed
  std::size_t pending_head_ = 0, pending_count_ = 0;
  std::int64_t next_feature_ = 0;   // next frame to compute
  std::int64_t next_filtered_ = 0;  // next frame to filter
  std::int64_t next_out_ = 0;       // next frame to release
  bool audio_done_ = false;
  bool labels_done_ = false;
  StreamCounters counters_;
};

// What FrameSynthesizer::lookahead_us() is for this model and these options: the features' look-ahead
// (audio, and labels for a model that uses them) plus the post-processing's frames.
Micros StreamLookahead(const FaceModel& model, const StreamOptions& options);

// A live-budget model's bound on mouth-to-face latency, in ms: the audio's look-ahead, or the labels'
// plus the model's label wait counted on the recogniser (FaceModel::live), whichever is later, plus the
// post-processing's frames and the longest wait for the recogniser's next decision (it decides once a
// block: a block less the greatest common step of block and hop). 0 for a model that is not live.
double LiveLatencyMs(const FaceModel& model, const StreamOptions& options = {});

// A whole utterance through one FrameSynthesizer, every label known (never degraded): what the daemon
// publishes for the same input. `labels` may be null for a "c" model.
Tracks SynthesizeStreaming(const FaceModel& model, std::span<const float> audio_16k,
                           const LabelSequence* labels, const PhonemeInventory& inventory,
                           const StreamOptions& options = {});

}  // namespace speechmesh
