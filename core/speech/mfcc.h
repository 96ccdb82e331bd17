// MFCC extraction, offline and streaming, on one code path.
//
// Default analysis (every number is a field of MfccConfig): 16 kHz mono; pre-emphasis of the whole
// signal y[n] = x[n] - 0.97 x[n-1] (y[0] = x[0]); 40 ms frames every 20 ms; frame j centred at j * hop,
// the signal zero-padded by half a window at both ends, so there are 1 + floor(samples / hop) frames;
// symmetric Hamming window; 1024-point real FFT (KissFFT) of the zero-padded frame; power spectrum; 26
// triangular filters evenly spaced on the HTK mel scale m = 2595 log10(1 + f / 700) between 0 and 8000 Hz,
// triangular in mel, peak 1, evaluated at each bin's exact frequency k * rate / fft_size; natural log with
// a floor of 1e-10; orthonormal DCT-II; the first 13 coefficients, c0 kept, no liftering.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "core/base/matrix.h"

namespace speechmesh {

struct NormConfig;
class RunningCmvn;

struct MfccConfig {
  int sample_rate = 16000;
  double preemphasis = 0.97;
  double window_ms = 40.0;
  double hop_ms = 20.0;
  int fft_size = 1024;
  int num_filters = 26;
  double low_hz = 0.0;
  double high_hz = 8000.0;  // 0 means the Nyquist frequency
  double log_floor = 1e-10;
  int num_ceps = 13;

  int window_samples() const;
  int hop_samples() const;
  double upper_hz() const { return high_hz > 0.0 ? high_hz : sample_rate / 2.0; }
  // Throws speechmesh::Error naming the offending field.
  void Validate() const;
};

double HzToMel(double hz);
double MelToHz(double mel);

// Computes one MFCC vector from one window of pre-emphasised samples. Owns its FFT plan and scratch
// buffers: not thread-safe (one per thread); Compute() does not allocate. A copy has its own FFT plan and
// scratch and shares the immutable tables (window, filterbank, DCT), so it costs an FFT plan, not the
// tables' log and cos: a daemon's new stream is a copy (core/model/stream_synth.h).
class MfccComputer {
 public:
  explicit MfccComputer(const MfccConfig& config);
  ~MfccComputer();
  MfccComputer(const MfccComputer& other);
  MfccComputer& operator=(const MfccComputer&) = delete;

  // `frame` holds window_samples() pre-emphasised samples; `out` receives num_ceps values.
  void Compute(std::span<const float> frame, std::span<float> out);
  // The log mel energies of the last Compute() call (num_filters values).
  std::span<const float> last_log_mel() const { return log_mel_; }

  const MfccConfig& config() const { return config_; }
  // Filter f's weight at FFT bin k (for tests and documentation).
  float FilterWeight(int filter, int bin) const;

 private:
  MfccConfig config_;
  struct Fft;
  static std::unique_ptr<Fft> NewFft(int nfft);
  std::unique_ptr<Fft> fft_;
  // What the configuration determines, computed once and shared by copies.
  struct Tables {
    std::vector<float> window;
    // Sparse filterbank: filter f covers bins [filter_first[f], filter_first[f] + filter_len[f]),
    // weights at filter_offset[f] in filter_weights.
    std::vector<int> filter_first, filter_len, filter_offset;
    std::vector<float> filter_weights;
    std::vector<float> dct;  // num_ceps x num_filters, row-major
  };
  std::shared_ptr<const Tables> tables_;
  std::vector<float> fft_in_;
  std::vector<float> power_;
  std::vector<float> log_mel_;
};

// Streaming MFCC in the shape of kaldi-native-fbank's online features: AcceptWaveform() any number of
// samples, InputFinished() at the end, then read the frames that are ready. The offline extractor
// (ComputeMfcc) is this very object fed the whole signal, so the two cannot disagree.
//
// Frames are indexed as in the offline definition: frame j is centred at sample j * hop. With
// `first_frame` < 0 the stream also yields the frames before the signal (computed on zero padding),
// which the context window needs. The stream retains the newest `retain_frames` frames; a consumer that
// falls further behind loses the oldest (Frame() of a lost index throws std::out_of_range).
//
// Not thread-safe. AcceptWaveform() and InputFinished() never allocate: all buffers are sized at
// construction.
class MfccStream {
 public:
  // With `norm` (and norm->mode not none), every frame is normalised as it is computed (core/speech/cmvn.h).
  explicit MfccStream(const MfccConfig& config, std::int64_t first_frame = 0, std::size_t retain_frames = 512,
                      const NormConfig* norm = nullptr);
  ~MfccStream();
  // A copy goes on from the same state (and shares the computer's tables, see MfccComputer).
  MfccStream(const MfccStream& other);
  MfccStream& operator=(const MfccStream&) = delete;

  void AcceptWaveform(std::span<const float> samples);
  // Pads with zeros so that the last frame, index floor(samples / hop), and `extra_frames` beyond it (on
  // the zero padding, for a context window's future) are computed. Further samples are ignored until
  // Reset().
  void InputFinished(std::int64_t extra_frames = 0);
  void Reset();

  std::int64_t first_frame() const { return first_frame_; }
  // One past the newest frame index computed so far.
  std::int64_t end_frame() const { return first_frame_ + frames_done_; }
  std::int64_t NumFramesReady() const { return frames_done_; }
  std::int64_t oldest_retained_frame() const;
  std::span<const float> Frame(std::int64_t j) const;
  // Frame j's energy in dB (FrameEnergyDb of its log mel energies), retained like the frames.
  float EnergyDb(std::int64_t j) const;

  bool finished() const { return finished_; }
  std::int64_t samples_accepted() const { return samples_accepted_; }
  int dim() const { return config_.num_ceps; }
  const MfccConfig& config() const { return config_; }

 private:
  void Push(const float* pre_emphasised, std::size_t n);
  void PushZeros(std::size_t n);
  void ComputeReadyFrames();

  MfccConfig config_;
  MfccComputer computer_;
  std::unique_ptr<RunningCmvn> cmvn_;  // null: raw cepstra
  std::int64_t first_frame_;
  std::size_t retain_;
  int window_, hop_;
  std::vector<float> ring_;        // last `window_` samples of the padded, pre-emphasised signal
  std::vector<float> frame_buf_;   // one window, unrolled from the ring
  std::vector<float> emph_buf_;    // pre-emphasis scratch
  std::vector<float> frames_;      // retain_ x num_ceps
  std::vector<float> energy_;      // retain_
  std::int64_t padded_total_ = 0;  // samples of the padded signal written so far
  std::int64_t frames_done_ = 0;
  std::int64_t samples_accepted_ = 0;
  float prev_sample_ = 0.0f;
  bool finished_ = false;
};

// Offline MFCC of a whole signal: rows are frames 0 .. floor(n / hop), columns the coefficients; normalised
// as the feature stream normalises them when `norm` is given.
// `energy_db`, if given, receives each frame's energy (MfccStream::EnergyDb).
FeatureMatrix ComputeMfcc(std::span<const float> signal, const MfccConfig& config,
                          const NormConfig* norm = nullptr, std::vector<float>* energy_db = nullptr);

}  // namespace speechmesh
