#include "core/speech/mfcc.h"

#include <kiss_fftr.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numbers>
#include <stdexcept>

#include "core/base/error.h"
#include "core/speech/cmvn.h"

namespace speechmesh {
namespace {

[[noreturn]] void Invalid(const std::string& field, const std::string& why) {
  throw Error("mfcc." + field + ": " + why);
}

}  // namespace

double HzToMel(double hz) { return 2595.0 * std::log10(1.0 + hz / 700.0); }
double MelToHz(double mel) { return 700.0 * (std::pow(10.0, mel / 2595.0) - 1.0); }

int MfccConfig::window_samples() const {
  return static_cast<int>(std::lround(window_ms * sample_rate / 1000.0));
}
int MfccConfig::hop_samples() const { return static_cast<int>(std::lround(hop_ms * sample_rate / 1000.0)); }

void MfccConfig::Validate() const {
  if (sample_rate < 1000 || sample_rate > 384000) Invalid("sample_rate", "must be in [1000, 384000] Hz");
  if (!(preemphasis >= 0.0 && preemphasis < 1.0)) Invalid("preemphasis", "must be in [0, 1)");
  if (!(window_ms > 0.0) || window_samples() < 2) Invalid("window_ms", "must cover at least 2 samples");
  if (!(hop_ms > 0.0) || hop_samples() < 1) Invalid("hop_ms", "must cover at least 1 sample");
  if (fft_size < window_samples()) {
    Invalid("fft_size", std::to_string(fft_size) + " is smaller than the window of " +
                            std::to_string(window_samples()) + " samples");
  }
  if (fft_size % 2 != 0 || fft_size > (1 << 20)) Invalid("fft_size", "must be even and at most 2^20");
  if (num_filters < 1 || num_filters > 512) Invalid("num_filters", "must be in [1, 512]");
  if (!(low_hz >= 0.0)) Invalid("low_hz", "must be >= 0");
  if (upper_hz() > sample_rate / 2.0 + 1e-9) Invalid("high_hz", "must not exceed the Nyquist frequency");
  if (!(upper_hz() > low_hz)) Invalid("high_hz", "must be above low_hz");
  if (!(log_floor > 0.0)) Invalid("log_floor", "must be > 0");
  if (num_ceps < 1 || num_ceps > num_filters) Invalid("num_ceps", "must be in [1, num_filters]");
}

struct MfccComputer::Fft {
  kiss_fftr_cfg cfg = nullptr;
  std::vector<kiss_fft_cpx> out;
  ~Fft() {
    if (cfg) kiss_fftr_free(cfg);
  }
};

std::unique_ptr<MfccComputer::Fft> MfccComputer::NewFft(int nfft) {
  auto fft = std::make_unique<MfccComputer::Fft>();
  fft->cfg = kiss_fftr_alloc(nfft, 0, nullptr, nullptr);
  if (fft->cfg == nullptr) throw Error("mfcc: cannot allocate an FFT of size " + std::to_string(nfft));
  fft->out.resize(static_cast<std::size_t>(nfft / 2 + 1));
  return fft;
}

MfccComputer::MfccComputer(const MfccConfig& config) : config_(config) {
  config_.Validate();
  const int n = config_.window_samples();
  const int nfft = config_.fft_size;
  const int bins = nfft / 2 + 1;
  fft_ = NewFft(nfft);
  fft_in_.assign(static_cast<std::size_t>(nfft), 0.0f);
  power_.assign(static_cast<std::size_t>(bins), 0.0f);

  auto t = std::make_shared<Tables>();
  std::vector<float>& window = t->window;
  window.resize(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    window[static_cast<std::size_t>(i)] =
        static_cast<float>(0.54 - 0.46 * std::cos(2.0 * std::numbers::pi * i / (n - 1)));
  }

  // Filter edges evenly spaced in mel; each filter is a triangle in mel with peak 1 at its centre,
  // evaluated at the exact frequency of every bin.
  const int nf = config_.num_filters;
  const double mel_lo = HzToMel(config_.low_hz);
  const double mel_hi = HzToMel(config_.upper_hz());
  std::vector<double> edges(static_cast<std::size_t>(nf + 2));
  for (int i = 0; i < nf + 2; ++i)
    edges[static_cast<std::size_t>(i)] = mel_lo + (mel_hi - mel_lo) * i / (nf + 1);
  std::vector<int>& filter_first = t->filter_first;
  std::vector<int>& filter_len = t->filter_len;
  std::vector<int>& filter_offset = t->filter_offset;
  std::vector<float>& filter_weights = t->filter_weights;
  filter_first.resize(static_cast<std::size_t>(nf));
  filter_len.resize(static_cast<std::size_t>(nf));
  filter_offset.resize(static_cast<std::size_t>(nf));
  for (int f = 0; f < nf; ++f) {
    const double l = edges[static_cast<std::size_t>(f)];
    const double c = edges[static_cast<std::size_t>(f + 1)];
    const double r = edges[static_cast<std::size_t>(f + 2)];
    int first = -1;
    int len = 0;
    filter_offset[static_cast<std::size_t>(f)] = static_cast<int>(filter_weights.size());
    for (int k = 0; k < bins; ++k) {
      const double mel = HzToMel(static_cast<double>(k) * config_.sample_rate / nfft);
      double w = 0.0;
      if (mel > l && mel <= c) {
        w = (mel - l) / (c - l);
      } else if (mel > c && mel < r) {
        w = (r - mel) / (r - c);
      }
      if (w > 0.0) {
        if (first < 0) first = k;
        // Bins between first and k are contiguous for a triangle; store every one of them.
        while (first + len < k) {
          filter_weights.push_back(0.0f);
          ++len;
        }
        filter_weights.push_back(static_cast<float>(w));
        ++len;
      }
    }
    filter_first[static_cast<std::size_t>(f)] = first < 0 ? 0 : first;
    filter_len[static_cast<std::size_t>(f)] = len;
  }

  log_mel_.assign(static_cast<std::size_t>(nf), 0.0f);
  const int nc = config_.num_ceps;
  std::vector<float>& dct = t->dct;
  dct.resize(static_cast<std::size_t>(nc * nf));
  for (int i = 0; i < nc; ++i) {
    const double scale = i == 0 ? std::sqrt(1.0 / nf) : std::sqrt(2.0 / nf);
    for (int j = 0; j < nf; ++j) {
      dct[static_cast<std::size_t>(i * nf + j)] =
          static_cast<float>(scale * std::cos(std::numbers::pi * i * (j + 0.5) / nf));
    }
  }
  tables_ = std::move(t);
}

MfccComputer::MfccComputer(const MfccComputer& other)
    : config_(other.config_),
      fft_(NewFft(other.config_.fft_size)),
      tables_(other.tables_),
      fft_in_(other.fft_in_),
      power_(other.power_),
      log_mel_(other.log_mel_) {}

MfccComputer::~MfccComputer() = default;

float MfccComputer::FilterWeight(int filter, int bin) const {
  const Tables& t = *tables_;
  const auto f = static_cast<std::size_t>(filter);
  const int rel = bin - t.filter_first[f];
  if (rel < 0 || rel >= t.filter_len[f]) return 0.0f;
  return t.filter_weights[static_cast<std::size_t>(t.filter_offset[f] + rel)];
}

void MfccComputer::Compute(std::span<const float> frame, std::span<float> out) {
  const Tables& t = *tables_;
  const std::size_t n = t.window.size();
  for (std::size_t i = 0; i < n; ++i) fft_in_[i] = frame[i] * t.window[i];
  // fft_in_[n..] stays zero: the frame is zero-padded to fft_size.
  kiss_fftr(fft_->cfg, fft_in_.data(), fft_->out.data());
  const std::size_t bins = power_.size();
  for (std::size_t k = 0; k < bins; ++k) {
    const float re = fft_->out[k].r;
    const float im = fft_->out[k].i;
    power_[k] = re * re + im * im;
  }
  const auto nf = static_cast<std::size_t>(config_.num_filters);
  const auto floor = static_cast<double>(config_.log_floor);
  for (std::size_t f = 0; f < nf; ++f) {
    const float* w = t.filter_weights.data() + t.filter_offset[f];
    const float* p = power_.data() + t.filter_first[f];
    // Four partial sums in double, so that the additions do not wait on one another in a single chain;
    // the order changes the sum by about 1e-16 of it.
    const int len = t.filter_len[f];
    double e0 = 0.0, e1 = 0.0, e2 = 0.0, e3 = 0.0;
    int k = 0;
    for (; k + 4 <= len; k += 4) {
      e0 += static_cast<double>(w[k]) * p[k];
      e1 += static_cast<double>(w[k + 1]) * p[k + 1];
      e2 += static_cast<double>(w[k + 2]) * p[k + 2];
      e3 += static_cast<double>(w[k + 3]) * p[k + 3];
    }
    for (; k < len; ++k) e0 += static_cast<double>(w[k]) * p[k];
    const double e = (e0 + e1) + (e2 + e3);
    log_mel_[f] = static_cast<float>(std::log(std::max(e, floor)));
  }
  const auto nc = static_cast<std::size_t>(config_.num_ceps);
  for (std::size_t i = 0; i < nc; ++i) {
    const float* row = t.dct.data() + i * nf;
    float acc = 0.0f;
    for (std::size_t j = 0; j < nf; ++j) acc += row[j] * log_mel_[j];
    out[i] = acc;
  }
}

MfccStream::MfccStream(const MfccConfig& config, std::int64_t first_frame, std::size_t retain_frames,
                       const NormConfig* norm)
    : config_(config),
      computer_(config),
      cmvn_(norm != nullptr && norm->mode != NormMode::kNone ? std::make_unique<RunningCmvn>(*norm, config)
                                                             : nullptr),
      first_frame_(first_frame),
      retain_(std::max<std::size_t>(retain_frames, 1)),
      window_(config_.window_samples()),
      hop_(config_.hop_samples()) {
  if (first_frame > 0) throw Error("mfcc stream: first_frame must be <= 0");
  ring_.assign(static_cast<std::size_t>(window_), 0.0f);
  frame_buf_.assign(static_cast<std::size_t>(window_), 0.0f);
  emph_buf_.assign(4096, 0.0f);
  frames_.assign(retain_ * static_cast<std::size_t>(config_.num_ceps), 0.0f);
  energy_.assign(retain_, 0.0f);
  Reset();
}

MfccStream::MfccStream(const MfccStream& other)
    : config_(other.config_),
      computer_(other.computer_),
      cmvn_(other.cmvn_ ? std::make_unique<RunningCmvn>(*other.cmvn_) : nullptr),
      first_frame_(other.first_frame_),
      retain_(other.retain_),
      window_(other.window_),
      hop_(other.hop_),
      ring_(other.ring_),
      frame_buf_(other.frame_buf_),
      emph_buf_(other.emph_buf_),
      frames_(other.frames_),
      energy_(other.energy_),
      padded_total_(other.padded_total_),
      frames_done_(other.frames_done_),
      samples_accepted_(other.samples_accepted_),
      prev_sample_(other.prev_sample_),
      finished_(other.finished_) {}

MfccStream::~MfccStream() = default;

void MfccStream::Reset() {
  if (cmvn_) cmvn_->Reset();
  std::fill(ring_.begin(), ring_.end(), 0.0f);
  padded_total_ = 0;
  frames_done_ = 0;
  samples_accepted_ = 0;
  prev_sample_ = 0.0f;
  finished_ = false;
  // Frame first_frame_ starts at signal sample first_frame_ * hop - window / 2: everything before
  // sample 0 is zero padding, written here so that frames before the signal come out of the same code.
  PushZeros(static_cast<std::size_t>(window_ / 2 - first_frame_ * hop_));
}

void MfccStream::AcceptWaveform(std::span<const float> samples) {
  if (finished_) return;
  const float a = static_cast<float>(config_.preemphasis);
  std::size_t at = 0;
  while (at < samples.size()) {
    const std::size_t n = std::min(emph_buf_.size(), samples.size() - at);
    for (std::size_t i = 0; i < n; ++i) {
      const float x = samples[at + i];
      emph_buf_[i] = x - a * prev_sample_;
      prev_sample_ = x;
    }
    Push(emph_buf_.data(), n);
    at += n;
  }
  samples_accepted_ += static_cast<std::int64_t>(samples.size());
}

void MfccStream::InputFinished(std::int64_t extra_frames) {
  if (finished_) return;
  // The last frame is floor(n / hop) (+ extra); pad until its window is complete.
  const std::int64_t last = samples_accepted_ / hop_ + std::max<std::int64_t>(0, extra_frames);
  const std::int64_t need = (last - first_frame_) * hop_ + window_;
  if (need > padded_total_) PushZeros(static_cast<std::size_t>(need - padded_total_));
  finished_ = true;
}

void MfccStream::PushZeros(std::size_t n) {
  std::fill(emph_buf_.begin(), emph_buf_.end(), 0.0f);
  while (n > 0) {
    const std::size_t k = std::min(n, emph_buf_.size());
    Push(emph_buf_.data(), k);
    n -= k;
  }
}

void MfccStream::Push(const float* x, std::size_t n) {
  const auto w = static_cast<std::int64_t>(window_);
  while (n > 0) {
    // Copy up to the end of the next frame's window, then compute it.
    const std::int64_t next_end = frames_done_ * hop_ + w;
    std::int64_t room = next_end - padded_total_;
    if (room <= 0) room = 1;  // cannot happen: frames are computed as soon as they complete
    const std::size_t take = std::min<std::size_t>(n, static_cast<std::size_t>(room));
    // Only the last `window_` samples matter; skip older ones of a long run.
    std::size_t skip = take > static_cast<std::size_t>(w) ? take - static_cast<std::size_t>(w) : 0;
    padded_total_ += static_cast<std::int64_t>(skip);
    for (std::size_t i = skip; i < take;) {
      const auto pos = static_cast<std::size_t>(padded_total_ % w);
      const std::size_t run = std::min(take - i, static_cast<std::size_t>(w) - pos);
      std::memcpy(ring_.data() + pos, x + i, run * sizeof(float));
      padded_total_ += static_cast<std::int64_t>(run);
      i += run;
    }
    x += take;
    n -= take;
    ComputeReadyFrames();
  }
}

void MfccStream::ComputeReadyFrames() {
  const auto w = static_cast<std::int64_t>(window_);
  while (frames_done_ * hop_ + w <= padded_total_) {
    const std::int64_t start = frames_done_ * hop_;
    if (start + w != padded_total_) {
      // The ring only holds the newest window; frames are computed exactly when their window completes.
      throw std::logic_error("mfcc stream: frame window no longer in the ring");
    }
    const auto pos = static_cast<std::size_t>(start % w);
    const std::size_t first = static_cast<std::size_t>(w) - pos;
    std::memcpy(frame_buf_.data(), ring_.data() + pos, first * sizeof(float));
    std::memcpy(frame_buf_.data() + first, ring_.data(), pos * sizeof(float));
    const auto slot = static_cast<std::size_t>(frames_done_ % static_cast<std::int64_t>(retain_));
    const auto dim = static_cast<std::size_t>(config_.num_ceps);
    const std::span<float> out(frames_.data() + slot * dim, dim);
    computer_.Compute(frame_buf_, out);
    energy_[slot] = FrameEnergyDb(computer_.last_log_mel());
    if (cmvn_) cmvn_->Apply(out, energy_[slot]);
    ++frames_done_;
  }
}

std::int64_t MfccStream::oldest_retained_frame() const {
  return first_frame_ + std::max<std::int64_t>(0, frames_done_ - static_cast<std::int64_t>(retain_));
}

std::span<const float> MfccStream::Frame(std::int64_t j) const {
  if (j < oldest_retained_frame() || j >= end_frame()) {
    throw std::out_of_range("mfcc stream: frame " + std::to_string(j) + " is not retained (have " +
                            std::to_string(oldest_retained_frame()) + " .. " +
                            std::to_string(end_frame() - 1) + ")");
  }
  const auto slot = static_cast<std::size_t>((j - first_frame_) % static_cast<std::int64_t>(retain_));
  const auto dim = static_cast<std::size_t>(config_.num_ceps);
  return {frames_.data() + slot * dim, dim};
}

float MfccStream::EnergyDb(std::int64_t j) const {
  (void)Frame(j);  // throws when not retained
  return energy_[static_cast<std::size_t>((j - first_frame_) % static_cast<std::int64_t>(retain_))];
}

FeatureMatrix ComputeMfcc(std::span<const float> signal, const MfccConfig& config, const NormConfig* norm,
                          std::vector<float>* energy_db) {
  MfccStream stream(config, 0, 256, norm);
  if (energy_db != nullptr) energy_db->clear();
  const std::int64_t total = 1 + static_cast<std::int64_t>(signal.size()) / config.hop_samples();
  FeatureMatrix out(total, config.num_ceps);
  std::int64_t read = 0;
  auto drain = [&] {
    for (; read < stream.end_frame(); ++read) {
      const auto f = stream.Frame(read);
      std::copy(f.begin(), f.end(), out.row(read).data());
      if (energy_db != nullptr) energy_db->push_back(stream.EnergyDb(read));
    }
  };
  const std::size_t chunk = 128 * static_cast<std::size_t>(config.hop_samples());
  for (std::size_t at = 0; at < signal.size(); at += chunk) {
    stream.AcceptWaveform(signal.subspan(at, std::min(chunk, signal.size() - at)));
    drain();
  }
  stream.InputFinished();
  drain();
  return out;
}

}  // namespace speechmesh
