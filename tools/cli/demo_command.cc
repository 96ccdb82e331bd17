#include <filesystem>
#include <iostream>
#include <memory>

#include "core/base/atomic_file.h"
#include "core/base/error.h"
#include "core/speech/audio.h"
#include "demo/demo_signal.h"
#include "platform/config_paths.h"
#include "tools/cli/commands.h"

namespace speechmesh::cli {
namespace {

struct DemoOptions {
  std::string out;
  std::uint64_t seed = 1;
};

void RunDemo(const DemoOptions& o) {
  std::error_code ec;
  std::filesystem::create_directories(o.out, ec);
  if (ec) throw Error("demo: cannot create '" + o.out + "': " + ec.message());
  const PhonemeInventory inventory = LoadInventory();
  const DemoUtterance u = MakeDemoUtterance(inventory, o.seed);
  const std::string wav = (std::filesystem::path(o.out) / "demo.wav").string();
  const std::string lab = (std::filesystem::path(o.out) / "demo.lab").string();
  WriteWavFile(wav, u.samples, u.sample_rate);
  WriteFileAtomically(lab, FormatPlainLabels(u.labels, inventory));
  std::cout << "demo: wrote " << wav << " (" << u.samples.size() << " samples, "
            << static_cast<double>(u.samples.size()) / u.sample_rate << " s at " << u.sample_rate
            << " Hz) and " << lab << " (" << u.labels.labels.size() << " phoneme labels)\n";
}

}  // namespace

Runner AddDemoCommand(CLI::App& app) {
  auto o = std::make_shared<DemoOptions>();
  CLI::App* cmd = app.add_subcommand(
      "demo", "Write the built-in speech-like demo utterance (demo.wav) and its phoneme labels (demo.lab)");
  cmd->add_option("--out", o->out, "Output directory")->required();
  cmd->add_option("--seed", o->seed, "Seed of the generated signal")->capture_default_str();
  return [cmd, o] {
    if (cmd->parsed()) RunDemo(*o);
  };
}

}  // namespace speechmesh::cli
