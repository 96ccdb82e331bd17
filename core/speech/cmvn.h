// Cepstral normalisation of the MFCC stream, causal, for speaker- and channel-independent features:
// cepstral mean normalisation (CMN: x - mean) or mean and variance normalisation (MVN: (x - mean) / std),
// with the mean and variance a running estimate over the speech heard so far.
//
// The estimate is an exponential moving average with time constant `window_ms`, updated only by speech
// frames (SpeechGate): a frame is speech when its energy (the sum of its mel filter energies, in dB) lies
// more than `gate_db` above the noise floor, the lowest energy of the last `floor_window_ms`. So pauses and
// a noise floor do not pull the mean, and a quiet microphone counts from its first words. It starts from a
// prior (the training data's speech statistics, stored in the model), so the first frames are sane.
// Each frame is normalised by the estimate after its own update.
//
// Streaming and offline are this one object fed the same frames, so they agree exactly. Apply() never
// allocates. Not thread-safe (one per stream).
#pragma once

#include <span>
#include <string_view>
#include <vector>

#include "core/speech/mfcc.h"

namespace speechmesh {

enum class NormMode { kNone, kCmn, kMvn };
// "none", "cmn", "mvn"; throws speechmesh::Error for other names.
NormMode ParseNormMode(std::string_view name);
std::string_view NormModeName(NormMode mode);

struct NormConfig {
  NormMode mode = NormMode::kNone;
  double window_ms = 1000.0;        // time constant of the running estimate
  double gate_db = 12.0;            // speech: energy this far above the noise floor
  double floor_window_ms = 2000.0;  // the noise floor: the lowest frame energy over this long
  bool c0 = true;                   // false: c0 (loudness) stays absolute, c1.. are normalised
  // Learned from the training data (LearnNormPrior); empty: mean 0 and variance 1 until the first speech
  // frame, which then is the estimate.
  std::vector<float> prior_mean, prior_var;
  void Validate(int num_ceps) const;
};

// dB of power per filter as a c0 difference (orthonormal DCT-II over `num_filters` log energies).
double DbToC0(double db, int num_filters);
// A frame's energy in dB: 10 log10 of the sum of its mel filter energies (from their natural logs).
float FrameEnergyDb(std::span<const float> log_mel);

// Speech or not, frame by frame, from the frames' energies: above the minimum of the last `window` frames
// (the current one included) by more than `gate_db`. Never allocates after construction.
class SpeechGate {
 public:
  SpeechGate(int window_frames, double gate_db);
  bool Push(float energy_db);
  void Reset();
  float floor_db() const { return floor_; }

 private:
  std::vector<float> ring_;
  std::size_t next_ = 0, filled_ = 0;
  double gate_;
  float floor_ = 0.0f;
};

class RunningCmvn {
 public:
  RunningCmvn(const NormConfig& config, const MfccConfig& mfcc);
  // Updates the estimate with `frame` (when its energy, FrameEnergyDb, says it is speech) and normalises it
  // in place. No-op for kNone.
  void Apply(std::span<float> frame, float energy_db);
  void Reset();
  std::span<const float> mean() const { return mean_; }
  std::span<const float> var() const { return var_; }
  const SpeechGate& gate() const { return gate_; }
  long speech_frames() const { return speech_frames_; }

 private:
  NormConfig config_;
  int dim_;
  double alpha_;
  SpeechGate gate_;
  std::vector<float> mean_, var_;
  long speech_frames_ = 0;
};

// The speech statistics of raw MFCC frames, for a prior: the frames a SpeechGate run over each utterance
// calls speech count. `utterances` holds each utterance's MFCC matrix (rows are frames), `energies_db`
// their frames' energies. Throws speechmesh::Error when no frame is speech.
void LearnNormPrior(std::span<const FeatureMatrix> utterances,
                    std::span<const std::vector<float>> energies_db, const MfccConfig& mfcc,
                    NormConfig* config);

}  // namespace speechmesh
