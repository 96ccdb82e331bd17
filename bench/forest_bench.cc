// The forest against scikit-learn on the same features: builds X (235 = 15 x 13 MFCC context + 40 SPV) and
// Y (17 PCA parameters) at 50 fps from a corpus, holds out the last sentences, trains our forest (100 trees,
// max_features 1/3, 2 threads), and measures training time, held-out MSE, single-frame prediction latency
// (median, p99) and batch throughput. With --export DIR it also writes the matrices as .npy for
// bench/sklearn_forest.py; bench/forest_vs_sklearn.sh runs both and prints the ratios. In the same run it
// trains once by the exact split search (forest.max_bins 0, the reference: --exact-repeats 0 skips it).
// --min-leaf N and --max-depth D set those forest options (forest size against error, docs/performance.md).
// --memory-rows N measures the training's memory on N rows drawn from the corpus's (each value jittered,
// so that they are distinct): the peak resident growth of one tree on one thread and of two trees on two
// threads, each in a child process, for the histogram and the exact search.
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "core/face/corpus.h"
#include "core/face/mesh.h"
#include "core/face/pca.h"
#include "core/face/visual.h"
#include "core/model/model_io.h"
#include "core/model/regressor.h"
#include "core/speech/features.h"
#include "platform/thread_pool.h"

using namespace speechmesh;

namespace {

void Append(FeatureMatrix* m, const FeatureMatrix& rows) {
  const Eigen::Index at = m->rows();
  m->conservativeResize(at + rows.rows(), rows.cols());
  m->bottomRows(rows.rows()) = rows;
}

void Save(const std::string& path, const FeatureMatrix& m) {
  const std::int64_t shape[] = {m.rows(), m.cols()};
  WriteNpy(path, shape, {m.data(), static_cast<std::size_t>(m.size())});
}

double Seconds(std::chrono::steady_clock::time_point a) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - a).count();
}

// The peak resident size of a child process running `work`, in MB (the parent's pages it inherits count
// too: subtract an idle child's).
template <class Work>
double ChildPeakMb(Work work) {
  const pid_t pid = fork();
  if (pid == 0) {
    work();
    _exit(0);
  }
  int status = 0;
  rusage ru{};
  wait4(pid, &status, 0, &ru);
  return static_cast<double>(ru.ru_maxrss) / 1024.0;  // kB
}

void MeasureMemory(const FeatureMatrix& xtr, const FeatureMatrix& ytr, Eigen::Index rows) {
  std::mt19937 rng(11);
  std::uniform_int_distribution<Eigen::Index> pick(0, xtr.rows() - 1);
  std::normal_distribution<float> jitter(0.0f, 1.0f);
  const Eigen::VectorXf sd =
      ((xtr.rowwise() - xtr.colwise().mean()).colwise().squaredNorm() / static_cast<float>(xtr.rows()))
          .cwiseSqrt()
          .transpose();
  FeatureMatrix x(rows, xtr.cols()), y(rows, ytr.cols());
  for (Eigen::Index r = 0; r < rows; ++r) {
    const Eigen::Index from = pick(rng);
    for (Eigen::Index c = 0; c < x.cols(); ++c) x(r, c) = xtr(from, c) + 0.01f * sd(c) * jitter(rng);
    y.row(r) = ytr.row(from);
  }
  const double idle = ChildPeakMb([] {});
  for (int max_bins : {ForestOptions{}.max_bins, 0}) {
    auto train = [&](int trees) {
      return ChildPeakMb([&] {
               ForestOptions o;
               o.n_trees = trees;
               o.max_bins = max_bins;
               RandomForest::Train(x, y, o, {}, ThreadPoolFor(trees));
             }) -
             idle;
    };
    const double one = train(1), two = train(2);
    std::printf(
        "memory, %s search, %ld rows x %ld features: one tree on one thread +%.0f MB, two trees on two "
        "threads +%.0f MB: %.0f MB more per thread and tree\n",
        max_bins > 0 ? "histogram" : "exact", static_cast<long>(rows), static_cast<long>(x.cols()), one, two,
        two - one);
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::string corpus_dir = "demo-out/corpus", export_dir, model_path;
  int test_sentences = 4, repeats = 3, trees = 100, exact_repeats = 1, max_bins = ForestOptions{}.max_bins;
  int min_leaf = ForestOptions{}.min_samples_leaf, max_depth = ForestOptions{}.max_depth;
  long memory_rows = 0;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--corpus") corpus_dir = argv[i + 1];
    if (a == "--export") export_dir = argv[i + 1];
    if (a == "--test") test_sentences = std::stoi(argv[i + 1]);
    if (a == "--repeats") repeats = std::stoi(argv[i + 1]);
    if (a == "--trees") trees = std::stoi(argv[i + 1]);
    if (a == "--model") model_path = argv[i + 1];  // predict with this model's forest: no training
    if (a == "--exact-repeats") exact_repeats = std::stoi(argv[i + 1]);
    if (a == "--memory-rows") memory_rows = std::stol(argv[i + 1]);
    if (a == "--max-bins") max_bins = std::stoi(argv[i + 1]);    // the histogram search's bins a feature
    if (a == "--min-leaf") min_leaf = std::stoi(argv[i + 1]);    // forest.min_samples_leaf (train --min-leaf)
    if (a == "--max-depth") max_depth = std::stoi(argv[i + 1]);  // forest.max_depth (0: unlimited)
  }
  const std::string cfg = SPEECHMESH_CONFIG_DIR;
  const PhonemeInventory inv = PhonemeInventory::Load(cfg + "/phonemes.toml", cfg + "/phone-maps");
  const Corpus corpus = Corpus::Open(corpus_dir);
  std::vector<CorpusSentence> sents;
  for (std::size_t i = 0; i < corpus.size(); ++i) sents.push_back(corpus.Load(i, inv, 16000));
  FeatureMatrix all_frames(0, 3 * corpus.num_vertices());
  for (const auto& s : sents) Append(&all_frames, s.mesh.frames);
  const PcaModel pca = PcaModel::Fit(all_frames, {});
  FeatureConfig fc;
  FeatureMatrix xtr(0, FeatureDim(fc, inv.size())), ytr(0, 17), xte(0, xtr.cols()), yte(0, 17);
  for (std::size_t i = 0; i < sents.size(); ++i) {
    const FeatureMatrix x = ComputeFeatures(sents[i].audio.samples, &sents[i].labels, fc, inv);
    const FeatureMatrix y =
        UpsampleSentence(sents[i], pca.Project(sents[i].mesh.frames), 50.0, static_cast<int>(x.rows()));
    const bool test = i + static_cast<std::size_t>(test_sentences) >= sents.size();
    Append(test ? &xte : &xtr, x);
    Append(test ? &yte : &ytr, y);
  }
  std::printf("data: %ld training frames, %ld held-out frames, %ld features, %ld outputs\n",
              static_cast<long>(xtr.rows()), static_cast<long>(xte.rows()), static_cast<long>(xtr.cols()),
              static_cast<long>(ytr.cols()));
  if (!export_dir.empty()) {
    std::filesystem::create_directories(export_dir);
    Save(export_dir + "/x_train.npy", xtr);
    Save(export_dir + "/y_train.npy", ytr);
    Save(export_dir + "/x_test.npy", xte);
    Save(export_dir + "/y_test.npy", yte);
  }
  if (memory_rows > 0) {
    MeasureMemory(xtr, ytr, memory_rows);
    return 0;
  }
  ForestOptions o;
  o.n_trees = trees;
  o.max_bins = max_bins;
  o.min_samples_leaf = min_leaf;
  o.max_depth = max_depth;
  std::vector<double> times;
  RandomForest forest = RandomForest::Train(xtr.topRows(10), ytr.topRows(10), ForestOptions{.n_trees = 1});
  // Each repeat its own seed (1, 2, ...): the held-out MSE is the mean over those forests, so that one
  // lucky or unlucky seed does not decide the comparison.
  double mse = 0.0;
  FaceModel loaded;
  if (!model_path.empty()) {
    loaded = LoadModel(model_path);
    const auto* f = dynamic_cast<const RandomForest*>(loaded.regressor.get());
    if (f == nullptr || f->input_dim() != xte.cols()) {
      std::fprintf(stderr, "forest_bench: '%s' holds no forest of %ld inputs\n", model_path.c_str(),
                   static_cast<long>(xte.cols()));
      return 1;
    }
    forest = *f;
    trees = forest.n_trees();
    repeats = 0;
    exact_repeats = 0;
    times.push_back(0.0);
    std::printf("forest of '%s' (trained on its own corpus: the held-out MSE below is not held out)\n",
                model_path.c_str());
  }
  for (int r = 0; r < repeats; ++r) {
    o.seed = static_cast<std::uint64_t>(r + 1);
    const auto t0 = std::chrono::steady_clock::now();
    forest = RandomForest::Train(xtr, ytr, o, {}, ThreadPoolFor(2));
    times.push_back(Seconds(t0));
    mse += (forest.PredictBatch(xte) - yte).rowwise().squaredNorm().mean() / repeats;
  }
  std::sort(times.begin(), times.end());
  // The exact split search, the reference, in the same run: its training time and held-out MSE.
  std::vector<double> exact_times;
  double exact_search_mse = 0.0;
  for (int r = 0; r < exact_repeats; ++r) {
    ForestOptions e = o;
    e.seed = static_cast<std::uint64_t>(r + 1);
    e.max_bins = 0;
    const auto t0 = std::chrono::steady_clock::now();
    const RandomForest exact = RandomForest::Train(xtr, ytr, e, {}, ThreadPoolFor(2));
    exact_times.push_back(Seconds(t0));
    exact_search_mse += (exact.PredictBatch(xte) - yte).rowwise().squaredNorm().mean() / exact_repeats;
  }
  std::sort(exact_times.begin(), exact_times.end());
  // Single-frame latency over every held-out frame, repeated: the packed layout Predict() uses, and in
  // the same run the exact node walk (RandomForest's flat node array) as the baseline.
  // In the frames' order (a stream's frames one after another, as one talker) or shuffled (as many
  // streams take turns: each frame's path is cold).
  std::vector<Eigen::Index> order(static_cast<std::size_t>(xte.rows()));
  std::iota(order.begin(), order.end(), 0);
  enum class Walk { kExact, kPacked };
  auto one_frame = [&](Walk walk, bool shuffled) {
    std::vector<double> lat;
    std::vector<float> out(17);
    std::mt19937 rng(7);
    for (int rep = 0; rep < 5; ++rep) {
      if (shuffled) std::shuffle(order.begin(), order.end(), rng);
      for (Eigen::Index i : order) {
        const std::span<const float> xi(xte.row(i).data(), static_cast<std::size_t>(xte.cols()));
        const auto t0 = std::chrono::steady_clock::now();
        if (walk == Walk::kExact) {
          forest.PredictExact(xi, out);
        } else {
          forest.Predict(xi, out);
        }
        lat.push_back(Seconds(t0) * 1e6);
      }
    }
    std::sort(lat.begin(), lat.end());
    return std::pair{lat[lat.size() / 2], lat[lat.size() * 99 / 100]};
  };
  // The mean path length: nodes tested per tree and frame.
  double steps = 0.0;
  for (Eigen::Index i = 0; i < xte.rows(); ++i) {
    for (std::int32_t root : forest.roots()) {
      const RandomForest::Node* nd = &forest.nodes()[static_cast<std::size_t>(root)];
      while (nd->feature >= 0) {
        nd = &forest.nodes()[static_cast<std::size_t>(xte(i, nd->feature) <= nd->threshold ? nd->left
                                                                                           : nd->right)];
        steps += 1.0;
      }
    }
  }
  std::printf("mean path: %.1f tests per tree and frame\n",
              steps / static_cast<double>(xte.rows() * forest.n_trees()));
  const auto [exact50, exact99] = one_frame(Walk::kExact, false);
  const auto [one50, one99] = one_frame(Walk::kPacked, false);
  const auto [exact_cold50, exact_cold99] = one_frame(Walk::kExact, true);
  const auto [cold50, cold99] = one_frame(Walk::kPacked, true);
  auto t0 = std::chrono::steady_clock::now();
  FeatureMatrix batch;
  for (int rep = 0; rep < 5; ++rep) batch = forest.PredictBatch(xte);
  const double per_frame_batch = Seconds(t0) / (5.0 * static_cast<double>(xte.rows())) * 1e6;
  t0 = std::chrono::steady_clock::now();
  FeatureMatrix exact_batch(xte.rows(), 17);
  for (int rep = 0; rep < 5; ++rep) {
    for (Eigen::Index i = 0; i < xte.rows(); ++i) {
      forest.PredictExact({xte.row(i).data(), static_cast<std::size_t>(xte.cols())},
                          {exact_batch.row(i).data(), 17});
    }
  }
  const double per_frame_exact = Seconds(t0) / (5.0 * static_cast<double>(xte.rows())) * 1e6;
  const double exact_mse = (exact_batch - yte).rowwise().squaredNorm().mean();
  const double packed_mse = (batch - yte).rowwise().squaredNorm().mean();
  const float max_diff = (batch - exact_batch).cwiseAbs().maxCoeff();
  std::printf(
      "speechmesh forest: %d trees, %zu nodes, training %.2f s (median of %d, 2 threads), held-out MSE "
      "%.4f (mean over seeds 1..%d)\n",
      trees, forest.nodes().size(), times[times.size() / 2], repeats, mse, repeats);
  if (!exact_times.empty()) {
    std::printf(
        "exact split search (the reference, forest.max_bins 0): training %.2f s (median of %d), held-out MSE "
        "%.4f (mean over seeds 1..%d); histograms / exact: training time %.2f, MSE %.3f\n",
        exact_times[exact_times.size() / 2], exact_repeats, exact_search_mse, exact_repeats,
        times[times.size() / 2] / exact_times[exact_times.size() / 2], mse / exact_search_mse);
  }
  {
    std::ifstream smaps("/proc/self/smaps_rollup");
    for (std::string line; std::getline(smaps, line);) {
      if (line.rfind("AnonHugePages:", 0) == 0) std::printf("huge pages in use: %s\n", line.c_str() + 14);
    }
  }
  std::printf("leaves: %zu, %zu distinct values\n", forest.packed()->leaves(),
              forest.packed()->distinct_leaf_values());
  std::printf("memory: exact nodes and leaves %.1f MB, packed %.1f MB\n",
              static_cast<double>(forest.nodes().size() * sizeof(RandomForest::Node) +
                                  forest.leaf_values().size() * sizeof(float)) /
                  1e6,
              static_cast<double>(forest.packed()->bytes()) / 1e6);
  std::printf(
      "speechmesh predict, packed: one frame median %.2f us, p99 %.2f us; batch %.2f us/frame (%.0f "
      "frames/s)\n",
      one50, one99, per_frame_batch, 1e6 / per_frame_batch);
  std::printf(
      "speechmesh predict, exact (baseline): one frame median %.2f us, p99 %.2f us; batch %.2f us/frame\n",
      exact50, exact99, per_frame_exact);
  std::printf(
      "frames shuffled (many streams): one frame median packed %.2f us (p99 %.2f), exact %.2f us (p99 %.2f): "
      "%.3f\n",
      cold50, cold99, exact_cold50, exact_cold99, cold50 / exact_cold50);
  std::printf(
      "packed / exact: one frame %.3f, batch %.3f; largest difference %.2e, held-out MSE of the last forest "
      "%.6f packed vs %.6f exact\n",
      one50 / exact50, per_frame_batch / per_frame_exact, static_cast<double>(max_diff), packed_mse,
      exact_mse);
  std::printf(
      "RESULT ours_train_s=%.4f ours_mse=%.6f ours_one_median_us=%.3f ours_one_p99_us=%.3f "
      "ours_batch_us=%.3f exact_one_median_us=%.3f exact_batch_us=%.3f\n",
      times[times.size() / 2], mse, one50, one99, per_frame_batch, exact50, per_frame_exact);
  return 0;
}
