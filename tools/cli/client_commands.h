// The client subcommands of the `speechmesh` tool: sub, replay, say, status, web.
#pragma once

#include "tools/cli/commands.h"

namespace speechmesh::cli {

Runner AddSubCommand(CLI::App& app);
Runner AddReplayCommand(CLI::App& app);
Runner AddSayCommand(CLI::App& app);
Runner AddStatusCommand(CLI::App& app);
Runner AddWebCommand(CLI::App& app);
Runner AddProxyCommand(CLI::App& app);
Runner AddVmcCommand(CLI::App& app);

}  // namespace speechmesh::cli
