// speechmeshd: the streaming daemon. Thin: the work is in daemon/ (and core/ under it).
#include <sys/prctl.h>

#include <CLI/CLI.hpp>
#include <csignal>
#include <cstring>
#include <iostream>

#include "core/base/error.h"
#include "daemon/capture.h"
#include "daemon/daemon.h"
#include "daemon/playback.h"

namespace {

using speechmesh::daemon::ConfigRecipe;
using speechmesh::daemon::DaemonConfigSchema;

// `speechmeshd --capture-helper ...`: the microphone's child process (daemon/capture.h), its records go to
// stdout; `speechmeshd --playback-helper ...`: the tts voice's (daemon/playback.h), samples come on stdin.
// Both are started by the daemon itself.
int HelperMain(int argc, char** argv, bool playback) {
  CLI::App app{playback ? "speechmeshd's playback helper (started by the daemon for tts.output_device)"
                        : "speechmeshd's capture helper (started by the daemon for source.type = \"mic\")"};
  std::string device;
  int rate = 16000, block = 320;
  double stall_ms = 500.0, delay_ms = 0.0;
  bool helper = true;
  app.add_flag(playback ? "--playback-helper" : "--capture-helper", helper, "run as the helper");
  app.add_option(
      "--device", device,
      std::string(playback ? "output" : "input") + " device name or part of one; empty = the default");
  app.add_option("--rate", rate, "sample rate in Hz")->check(CLI::Range(8000, 192000));
  app.add_option("--block", block, "samples per callback")->check(CLI::Range(16, 16384));
  app.add_option("--stall-ms", stall_ms, "no callback for this long: the device is gone");
  if (playback)
    app.add_option("--delay-ms", delay_ms, "silence before the samples that follow a pause")
        ->check(CLI::Range(0.0, 1000.0));
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  // The daemon may die without a word: then this process goes too (and a write to the pipe fails
  // with EPIPE instead of a signal).
  prctl(PR_SET_PDEATHSIG, SIGKILL);
  std::signal(SIGPIPE, SIG_IGN);
  if (playback) return speechmesh::daemon::RunPlaybackHelper({device, rate, block, stall_ms, delay_ms}, 0, 1);
  return speechmesh::daemon::RunCaptureHelper({device, rate, block, stall_ms}, 1);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc > 1 && std::strcmp(argv[1], "--capture-helper") == 0) return HelperMain(argc, argv, false);
  if (argc > 1 && std::strcmp(argv[1], "--playback-helper") == 0) return HelperMain(argc, argv, true);
  CLI::App app{
      "speechmeshd: drives a face live from speech. Reads audio (microphone, file, text-to-speech or a "
      "network feed) and phoneme events, and publishes the face model's coefficients over ZeroMQ at 50 fps."};
  app.set_version_flag("--version", "speechmeshd " SPEECHMESH_VERSION);
  ConfigRecipe recipe;
  std::string model, source, publish, ingest, control, log_level;
  std::vector<std::string> sets;
  bool check = false, print = false, keypair = false, devices = false;
  app.add_option("--config", recipe.file, "TOML configuration (config/speechmeshd.toml documents every key)");
  app.add_option("--model", model, "model file (daemon.model)");
  app.add_option("--source", source, "mic, file, network or tts (source.type)")
      ->check(CLI::IsMember({"mic", "file", "network", "tts"}));
  app.add_option("--publish", publish, "PUB endpoint (publish.endpoint)");
  app.add_option("--ingest", ingest, "PULL endpoint (ingest.endpoint)");
  app.add_option("--control", control, "REP endpoint (control.endpoint)");
  app.add_option("--set", sets, "override one key: section.key=value (repeatable)");
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error or off (daemon.log_level)");
  app.add_flag("--check-config", check, "load and check the configuration and the model, then exit");
  app.add_flag("--print-config", print, "print the effective configuration as TOML, then exit");
  app.add_flag("--curve-keypair", keypair,
               "print a new CURVE key pair for security.curve_secret_key, then exit");
  app.add_flag("--list-devices", devices, "list PortAudio's audio devices, then exit");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  recipe.settings = sets;
  auto named = [&](const char* key, const std::string& v) {
    if (!v.empty()) recipe.settings.push_back(std::string(key) + "=" + v);
  };
  named("daemon.model", model);
  named("source.type", source);
  named("publish.endpoint", publish);
  named("ingest.endpoint", ingest);
  named("control.endpoint", control);
  named("daemon.log_level", log_level);
  try {
    if (keypair) {
      const auto [pub, sec] = speechmesh::daemon::CurveKeypair();
      std::cout << "public = \"" << pub << "\"   # give this to clients\nsecret = \"" << sec
                << "\"   # security.curve_secret_key\n";
      return 0;
    }
    if (devices) {
      std::cout << speechmesh::daemon::ListAudioDevices();
      return 0;
    }
    const speechmesh::daemon::DaemonConfig config = recipe.Build();
    if (print) {
      std::cout << DaemonConfigSchema().ToToml(config);
      return 0;
    }
    // Signals are taken synchronously by this thread; every thread started after this inherits the mask.
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGINT);
    sigaddset(&set, SIGTERM);
    sigaddset(&set, SIGHUP);
    pthread_sigmask(SIG_BLOCK, &set, nullptr);
    // A peer that goes away is an error return (EPIPE), never the end of the daemon.
    std::signal(SIGPIPE, SIG_IGN);
    speechmesh::daemon::Daemon daemon(recipe);
    if (check) {
      std::cout << "speechmeshd: configuration and model are valid\n";
      return 0;
    }
    daemon.Start();
    spdlog::info("running (pid {}); SIGHUP reloads, SIGINT/SIGTERM stop", static_cast<long>(getpid()));
    for (;;) {
      timespec wait{0, 100 * 1000 * 1000};
      const int sig = sigtimedwait(&set, nullptr, &wait);
      if (sig == SIGHUP) {
        daemon.Reload();
      } else if (sig == SIGINT || sig == SIGTERM) {
        spdlog::info("signal {}: stopping", sig);
        break;
      }
      daemon.engine().Wake();  // status messages are due by the clock
    }
    daemon.Stop();
  } catch (const speechmesh::Error& e) {
    std::cerr << "speechmeshd: error: " << e.what() << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "speechmeshd: internal error: " << e.what() << "\n";
    return 2;
  }
  return 0;
}
