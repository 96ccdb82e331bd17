// The subcommands of the `speechmesh` tool. Each registers its options on a CLI11 app and runs when
// selected; errors are thrown as speechmesh::Error and mapped to an exit status by main.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>

namespace speechmesh::cli {

using Runner = std::function<void()>;

Runner AddFeaturesCommand(CLI::App& app);
Runner AddDemoCommand(CLI::App& app);
Runner AddCorpusCommand(CLI::App& app);
Runner AddModelCommands(CLI::App& app);
Runner AddEvalCommand(CLI::App& app);
Runner AddCheckSyncCommand(CLI::App& app);

}  // namespace speechmesh::cli
