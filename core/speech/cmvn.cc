#include "core/speech/cmvn.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "core/base/error.h"

namespace speechmesh {

NormMode ParseNormMode(std::string_view name) {
  if (name == "none") return NormMode::kNone;
  if (name == "cmn") return NormMode::kCmn;
  if (name == "mvn") return NormMode::kMvn;
  throw Error("norm.mode: unknown normalisation '" + std::string(name) + "' (none, cmn or mvn)");
}

std::string_view NormModeName(NormMode mode) {
  switch (mode) {
    case NormMode::kCmn:
      return "cmn";
    case NormMode::kMvn:
      return "mvn";
    case NormMode::kNone:
      break;
  }
  return "none";
}

void NormConfig::Validate(int num_ceps) const {
  if (!(window_ms > 0.0)) throw Error("norm.window_ms must be positive");
  if (!(gate_db > 0.0)) throw Error("norm.gate_db must be positive");
  if (!(floor_window_ms > 0.0)) throw Error("norm.floor_window_ms must be positive");
  const auto n = static_cast<std::size_t>(num_ceps);
  if ((!prior_mean.empty() && prior_mean.size() != n) || prior_var.size() != prior_mean.size()) {
    throw Error("norm prior: " + std::to_string(prior_mean.size()) + " means and " +
                std::to_string(prior_var.size()) + " variances for " + std::to_string(num_ceps) +
                " coefficients");
  }
  for (std::size_t i = 0; i < prior_mean.size(); ++i) {
    if (!std::isfinite(prior_mean[i]) || !std::isfinite(prior_var[i]) || !(prior_var[i] > 0.0f))
      throw Error("norm prior: coefficient " + std::to_string(i) + " is not finite or has no variance");
  }
}

double DbToC0(double db, int num_filters) { return db * std::log(10.0) / 10.0 * std::sqrt(num_filters); }

float FrameEnergyDb(std::span<const float> log_mel) {
  double e = 0.0;
  for (float v : log_mel) e += std::exp(static_cast<double>(v));
  return static_cast<float>(10.0 * std::log10(std::max(e, 1e-30)));
}

SpeechGate::SpeechGate(int window_frames, double gate_db)
    : ring_(static_cast<std::size_t>(std::max(window_frames, 1))), gate_(gate_db) {}

void SpeechGate::Reset() {
  next_ = 0;
  filled_ = 0;
}

bool SpeechGate::Push(float energy_db) {
  ring_[next_] = energy_db;
  next_ = (next_ + 1) % ring_.size();
  filled_ = std::min(filled_ + 1, ring_.size());
  floor_ = *std::min_element(ring_.begin(), ring_.begin() + static_cast<std::ptrdiff_t>(filled_));
  return energy_db > floor_ + gate_;
}

namespace {
int FloorFrames(const NormConfig& c, const MfccConfig& m) {
  return std::max(1, static_cast<int>(std::lround(c.floor_window_ms / m.hop_ms)));
}
}  // namespace

RunningCmvn::RunningCmvn(const NormConfig& config, const MfccConfig& mfcc)
    : config_(config),
      dim_(mfcc.num_ceps),
      alpha_(std::min(1.0, mfcc.hop_ms / config.window_ms)),
      gate_(FloorFrames(config, mfcc), config.gate_db) {
  config_.Validate(dim_);
  Reset();
}

void RunningCmvn::Reset() {
  const auto n = static_cast<std::size_t>(dim_);
  if (config_.prior_mean.empty()) {
    mean_.assign(n, 0.0f);
    var_.assign(n, 1.0f);
  } else {
    mean_ = config_.prior_mean;
    var_ = config_.prior_var;
  }
  gate_.Reset();
  speech_frames_ = 0;
}

void RunningCmvn::Apply(std::span<float> frame, float energy_db) {
  if (config_.mode == NormMode::kNone) return;
  const auto n = static_cast<std::size_t>(dim_);
  if (gate_.Push(energy_db)) {
    // Without a prior the first speech frame is the estimate.
    const bool first = config_.prior_mean.empty() && speech_frames_ == 0;
    for (std::size_t i = 0; i < n; ++i) {
      const double d = frame[i] - mean_[i];
      if (first) {
        mean_[i] = frame[i];
      } else {
        mean_[i] = static_cast<float>(mean_[i] + alpha_ * d);
        var_[i] = static_cast<float>((1.0 - alpha_) * (var_[i] + alpha_ * d * d));
      }
    }
    ++speech_frames_;
  }
  for (std::size_t i = config_.c0 ? 0 : 1; i < n; ++i) {
    float v = frame[i] - mean_[i];
    if (config_.mode == NormMode::kMvn) v /= std::sqrt(std::max(var_[i], 1e-6f));
    frame[i] = v;
  }
}

void LearnNormPrior(std::span<const FeatureMatrix> utterances,
                    std::span<const std::vector<float>> energies_db, const MfccConfig& mfcc,
                    NormConfig* config) {
  const auto n = static_cast<std::size_t>(mfcc.num_ceps);
  std::vector<double> sum(n, 0.0), sq(n, 0.0);
  long count = 0;
  SpeechGate gate(FloorFrames(*config, mfcc), config->gate_db);
  if (energies_db.size() != utterances.size())
    throw Error("norm prior: one energy track per utterance needed");
  for (std::size_t ui = 0; ui < utterances.size(); ++ui) {
    const FeatureMatrix& u = utterances[ui];
    const std::vector<float>& en = energies_db[ui];
    if (u.rows() == 0) continue;
    if (u.cols() != mfcc.num_ceps || en.size() != static_cast<std::size_t>(u.rows()))
      throw Error("norm prior: an utterance's MFCC or energy track has the wrong size");
    gate.Reset();
    for (Eigen::Index r = 0; r < u.rows(); ++r) {
      if (!gate.Push(en[static_cast<std::size_t>(r)])) continue;
      for (std::size_t i = 0; i < n; ++i) {
        const double v = u(r, static_cast<Eigen::Index>(i));
        sum[i] += v;
        sq[i] += v * v;
      }
      ++count;
    }
  }
  if (count == 0) throw Error("norm prior: the training audio holds no speech frame");
  config->prior_mean.assign(n, 0.0f);
  config->prior_var.assign(n, 1.0f);
  for (std::size_t i = 0; i < n; ++i) {
    const double m = sum[i] / static_cast<double>(count);
    config->prior_mean[i] = static_cast<float>(m);
    config->prior_var[i] = static_cast<float>(std::max(1e-6, sq[i] / static_cast<double>(count) - m * m));
  }
}

}  // namespace speechmesh
