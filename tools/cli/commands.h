// The subcommands of the `speechmesh` tool. Each registers its options on a CLI11 app and runs when
// selected; errors are thrown as speechmesh::Error and mapped to an exit status by main.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>

#include "core/speech/audio.h"
#include "core/speech/labels.h"
#include "core/speech/mfcc.h"
#include "recognizers/live_synthesis.h"

namespace speechmesh::cli {

using Runner = std::function<void()>;

// How the subcommands read a recording for a model or feature configuration: resampled to its rate and
// padded to at least one analysis window.
inline AudioReadOptions AudioOptionsFor(const MfccConfig& mfcc) {
  AudioReadOptions o;
  o.target_rate = mfcc.sample_rate;
  o.min_samples = static_cast<std::size_t>(mfcc.window_samples());
  return o;
}

// Recognised labels for the offline path: one phone recogniser (the daemon's) configured by
// "recognizer.key=value" settings, its results cached per sentence and audio. `what` names the caller
// in errors. The provider is not thread-safe (one recogniser).
using LabelProvider = std::function<LabelSequence(std::size_t sentence, std::span<const float> audio)>;
LabelProvider MakeRecognizedLabelProvider(const std::vector<std::string>& settings,
                                          const PhonemeInventory& inv, int sample_rate,
                                          const std::string& what);
// One recording's recognised labels, with the recogniser these settings configure.
LabelSequence RecognizeRecording(const std::vector<std::string>& settings, std::span<const float> audio_16k,
                                 const PhonemeInventory& inv, const std::string& source);

// A live-budget model on one recording as speechmeshd runs it on a stream without labels
// (recognizers/live_synthesis.h): the recogniser with the model's settings, then `settings` over them.
LiveSynthesis SynthesizeLive(const std::vector<std::string>& settings, const FaceModel& model,
                             std::span<const float> audio_16k, const PhonemeInventory& inv,
                             const StreamOptions& base, const std::string& source);

// `train --live` / `eval --live` key=value settings over the live budget's defaults. Throws Error naming
// the setting.
LiveBudget ParseLiveBudget(const std::vector<std::string>& settings);

Runner AddFeaturesCommand(CLI::App& app);
Runner AddDemoCommand(CLI::App& app);
Runner AddCorpusCommand(CLI::App& app);
Runner AddModelCommands(CLI::App& app);
Runner AddEvalCommand(CLI::App& app);
Runner AddCheckSyncCommand(CLI::App& app);
Runner AddRecognizeCommand(CLI::App& app);

}  // namespace speechmesh::cli
