// Training on a small demo corpus, synthesis of a held-out sentence, the model file and its failure modes,
// and the synth command's outputs.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <tiny_gltf.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <vector>

#include "core/base/error.h"
#include "core/face/normals.h"
#include "core/model/model_io.h"
#include "demo/corpus_synth.h"
#include "platform/thread_pool.h"
#include "tests/support/test_util.h"
#include "tests/support/trained_model.h"

namespace speechmesh {
namespace {

namespace fs = std::filesystem;
using test::DefaultInventory;

using Trained = test::TrainedModel;
Trained& Shared() { return test::SharedTrainedModel(); }

int Speechmesh(const std::string& args) {
  const int st = std::system((std::string(SPEECHMESH_BINARY) + " " + args + " > /dev/null 2>&1").c_str());
  return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

TEST(Model, TrainsAndPredictsAHeldOutSentenceBetterThanTheMean) {
  Trained& t = Shared();
  const FaceModel& m = t.model;
  EXPECT_EQ(m.pca.dim(), 17);
  EXPECT_EQ(m.summary.sentences, 7);
  EXPECT_EQ(m.regressor->input_dim(), 235);
  const Corpus c = Corpus::Open(t.corpus);
  const CorpusSentence s = c.Load(c.IndexOf("s008"), DefaultInventory(), 16000);
  const Tracks y = Synthesize(m, s.audio.samples, &s.labels, DefaultInventory());
  const Tracks truth = UpsampleCubic(m.pca.Project(s.mesh.frames), 25.0, 50.0, static_cast<int>(y.rows()));
  ASSERT_EQ(y.rows(), 1 + static_cast<Eigen::Index>(s.audio.samples.size()) / 320);
  const double mse = (y - truth).rowwise().squaredNorm().mean();
  const double mean_mse = (truth.rowwise() - truth.colwise().mean()).rowwise().squaredNorm().mean();
  std::printf("held-out sentence: param MSE %.3f vs %.3f predicting its mean\n", mse, mean_mse);
  EXPECT_LT(mse, 0.6 * mean_mse);
  // Every p/b/m of the held-out sentence is closed after post-processing.
  int bilabials = 0, closed = 0;
  for (const auto& l : s.labels.labels) {
    if (!DefaultInventory().IsBilabial(l.phone)) continue;
    ++bilabials;
    double best = 1e9;
    // Within the label +- one frame, as the constraint searches.
    const int first = static_cast<int>(std::floor(l.start / 20000.0)) - 1;
    const int last = static_cast<int>(std::ceil(l.end / 20000.0)) + 1;
    for (int k = first; k <= last; ++k) {
      if (k < 0 || k >= y.rows()) continue;
      const Eigen::VectorXf row = y.row(k).transpose();
      best = std::min(best, LipDistance(m.pca, {row.data(), 17}, m.lips()));
    }
    const bool ok = best <= m.closed_lip + 0.05 * (m.rest_lip - m.closed_lip) + 1e-6;
    if (!ok)
      std::printf("open at %s %.3f s: lip distance %.4f (closed %.4f, rest %.4f)\n", l.symbol.c_str(),
                  l.start / 1e6, best, m.closed_lip, m.rest_lip);
    closed += ok ? 1 : 0;
  }
  EXPECT_GT(bilabials, 0);
  EXPECT_EQ(closed, bilabials);
  // An x model without labels is an error that says so.
  EXPECT_NE(test::ErrorOf([&] {
              Synthesize(m, s.audio.samples, nullptr, DefaultInventory());
            }).find("needs phoneme labels"),
            std::string::npos);
}

TEST(Model, FileRoundTripsExactly) {
  Trained& t = Shared();
  const FaceModel back = LoadModel(t.model_path);
  const Corpus c = Corpus::Open(t.corpus);
  const CorpusSentence s = c.Load(0, DefaultInventory(), 16000);
  EXPECT_EQ(Synthesize(t.model, s.audio.samples, &s.labels, DefaultInventory()),
            Synthesize(back, s.audio.samples, &s.labels, DefaultInventory()));
  EXPECT_EQ(back.summary.corpus_hash, t.model.summary.corpus_hash);
  EXPECT_EQ(back.lowpass.cutoff_hz(), t.model.lowpass.cutoff_hz());
  EXPECT_EQ(back.faces.size(), t.model.faces.size());
  EXPECT_EQ(SerializeModel(back), SerializeModel(t.model));
}

TEST(Model, BadFilesAreClearErrorsNeverCrashes) {
  Trained& t = Shared();
  const std::string bytes = test::ReadText(t.model_path);
  auto err = [&](const std::string& data) { return test::ErrorOf([&] { DeserializeModel(data, "m.smm"); }); };
  for (std::size_t cut : {std::size_t{0}, std::size_t{5}, bytes.size() / 2, bytes.size() - 1}) {
    EXPECT_NE(err(bytes.substr(0, cut)).find("model 'm.smm'"), std::string::npos) << cut;
  }
  std::string flipped = bytes;
  flipped[bytes.size() - 100] ^= 0x5A;
  EXPECT_NE(err(flipped).find("checksum mismatch"), std::string::npos);
  std::string version = bytes;
  const std::size_t at = version.find("version");
  ASSERT_NE(at, std::string::npos);
  version[at + 7] = 0x07;  // the msgpack integer after the key
  EXPECT_NE(err(version).find("version 7"), std::string::npos) << err(version);
  std::string kind = bytes;
  const std::size_t f = kind.find("speechmesh-model");
  kind.replace(f, 16, "speechmesh-other");
  EXPECT_NE(err(kind).find("not a speechmesh model"), std::string::npos);
  EXPECT_NE(err("definitely not msgpack").find("model 'm.smm'"), std::string::npos);
  EXPECT_NE(test::ErrorOf([] { LoadModel("/nonexistent.smm"); }).find("no such file"), std::string::npos);
}

TEST(Model, ALiveBudgetModelKeepsItsRecogniserTimingAndABadOneIsNamed) {
  Trained& t = Shared();
  FaceModel m = DeserializeModel(SerializeModel(t.model), "copy.smm");
  EXPECT_FALSE(m.live.enabled());
  m.live = {100.0, 0.0, 20.0};
  const FaceModel back = DeserializeModel(SerializeModel(m), "live.smm");
  EXPECT_DOUBLE_EQ(back.live.label_wait_ms, 100.0);
  EXPECT_DOUBLE_EQ(back.live.stability_ms, 0.0);
  EXPECT_DOUBLE_EQ(back.live.block_ms, 20.0);
  EXPECT_EQ(SerializeModel(back), SerializeModel(m));
  m.live.block_ms = 5.0;
  const std::string e = test::ErrorOf([&] { DeserializeModel(SerializeModel(m), "live.smm"); });
  EXPECT_NE(e.find("model 'live.smm'"), std::string::npos) << e;
  EXPECT_NE(e.find("block_ms"), std::string::npos) << e;
}

TEST(Model, SynthCommandWritesCsvNpyObjAndGlb) {
  Trained& t = Shared();
  const std::string s = t.corpus + "/sentences/s008/";
  const std::string base =
      "synth --model " + t.model_path + " --audio " + s + "audio.wav --labels " + s + "labels.lab --out ";
  ASSERT_EQ(Speechmesh(base + (t.dir / "y.csv")), 0);
  ASSERT_EQ(Speechmesh(base + (t.dir / "y.npy") + " --causal"), 0);
  ASSERT_EQ(Speechmesh(base + (t.dir / "frames")), 0);
  ASSERT_EQ(Speechmesh(base + (t.dir / "y.glb")), 0);
  const std::string csv = test::ReadText(t.dir / "y.csv");
  EXPECT_EQ(csv.substr(0, 12), "t,y1,y2,y3,y");
  const long rows = std::count(csv.begin(), csv.end(), '\n') - 1;
  const NpyArray npy = ReadNpy(t.dir / "y.npy");
  ASSERT_EQ(npy.shape.size(), 2u);
  EXPECT_EQ(npy.shape[0], rows);
  EXPECT_EQ(npy.shape[1], 17);
  long objs = 0;
  for (const auto& e : fs::directory_iterator(t.dir / "frames")) objs += e.path().extension() == ".obj";
  EXPECT_EQ(objs, rows);
  EXPECT_EQ(ReadMesh(t.dir / "frames/frame_00000.obj").num_vertices(), t.model.pca.size() / 3);
  // The .glb: the mean face, 17 morph targets, an animation of the weights at 50 fps.
  tinygltf::Model g;
  tinygltf::TinyGLTF loader;
  std::string gerr, gwarn;
  ASSERT_TRUE(loader.LoadBinaryFromFile(&g, &gerr, &gwarn, t.dir / "y.glb")) << gerr;
  ASSERT_EQ(g.meshes.size(), 1u);
  EXPECT_EQ(g.meshes[0].primitives[0].targets.size(), 17u);
  ASSERT_EQ(g.animations.size(), 1u);
  EXPECT_EQ(g.animations[0].channels[0].target_path, "weights");
  const auto& times = g.accessors[static_cast<std::size_t>(g.animations[0].samplers[0].input)];
  EXPECT_EQ(static_cast<long>(times.count), rows);
  EXPECT_NEAR(times.maxValues[0], (rows - 1) / 50.0, 1e-4);
  // Errors: a c model needs no labels; an x model without labels fails with a message.
  EXPECT_EQ(
      Speechmesh("synth --model " + t.model_path + " --audio " + s + "audio.wav --out " + (t.dir / "n.csv")),
      1);
  EXPECT_EQ(Speechmesh("model info " + t.model_path), 0);
  EXPECT_EQ(Speechmesh("model info " + (t.dir / "y.csv")), 1);
}

// An accessor's floats (or, for indices, unsigned ints as floats), tightly packed as the exporter writes.
std::vector<float> AccessorFloats(const tinygltf::Model& g, int index, int components) {
  const auto& a = g.accessors.at(static_cast<std::size_t>(index));
  const auto& v = g.bufferViews.at(static_cast<std::size_t>(a.bufferView));
  const unsigned char* p =
      g.buffers.at(static_cast<std::size_t>(v.buffer)).data.data() + v.byteOffset + a.byteOffset;
  std::vector<float> out(a.count * static_cast<std::size_t>(components));
  if (a.componentType == TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT) {
    std::vector<std::uint32_t> u(out.size());
    std::memcpy(u.data(), p, u.size() * 4);
    std::copy(u.begin(), u.end(), out.begin());
  } else {
    EXPECT_EQ(a.componentType, TINYGLTF_COMPONENT_TYPE_FLOAT);
    std::memcpy(out.data(), p, out.size() * 4);
  }
  return out;
}

double AngleDegrees(const float* a, const float* b) {
  const double dot = double{a[0]} * b[0] + double{a[1]} * b[1] + double{a[2]} * b[2];
  const double na = std::sqrt(double{a[0]} * a[0] + double{a[1]} * a[1] + double{a[2]} * a[2]);
  const double nb = std::sqrt(double{b[0]} * b[0] + double{b[1]} * b[1] + double{b[2]} * b[2]);
  return std::acos(std::clamp(dot / (na * nb), -1.0, 1.0)) * 180.0 / 3.14159265358979;
}

// The .glb's normals: on the primitive (unit, the mean face's) and on every morph target; over the whole
// animation the viewer's blend normalize(N + sum_k w_k dN_k) is compared with the normals of the blended
// face mean + sum_k w_k dP_k recomputed here. Linear deltas cannot follow a normal that swings far: a few
// inner-lip vertices turn by up to 100 degrees when the mouth opens wide, and there the blend is off by as
// much, so the bounds are on the mean and the 99th percentile, not the maximum. They lie between what the
// real deltas give and what deltas off by a factor of 2 (either way), or no deltas, give.
TEST(Model, GlbNormalsFollowTheAnimatedFace) {
  Trained& t = Shared();
  const std::string s = t.corpus + "/sentences/s008/";
  const std::string path = t.dir / "normals.glb";
  ASSERT_EQ(Speechmesh("synth --model " + t.model_path + " --audio " + s + "audio.wav --labels " + s +
                       "labels.lab --out " + path),
            0);
  tinygltf::Model g;
  tinygltf::TinyGLTF loader;
  std::string gerr, gwarn;
  ASSERT_TRUE(loader.LoadBinaryFromFile(&g, &gerr, &gwarn, path)) << gerr;
  const auto& prim = g.meshes.at(0).primitives.at(0);
  const int n = t.model.pca.size() / 3;
  const int d = t.model.pca.dim();
  ASSERT_EQ(prim.attributes.count("NORMAL"), 1u);
  ASSERT_EQ(g.accessors[static_cast<std::size_t>(prim.attributes.at("NORMAL"))].count,
            static_cast<std::size_t>(n));
  const std::vector<float> pos = AccessorFloats(g, prim.attributes.at("POSITION"), 3);
  const std::vector<float> normal = AccessorFloats(g, prim.attributes.at("NORMAL"), 3);
  for (int v = 0; v < n; ++v) {
    const float* q = &normal[static_cast<std::size_t>(3 * v)];
    EXPECT_NEAR(std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]), 1.0, 1e-5) << "vertex " << v;
  }
  ASSERT_EQ(prim.targets.size(), static_cast<std::size_t>(d));
  std::vector<std::vector<float>> dpos, dnormal;
  for (const auto& target : prim.targets) {
    ASSERT_EQ(target.count("POSITION"), 1u);
    ASSERT_EQ(target.count("NORMAL"), 1u);
    ASSERT_EQ(g.accessors[static_cast<std::size_t>(target.at("NORMAL"))].count, static_cast<std::size_t>(n));
    dpos.push_back(AccessorFloats(g, target.at("POSITION"), 3));
    dnormal.push_back(AccessorFloats(g, target.at("NORMAL"), 3));
  }
  const std::vector<float> idx = AccessorFloats(g, prim.indices, 1);
  std::vector<std::array<int, 3>> faces(idx.size() / 3);
  for (std::size_t f = 0; f < faces.size(); ++f)
    faces[f] = {static_cast<int>(idx[3 * f]), static_cast<int>(idx[3 * f + 1]),
                static_cast<int>(idx[3 * f + 2])};
  ASSERT_EQ(faces.size(), t.model.faces.size());
  const std::vector<float> weights = AccessorFloats(g, g.animations.at(0).samplers.at(0).output, 1);
  const std::size_t frames = weights.size() / static_cast<std::size_t>(d);
  ASSERT_GT(frames, 10u);
  std::vector<float> blended(pos.size()), blended_normal(pos.size()), recomputed(pos.size());
  std::vector<double> error, unmorphed;  // per vertex and frame, degrees: with the deltas, with N alone
  for (std::size_t f = 0; f < frames; ++f) {
    blended = pos;
    blended_normal = normal;
    for (int k = 0; k < d; ++k) {
      const float w = weights[f * static_cast<std::size_t>(d) + static_cast<std::size_t>(k)];
      for (std::size_t i = 0; i < pos.size(); ++i) {
        blended[i] += w * dpos[static_cast<std::size_t>(k)][i];
        blended_normal[i] += w * dnormal[static_cast<std::size_t>(k)][i];
      }
    }
    VertexNormals(blended, faces, recomputed);
    for (std::size_t i = 0; i < pos.size(); i += 3) {
      error.push_back(AngleDegrees(&blended_normal[i], &recomputed[i]));
      unmorphed.push_back(AngleDegrees(&normal[i], &recomputed[i]));
    }
  }
  const auto mean = [](const std::vector<double>& v) {
    double sum = 0.0;
    for (double x : v) sum += x;
    return sum / static_cast<double>(v.size());
  };
  const double mean_error = mean(error), mean_unmorphed = mean(unmorphed);
  std::vector<double> sorted = error;
  std::sort(sorted.begin(), sorted.end());
  const double p99 = sorted[sorted.size() * 99 / 100], p999 = sorted[sorted.size() * 999 / 1000];
  std::printf(
      "blended vs recomputed normals, %zu frames x %d vertices: mean %.4f deg (%.4f without the deltas), "
      "99th percentile %.3f, 99.9th %.3f, max %.3f\n",
      frames, n, mean_error, mean_unmorphed, p99, p999, sorted.back());
  EXPECT_LT(mean_error, 0.15);
  EXPECT_LT(mean_error, 0.2 * mean_unmorphed);
  EXPECT_LT(p99, 1.5);
}

TEST(Model, TrainCommandWritesALoadableModel) {
  Trained& t = Shared();
  const std::string out = t.dir / "cli.smm";
  ASSERT_EQ(
      Speechmesh("train --corpus " + t.corpus + " --trees 3 --exclude s007,s008 --features p --out " + out),
      0);
  const FaceModel m = LoadModel(out);
  EXPECT_EQ(m.feature_set, "p");
  EXPECT_EQ(m.summary.sentences, 6);
  EXPECT_EQ(dynamic_cast<const RandomForest&>(*m.regressor).n_trees(), 3);
  EXPECT_EQ(Speechmesh("train --corpus " + t.corpus + " --exclude nosuch --out " + (t.dir / "x.smm")), 1);
  EXPECT_FALSE(fs::exists(t.dir / "x.smm"));
}

TEST(Model, ACorpusNeutralFrameIsTheNeutralFace) {
  Trained& t = Shared();
  // Copy the corpus and give it a neutral face: the first frame of s001, written as OBJ.
  const std::string copy = t.dir / "with-neutral";
  fs::copy(t.corpus, copy, fs::copy_options::recursive);
  const Corpus c0 = Corpus::Open(copy);
  const MeshSequence frames = c0.LoadFrames(0);
  Mesh neutral = c0.topology();
  neutral.vertices = frames.Frame(0);
  WriteObj(copy + "/neutral.obj", neutral);
  std::string manifest = test::ReadText(copy + "/corpus.toml");
  manifest.replace(manifest.find("\n[landmarks]"), 0, "\nneutral_frame = \"neutral.obj\"");
  test::WriteText(copy + "/corpus.toml", manifest);
  TrainOptions o;
  o.regressor = "ridge";
  const FaceModel m = TrainFaceModel(Corpus::Open(copy), DefaultInventory(), o);
  Eigen::VectorXf expected(m.pca.dim());
  m.pca.ProjectFrame({frames.frames.row(0).data(), static_cast<std::size_t>(frames.frames.cols())},
                     {expected.data(), static_cast<std::size_t>(expected.size())});
  EXPECT_TRUE(m.neutral.isApprox(expected, 1e-4f));
  EXPECT_FALSE(t.model.neutral.isApprox(expected, 1e-2f));  // the default is the silent frames' mean
}

TEST(Model, CModelNeedsNoLabelsAndRidgeWorks) {
  Trained& t = Shared();
  TrainOptions o;
  o.features.set = FeatureSet::kC;
  o.regressor = "ridge";
  const FaceModel m = TrainFaceModel(Corpus::Open(t.corpus), DefaultInventory(), o);
  EXPECT_FALSE(m.needs_labels());
  EXPECT_EQ(m.regressor->kind(), "ridge");
  const Corpus c = Corpus::Open(t.corpus);
  const CorpusSentence s = c.Load(7, DefaultInventory(), 16000);
  const Tracks y = Synthesize(m, s.audio.samples, nullptr, DefaultInventory());
  EXPECT_TRUE(y.allFinite());
  const FaceModel back = DeserializeModel(SerializeModel(m), "ridge");
  EXPECT_EQ(Synthesize(back, s.audio.samples, nullptr, DefaultInventory()), y);
}

TEST(Model, ANormalisedModelKeepsItsPriorAndABadPriorIsNamed) {
  Trained& t = Shared();
  TrainOptions o;
  o.regressor = "ridge";
  o.features.norm.mode = NormMode::kCmn;
  o.exclude = {"s00*"};  // a prefix: every sentence
  const Corpus c = Corpus::Open(t.corpus);
  EXPECT_NE(test::ErrorOf([&] { TrainFaceModel(c, DefaultInventory(), o); }).find("no sentences left"),
            std::string::npos);
  o.exclude = {"s008*"};
  const FaceModel m = TrainFaceModel(c, DefaultInventory(), o);
  EXPECT_EQ(m.summary.sentences, 7);
  // The prior is the training speech's statistics: c0's mean is a speech level, far above silence's.
  ASSERT_EQ(m.features.norm.prior_mean.size(), 13u);
  const CorpusSentence s = c.Load(7, DefaultInventory(), 16000);
  std::vector<float> energy;
  const FeatureMatrix raw = ComputeMfcc(s.audio.samples, m.features.mfcc, nullptr, &energy);
  EXPECT_GT(m.features.norm.prior_mean[0], raw.col(0).mean());
  EXPECT_LT(m.features.norm.prior_mean[0], raw.col(0).maxCoeff());
  const FaceModel back = DeserializeModel(SerializeModel(m), "cmn");
  EXPECT_EQ(back.features.norm.mode, NormMode::kCmn);
  EXPECT_EQ(back.features.norm.prior_mean, m.features.norm.prior_mean);
  EXPECT_EQ(back.features.norm.prior_var, m.features.norm.prior_var);
  const Tracks y = Synthesize(m, s.audio.samples, &s.labels, DefaultInventory());
  EXPECT_EQ(Synthesize(back, s.audio.samples, &s.labels, DefaultInventory()), y);
  // Normalisation changes what the model sees.
  FaceModel raw_model = DeserializeModel(SerializeModel(m), "cmn");
  raw_model.features.norm.mode = NormMode::kNone;
  EXPECT_NE(Synthesize(raw_model, s.audio.samples, &s.labels, DefaultInventory()), y);
  // A prior of the wrong size is a clear error naming it.
  FaceModel bad = DeserializeModel(SerializeModel(m), "cmn");
  bad.features.norm.prior_mean.resize(5);
  bad.features.norm.prior_var.resize(5);
  const std::string err = test::ErrorOf([&] { DeserializeModel(SerializeModel(bad), "bad.smm"); });
  EXPECT_NE(err.find("bad.smm"), std::string::npos) << err;
  EXPECT_NE(err.find("mean"), std::string::npos) << err;
  // `features --model` prints the normalisation and its prior.
  const std::string path = t.dir / "cmn.smm";
  SaveModel(path, m);
  const std::string out = t.dir / "cfg.txt";
  ASSERT_EQ(Speechmesh("features --model " + path + " --print-config > " + out + " 2>&1; exit 0"), 0);
  const std::string printed = test::ReadText(out);
  EXPECT_NE(printed.find("mode = \"cmn\""), std::string::npos) << printed;
  EXPECT_NE(printed.find("# norm prior, learned from the training speech"), std::string::npos) << printed;
}

TEST(Model, CheckSyncComparesWithTheDemoRigOnRealSpeech) {
  const std::string wav = test::SharedData("cmu-arctic/arctic_a0009.wav");
  SPEECHMESH_REQUIRE_DATA(wav);
  Trained& t = Shared();
  const std::string out = t.dir / "cs.json";
  const std::string cmd = std::string(SPEECHMESH_BINARY) + " check-sync --model " + t.model_path +
                          " --audio " + wav + " --labels " +
                          test::SharedData("cmu-arctic/arctic_a0009_phone.lab") +
                          " --json --rig-reference --trace " + (t.dir / "cs.csv") + " > " + out;
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  const auto j = nlohmann::json::parse(test::ReadText(out));
  // A model of the demo face follows what the demo's own rig does with this human recording.
  EXPECT_GT(j["rig_opening_corr"].get<double>(), 0.5);
  EXPECT_GT(j["rig_loudness_corr"].get<double>(), 0.0);
  EXPECT_LT(j["rig_opening_mae"].get<double>(), 0.5);
  const std::string csv = test::ReadText(t.dir / "cs.csv");
  EXPECT_EQ(csv.rfind("t,loudness_db,mouth_opening,rig_opening\n", 0), 0u);
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 1 + j["frames"].get<int>());
}

}  // namespace
}  // namespace speechmesh

namespace speechmesh {
namespace {

// The model fuzz target's seed is a real model file of the current format (regenerate it with
// build/tests/fuzz/fuzz_make_seeds tests/fuzz/corpus when the format changes).
TEST(Model, TheFuzzSeedIsAModelOfTheCurrentFormat) {
  const std::string path = std::string(SPEECHMESH_SOURCE_DIR) + "/tests/fuzz/corpus/model/tiny.smm";
  const FaceModel m = DeserializeModel(test::ReadText(path), path);
  EXPECT_EQ(m.pca.dim(), 2);
  EXPECT_EQ(m.regressor->kind(), "ridge");
}

}  // namespace
}  // namespace speechmesh
