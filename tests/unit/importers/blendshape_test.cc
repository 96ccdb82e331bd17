// Blendshape corpora and models: a channels corpus read and checked, a Live Link Face take
// imported, and a model trained on the demo's ARKit corpus whose jawOpen and mouthClose close the lips at
// p, b and m.
#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>

#include "core/eval/evaluation.h"
#include "core/face/corpus.h"
#include "core/face/mouth_channels.h"
#include "core/model/face_model.h"
#include "core/model/model_io.h"
#include "core/speech/audio.h"
#include "demo/arkit_rig.h"
#include "demo/corpus_synth.h"
#include "importers/livelink.h"
#include "platform/thread_pool.h"
#include "tests/support/test_util.h"

namespace speechmesh {
namespace {

LabelSequence OneSecondOfLabels() {
  LabelSequence l;
  l.labels = {{0, 300000, test::Ph("sil"), "", 0},
              {300000, 600000, test::Ph("m"), "", 0},
              {600000, 1000000, test::Ph("aa"), "", 0}};
  return l;
}

TEST(ChannelsCorpus, ReadsBackItsWeightsAndInfoNamesMisspeltChannelsAndValuesOutOfRange) {
  test::TempDir dir;
  CorpusManifest m;
  m.name = "weights";
  m.SetChannels({"jawOpen", "mouthClose", "MouthPucker", "HeadYaw", "myRigSmirk"}, "test");
  EXPECT_EQ(m.landmarks.upper_lip, 0);
  EXPECT_EQ(m.landmarks.lower_lip, 1);
  CorpusWriter w = CorpusWriter::Channels(dir / "c", m);
  FeatureMatrix weights(25, 5);
  for (int f = 0; f < 25; ++f) {
    weights.row(f) << 0.04f * f, 0.02f * f, 0.5f, -0.5f, 3.0f;  // a custom channel's range is its own
  }
  weights(7, 0) = 1.25f;  // jawOpen above 1
  weights(9, 3) = -1.5f;  // a rotation below -1
  w.AddSentence("s1", std::vector<float>(16000, 0.1f), 16000, OneSecondOfLabels(), test::DefaultInventory(),
                ChannelFramesAsPoints(weights));

  const Corpus c = Corpus::Open(dir / "c");
  ASSERT_TRUE(c.manifest().is_channels());
  EXPECT_EQ(c.manifest().channels, m.channels);
  EXPECT_EQ(c.num_vertices(), 5);
  const MeshSequence seq = c.LoadFrames(0);
  ASSERT_EQ(seq.frames.rows(), 25);
  ASSERT_EQ(seq.frames.cols(), 15);
  for (int f = 0; f < 25; ++f) {
    for (int k = 0; k < 5; ++k) {
      EXPECT_EQ(seq.frames(f, 3 * k), weights(f, k));  // the weight is the point's x
      EXPECT_EQ(seq.frames(f, 3 * k + 1), 0.0f);
      EXPECT_EQ(seq.frames(f, 3 * k + 2), 0.0f);
    }
  }
  const std::vector<int> mouth = c.MouthRegion();
  EXPECT_EQ(mouth, (std::vector<int>{0, 1, 2}));  // jaw* and mouth*

  const CorpusReport r = c.Check(test::DefaultInventory());
  std::vector<std::string> problems;
  for (const auto& p : r.problems) problems.push_back(p.ToString());
  ASSERT_EQ(problems.size(), 3u) << ::testing::PrintToString(problems);
  EXPECT_NE(problems[0].find("'MouthPucker' is not spelled as ARKit spells it: 'mouthPucker'"),
            std::string::npos)
      << problems[0];
  EXPECT_NE(problems[1].find("channel 'jawOpen' is 1.25 at frame 7, above 1"), std::string::npos)
      << problems[1];
  EXPECT_NE(problems[2].find("channel 'HeadYaw' is -1.5 at frame 9, below -1"), std::string::npos)
      << problems[2];
  EXPECT_NE(problems[1].find("sentence 's1'"), std::string::npos);

  // A manifest whose lip channel is not among its channels, and frames of the wrong width.
  CorpusManifest bad;
  bad.lip_close = "mouthShut";
  EXPECT_NE(test::ErrorOf([&] {
              bad.SetChannels({"jawOpen", "mouthClose"}, "m.toml");
            }).find("m.toml: the lip channel lip_close = 'mouthShut' is not among the channels"),
            std::string::npos);
  const std::int64_t shape[] = {4, 3};
  const std::vector<float> zeros(12, 0.0f);
  WriteNpy(dir / "narrow.npy", shape, zeros);
  EXPECT_NE(test::ErrorOf([&] {
              ReadChannelFrames(dir / "narrow.npy", m.channels, "s9");
            }).find("shape (4, 3), the corpus has 5 channels"),
            std::string::npos);
}

// A take in Live Link Face's layout: the 52 capitalised names and 9 rotations; `skip` a frame the app
// dropped (its timecode absent).
std::string TakeCsv(int frames, int skip, const std::function<float(int frame, int column)>& value) {
  std::string out = "Timecode,BlendShapeCount";
  for (std::string_view n : ArkitBlendshapeNames()) {
    std::string cap(n);
    cap[0] = static_cast<char>(std::toupper(static_cast<unsigned char>(cap[0])));
    out += "," + cap;
  }
  for (const char* r : {"HeadYaw", "HeadPitch", "HeadRoll", "LeftEyeYaw", "LeftEyePitch", "LeftEyeRoll",
                        "RightEyeYaw", "RightEyePitch", "RightEyeRoll"}) {
    out += ",";
    out += r;
  }
  out += "\n";
  for (int f = 0; f < frames; ++f) {
    if (f == skip) continue;
    char tc[64];
    std::snprintf(tc, sizeof(tc), "10:20:30:%02d.000,61", f);  // 60 fps, all in one second
    out += tc;
    for (int c = 0; c < 61; ++c) {
      char v[32];
      std::snprintf(v, sizeof(v), ",%.6f", static_cast<double>(value(f, c)));
      out += v;
    }
    out += "\n";
  }
  return out;
}

TEST(LiveLinkImport, ATakeBecomesAChannelsSentenceOnItsOwnGridWithTheDroppedFrameInterpolated) {
  test::TempDir dir;
  const auto value = [](int f, int c) { return c < 52 ? 0.01f * static_cast<float>((f + c) % 90) : 0.1f; };
  test::WriteText(dir / "take.csv", TakeCsv(60, 17, value));
  WriteWavFile(dir / "take.wav", std::vector<float>(16000, 0.05f), 16000);  // 1 s: 60 frames at 60 fps
  test::WriteText(dir / "take.lab", "0.0 0.3 sil\n0.3 0.6 m\n0.6 1.0 aa\n");
  LiveLinkImportOptions o;
  o.corpus = dir / "c";
  o.csv = dir / "take.csv";
  o.audio = dir / "take.wav";
  o.labels = dir / "take.lab";
  const LiveLinkImportResult r = ImportLiveLinkTake(o);
  EXPECT_EQ(r.name, "take");
  EXPECT_DOUBLE_EQ(r.fps, 60.0);
  EXPECT_EQ(r.frames, 60);
  EXPECT_EQ(r.channels, 52);  // rotations dropped
  EXPECT_EQ(r.filled, 1);

  const Corpus c = Corpus::Open(o.corpus);
  EXPECT_DOUBLE_EQ(c.manifest().mesh_fps, 60.0);
  EXPECT_EQ(c.manifest().channels[17], "jawOpen");  // ARKit's spelling
  const FeatureMatrix w = PointsAsChannelFrames(c.LoadFrames(0).frames);
  ASSERT_EQ(w.rows(), 60);
  ASSERT_EQ(w.cols(), 52);
  for (int f = 0; f < 60; ++f) {
    for (int k = 0; k < 52; ++k) {
      // Frame 17 was dropped: the mean of 16 and 18 (as printed, 6 decimals).
      const double want = f == 17 ? 0.5 * (value(16, k) + value(18, k)) : value(f, k);
      ASSERT_NEAR(w(f, k), want, 2e-6) << "frame " << f << " channel " << k;
    }
  }
  EXPECT_TRUE(c.Check(test::DefaultInventory()).problems.empty());

  // Kept rotations make a second corpus of 61 channels; a take of the other kind is refused by name.
  LiveLinkImportOptions rot = o;
  rot.corpus = dir / "rot";
  rot.rotations = true;
  EXPECT_EQ(ImportLiveLinkTake(rot).channels, 61);
  EXPECT_EQ(Corpus::Open(rot.corpus).manifest().channels.back(), "RightEyeRoll");
  LiveLinkImportOptions again = o;
  again.name = "take2";
  again.rotations = true;
  EXPECT_NE(test::ErrorOf([&] { ImportLiveLinkTake(again); }).find("its 61 channels are not corpus"),
            std::string::npos);
  again.rotations = false;
  test::WriteText(dir / "take30.csv", TakeCsv(30, -1, value));
  again.csv = dir / "take30.csv";
  again.fps = 30.0;
  const std::string e = test::ErrorOf([&] { ImportLiveLinkTake(again); });
  EXPECT_NE(e.find("is at 60"), std::string::npos) << e;
}

TEST(MouthShape, ArkitWeightsReadBackTheShapeTheyWereMadeFrom) {
  // The inverse (core/face/mouth_channels.h): o = j - mouthClose + mouthLowerDown, r = funnel + pucker.
  const auto arkit = AvatarChannels({}, ChannelSet::kArkit);
  std::vector<float> w(arkit.size());
  for (double o : {0.0, 0.3, 1.0})
    for (double j : {0.0, 0.5, 1.0})
      for (double r : {0.0, 0.4})
        for (double s : {0.0, 0.7}) {
          ShapeWeights(ChannelSet::kArkit, {o, j, r, s}, w);
          const MouthShape back = MouthShapeOfArkit(arkit, w);
          EXPECT_NEAR(back.open, o, 1e-6);
          EXPECT_NEAR(back.jaw, j, 1e-6);
          EXPECT_NEAR(back.round, r, 1e-6);
          EXPECT_NEAR(back.stretch, s, 1e-6);
        }
  // A blendshape model's VRM: its ARKit weights read back, then VRM's formula. Wide open, not rounded:
  // A = o (1 - r)(1 - s) = 0.8; closed with the jaw open (mouthClose = jawOpen): all 0.
  const std::vector<std::string> names = {"jawOpen", "mouthClose", "eyeBlinkLeft"};
  std::vector<float> vrm(5);
  BlendshapeAvatarWeights(ChannelSet::kVrm, names, std::vector<float>{0.8f, 0.0f, 1.0f}, vrm);
  EXPECT_NEAR(vrm[0], 0.8, 1e-6);
  BlendshapeAvatarWeights(ChannelSet::kVrm, names, std::vector<float>{0.8f, 0.8f, 1.0f}, vrm);
  for (float v : vrm) EXPECT_NEAR(v, 0.0, 1e-6);
  EXPECT_EQ(AvatarChannels(names, ChannelSet::kArkit), names);  // its own ARKit channels
}

TEST(MetaVisemes, HandComputedFromTheMouthsShapeAndThePhonemeAtTheFrame) {
  const auto names = ChannelNames(ChannelSet::kMeta);
  ASSERT_EQ(names.size(), 15u);
  const auto at = [&](const std::vector<float>& w, std::string_view n) {
    return w[static_cast<std::size_t>(std::find(names.begin(), names.end(), n) - names.begin())];
  };
  std::vector<float> w(15);
  // Wide open, neither round nor stretched, during "aa": aa = o = 0.8 (VRM's A), no consonant, sil 0.2.
  MetaWeights({0.8, 0.6, 0.0, 0.0}, "aa", 0.0f, w);
  EXPECT_NEAR(at(w, "aa"), 0.8, 1e-6);
  EXPECT_NEAR(at(w, "sil"), 0.2, 1e-6);
  for (const char* c : {"PP", "FF", "TH", "DD", "kk", "CH", "SS", "nn", "RR", "E", "ih", "oh", "ou"})
    EXPECT_EQ(at(w, c), 0.0f) << c;
  // Nearly closed and stretched during "s": SS = 1 - o = 0.9; ih = (1 - o) s = 0.45 (VRM's I); E = o s
  // = 0.05; sil = 1 - 0.9 - 0.45 - 0.05 < 0 -> 0.
  MetaWeights({0.1, 0.1, 0.0, 0.5}, "s", 0.0f, w);
  EXPECT_NEAR(at(w, "SS"), 0.9, 1e-6);
  EXPECT_NEAR(at(w, "ih"), 0.45, 1e-6);
  EXPECT_NEAR(at(w, "E"), 0.05, 1e-6);
  EXPECT_EQ(at(w, "sil"), 0.0f);
  // No phoneme: PP is the frame's closure weight; the closure is ignored when the phoneme is known.
  MetaWeights({0.0, 0.3, 0.0, 0.0}, "", 0.75f, w);
  EXPECT_NEAR(at(w, "PP"), 0.75, 1e-6);
  EXPECT_NEAR(at(w, "sil"), 0.25, 1e-6);
  MetaWeights({0.0, 0.3, 0.0, 0.0}, "t", 0.75f, w);
  EXPECT_EQ(at(w, "PP"), 0.0f);
  EXPECT_NEAR(at(w, "DD"), 1.0, 1e-6);
  // An unknown name adds no viseme; every phoneme of the inventory has one.
  MetaWeights({0.0, 0.0, 0.0, 0.0}, "xx", 0.0f, w);
  EXPECT_NEAR(at(w, "sil"), 1.0, 1e-6);
  for (const std::string& p : test::DefaultInventory().names()) EXPECT_GE(MetaVisemeOf(p), 0) << p;
  EXPECT_EQ(MetaVisemeOf("m"), 1);
  EXPECT_EQ(MetaVisemeOf("zh"), 6);
  EXPECT_EQ(MetaVisemeOf("ow"), 13);
  // FramePhones: the label at t_k = k / fps (silence outside every label).
  LabelSequence l = OneSecondOfLabels();
  l.labels.pop_back();  // nothing after 0.6 s
  const auto phones = FramePhones(l, test::DefaultInventory(), 50.0, 40);
  EXPECT_EQ(phones[14], "sil");  // 0.28 s
  EXPECT_EQ(phones[15], "m");    // 0.30 s: a label starts at its start
  EXPECT_EQ(phones[29], "m");    // 0.58 s
  EXPECT_EQ(phones[30], "sil");  // 0.60 s: and ends before its end
}

TEST(BlendshapeModel, TrainedOnTheDemosArkitCorpusItsJawOpenAndMouthCloseCloseTheLipsAtPbm) {
  test::TempDir dir;
  DemoCorpusOptions d;
  d.out = dir / "arkit";
  d.sentences = 10;
  d.channels = "arkit";
  SynthesizeDemoCorpus(d, {});
  const Corpus corpus = Corpus::Open(d.out);
  // Hold out the sentence with the most p, b and m.
  const PhonemeInventory& inv = test::DefaultInventory();
  std::size_t held = 0;
  int most = -1;
  for (std::size_t i = 0; i < corpus.size(); ++i) {
    int n = 0;
    for (const auto& l : corpus.Load(i, inv).labels.labels) n += inv.IsBilabial(l.phone) ? 1 : 0;
    if (n > most) {
      most = n;
      held = i;
    }
  }
  ASSERT_GE(most, 2);
  TrainOptions t;
  t.forest.n_trees = 20;
  t.exclude = {corpus.manifest().sentences[held].name};
  const FaceModel trained = TrainFaceModel(corpus, inv, t, {}, ThreadPoolFor(2));
  SaveModel(dir / "m.smm", trained);
  const FaceModel m = LoadModel(dir / "m.smm");
  ASSERT_EQ(m.channels, DemoArkitChannels());
  EXPECT_LE(m.pca.dim(), 17);

  const CorpusSentence s = corpus.Load(held, inv, 16000);
  for (const bool causal : {false, true}) {
    SynthOptions so;
    so.causal = causal;
    const Tracks y = Synthesize(m, s.audio.samples, &s.labels, inv, so);
    const FeatureMatrix w = ChannelWeights(m, y);
    const auto col = [&](const char* n) {
      return static_cast<Eigen::Index>(std::find(m.channels.begin(), m.channels.end(), n) -
                                       m.channels.begin());
    };
    const Eigen::Index jaw = col("jawOpen"), close = col("mouthClose");
    std::vector<double> at_bilabials, at_vowels;
    for (const auto& l : s.labels.labels) {
      const auto k = static_cast<Eigen::Index>(std::llround((l.start + l.end) / 2.0 / 20000.0));
      if (k >= w.rows()) continue;
      const double opening = std::abs(w(k, jaw) - w(k, close));
      if (inv.IsBilabial(l.phone)) at_bilabials.push_back(opening);
      const std::string& name = inv.Name(l.phone);
      if (name == "aa" || name == "ae" || name == "ah" || name == "ao" || name == "aw" || name == "ay")
        at_vowels.push_back(opening);
    }
    ASSERT_FALSE(at_bilabials.empty());
    ASSERT_FALSE(at_vowels.empty());
    // Closed: within the closure tolerance of the closed-lip distance (core/face/visual.h).
    const double closed = m.closed_lip + m.bilabial.tolerance * std::max(0.0, m.rest_lip - m.closed_lip);
    for (double o : at_bilabials) EXPECT_LE(o, closed + 1e-3) << (causal ? "causal" : "offline");
    std::sort(at_vowels.begin(), at_vowels.end());
    EXPECT_GT(at_vowels[at_vowels.size() / 2], 0.1) << "the open vowels' median opening";
    EXPECT_LT(closed, 0.05);
    // Every weight stays near ARKit's range.
    EXPECT_GT(w.minCoeff(), -0.1);
    EXPECT_LT(w.maxCoeff(), 1.1);
  }
}

// The evaluation on a channels corpus, as on meshes: its metrics are then on the weights (the "lip
// distance" |jawOpen - mouthClose|). The closure rule closes the model's p, b and m; C alone, without
// labels, does not.
TEST(BlendshapeModel, TheEvaluationRunsOnAChannelsCorpusAndTheClosureRuleCloses) {
  test::TempDir dir;
  DemoCorpusOptions d;
  d.out = dir / "arkit";
  d.sentences = 8;
  d.channels = "arkit";
  SynthesizeDemoCorpus(d, {});
  EvalOptions o;
  o.test_sentences = 2;
  o.setups = {"gt", "xpost", "conly"};
  o.jitter_ms = {0.0};
  o.train.forest.n_trees = 10;
  const EvalResult r = Evaluate(Corpus::Open(d.out), test::DefaultInventory(), o, {}, ThreadPoolFor(2));
  const auto metric = [&](const char* setup, const char* m) {
    return r.by_jitter.at(setup).at("0").at(m).mean;
  };
  EXPECT_EQ(metric("gt", "param_mse"), 0.0);
  EXPECT_GT(metric("xpost", "param_mse"), 0.0);
  EXPECT_EQ(metric("xpost", "closed_pct"), 100.0);  // every p/b/m closed at its centre
  EXPECT_LT(metric("xpost", "closure_mm"), metric("conly", "closure_mm"));  // (in the corpus's units)
  EXPECT_GT(metric("xpost", "open_corr"), 0.8);
}

}  // namespace
}  // namespace speechmesh
