// The subcommands of the `speechmesh` tool. Each registers its options on a CLI11 app and runs when
// selected; errors are thrown as speechmesh::Error and mapped to an exit status by main.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>

#include "core/speech/audio.h"
#include "core/speech/mfcc.h"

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

Runner AddFeaturesCommand(CLI::App& app);
Runner AddDemoCommand(CLI::App& app);
Runner AddCorpusCommand(CLI::App& app);
Runner AddModelCommands(CLI::App& app);
Runner AddEvalCommand(CLI::App& app);
Runner AddCheckSyncCommand(CLI::App& app);
Runner AddRecognizeCommand(CLI::App& app);

}  // namespace speechmesh::cli
