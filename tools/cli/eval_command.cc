#include <cstdio>
#include <filesystem>
#include <memory>

#include "core/base/atomic_file.h"
#include "core/base/error.h"
#include "core/eval/evaluation.h"
#include "platform/config_paths.h"
#include "platform/thread_pool.h"
#include "tools/cli/commands.h"
#include "tools/cli/progress.h"

namespace speechmesh::cli {
namespace {

struct EvalCliOptions {
  std::string corpus, out;
  int test = 10, trees = 100, threads = 0;
  std::vector<std::string> setups = {"gt", "xpost", "x", "ppost", "conly", "ridge"};
  std::vector<double> jitter = {0.0, 20.0, 40.0};
  std::vector<double> future = {160.0};
  std::uint64_t seed = 1;
};

void RunEval(const EvalCliOptions& c) {
  const PhonemeInventory inv = LoadInventory();
  const Corpus corpus = Corpus::Open(c.corpus);
  EvalOptions o;
  o.test_sentences = c.test;
  o.setups = c.setups;
  o.jitter_ms = c.jitter;
  o.future_ms = c.future;
  o.seed = c.seed;
  o.train.forest.n_trees = c.trees;
  std::error_code ec;
  std::filesystem::create_directories(c.out, ec);
  if (ec) throw Error("eval: cannot create '" + c.out + "': " + ec.message());
  const ProgressBar bar("forests");
  const EvalResult r = Evaluate(
      corpus, inv, o, [&](int done, int total) { bar.Update(done, total); }, ThreadPoolFor(c.threads));
  namespace fs = std::filesystem;
  WriteFileAtomically((fs::path(c.out) / "results.json").string(), EvalResultJson(r, corpus, o));
  const std::string md = EvalResultMarkdown(r, corpus, o);
  WriteFileAtomically((fs::path(c.out) / "results.md").string(), md);
  WriteFileAtomically((fs::path(c.out) / "closure.svg").string(), EvalFigureSvg(r, inv));
  std::printf("%s", md.c_str());
  std::printf("eval: wrote results.json, results.md and closure.svg to %s (%d forests, %.0f s)\n",
              c.out.c_str(), r.forests_trained, r.seconds);
}

}  // namespace

Runner AddEvalCommand(CLI::App& app) {
  auto o = std::make_shared<EvalCliOptions>();
  CLI::App* cmd =
      app.add_subcommand("eval", "Reproduce the paper's comparison: leave-one-out synthesis and metrics");
  cmd->add_option("--corpus", o->corpus, "Corpus directory")->required();
  cmd->add_option("--out", o->out, "Output directory (results.json, results.md, closure.svg)")->required();
  cmd->add_option("--test", o->test, "Test sentences, spread evenly over the corpus")->capture_default_str();
  cmd->add_option("--setups", o->setups, "gt, xpost, x, ppost, conly, ridge")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--label-jitter-ms", o->jitter, "Sigma of the test labels' boundary noise, ms")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--future-ms", o->future, "Future extent of the context window (and S), ms")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--trees", o->trees, "Trees per forest")->capture_default_str();
  cmd->add_option("--threads", o->threads, "Training threads (0: all cores)")->capture_default_str();
  cmd->add_option("--seed", o->seed, "Seed of the label jitter")->capture_default_str();
  return [cmd, o] {
    if (cmd->parsed()) RunEval(*o);
  };
}

}  // namespace speechmesh::cli
