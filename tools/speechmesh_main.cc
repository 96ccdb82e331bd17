// speechmesh: the command-line tool. Thin: the subcommands live in tools/cli, the algorithms in core/.
#include <CLI/CLI.hpp>
#include <csignal>
#include <iostream>

#include "core/base/error.h"
#include "tools/cli/client_commands.h"
#include "tools/cli/commands.h"

int main(int argc, char** argv) {
  // A file-size limit (or a full disk) must fail the write with an error, not kill the process.
  std::signal(SIGXFSZ, SIG_IGN);
  CLI::App app{"speechmesh: visual speech synthesis from speech features (Kuhnke & Ostermann, ICME 2017)"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "speechmesh 0.1.0");
  std::vector<speechmesh::cli::Runner> runners = {
      speechmesh::cli::AddFeaturesCommand(app),  speechmesh::cli::AddDemoCommand(app),
      speechmesh::cli::AddCorpusCommand(app),    speechmesh::cli::AddModelCommands(app),
      speechmesh::cli::AddEvalCommand(app),      speechmesh::cli::AddCheckSyncCommand(app),
      speechmesh::cli::AddSubCommand(app),       speechmesh::cli::AddReplayCommand(app),
      speechmesh::cli::AddSayCommand(app),       speechmesh::cli::AddStatusCommand(app),
      speechmesh::cli::AddRecognizeCommand(app), speechmesh::cli::AddWebCommand(app),
      speechmesh::cli::AddProxyCommand(app),     speechmesh::cli::AddVmcCommand(app),
  };
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    for (auto& run : runners) run();
  } catch (const speechmesh::Error& e) {
    std::cerr << "speechmesh: error: " << e.what() << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "speechmesh: internal error: " << e.what() << "\n";
    return 2;
  }
  return 0;
}
