#include "core/eval/evaluation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <nlohmann/json.hpp>

#include "demo/corpus_synth.h"
#include "tests/test_util.h"

namespace speechmesh {
namespace {

using test::DefaultInventory;
using test::Ph;

LabelSequence Labels() {
  LabelSequence s;
  Micros t = 0;
  const char* names[] = {"sil", "m", "aa", "p", "iy", "t", "sil"};
  const Micros durs[] = {200000, 60000, 150000, 12000, 5000, 90000, 300000};
  for (int i = 0; i < 7; ++i) {
    s.labels.push_back({t, t + durs[i], Ph(names[i]), "", 0});
    t += durs[i];
  }
  return s;
}

TEST(Jitter, KeepsOrderEndsAndMinimumDurations) {
  const LabelSequence base = Labels();
  for (std::uint64_t seed = 1; seed <= 50; ++seed) {
    Rng rng(seed);
    const LabelSequence j = JitterLabels(base, 40.0, rng);
    ASSERT_EQ(j.labels.size(), base.labels.size());
    EXPECT_EQ(j.labels.front().start, base.labels.front().start);
    EXPECT_EQ(j.labels.back().end, base.labels.back().end);
    for (std::size_t i = 0; i < j.labels.size(); ++i) {
      EXPECT_EQ(j.labels[i].phone, base.labels[i].phone);
      EXPECT_GE(j.labels[i].end - j.labels[i].start, 10000) << "seed " << seed << " label " << i;
      if (i > 0) {
        EXPECT_EQ(j.labels[i].start, j.labels[i - 1].end);
      }
    }
  }
  Rng a(3), b(3), c(4);
  EXPECT_EQ(JitterLabels(base, 20.0, a).labels[2].start, JitterLabels(base, 20.0, b).labels[2].start);
  EXPECT_NE(JitterLabels(base, 20.0, a).labels[2].start, JitterLabels(base, 20.0, c).labels[2].start);
  Rng z(1);
  const LabelSequence none = JitterLabels(base, 0.0, z);
  for (std::size_t i = 0; i < base.labels.size(); ++i) EXPECT_EQ(none.labels[i].start, base.labels[i].start);
  // The boundaries move by about sigma.
  double sum = 0.0;
  int n = 0;
  for (std::uint64_t seed = 1; seed <= 200; ++seed) {
    Rng r(seed);
    const LabelSequence j = JitterLabels(base, 20.0, r);
    sum += std::pow(static_cast<double>(j.labels[2].start - base.labels[2].start) / 1000.0, 2);
    ++n;
  }
  EXPECT_NEAR(std::sqrt(sum / n), 20.0, 4.0);
}

// Two lip vertices: upper (0, 1, 0), lower (0, -1, 0); one parameter lowers the lower lip.
PcaModel TwoVertexPca() {
  Eigen::VectorXf mean(6);
  mean << 0, 1, 0, 0, -1, 0;
  Eigen::MatrixXf basis = Eigen::MatrixXf::Zero(6, 1);
  basis(4, 0) = -1.0f;
  return PcaModel(mean, basis, Eigen::VectorXd::Ones(1), 1.0);
}

TEST(Metrics, HandComputedValuesOnATinyFace) {
  const PcaModel pca = TwoVertexPca();
  MetricInput in{&pca, {0, 1}, {0, 1}, 50.0, 25.0};
  const int k = 21;  // 50 fps frames; 11 captured frames at 25 fps
  Tracks truth = Tracks::Zero(k, 1), pred = Tracks::Ones(k, 1);
  MeshSequence cap;
  cap.num_vertices = 2;
  cap.frames.resize(11, 6);
  for (int f = 0; f < 11; ++f) cap.frames.row(f) = pca.mean().transpose();
  LabelSequence labels;
  labels.labels = {
      {0, 100000, Ph("sil"), "", 0}, {100000, 140000, Ph("m"), "", 0}, {140000, 420000, Ph("aa"), "", 0}};
  SentenceMetrics m = ComputeMetrics(pred, truth, cap, labels, DefaultInventory(), in);
  EXPECT_NEAR(m.param_mse, 1.0, 1e-9);
  EXPECT_NEAR(m.lve, 1.0, 1e-6);      // the lower lip is 1 below the captured one, the upper exact
  EXPECT_NEAR(m.closure, 3.0, 1e-6);  // lips 2 apart, opened by 1 more, at the m's centre (120 ms)
  EXPECT_NEAR(m.jitter, 0.0, 1e-9);   // constant
  EXPECT_EQ(m.open_corr, 0.0);        // a constant has no correlation
  // A quadratic opening: second difference 0.02 on the lower lip, 0 on the upper: mean 0.01.
  for (int i = 0; i < k; ++i) pred(i, 0) = 0.01f * static_cast<float>(i * i);
  // The captured lower lip follows the same opening at the captured frames: correlation 1.
  for (int f = 0; f < 11; ++f) cap.frames(f, 4) = -1.0f - 0.01f * static_cast<float>(4 * f * f);
  m = ComputeMetrics(pred, truth, cap, labels, DefaultInventory(), in);
  EXPECT_NEAR(m.jitter, 0.01, 1e-6);
  EXPECT_NEAR(m.open_corr, 1.0, 1e-6);
  EXPECT_NEAR(m.lve, 0.0, 1e-5);
  LabelSequence no_bilabial;
  no_bilabial.labels = {{0, 420000, Ph("aa"), "", 0}};
  EXPECT_TRUE(std::isnan(ComputeMetrics(pred, truth, cap, no_bilabial, DefaultInventory(), in).closure));
}

TEST(Evaluation, LeaveOneOutOnATinyCorpus) {
  test::TempDir dir;
  DemoCorpusOptions d;
  d.out = dir / "c";
  d.sentences = 5;
  SynthesizeDemoCorpus(d, {});
  const Corpus c = Corpus::Open(d.out);
  EvalOptions o;
  o.test_sentences = 2;
  o.setups = {"gt", "xpost", "ppost", "conly"};
  o.jitter_ms = {0.0, 30.0};
  o.future_ms = {160.0, 40.0};
  o.train.forest.n_trees = 3;
  int calls = 0;
  const EvalResult r = Evaluate(c, DefaultInventory(), o, [&](int, int total) {
    ++calls;
    EXPECT_EQ(total, 2 * 2 * 3);
  });
  EXPECT_EQ(calls, 12);
  EXPECT_EQ(r.forests_trained, 12);
  ASSERT_EQ(r.test_names.size(), 2u);
  for (const auto& t : r.test_names) {
    const auto& used = r.trained_on.at(t);
    EXPECT_EQ(used.size(), 4u);
    EXPECT_EQ(std::count(used.begin(), used.end(), t), 0) << t;
  }
  EXPECT_EQ(ChooseTestSentences(5, 2), (std::vector<std::size_t>{1, 3}));
  EXPECT_NEAR(r.by_jitter.at("gt").at("0").at("param_mse").mean, 0.0, 1e-9);
  EXPECT_GT(r.by_jitter.at("xpost").at("0").at("param_mse").mean, 0.0);
  // conly does not use labels: jitter changes nothing.
  EXPECT_EQ(r.by_jitter.at("conly").at("0").at("param_mse").mean,
            r.by_jitter.at("conly").at("30").at("param_mse").mean);
  EXPECT_TRUE(r.by_future.at("xpost").count("40"));
  const auto j = nlohmann::json::parse(EvalResultJson(r, c, o));
  EXPECT_TRUE(j["setups"]["xpost"]["jitter_ms"]["30"].contains("lve_mm"));
  EXPECT_TRUE(j["future_ms"]["ppost"]["40"].contains("param_mse"));
  EXPECT_EQ(j["settings"]["test_sentences"].size(), 2u);
  const std::string md = EvalResultMarkdown(r, c, o);
  EXPECT_NE(md.find("| xpost |"), std::string::npos);
  EXPECT_NE(md.find("40 ms"), std::string::npos);
  const std::string svg = EvalFigureSvg(r, DefaultInventory());
  EXPECT_EQ(std::count(svg.begin(), svg.end(), '\n') > 5, true);
  EXPECT_NE(svg.find("<polyline"), std::string::npos);
  o.setups = {"nonsense"};
  EXPECT_THROW(Evaluate(c, DefaultInventory(), o), Error);
  // The command writes the three files.
  const std::string cmd = std::string(SPEECHMESH_BINARY) + " eval --corpus " + d.out + " --out " +
                          (dir / "ev") +
                          " --test 1 --trees 2 --setups gt,conly --label-jitter-ms 0 > /dev/null 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  const auto written = nlohmann::json::parse(test::ReadText(dir / "ev/results.json"));
  EXPECT_TRUE(written["setups"]["conly"]["jitter_ms"]["0"].contains("open_corr"));
  EXPECT_NE(test::ReadText(dir / "ev/results.md").find("| conly |"), std::string::npos);
  EXPECT_NE(test::ReadText(dir / "ev/closure.svg").find("<svg"), std::string::npos);
  EXPECT_NE(std::system((std::string(SPEECHMESH_BINARY) + " eval --corpus " + d.out + " --out " +
                         (dir / "ev2") + " --test 9 > /dev/null 2>&1")
                            .c_str()),
            0);
}

}  // namespace
}  // namespace speechmesh
