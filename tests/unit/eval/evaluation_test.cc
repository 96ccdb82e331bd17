#include "core/eval/evaluation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>
#include <numbers>

#include "core/model/model_io.h"
#include "demo/corpus_synth.h"
#include "recognizers/phone_recognizer.h"
#include "tests/support/test_util.h"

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

TEST(Metrics, ClosureHeldAndLateCountedByHand) {
  // 50 fps, an m over frames 10..16 (200-340 ms) and a p over 25..29 (500-600 ms: closure to 580 ms,
  // frames 25..28). Closed (<= 0.1) at frames 12..16 and 26..27; the threshold is inclusive.
  std::vector<double> opening(40, 1.0);
  for (int k = 12; k <= 16; ++k) opening[static_cast<std::size_t>(k)] = 0.05;
  opening[26] = 0.1;
  opening[27] = 0.0;
  LabelSequence labels;
  labels.labels = {{0, 200000, Ph("aa"), "", 0},
                   {200000, 340000, Ph("m"), "", 0},
                   {340000, 500000, Ph("aa"), "", 0},
                   {500000, 600000, Ph("p"), "", 0},
                   {600000, 800000, Ph("aa"), "", 0}};
  const ClosureMetrics m = MeasureClosure(opening, labels, DefaultInventory(), 0.1, 50.0);
  EXPECT_EQ(m.bilabials, 2);
  // Centres: the m's at 270 ms -> frame 14 (closed), the p's at 550 ms -> frame 28 (open).
  EXPECT_NEAR(m.closed_pct, 50.0, 1e-9);
  // The m holds 5 of its 7 frames, the p 2 of its 4.
  EXPECT_NEAR(m.closure_hold_pct, 100.0 * (5.0 / 7.0 + 2.0 / 4.0) / 2.0, 1e-9);
  // First closed frames: 12 (240 ms, 40 ms after the m's start) and 26 (520 ms, 20 ms after the p's).
  EXPECT_NEAR(m.closure_lag_ms, 30.0, 1e-9);
  // "m-a-m": the second m's closure is found after the first m ended, not in the first m's closure.
  std::vector<double> mam(40, 1.0);
  for (int k = 10; k <= 14; ++k) mam[static_cast<std::size_t>(k)] = 0.0;
  for (int k = 17; k <= 21; ++k) mam[static_cast<std::size_t>(k)] = 0.0;
  LabelSequence mam_labels;
  mam_labels.labels = {{0, 200000, Ph("aa"), "", 0},
                       {200000, 300000, Ph("m"), "", 0},
                       {300000, 340000, Ph("aa"), "", 0},
                       {340000, 440000, Ph("m"), "", 0},
                       {440000, 800000, Ph("aa"), "", 0}};
  const ClosureMetrics two = MeasureClosure(mam, mam_labels, DefaultInventory(), 0.1, 50.0);
  EXPECT_NEAR(two.closure_lag_ms, 0.0, 1e-9);  // both close at their first frame: 200 and 340 ms
  EXPECT_NEAR(two.closure_hold_pct, 100.0, 1e-9);
  // No bilabial: everything NaN.
  LabelSequence none;
  none.labels = {{0, 800000, Ph("aa"), "", 0}};
  const ClosureMetrics n = MeasureClosure(opening, none, DefaultInventory(), 0.1, 50.0);
  EXPECT_EQ(n.bilabials, 0);
  EXPECT_TRUE(std::isnan(n.closed_pct));
  EXPECT_TRUE(std::isnan(n.closure_lag_ms));
}

TEST(Metrics, CrossCorrelationLagAndLoudnessByHand) {
  // b is a copy of a, 3 frames (60 ms at 50 fps) late.
  std::vector<double> a(200), b(200);
  for (int k = 0; k < 200; ++k) a[static_cast<std::size_t>(k)] = std::sin(0.05 * k * k / 20.0);
  for (int k = 0; k < 200; ++k)
    b[static_cast<std::size_t>(k)] = k >= 3 ? a[static_cast<std::size_t>(k - 3)] : 0.0;
  EXPECT_DOUBLE_EQ(CrossCorrelationLagMs(a, b, 50.0), 60.0);
  EXPECT_DOUBLE_EQ(CrossCorrelationLagMs(b, a, 50.0), -60.0);
  EXPECT_DOUBLE_EQ(CrossCorrelationLagMs(a, a, 50.0), 0.0);
  // A 0.5-amplitude sine has RMS 0.5 / sqrt(2): -9.03 dB; silence is floored at -100 dB.
  std::vector<float> audio(16000, 0.0f);
  for (int i = 0; i < 8000; ++i)
    audio[static_cast<std::size_t>(i)] =
        0.5f * static_cast<float>(std::sin(2 * std::numbers::pi * 500.0 * i / 16000.0));
  const std::vector<double> db = LoudnessDb(audio, 16000, 50.0, 50);
  ASSERT_EQ(db.size(), 50u);
  EXPECT_NEAR(db[10], 20.0 * std::log10(0.5 / std::sqrt(2.0)), 0.01);
  EXPECT_DOUBLE_EQ(db[40], -100.0);
  EXPECT_NEAR(Pearson(std::vector<double>{1, 2, 3}, std::vector<double>{2, 4, 6}), 1.0, 1e-12);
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

// xrec and xrec-matched against an oracle "recogniser" that returns the corpus's own labels: the x model
// with those labels is xpost, and a model trained on them is the x model, so all three agree exactly. A
// recogniser that hears only silence puts no p/b/m anywhere: the lips are no longer shut at them. The
// model trained through feature_labels says so in its file. The command runs the real recogniser.
TEST(Evaluation, RecognisedLabelSetupsAgreeWithXpostUnderAnOracleRecogniser) {
  test::TempDir dir;
  DemoCorpusOptions d;
  d.out = dir / "c";
  d.sentences = 5;
  SynthesizeDemoCorpus(d, {});
  const Corpus c = Corpus::Open(d.out);
  EvalOptions o;
  o.test_sentences = 2;
  o.setups = {"gt", "xpost", "xrec", "xrec-matched"};
  o.jitter_ms = {0.0};
  o.train.forest.n_trees = 3;
  EXPECT_THROW(Evaluate(c, DefaultInventory(), o), Error) << "xrec without a recogniser";
  int calls = 0;
  o.recognize = [&](std::size_t i, std::span<const float> audio) {
    ++calls;
    const CorpusSentence s = c.Load(i, DefaultInventory(), 16000);
    EXPECT_EQ(audio.size(), s.audio.samples.size());
    return s.labels;
  };
  const EvalResult r = Evaluate(c, DefaultInventory(), o);
  EXPECT_EQ(r.forests_trained, 2 * 2);
  EXPECT_EQ(calls, 2 * (4 + 1)) << "each model's training sentences and each test sentence";
  for (const char* metric : {"param_mse", "lve_mm", "closed_pct", "closure_mm"}) {
    const double xpost = r.by_jitter.at("xpost").at("0").at(metric).mean;
    EXPECT_EQ(r.by_jitter.at("xrec").at("0").at(metric).mean, xpost) << metric;
    EXPECT_EQ(r.by_jitter.at("xrec-matched").at("0").at(metric).mean, xpost) << metric;
  }
  EXPECT_NE(EvalResultMarkdown(r, c, o).find("| xrec-matched |"), std::string::npos);
  // Deaf: silence throughout.
  o.setups = {"gt", "xpost", "xrec"};
  o.recognize = [&](std::size_t i, std::span<const float>) {
    LabelSequence l = c.Load(i, DefaultInventory(), 16000).labels;
    for (auto& x : l.labels) x.phone = DefaultInventory().silence();
    return l;
  };
  const EvalResult deaf = Evaluate(c, DefaultInventory(), o);
  EXPECT_EQ(deaf.by_jitter.at("xpost").at("0").at("closed_pct").mean, 100.0);
  EXPECT_LT(deaf.by_jitter.at("xrec").at("0").at("closed_pct").mean, 100.0);
  EXPECT_GT(deaf.by_jitter.at("xrec").at("0").at("lve_mm").mean,
            deaf.by_jitter.at("xpost").at("0").at("lve_mm").mean);
  // A model trained on provided labels records it, through its file.
  TrainOptions t;
  t.forest.n_trees = 2;
  t.feature_labels = [&](std::size_t i, std::span<const float>) {
    return c.Load(i, DefaultInventory(), 16000).labels;
  };
  SaveModel(dir / "m.smm", TrainFaceModel(c, DefaultInventory(), t));
  EXPECT_EQ(LoadModel(dir / "m.smm").label_source, "recognized");
  t.feature_labels = nullptr;
  SaveModel(dir / "ref.smm", TrainFaceModel(c, DefaultInventory(), t));
  EXPECT_EQ(LoadModel(dir / "ref.smm").label_source, "reference");
  // The command with the real recogniser (PocketSphinx on the demo voice).
  if (std::filesystem::exists(RecognizerConfig{}.hmm)) {
    const std::string cmd = std::string(SPEECHMESH_BINARY) + " eval --corpus " + d.out + " --out " +
                            (dir / "ev") +
                            " --test 1 --trees 2 --setups gt,conly,xrec,xrec-matched --label-jitter-ms 0 > " +
                            (dir / "ev.log") + " 2>&1";
    ASSERT_EQ(std::system(cmd.c_str()), 0) << test::ReadText(dir / "ev.log");
    const auto written = nlohmann::json::parse(test::ReadText(dir / "ev/results.json"));
    EXPECT_TRUE(written["setups"]["xrec-matched"]["jitter_ms"]["0"].contains("lve_mm"));
    const std::string train = std::string(SPEECHMESH_BINARY) + " train --corpus " + d.out +
                              " --trees 2 --recognized-labels --out " + (dir / "rec.smm") +
                              " > /dev/null 2>&1";
    ASSERT_EQ(std::system(train.c_str()), 0);
    EXPECT_EQ(LoadModel(dir / "rec.smm").label_source, "recognized");
    const std::string s1 = d.out + "/" + c.manifest().sentences[0].audio;
    const std::string synth = std::string(SPEECHMESH_BINARY) + " synth --model " + (dir / "rec.smm") +
                              " --audio " + s1 + " --recognize --out " + (dir / "s.csv") + " > " +
                              (dir / "synth.log") + " 2>&1";
    ASSERT_EQ(std::system(synth.c_str()), 0) << test::ReadText(dir / "synth.log");
    EXPECT_NE(test::ReadText(dir / "synth.log").find("recognised phone segments"), std::string::npos);
  }
}

TEST(Evaluation, LeaveVoiceOutHoldsOutTheVoiceAndTheTestTextsInEveryVoice) {
  test::TempDir dir;
  DemoCorpusOptions d;
  d.out = dir / "c";
  d.sentences = 4;
  d.voices = "espeak:en-us,flite:slt,flite:rms";
  SynthesizeDemoCorpus(d, {});
  const Corpus c = Corpus::Open(d.out);
  EvalOptions o;
  o.test_sentences = 1;
  o.setups = {"gt", "xpost", "conly"};
  o.train.forest.n_trees = 3;
  o.test_gain_db = -10.0;
  const VoiceEvalResult r = EvaluateVoices(c, DefaultInventory(), o, {"flite:slt"});
  EXPECT_EQ(r.voices, (std::vector<std::string>{"espeak:en-us", "flite:slt", "flite:rms"}));
  ASSERT_EQ(r.test_texts.size(), 1u);
  EXPECT_EQ(r.forests_trained, 2);  // x and c for the one test voice
  // Trained on the other two voices, without the test text: 2 voices x 3 texts.
  const auto& used = r.trained_on.at("flite:slt");
  EXPECT_EQ(used.size(), 6u);
  for (const auto& n : used) {
    EXPECT_EQ(n.find("flite-slt"), std::string::npos) << n;
    EXPECT_NE(c.manifest().sentences[c.IndexOf(n)].text, r.test_texts.front()) << n;
  }
  const auto& g = r.by_voice.at("flite:slt");
  EXPECT_EQ(g.at("xpost").at("held_out_voice").at("lve_mm").n, 1);   // the test text in slt
  EXPECT_EQ(g.at("xpost").at("training_voices").at("lve_mm").n, 2);  // and in the two others
  EXPECT_NEAR(g.at("gt").at("held_out_voice").at("param_mse").mean, 0.0, 1e-9);
  EXPECT_GT(g.at("xpost").at("held_out_voice").at("lve_mm").mean,
            g.at("gt").at("held_out_voice").at("lve_mm").mean);
  const std::string md = VoiceEvalMarkdown(r, c, o);
  EXPECT_NE(md.find("| flite:slt | xpost |"), std::string::npos);
  EXPECT_NE(md.find("gain -10 dB"), std::string::npos);
  const auto j = nlohmann::json::parse(VoiceEvalJson(r, c, o));
  EXPECT_TRUE(j["by_voice"]["flite:slt"]["conly"]["held_out_voice"].contains("lve_mm"));
  EXPECT_NE(test::ErrorOf([&] {
              EvaluateVoices(c, DefaultInventory(), o, {"flite:awb"});
            }).find("no voice 'flite:awb'"),
            std::string::npos);
  o.setups = {"xzero"};
  EXPECT_NE(
      test::ErrorOf([&] { EvaluateVoices(c, DefaultInventory(), o, {}); }).find("not evaluated per voice"),
      std::string::npos);
  // A corpus of one voice cannot be split by voice.
  DemoCorpusOptions one;
  one.out = dir / "one";
  one.sentences = 2;
  SynthesizeDemoCorpus(one, {});
  o.setups = {"gt"};
  EXPECT_NE(test::ErrorOf([&] {
              EvaluateVoices(Corpus::Open(one.out), DefaultInventory(), o, {});
            }).find("leave-voice-out needs two or more"),
            std::string::npos);
}

TEST(Evaluation, DegradedAudioIsGainedAndNoisyAsAsked) {
  std::vector<float> x(16000, 0.5f);
  DegradeAudio(&x, -20.0, -std::numeric_limits<double>::infinity(), 1);
  EXPECT_FLOAT_EQ(x[100], 0.05f);
  std::vector<float> z(64000, 0.0f);
  DegradeAudio(&z, 0.0, -40.0, 2);
  double e = 0.0;
  for (float v : z) e += static_cast<double>(v) * v;
  EXPECT_NEAR(10.0 * std::log10(e / static_cast<double>(z.size())), -40.0, 0.2);
}

}  // namespace
}  // namespace speechmesh
