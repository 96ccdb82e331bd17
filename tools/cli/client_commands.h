// The client subcommands of the `speechmesh` tool: sub, replay, say, status.
#pragma once

#include "tools/cli/commands.h"

namespace speechmesh::clients {

cli::Runner AddSubCommand(CLI::App& app);
cli::Runner AddReplayCommand(CLI::App& app);
cli::Runner AddSayCommand(CLI::App& app);
cli::Runner AddStatusCommand(CLI::App& app);

}  // namespace speechmesh::clients
