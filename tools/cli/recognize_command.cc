// speechmesh recognize: phoneme labels from audio alone, by the streaming phone recogniser the daemon runs,
// fed the recording in chunks as a microphone would; optionally scored against reference labels.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <map>
#include <memory>

#include "core/base/error.h"
#include "core/base/percentile.h"
#include "core/base/text.h"
#include "core/eval/phone_metrics.h"
#include "core/speech/audio.h"
#include "core/speech/labels.h"
#include "exporters/labels.h"
#include "platform/config_paths.h"
#include "recognizers/phone_recognizer.h"
#include "tools/cli/commands.h"

namespace speechmesh::cli {
namespace {

struct RecognizeOptions {
  std::vector<std::string> audio;
  std::string out;
  std::vector<std::string> reference;
  std::string config;
  std::vector<std::string> settings;
  std::string inventory;
  double chunk_ms = 20.0;
  int raw_rate = 0;
  bool print_config = false;
};

std::string Fmt(const char* f, double v) {
  char b[64];
  std::snprintf(b, sizeof(b), f, v);
  return b;
}

void RunRecognize(const RecognizeOptions& o) {
  RecognizerConfig config;
  if (!o.config.empty())
    RecognizerConfigSchema().ApplyToml(ReadFileBytes(o.config, "config"), o.config, &config);
  for (const auto& s : o.settings) RecognizerConfigSchema().ApplySetting(s, &config);
  config.Validate();
  if (o.print_config) {
    std::cout << RecognizerConfigSchema().ToToml(config);
    return;
  }
  if (o.audio.empty()) throw Error("recognize: --audio is required");
  if (o.out.empty() && o.reference.empty()) throw Error("recognize: give --out LABELS and/or --reference");
  if (!o.out.empty() && o.audio.size() != 1) throw Error("recognize: --out takes one --audio");
  if (!o.reference.empty() && o.reference.size() != o.audio.size()) {
    throw Error("recognize: give one --reference per --audio (" + std::to_string(o.audio.size()) +
                " audio, " + std::to_string(o.reference.size()) + " references)");
  }
  if (!(o.chunk_ms > 0.0)) throw Error("recognize: --chunk-ms must be positive");
  const PhonemeInventory inventory = LoadInventory(o.inventory);
  std::unique_ptr<PhoneRecognizer> rec = MakePhoneRecognizer(config);
  PhoneComparison total;
  std::vector<double> lags;
  double audio_s = 0.0, cpu_s = 0.0;
  for (std::size_t f = 0; f < o.audio.size(); ++f) {
    AudioReadOptions ao;
    ao.target_rate = 16000;
    ao.raw_rate = o.raw_rate;
    const Audio audio = ReadAudioFile(o.audio[f], ao);
    rec->Reset();
    // Chunks as they would arrive live; after each, how far the final labels are behind the audio.
    const auto chunk = static_cast<std::size_t>(std::max(1.0, o.chunk_ms * 16.0));
    std::vector<RecognizedPhone> phones;
    for (std::size_t i = 0; i < audio.samples.size(); i += chunk) {
      const std::size_t n = std::min(chunk, audio.samples.size() - i);
      rec->AcceptWaveform(std::span<const float>(audio.samples.data() + i, n));
      rec->TakeFinal(&phones);
      lags.push_back(static_cast<double>(rec->audio_time() - rec->watermark()) / 1000.0);
    }
    rec->InputFinished();
    rec->TakeFinal(&phones);
    audio_s += static_cast<double>(audio.samples.size()) / 16000.0;
    cpu_s += rec->cpu_seconds();
    const LabelSequence labels = ToLabelSequence(phones, inventory, rec->symbol_set(), o.audio[f]);
    for (const auto& w : labels.warnings) std::cerr << "warning: " << w << "\n";
    if (!o.out.empty()) {
      WriteLabelFile(o.out, labels, inventory);
      std::cout << "recognize: wrote " << labels.labels.size() << " phone segments of '" << o.audio[f]
                << "' to " << o.out << "\n";
    }
    if (!o.reference.empty()) {
      const LabelSequence ref = ReadLabelFile(o.reference[f], inventory);
      const PhoneComparison c = ComparePhones(labels, ref, inventory);
      total.Add(c);
      std::cout << "recognize: " << o.audio[f] << ": phone error rate " << Fmt("%.3f", c.per) << " ("
                << c.reference_phones << " reference phones: " << c.substitutions << " sub, " << c.deletions
                << " del, " << c.insertions << " ins), boundary error median "
                << Fmt("%.1f", c.boundary_median_ms) << " ms, mean " << Fmt("%.1f", c.boundary_mean_ms)
                << " ms; p/b/m found " << c.bilabials_found << "/" << c.bilabials << "\n";
    }
  }
  if (!o.reference.empty() && o.audio.size() > 1) {
    std::cout << "recognize: all " << o.audio.size() << " recordings: phone error rate "
              << Fmt("%.3f", total.per) << " (" << total.reference_phones
              << " phones), boundary error median " << Fmt("%.1f", total.boundary_median_ms) << " ms, mean "
              << Fmt("%.1f", total.boundary_mean_ms) << " ms; p/b/m found " << total.bilabials_found << "/"
              << total.bilabials << " (onset error mean " << Fmt("%.1f", total.bilabial_onset_mean_ms)
              << " ms), recognised p/b/m right " << Fmt("%.0f", 100.0 * total.bilabial_precision) << " %\n";
  }
  std::cout << "recognize: " << Fmt("%.1f", audio_s) << " s of audio in " << Fmt("%.2f", cpu_s)
            << " s of CPU (real-time factor " << Fmt("%.3f", audio_s > 0 ? cpu_s / audio_s : 0.0)
            << "); final labels behind the audio (every " << o.chunk_ms << " ms chunk): median "
            << Fmt("%.0f", Percentile(lags, 50)) << " ms, p95 " << Fmt("%.0f", Percentile(lags, 95))
            << " ms, max " << Fmt("%.0f", Percentile(lags, 100)) << " ms\n";
}

RecognizerConfig ConfigFrom(const std::vector<std::string>& settings) {
  RecognizerConfig config;
  for (const auto& s : settings) RecognizerConfigSchema().ApplySetting(s, &config);
  config.Validate();
  return config;
}

}  // namespace

LabelSequence RecognizeRecording(const std::vector<std::string>& settings, std::span<const float> audio_16k,
                                 const PhonemeInventory& inv, const std::string& source) {
  std::unique_ptr<PhoneRecognizer> rec = MakePhoneRecognizer(ConfigFrom(settings));
  LabelSequence l = RecognizeLabels(*rec, audio_16k, inv, source);
  for (const auto& w : l.warnings) std::cerr << "warning: " << w << "\n";
  return l;
}

LiveSynthesis SynthesizeLive(const std::vector<std::string>& settings, const FaceModel& model,
                             std::span<const float> audio_16k, const PhonemeInventory& inv,
                             const StreamOptions& base, const std::string& source) {
  std::unique_ptr<PhoneRecognizer> rec = MakePhoneRecognizer(RecognizerConfigFor(model, settings));
  // The daemon's audio-time wait (recognizer.label_wait_ms) comes after the heard time's on a recogniser
  // that keeps up: only the latter is simulated.
  const StreamOptions o = RecognizedStreamOptions(model, base, -1.0);
  LiveSynthesis l = SynthesizeRecognized(model, audio_16k, *rec, inv, o, source);
  for (const auto& w : l.labels.warnings) std::cerr << "warning: " << w << "\n";
  return l;
}

LabelProvider MakeRecognizedLabelProvider(const std::vector<std::string>& settings,
                                          const PhonemeInventory& inv, int sample_rate,
                                          const std::string& what) {
  if (sample_rate != 16000) {
    throw Error(what + ": the phone recogniser takes 16 kHz audio; the features run at " +
                std::to_string(sample_rate) + " Hz");
  }
  struct State {
    std::shared_ptr<PhoneRecognizer> rec;
    std::map<std::pair<std::size_t, double>, LabelSequence> cache;  // (sentence, audio checksum)
  };
  auto st = std::make_shared<State>();
  st->rec = MakePhoneRecognizer(ConfigFrom(settings));
  const PhonemeInventory* inventory = &inv;
  return [st, inventory](std::size_t sentence, std::span<const float> audio) {
    double sum = static_cast<double>(audio.size());
    for (std::size_t i = 0; i < audio.size(); i += 97)
      sum += std::abs(static_cast<double>(audio[i])) * (1.0 + i % 7);
    const auto key = std::make_pair(sentence, sum);
    auto it = st->cache.find(key);
    if (it != st->cache.end()) return it->second;
    st->rec->Reset();
    LabelSequence l = RecognizeLabels(*st->rec, audio, *inventory, "sentence " + std::to_string(sentence));
    st->cache.emplace(key, l);
    return l;
  };
}

Runner AddRecognizeCommand(CLI::App& app) {
  auto o = std::make_shared<RecognizeOptions>();
  CLI::App* cmd = app.add_subcommand(
      "recognize", "Recognise phoneme labels from audio alone (the daemon's streaming phone recogniser)");
  cmd->add_option("--audio", o->audio, "Audio file(s): WAV, FLAC, OGG, or headerless s16le PCM (.raw/.pcm)");
  cmd->add_option(
      "--out", o->out,
      "Labels to write (atomically), by extension: .lab (HTK), .TextGrid, .json, else plain text");
  cmd->add_option("--reference", o->reference,
                  "Reference labels, one per --audio: prints phone error rate, boundary error, p/b/m found");
  cmd->add_option("--chunk-ms", o->chunk_ms,
                  "Audio fed in chunks of this length, as live (the labels do not "
                  "depend on it)")
      ->capture_default_str();
  cmd->add_option("--config", o->config, "TOML with a [recognizer] section (see config/speechmeshd.toml)");
  cmd->add_option("--set", o->settings, "Override one key, e.g. --set recognizer.beam=1e-20");
  cmd->add_option("--inventory", o->inventory, "Phoneme inventory TOML (default: config/phonemes.toml)");
  cmd->add_option("--raw-rate", o->raw_rate, "Sample rate of headerless s16le PCM input");
  cmd->add_flag("--print-config", o->print_config, "Print the effective [recognizer] settings and exit");
  return [cmd, o] {
    if (cmd->parsed()) RunRecognize(*o);
  };
}

}  // namespace speechmesh::cli
