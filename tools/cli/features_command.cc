#include <cstdio>
#include <iostream>
#include <memory>

#include "core/base/error.h"
#include "core/base/text.h"
#include "core/model/model_io.h"
#include "core/speech/audio.h"
#include "core/speech/feature_config.h"
#include "core/speech/features.h"
#include "core/speech/labels.h"
#include "core/speech/mfcc.h"
#include "exporters/csv.h"
#include "platform/config_paths.h"
#include "tools/cli/commands.h"

namespace speechmesh::cli {
namespace {

struct FeaturesOptions {
  std::string audio;
  std::string labels;
  std::string what = "x";
  std::string config;
  std::string out;
  std::string inventory;
  std::string label_format = "auto";
  std::string tier;
  std::string symbol_set;
  bool lenient = false;
  int raw_rate = 0;
  std::vector<std::string> settings;
  bool print_config = false;
  std::string model;
};

std::string PriorToml(const NormConfig& n) {
  if (n.prior_mean.empty()) return "# norm prior: none (mean 0, variance 1)\n";
  std::string o = "# norm prior, learned from the training speech (stored in the model):\n# mean = [";
  char buf[32];
  for (std::size_t i = 0; i < n.prior_mean.size(); ++i) {
    std::snprintf(buf, sizeof(buf), "%s%.4g", i ? ", " : "", n.prior_mean[i]);
    o += buf;
  }
  o += "]\n# var = [";
  for (std::size_t i = 0; i < n.prior_var.size(); ++i) {
    std::snprintf(buf, sizeof(buf), "%s%.4g", i ? ", " : "", n.prior_var[i]);
    o += buf;
  }
  return o + "]\n";
}

void RunFeatures(const FeaturesOptions& o) {
  FeatureConfig config;
  if (!o.model.empty()) config = LoadModel(o.model).features;
  if (!o.config.empty()) ApplyFeatureToml(ReadFileBytes(o.config, "config"), o.config, &config);
  for (const auto& s : o.settings) ApplyFeatureSetting(s, &config);
  if (o.what != "mfcc") config.set = ParseFeatureSet(o.what);
  config.Validate();
  if (o.print_config) {
    std::cout << FeatureConfigToToml(config);
    if (config.norm.mode != NormMode::kNone || !config.norm.prior_mean.empty())
      std::cout << PriorToml(config.norm);
    return;
  }
  if (o.audio.empty()) throw Error("features: --audio is required");
  if (o.out.empty()) throw Error("features: --out is required");
  const bool labels_needed = o.what != "mfcc" && NeedsLabels(config.set);
  if (labels_needed && o.labels.empty()) {
    throw Error("features: --what " + o.what + " needs phoneme labels (--labels FILE)");
  }

  AudioReadOptions ao = AudioOptionsFor(config.mfcc);
  ao.raw_rate = o.raw_rate;
  const Audio audio = ReadAudioFile(o.audio, ao);

  if (o.what == "mfcc") {
    const FeatureMatrix m = ComputeMfcc(audio.samples, config.mfcc, &config.norm);
    std::vector<std::string> names;
    for (int i = 0; i < config.mfcc.num_ceps; ++i) names.push_back("c" + std::to_string(i));
    WriteFeatureCsv(o.out, names, m, config.mfcc.hop_ms / 1000.0);
    std::cout << "features: wrote " << m.rows() << " MFCC frames x " << m.cols() << " coefficients of '"
              << o.audio << "' to " << o.out << "\n";
    return;
  }

  const PhonemeInventory inventory = LoadInventory(o.inventory);
  LabelSequence labels;
  if (labels_needed) {
    LabelReadOptions lo;
    lo.format = ParseLabelFormat(o.label_format);
    lo.tier = o.tier;
    lo.symbol_set = o.symbol_set;
    lo.lenient = o.lenient;
    labels = ReadLabelFile(o.labels, inventory, lo);
    for (const auto& w : labels.warnings) std::cerr << "warning: " << w << "\n";
  }
  const FeatureMatrix m =
      ComputeFeatures(audio.samples, labels_needed ? &labels : nullptr, config, inventory);
  WriteFeatureCsv(o.out, FeatureNames(config, inventory), m, config.mfcc.hop_ms / 1000.0);
  const Lookahead la = FeatureLookahead(config);
  std::cout << "features: wrote " << m.rows() << " frames x " << m.cols() << " values (" << o.what << ") of '"
            << o.audio << "'"
            << (labels_needed
                    ? " with labels '" + o.labels + "' (" + std::string(LabelFormatName(labels.format)) +
                          ", " + labels.symbol_set + ")"
                    : std::string())
            << " to " << o.out << "; look-ahead: audio " << la.audio_us / 1000 << " ms, labels "
            << la.labels_us / 1000 << " ms\n";
}

}  // namespace

Runner AddFeaturesCommand(CLI::App& app) {
  auto o = std::make_shared<FeaturesOptions>();
  CLI::App* cmd =
      app.add_subcommand("features", "Compute speech features of a recording and write them as CSV");
  cmd->add_option("--audio", o->audio, "Audio file: WAV, FLAC, OGG, or headerless s16le PCM (.raw/.pcm)");
  cmd->add_option("--labels", o->labels, "Phoneme labels: HTK .lab, plain 'start end phone', TextGrid, JSON");
  cmd->add_option(
         "--what", o->what,
         "mfcc: one row per MFCC frame (t,c0..c12); c: MFCC context C; spv: smoothed phoneme vector S; "
         "p: one-hot phoneme context P; x: [C, S]")
      ->check(CLI::IsMember({"mfcc", "c", "spv", "s", "p", "x"}))
      ->capture_default_str();
  cmd->add_option("--model", o->model,
                  "Take the feature configuration (and the normalisation's learned prior) from this model");
  cmd->add_option("--config", o->config,
                  "TOML feature configuration applied on top (see config/features.toml)");
  cmd->add_option("--set", o->settings, "Override one configuration key, e.g. --set context.future_ms=0");
  cmd->add_option("--out", o->out, "Output CSV file (written atomically)");
  cmd->add_option("--inventory", o->inventory, "Phoneme inventory TOML (default: config/phonemes.toml)");
  cmd->add_option("--label-format", o->label_format, "auto, htk, plain, textgrid or json")
      ->capture_default_str();
  cmd->add_option("--tier", o->tier, "TextGrid tier (default: the first interval tier named like 'phon')");
  cmd->add_option("--symbol-set", o->symbol_set,
                  "Symbol set of the labels: arpabet, timit, mrpa, ipa, sampa, espeak (default: detected)");
  cmd->add_flag("--lenient", o->lenient, "Map unknown phoneme symbols to silence, with a warning");
  cmd->add_option("--raw-rate", o->raw_rate, "Sample rate of headerless s16le PCM input");
  cmd->add_flag("--print-config", o->print_config,
                "Print the effective feature configuration as TOML and exit");
  return [cmd, o] {
    if (cmd->parsed()) RunFeatures(*o);
  };
}

}  // namespace speechmesh::cli
