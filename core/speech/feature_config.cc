#include "core/speech/feature_config.h"

namespace speechmesh {

const ConfigSchema<FeatureConfig>& FeatureConfigSchema() {
  static const ConfigSchema<FeatureConfig> kSchema = [] {
    ConfigSchema<FeatureConfig> s({"mfcc", "norm", "context", "spv", "features"},
                                  [](const FeatureConfig& c) { c.Validate(); });
    s.Number(
        "mfcc.sample_rate", "model sample rate in Hz; audio is resampled to it", 1000, 384000,
        [](FeatureConfig & c) -> auto& { return c.mfcc.sample_rate; });
    s.Number(
        "mfcc.preemphasis", "pre-emphasis y[n] = x[n] - a x[n-1] over the whole signal", 0.0, 0.999,
        [](FeatureConfig & c) -> auto& { return c.mfcc.preemphasis; });
    s.Number(
        "mfcc.window_ms", "analysis window length (symmetric Hamming)", 1.0, 1000.0,
        [](FeatureConfig & c) -> auto& { return c.mfcc.window_ms; });
    s.Number(
        "mfcc.hop_ms", "hop between MFCC frames, also the visual frame period (20 ms = 50 fps)", 1.0, 1000.0,
        [](FeatureConfig & c) -> auto& { return c.mfcc.hop_ms; });
    s.Number(
        "mfcc.fft_size", "FFT length; the window is zero-padded to it (even, >= window)", 16, 1 << 20,
        [](FeatureConfig & c) -> auto& { return c.mfcc.fft_size; });
    s.Number(
        "mfcc.num_filters", "triangular filters evenly spaced on the HTK mel scale", 1, 512,
        [](FeatureConfig & c) -> auto& { return c.mfcc.num_filters; });
    s.Number(
        "mfcc.low_hz", "lowest filter edge in Hz", 0.0, 192000.0,
        [](FeatureConfig & c) -> auto& { return c.mfcc.low_hz; });
    s.Number(
        "mfcc.high_hz", "highest filter edge in Hz; 0 means the Nyquist frequency", 0.0, 192000.0,
        [](FeatureConfig & c) -> auto& { return c.mfcc.high_hz; });
    s.Number(
        "mfcc.log_floor", "floor applied to filter energies before the natural log", 1e-30, 1.0,
        [](FeatureConfig & c) -> auto& { return c.mfcc.log_floor; });
    s.Number(
        "mfcc.num_ceps", "cepstral coefficients kept (c0 included), after an orthonormal DCT-II", 1, 512,
        [](FeatureConfig & c) -> auto& { return c.mfcc.num_ceps; });
    s.Custom(
        "norm.mode",
        "cepstral normalisation of the MFCC frames, causal: none, cmn (mean) or mvn (mean and variance)",
        {"none", "cmn", "mvn"}, [](const FeatureConfig& c) { return std::string(NormModeName(c.norm.mode)); },
        [](FeatureConfig& c, const std::string& v) { c.norm.mode = ParseNormMode(v); });
    s.Number(
        "norm.window_ms", "time constant of the running mean and variance (speech frames only)", 20.0,
        600000.0, [](FeatureConfig & c) -> auto& { return c.norm.window_ms; });
    s.Number(
        "norm.gate_db", "a frame is speech (updates the estimate) this many dB above the noise floor", 1.0,
        120.0, [](FeatureConfig & c) -> auto& { return c.norm.gate_db; });
    s.Number(
        "norm.floor_window_ms", "the noise floor is the lowest frame energy over this long", 20.0, 600000.0,
        [](FeatureConfig & c) -> auto& { return c.norm.floor_window_ms; });
    s.Bool(
        "norm.c0", "normalise c0 too (false: loudness stays absolute)",
        [](FeatureConfig & c) -> auto& { return c.norm.c0; });
    s.Number(
        "context.past_ms", "context window extent before the frame time", 0.0, 5000.0,
        [](FeatureConfig & c) -> auto& { return c.context.past_ms; });
    s.Number(
        "context.future_ms",
        "context window extent after the frame time; the audio look-ahead follows from it", 0.0, 5000.0,
        [](FeatureConfig & c) -> auto& { return c.context.future_ms; });
    s.Number(
        "spv.extra_ms", "J: added to each phoneme's duration to form its SPV window", 0.0, 10000.0,
        [](FeatureConfig & c) -> auto& { return c.spv.extra_ms; });
    s.Number(
        "spv.future_ms",
        "label look-ahead of S: < 0 uses whole occurrences (the paper); >= 0 only labels up to t + this",
        -1.0, 10000.0, [](FeatureConfig & c) -> auto& { return c.spv.future_ms; });
    s.Number(
        "spv.sigma", "Gaussian width of the SPV window, relative to its half length", 0.01, 10.0,
        [](FeatureConfig & c) -> auto& { return c.spv.sigma; });
    s.Custom(
        "features.set", "feature set: x = [C, S], c = MFCC context C, p = one-hot labels P, s = S",
        {"x", "c", "p", "s"}, [](const FeatureConfig& c) { return std::string(FeatureSetName(c.set)); },
        [](FeatureConfig& c, const std::string& v) { c.set = ParseFeatureSet(v); });
    return s;
  }();
  return kSchema;
}

const std::vector<ConfigKey>& FeatureConfigKeys() {
  static const std::vector<ConfigKey> kKeys = FeatureConfigSchema().keys();
  return kKeys;
}

void ApplyFeatureToml(std::string_view text, const std::string& source, FeatureConfig* config) {
  FeatureConfigSchema().ApplyToml(text, source, config);
}

void ApplyFeatureSetting(std::string_view assignment, FeatureConfig* config) {
  FeatureConfigSchema().ApplySetting(assignment, config);
}

std::string FeatureConfigToToml(const FeatureConfig& config) { return FeatureConfigSchema().ToToml(config); }

}  // namespace speechmesh
