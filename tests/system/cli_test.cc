// Runs the real `speechmesh` binary as a user would and checks what it writes.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <sstream>

#include "core/face/corpus.h"
#include "core/speech/audio.h"
#include "core/speech/labels.h"
#include "core/speech/mfcc.h"
#include "tests/support/test_util.h"

namespace speechmesh {
namespace {

using test::CmdResult;

CmdResult Speechmesh(const std::string& args) {
  return test::RunCommand(std::string(SPEECHMESH_BINARY) + " " + args);
}

std::vector<std::vector<std::string>> ReadCsv(const std::string& path) {
  std::vector<std::vector<std::string>> rows;
  std::istringstream in(test::ReadText(path));
  std::string line;
  while (std::getline(in, line)) {
    std::vector<std::string> cells;
    std::stringstream ls(line);
    std::string cell;
    while (std::getline(ls, cell, ',')) cells.push_back(cell);
    rows.push_back(cells);
  }
  return rows;
}

TEST(Cli, HelpOnEverySubcommand) {
  CmdResult r = Speechmesh("--help");
  EXPECT_EQ(r.status, 0);
  EXPECT_NE(r.out.find("features"), std::string::npos);
  EXPECT_NE(r.out.find("demo"), std::string::npos);
  r = Speechmesh("features --help");
  EXPECT_EQ(r.status, 0);
  for (const char* opt : {"--audio", "--labels", "--what", "--config", "--out", "--lenient"}) {
    EXPECT_NE(r.out.find(opt), std::string::npos) << opt;
  }
  r = Speechmesh("demo --help");
  EXPECT_EQ(r.status, 0);
  EXPECT_NE(r.out.find("--out"), std::string::npos);
}

TEST(Cli, MfccCsvOfRealSpeechMatchesTheLibrary) {
  const std::string wav = test::SharedData("cmu-arctic/arctic_a0009.wav");
  SPEECHMESH_REQUIRE_DATA(wav);
  test::TempDir dir;
  const CmdResult r = Speechmesh("features --audio " + wav + " --what mfcc --out " + (dir / "m.csv"));
  ASSERT_EQ(r.status, 0) << r.out;
  const auto rows = ReadCsv(dir / "m.csv");
  const Audio a = ReadAudioFile(wav);
  const auto m = ComputeMfcc(a.samples, {});
  ASSERT_EQ(rows.size(), static_cast<std::size_t>(m.rows()) + 1);
  EXPECT_EQ(rows[0].size(), 14u);
  EXPECT_EQ(rows[0][0], "t");
  EXPECT_EQ(rows[0][1], "c0");
  EXPECT_EQ(rows[0][13], "c12");
  EXPECT_EQ(rows[51][0], "1.000");  // frame 50 is centred at 1 s
  for (std::size_t j = 0; j < static_cast<std::size_t>(m.rows()); j += 13) {
    for (int c = 0; c < 13; ++c) {
      EXPECT_NEAR(std::stod(rows[j + 1][static_cast<std::size_t>(c) + 1]), m(static_cast<Eigen::Index>(j), c),
                  1e-5 * std::max(1.0f, std::abs(m(static_cast<Eigen::Index>(j), c))));
    }
  }
}

TEST(Cli, XAndSpvWithTextGridLabels) {
  const std::string wav = test::SharedData("praat-textgrids/bobby.wav");
  const std::string tg = test::SharedData("praat-textgrids/bobby_phones.TextGrid");
  SPEECHMESH_REQUIRE_DATA(wav);
  test::TempDir dir;
  CmdResult r =
      Speechmesh("features --audio " + wav + " --labels " + tg + " --what spv --out " + (dir / "s.csv"));
  ASSERT_EQ(r.status, 0) << r.out;
  auto rows = ReadCsv(dir / "s.csv");
  ASSERT_EQ(rows[0].size(), 41u);
  EXPECT_EQ(rows[0][1], "sil");
  EXPECT_EQ(rows[0][2], "aa");
  // 1.195 s at 48 kHz, resampled to 16 kHz: 19120 samples, 60 frames.
  EXPECT_EQ(rows.size(), 1u + 60u);
  r = Speechmesh("features --audio " + wav + " --labels " + tg + " --out " + (dir / "x.csv"));
  ASSERT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("look-ahead: audio 160 ms, labels 140 ms"), std::string::npos) << r.out;
  rows = ReadCsv(dir / "x.csv");
  EXPECT_EQ(rows[0].size(), 1u + 195u + 40u);
  r = Speechmesh("features --audio " + wav + " --labels " + tg +
                 " --what p --set context.future_ms=0 --out " + (dir / "p.csv"));
  ASSERT_EQ(r.status, 0) << r.out;
  rows = ReadCsv(dir / "p.csv");
  // Past 160 ms and no future: the offsets of C, -140 .. -20 ms, seven of them.
  EXPECT_EQ(rows[0].size(), 1u + 7u * 40u);
  EXPECT_EQ(rows[0][1], "sil@-140");
  EXPECT_EQ(rows[0].back(), "zh@-20");
}

TEST(Cli, ErrorsGoToStderrWithNonZeroStatus) {
  test::TempDir dir;
  CmdResult r = Speechmesh("features --audio /nonexistent/a.wav --what mfcc --out " + (dir / "m.csv"));
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.out.find("audio file '/nonexistent/a.wav': no such file"), std::string::npos) << r.out;
  r = Speechmesh("demo --out " + dir.path().string());
  ASSERT_EQ(r.status, 0) << r.out;
  r = Speechmesh("features --audio " + (dir / "demo.wav") + " --what x --out " + (dir / "x.csv"));
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.out.find("needs phoneme labels"), std::string::npos) << r.out;
  r = Speechmesh("features --audio " + (dir / "demo.wav") + " --what q --out " + (dir / "x.csv"));
  EXPECT_NE(r.status, 0);
  r = Speechmesh("features --audio " + (dir / "demo.wav") + " --what mfcc --set mfcc.num_ceps=99 --out " +
                 (dir / "x.csv"));
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.out.find("mfcc.num_ceps"), std::string::npos) << r.out;
  EXPECT_FALSE(std::filesystem::exists(dir / "x.csv"));
}

// speechmesh recognize on real speech: every label format it writes reads back (the file's own
// detection), a reference gives the scores, the settings print and bad ones are named.
TEST(Cli, RecognizeWritesLabelsThatReadBackAndScoresAgainstAReference) {
  SPEECHMESH_REQUIRE_DATA(test::SharedData("cmu-arctic/arctic_a0009.wav"));
  test::TempDir dir;
  const std::string wav = test::SharedData("cmu-arctic/arctic_a0009.wav");
  std::string first;
  for (const char* ext : {".lab", ".TextGrid", ".json", ".txt"}) {
    const std::string out = dir / (std::string("a") + ext);
    const CmdResult r = Speechmesh("recognize --audio " + wav + " --out " + out);
    ASSERT_EQ(r.status, 0) << r.out;
    const LabelSequence l = ReadLabelFile(out, test::DefaultInventory());
    ASSERT_GT(l.labels.size(), 20u) << ext;
    EXPECT_EQ(l.labels.front().start, 0);
    const std::string plain = FormatPlainLabels(l, test::DefaultInventory());
    if (first.empty()) first = plain;
    EXPECT_EQ(plain, first) << ext << ": every format holds the same labels";
  }
  const CmdResult scored = Speechmesh("recognize --audio " + wav + " --reference " +
                                      test::SharedData("cmu-arctic/arctic_a0009_phone.lab"));
  ASSERT_EQ(scored.status, 0) << scored.out;
  EXPECT_NE(scored.out.find("phone error rate"), std::string::npos) << scored.out;
  EXPECT_NE(scored.out.find("real-time factor"), std::string::npos) << scored.out;
  const CmdResult printed = Speechmesh("recognize --print-config --set recognizer.stability_ms=250");
  ASSERT_EQ(printed.status, 0);
  EXPECT_NE(printed.out.find("stability_ms = 250.0"), std::string::npos) << printed.out;
  const CmdResult bad = Speechmesh("recognize --audio " + wav + " --out " + (dir / "b.lab") +
                                   " --set recognizer.hmm=/nonexistent/model");
  EXPECT_EQ(bad.status, 1);
  EXPECT_NE(bad.out.find("/nonexistent/model"), std::string::npos) << bad.out;
  EXPECT_FALSE(std::filesystem::exists(dir / "b.lab"));
  const CmdResult range =
      Speechmesh("recognize --audio " + wav + " --out " + (dir / "b.lab") + " --set recognizer.beam=2");
  EXPECT_EQ(range.status, 1);
  EXPECT_NE(range.out.find("recognizer.beam"), std::string::npos) << range.out;
}

TEST(Cli, DemoThenFeaturesOnTheBuiltInUtterance) {
  test::TempDir dir;
  CmdResult r = Speechmesh("demo --out " + dir.path().string());
  ASSERT_EQ(r.status, 0) << r.out;
  r = Speechmesh("features --audio " + (dir / "demo.wav") + " --labels " + (dir / "demo.lab") + " --out " +
                 (dir / "x.csv"));
  ASSERT_EQ(r.status, 0) << r.out;
  const auto rows = ReadCsv(dir / "x.csv");
  const Audio a = ReadAudioFile(dir / "demo.wav");
  EXPECT_EQ(rows.size(), 1 + 1 + a.samples.size() / 320);
  r = Speechmesh("features --print-config");
  ASSERT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("hop_ms = 20.0"), std::string::npos) << r.out;
}

TEST(Cli, CorpusImportFromObjFramesThenInfo) {
  const std::string obj = test::SharedData("mediapipe-face-geometry/canonical_face_model.obj");
  const std::string wav = test::SharedData("cmu-arctic/arctic_a0009.wav");
  SPEECHMESH_REQUIRE_DATA(obj);
  test::TempDir dir;
  // A registered "capture": the MediaPipe face, its jaw lowered a little more in every frame, as OBJ files.
  const Mesh face = ReadMesh(obj);
  const Audio a = ReadAudioFile(wav);
  const int frames = static_cast<int>(std::lround(static_cast<double>(a.samples.size()) / 16000.0 * 25.0));
  std::filesystem::create_directories(dir / "cap");
  for (int f = 0; f < frames; ++f) {
    Mesh m = face;
    for (Eigen::Index i = 0; i < m.vertices.rows(); ++i) {
      if (m.vertices(i, 1) < face.vertices(14, 1)) m.vertices(i, 1) -= 0.01f * static_cast<float>(f % 10);
    }
    WriteObj(dir / ("cap/frame_" + std::to_string(f) + ".obj"), m);
  }
  const std::string landmarks = std::string(SPEECHMESH_CONFIG_DIR) + "/landmarks/mediapipe-canonical.toml";
  CmdResult r =
      Speechmesh("corpus import --corpus " + (dir / "corpus") + " --frames '" + (dir / "cap/*.obj") +
                 "' --audio " + wav + " --labels " + test::SharedData("cmu-arctic/arctic_a0009_phone.lab") +
                 " --landmarks " + landmarks + " --name a0009");
  ASSERT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("added 'a0009'"), std::string::npos) << r.out;
  r = Speechmesh("corpus info " + (dir / "corpus"));
  ASSERT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("468 vertices, 898 triangles"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("problems: none"), std::string::npos) << r.out;
  const Corpus c = Corpus::Open(dir / "corpus");
  const CorpusSentence s = c.Load(0, test::DefaultInventory());
  ASSERT_EQ(s.mesh.num_frames(), frames);
  // frame_12 (natural order, not frame_1 frame_10 frame_11 frame_12) is lowered by 0.02.
  EXPECT_NEAR(s.mesh.frames(12, 3 * 152 + 1), face.vertices(152, 1) - 0.02f, 1e-5);
  // A second sentence whose frames do not match the corpus's topology: an error naming the frame.
  Mesh small = face;
  small.vertices.conservativeResize(400, 3);
  small.faces.clear();
  std::filesystem::create_directories(dir / "bad");
  WriteObj(dir / "bad/f0.obj", small);
  r = Speechmesh("corpus import --corpus " + (dir / "corpus") + " --frames " + (dir / "bad") + " --audio " +
                 wav + " --labels " + test::SharedData("cmu-arctic/arctic_a0009_phone.lab") + " --name bad");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.out.find("f0.obj': 400 vertices, the topology has 468 (not registered)"), std::string::npos)
      << r.out;
  // Break a file: info lists the problem and exits 1.
  std::filesystem::remove(c.PathOf(c.manifest().sentences[0].labels));
  r = Speechmesh("corpus info " + (dir / "corpus"));
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.out.find("problems: 1"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("sentence 'a0009'"), std::string::npos) << r.out;
}

}  // namespace
}  // namespace speechmesh
