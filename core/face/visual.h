// Visual data preparation (paper §3.3) and post-processing (§3.6) of face-parameter tracks Y (frames x D):
// cubic-spline upsampling from the capture rate to 50 fps, the bilabial constraint that restores lip
// closure at p/b/m, replacement of long silences by the neutral face, and a per-parameter low-pass
// whose cut-offs are learned from the training tracks: a linear-phase FIR with a bounded look-ahead
// (FirSmoother, the same sum offline and live) and, for comparison, the zero-phase Butterworth.
//
// Functions are pure and allocate; FirSmoother::Apply() and LipCloser::CloseFrame() do not allocate.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <span>
#include <string>
#include <vector>

#include "core/face/pca.h"
#include "core/speech/labels.h"
#include "core/speech/phonemes.h"

namespace speechmesh {

using Tracks = Eigen::MatrixXf;  // frames x D

// Natural cubic spline through the rows of `y` (sampled at from_fps), evaluated at k / to_fps for
// k = 0 .. out_frames - 1; beyond the last sample the last value is held.
Tracks UpsampleCubic(const Tracks& y, double from_fps, double to_fps, int out_frames);
// The same through samples at increasing `times` (seconds; a variable-rate video's frames): evaluated at
// k / to_fps, the first value held before the first time and the last after the last.
Tracks UpsampleCubicAt(const Tracks& y, std::span<const double> times, double to_fps, int out_frames);

struct LipVertices {
  int upper = 0;
  int lower = 0;
};
double LipDistance(const PcaModel& pca, std::span<const float> y, LipVertices lips);
// The closed-lip distance of a set of tracks: the mean of the most closed 1 % of frames.
double ClosedLipDistance(const PcaModel& pca, const std::vector<Tracks>& tracks, LipVertices lips);

// How the lips are closed at a p/b/m label.
//   kHold (the default): every frame of the occlusion is closed, with a smooth approach and release. The
//     occlusion of a nasal (any bilabial but p and b) is its whole label; that of a stop (p, b) is its
//     label without its release burst (the last stop_release_ms, at most half the label). The frames of
//     the occlusion are those whose times fall in it (the frame nearest its middle if none does), and
//     always the frame nearest the label's centre (a short stop's centre can fall in its release); each
//     is moved all the way to closure, and the spread_frames frames before and after it part of the way
//     (Hann weights). Each frame t is closed along the paper's G at t, Y[t] - (Y[t-1] + Y[t+1]) / 2, or
//     by the least-norm change where G cannot close it; frames already closed are left alone.
//   kPaper (the paper's form, for comparison): one frame t_m, the most closed within the label +-
//     search_frames, is closed along its G and the change spread over t_m +- spread_frames.
enum class ClosureRule { kHold, kPaper };
const char* ClosureRuleName(ClosureRule rule);          // "hold", "paper"
ClosureRule ParseClosureRule(const std::string& name);  // throws Error naming the value

struct BilabialOptions {
  int search_frames = 1;    // paper rule: t_m is searched within the label +- this many frames
  int spread_frames = 3;    // paper rule: the change is spread over t_m +- this; hold rule: the ramps
  double tolerance = 0.05;  // closed when within closed + tolerance * (rest - closed)
  double max_alpha = 8.0;
  ClosureRule rule = ClosureRule::kHold;
  double stop_release_ms = 20.0;  // hold rule: the release burst at the end of a stop's label
};

// The hold rule's frames for one label: [first, last] closed, the ramps outside them.
struct ClosureSpan {
  std::int64_t first = 0;
  std::int64_t last = -1;
};
// `end` may be kUnknownEnd (the label runs on): the span then runs on too. `hop_us` is the frame period.
ClosureSpan HoldSpan(Micros start, Micros end, bool stop, Micros hop_us, const BilabialOptions& options);
// The weight of frame k under one span: 1 inside, Hann ramps of `ramp` frames outside, else 0.
float HoldWeight(std::int64_t k, const ClosureSpan& span, int ramp);
// Whether a bilabial is a stop (p, b: closure then release) rather than a nasal (held through its label).
bool IsBilabialStop(const PhonemeInventory& inventory, PhoneId id);
struct BilabialReport {
  int bilabials = 0;
  int already_closed = 0;
  int closed = 0;  // closed along G
  int closed_by_gradient =
      0;                // G could not close them (a smooth track): closed along the lip-distance gradient
  int not_reached = 0;  // still open
};
enum class BilabialOutcome { kAlreadyClosed, kClosed, kClosedByGradient, kNotReached, kSkipped };

// The constraint at one p/b/m label, on a track held in any store (a whole Tracks, or the streaming
// ring of core/stream_synth.h). Precomputes the lip rows of the basis; Close() does not allocate.
// Not thread-safe (it owns its workspace).
class LipCloser {
 public:
  LipCloser(const PcaModel& pca, LipVertices lips, double closed, double rest,
            const BilabialOptions& options);
  double Distance(const Eigen::Ref<const Eigen::VectorXf>& y) const {
    return (offset0_ + jacobian_ * y).norm();
  }
  // t_m is searched over frames [first, last]; `row(t)` gives frame t (t in [first - 1, last + 1]) as a
  // mutable Eigen::Map<Eigen::VectorXf>; the change is added to the frames t_m +- spread through
  // `add(t, weight, delta)` (the store decides what to do with frames it does not hold).
  template <class Row, class Add>
  BilabialOutcome Close(int first, int last, const Row& row, const Add& add);
  // The hold rule at one frame: out = cur + w * (the change that closes cur, along G = cur - (prev +
  // next) / 2 or else by least norm). `out` may not alias the inputs. Frames already closed, or w = 0:
  // out = cur (kAlreadyClosed / kSkipped).
  BilabialOutcome CloseFrame(const Eigen::Ref<const Eigen::VectorXf>& prev,
                             const Eigen::Ref<const Eigen::VectorXf>& cur,
                             const Eigen::Ref<const Eigen::VectorXf>& next, float w,
                             Eigen::Ref<Eigen::VectorXf> out);

 private:
  // The change that closes the lips from `base` (into delta_); whether it came from the gradient fallback.
  bool FindDelta(const Eigen::VectorXf& base, const Eigen::VectorXf& g);

  BilabialOptions o_;
  double closed_ = 0.0;
  double target_ = 0.0;
  Eigen::Vector3f offset0_;                           // mean_upper - mean_lower
  Eigen::Matrix<float, 3, Eigen::Dynamic> jacobian_;  // B_upper - B_lower
  Eigen::Matrix<double, Eigen::Dynamic, 3> jacobian_t_;
  Eigen::LDLT<Eigen::Matrix3d> jjt_;
  Eigen::VectorXf base_, g_, cand_, delta_;
  Eigen::VectorXd step_;
};

template <class Row, class Add>
BilabialOutcome LipCloser::Close(int first, int last, const Row& row, const Add& add) {
  if (first > last) return BilabialOutcome::kSkipped;
  int tm = first;
  double best = 1e300;
  for (int t = first; t <= last; ++t) {
    const double d = Distance(row(t));
    if (d < best) {
      best = d;
      tm = t;
    }
  }
  if (best <= target_) return BilabialOutcome::kAlreadyClosed;
  base_ = row(tm);
  g_ = base_ - 0.5f * (row(tm - 1) + row(tm + 1));
  const bool by_gradient = FindDelta(base_, g_);
  // Spread the change with a Hann window centred on t_m (weight 1 there).
  for (int t = tm - o_.spread_frames; t <= tm + o_.spread_frames; ++t) {
    const double w = 0.5 + 0.5 * std::cos(std::numbers::pi * (t - tm) / (o_.spread_frames + 1));
    add(t, static_cast<float>(w), delta_);
  }
  if (Distance(row(tm)) > target_) return BilabialOutcome::kNotReached;
  return by_gradient ? BilabialOutcome::kClosedByGradient : BilabialOutcome::kClosed;
}

// Applies the constraint at every p/b/m label by options.rule. The hold rule: every frame gets the
// largest weight of the spans it falls under, and is closed by LipCloser::CloseFrame from the track as it
// was (its first and last frames held beyond its ends); a label counts as closed when every frame of its
// span is. The paper's rule: t_m the frame of maximal closure near the label,
// G = Y[t_m] - (Y[t_m - 1] + Y[t_m + 1]) / 2, alpha found by 1-D search so that Y[t_m] + alpha G reaches the
// closed-lip distance, alpha G spread smoothly over the neighbouring frames. `rest` is the lip distance of
// the neutral face. Frames whose lips are closed already are left alone. Where the track is smooth (after a
// low-pass, say) G is too small to close the lips; then the smallest parameter change that closes them (the
// least-norm solution of the linear lip-offset equation) is spread instead.
BilabialReport ApplyBilabialConstraint(Tracks* y, const LabelSequence& labels,
                                       const PhonemeInventory& inventory, const PcaModel& pca,
                                       LipVertices lips, double closed, double rest, double fps,
                                       const BilabialOptions& options = {});

struct SilenceOptions {
  double min_ms = 300.0;     // silences at least this long (not counting the margins) are replaced
  double margin_ms = 100.0;  // kept next to speech on both sides
  double fade_ms = 60.0;     // cross-fade inside the replaced stretch
};
// Frames inside long silences (labels mapped to the inventory's silence).
std::vector<bool> LongSilenceFrames(const LabelSequence& labels, const PhonemeInventory& inventory,
                                    double fps, int frames, const SilenceOptions& options);
void ReplaceSilence(Tracks* y, const LabelSequence& labels, const PhonemeInventory& inventory,
                    const Eigen::VectorXf& neutral, double fps, const SilenceOptions& options = {});

// The low-pass of synthesis, offline and live: per parameter a linear-phase FIR of 2L + 1 taps, a
// Hann-windowed sinc at the learned cut-off normalised to unit gain at DC. Output frame k is
// sum_{n=-L..L} h[n] y[k + n], the track's first and last frames held beyond its ends; it is symmetric, so
// it does not delay the motion, and it needs only L frames of look-ahead. L = 0 passes the track through.
// Immutable after construction; Apply() does not allocate.
class FirSmoother {
 public:
  FirSmoother() = default;
  FirSmoother(const std::vector<double>& cutoff_hz, double fps, int half_frames);
  int half_frames() const { return half_; }
  int dim() const { return dim_; }
  double tap(int d, int n) const { return taps_[static_cast<std::size_t>(d * (2 * half_ + 1) + n + half_)]; }
  // Output frame k into `out` (dim() values); `row(j)` gives frame j (a pointer to dim() floats) for
  // j in [k - L, k + L], already held at the ends by the caller.
  template <class Row>
  void Apply(std::int64_t k, const Row& row, float* out) const {
    const int width = 2 * half_ + 1;
    for (int d = 0; d < dim_; ++d) {
      const double* h = taps_.data() + static_cast<std::size_t>(d * width);
      double acc = 0.0;
      for (int n = -half_; n <= half_; ++n) acc += h[n + half_] * static_cast<double>(row(k + n)[d]);
      out[d] = static_cast<float>(acc);
    }
  }
  Tracks Smooth(const Tracks& y) const;

 private:
  int dim_ = 0;
  int half_ = 0;
  std::vector<double> taps_;  // dim x (2L + 1)
};

// A second-order Butterworth low-pass per parameter: holds the learned cut-offs; ZeroPhase() is the
// unbounded (whole-track) smoother the evaluation compares the FIR with.
class LowPassBank {
 public:
  struct Biquad {
    double b0 = 1, b1 = 0, b2 = 0, a1 = 0, a2 = 0;
  };
  LowPassBank() = default;
  LowPassBank(std::vector<double> cutoff_hz, double fps);
  // For each parameter, the frequency below which `share` of its spectral energy (mean removed) lies,
  // over all the training tracks; clamped to [min_hz, 0.45 fps].
  static LowPassBank Learn(const std::vector<Tracks>& tracks, double fps, double share = 0.95,
                           double min_hz = 1.0);

  const std::vector<double>& cutoff_hz() const { return cutoff_hz_; }
  double fps() const { return fps_; }
  int dim() const { return static_cast<int>(cutoff_hz_.size()); }
  // Forward and backward (zero phase), with reflected padding at both ends.
  Tracks ZeroPhase(const Tracks& y) const;

 private:
  std::vector<double> cutoff_hz_;
  double fps_ = 50.0;
  std::vector<Biquad> filters_;
};

}  // namespace speechmesh
