#include "core/face/corpus.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "core/base/error.h"
#include "demo/face_rig.h"
#include "tests/support/test_util.h"

namespace speechmesh {
namespace {

namespace fs = std::filesystem;
using test::DefaultInventory;
using test::ErrorOf;

// A tiny corpus: a 4-vertex "face", 1 s sentences of 25 frames, a tone, three labels.
struct Fixture {
  test::TempDir dir;
  Mesh topo;
  Landmarks lm;
  Fixture() {
    topo.vertices.resize(5, 3);
    topo.vertices << -1, 0, 0, 1, 0, 0, 0, 0.1f, 0, 0, -0.1f, 0, 0, -2, 0;
    topo.faces = {{0, 2, 1}, {0, 1, 3}, {0, 3, 4}};
    lm.mouth_left = 0;
    lm.mouth_right = 1;
    lm.upper_lip = 2;
    lm.lower_lip = 3;
    lm.chin = 4;
  }
  std::string path() const { return dir.path().string() + "/c"; }
  MeshSequence Frames(int n) const {
    MeshSequence s;
    s.num_vertices = 5;
    s.frames.resize(n, 15);
    for (int f = 0; f < n; ++f) {
      for (int i = 0; i < 15; ++i) s.frames(f, i) = topo.vertices.data()[i] + 0.01f * static_cast<float>(f);
    }
    return s;
  }
  static LabelSequence Labels() {
    LabelSequence l;
    l.labels = {{0, 300000, test::Ph("sil"), "", 0},
                {300000, 600000, test::Ph("m"), "", 0},
                {600000, 1000000, test::Ph("aa"), "", 0}};
    return l;
  }
  CorpusWriter Build(int sentences = 2) const {
    CorpusManifest m;
    m.name = "tiny";
    m.landmarks = lm;
    CorpusWriter w(path(), m, topo);
    for (int i = 0; i < sentences; ++i) {
      std::string name = "s", text = "text ";  // (+= not +: GCC 12's false -Wrestrict)
      name += std::to_string(i);
      text += std::to_string(i);
      w.AddSentence(name, std::vector<float>(16000, 0.1f), 16000, Labels(), DefaultInventory(), Frames(25),
                    "", text);
    }
    return w;
  }
};

TEST(Corpus, WrittenCorpusReadsBackAndChecksClean) {
  Fixture fx;
  fx.Build();
  const Corpus c = Corpus::Open(fx.path());
  EXPECT_EQ(c.size(), 2u);
  EXPECT_EQ(c.num_vertices(), 5);
  EXPECT_EQ(c.topology().faces.size(), 3u);
  EXPECT_EQ(c.manifest().sentences[1].text, "text 1");
  const CorpusSentence s = c.Load(1, DefaultInventory());
  EXPECT_EQ(s.mesh.num_frames(), 25);
  EXPECT_FLOAT_EQ(s.mesh.frames(24, 0), -1.0f + 0.24f);
  EXPECT_EQ(s.labels.labels.size(), 3u);
  EXPECT_EQ(s.labels.labels[1].phone, test::Ph("m"));
  EXPECT_EQ(s.audio.samples.size(), 16000u);
  const CorpusReport r = c.Check(DefaultInventory());
  EXPECT_TRUE(r.problems.empty()) << r.problems[0].ToString();
  EXPECT_EQ(r.total_frames(), 50);
  EXPECT_NEAR(r.total_seconds(), 2.0, 1e-9);
  // Appending keeps the first sentences.
  CorpusWriter w = CorpusWriter::Append(fx.path());
  w.AddSentence("s2", std::vector<float>(16000, 0.1f), 16000, Fixture::Labels(), DefaultInventory(),
                fx.Frames(25));
  EXPECT_EQ(Corpus::Open(fx.path()).size(), 3u);
  EXPECT_NE(ErrorOf([&] {
              w.AddSentence("s2", std::vector<float>(16000), 16000, Fixture::Labels(), DefaultInventory(),
                            fx.Frames(25));
            }).find("exists already"),
            std::string::npos);
}

TEST(Corpus, EveryBadInputIsAProblemNamingSentenceAndFile) {
  Fixture fx;
  fx.Build(4);
  const Corpus c = Corpus::Open(fx.path());
  // s0: audio removed; s1: labels removed; s2: NaN in the frames; s3: frames of another vertex count.
  fs::remove(c.PathOf(c.manifest().sentences[0].audio));
  fs::remove(c.PathOf(c.manifest().sentences[1].labels));
  MeshSequence nan = fx.Frames(25);
  nan.frames(7, 4) = std::nanf("");
  WriteSequenceNpy(c.PathOf(c.manifest().sentences[2].frames), nan);
  MeshSequence other;
  other.num_vertices = 4;
  other.frames = Eigen::MatrixXf::Zero(25, 12).cast<float>();
  WriteSequenceNpy(c.PathOf(c.manifest().sentences[3].frames), other);
  const CorpusReport r = c.Check(DefaultInventory());
  ASSERT_EQ(r.problems.size(), 4u);
  EXPECT_EQ(r.problems[0].sentence, "s0");
  EXPECT_NE(r.problems[0].message.find("audio.wav': no such file"), std::string::npos)
      << r.problems[0].message;
  EXPECT_NE(r.problems[1].message.find("labels.lab"), std::string::npos) << r.problems[1].message;
  EXPECT_NE(r.problems[2].message.find("frame 7, vertex 1: NaN"), std::string::npos) << r.problems[2].message;
  EXPECT_NE(r.problems[2].message.find("frames.npy"), std::string::npos) << r.problems[2].message;
  EXPECT_NE(r.problems[3].message.find("4 vertices per frame, the topology has 5 (not registered)"),
            std::string::npos)
      << r.problems[3].message;
  EXPECT_NE(ErrorOf([&] { c.Load(3, DefaultInventory()); }).find("sentence 's3'"), std::string::npos);
}

TEST(Corpus, DurationsThatDisagreeByMoreThanAFrameAreRejected) {
  Fixture fx;
  CorpusManifest m;
  m.landmarks = fx.lm;
  CorpusWriter w(fx.path(), m, fx.topo);
  // 1 s of audio: 24 to 26 frames at 25 fps are fine, 27 is not.
  EXPECT_NO_THROW(w.AddSentence("ok", std::vector<float>(16000, 0.1f), 16000, Fixture::Labels(),
                                DefaultInventory(), fx.Frames(26)));
  const std::string err = ErrorOf([&] {
    w.AddSentence("long", std::vector<float>(16000, 0.1f), 16000, Fixture::Labels(), DefaultInventory(),
                  fx.Frames(27));
  });
  EXPECT_NE(err.find("sentence 'long'"), std::string::npos) << err;
  EXPECT_NE(err.find("disagree by more than one frame"), std::string::npos) << err;
  // And on reading, when the files on disk disagree.
  const Corpus c = Corpus::Open(fx.path());
  WriteSequenceNpy(c.PathOf(c.manifest().sentences[0].frames), fx.Frames(30));
  const std::string err2 = ErrorOf([&] { c.Load(0, DefaultInventory()); });
  EXPECT_NE(err2.find("frames.npy' last 1.2 s"), std::string::npos) << err2;
}

TEST(Corpus, LandmarksOutOfRangeOrMissingAreNamed) {
  Fixture fx;
  fx.Build(1);
  const std::string manifest = fx.path() + "/corpus.toml";
  std::string text = test::ReadText(manifest);
  const std::size_t at = text.find("chin = 4");
  ASSERT_NE(at, std::string::npos);
  test::WriteText(manifest, text.substr(0, at) + "chin = 99" + text.substr(at + 8));
  std::string err = ErrorOf([&] { Corpus::Open(fx.path()); });
  EXPECT_NE(err.find("landmark 'chin' = 99 is out of range for a mesh of 5 vertices"), std::string::npos)
      << err;
  test::WriteText(manifest, text.substr(0, at) + text.substr(at + 8));
  err = ErrorOf([&] { Corpus::Open(fx.path()); });
  EXPECT_NE(err.find("landmark 'chin' is missing"), std::string::npos) << err;
  test::WriteText(manifest, "format = \"speechmesh-corpus\"\nversion = 7\n");
  EXPECT_NE(ErrorOf([&] { Corpus::Open(fx.path()); }).find("unsupported version 7"), std::string::npos);
  EXPECT_NE(ErrorOf([&] { Corpus::Open(fx.dir.path().string()); }).find("not a speechmesh corpus"),
            std::string::npos);
}

TEST(Corpus, FramesFromAFolderOrGlobInNaturalOrder) {
  test::TempDir dir;
  Mesh m;
  m.vertices.resize(3, 3);
  m.faces = {{0, 1, 2}};
  for (int f : {1, 2, 10}) {
    m.vertices.setConstant(static_cast<float>(f));
    WriteObj(dir / ("frame" + std::to_string(f) + ".obj"), m);
  }
  test::WriteText(dir / "notes.txt", "not a frame");
  const MeshSequence s = ReadMeshFrames(dir.path().string(), 3, "x");
  ASSERT_EQ(s.num_frames(), 3);
  EXPECT_EQ(s.frames(1, 0), 2.0f);
  EXPECT_EQ(s.frames(2, 0), 10.0f);  // frame10 after frame2
  EXPECT_EQ(ReadMeshFrames(dir / "frame1*.obj", 3, "x").num_frames(), 2);
  m.vertices.resize(4, 3);
  m.vertices.setZero();
  WriteObj(dir / "frame11.obj", m);
  const std::string err = ErrorOf([&] { ReadMeshFrames(dir.path().string(), 3, "x"); });
  EXPECT_NE(err.find("frame11.obj': 4 vertices"), std::string::npos) << err;
  EXPECT_TRUE(NaturalLess("a2", "a10"));
  EXPECT_FALSE(NaturalLess("a10", "a2"));
  EXPECT_TRUE(NaturalLess("f_009", "f_10"));
}

TEST(Corpus, IndexListsInBiwiRegionFormat) {
  const std::string path = test::SharedData("biwi-regions/lve_mouth_region_indices.txt");
  SPEECHMESH_REQUIRE_DATA(path);
  const auto idx = ParseIndexList(test::ReadText(path), path);
  EXPECT_EQ(idx.size(), 4996u);
  EXPECT_EQ(*std::max_element(idx.begin(), idx.end()), 23339);
  EXPECT_EQ(ParseIndexList("1, 2,3\n4", "x"), (std::vector<int>{1, 2, 3, 4}));
  EXPECT_THROW(ParseIndexList("1, x", "x"), Error);
}

}  // namespace
}  // namespace speechmesh
