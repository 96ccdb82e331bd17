// The demo corpus behaves like the paper's data: lips close at every p/b/m in the true tracks, the capture
// loses a share of those closures, mouth opening follows loudness, the same seed gives the same bytes, and
// the same generator works on the real MediaPipe face.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <sstream>

#include "core/face/corpus.h"
#include "demo/articulation.h"
#include "demo/corpus_synth.h"
#include "tests/support/test_util.h"

namespace speechmesh {
namespace {

namespace fs = std::filesystem;

std::vector<std::vector<double>> ReadCsv(const std::string& path, std::vector<std::string>* header) {
  std::istringstream in(test::ReadText(path));
  std::string line;
  std::getline(in, line);
  std::stringstream hs(line);
  std::string cell;
  while (std::getline(hs, cell, ',')) header->push_back(cell);
  std::vector<std::vector<double>> rows;
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::vector<double> r;
    while (std::getline(ss, cell, ',')) r.push_back(std::stod(cell));
    rows.push_back(r);
  }
  return rows;
}

double LipDistance(const MeshSequence& m, int f, const Landmarks& lm) {
  const auto r = m.frames.row(f);
  double s = 0.0;
  for (int c = 0; c < 3; ++c) s += std::pow(r[3 * lm.upper_lip + c] - r[3 * lm.lower_lip + c], 2);
  return std::sqrt(s);
}

struct Stats {
  int bilabials = 0;
  int closed_true = 0;  // true tracks closed within +-40 ms of the centre
  int lost = 0;         // captured frames within +-40 ms all open
  double loudness_corr = 0.0;
};

Stats Measure(const Corpus& c, double tolerance) {
  const auto& inv = test::DefaultInventory();
  const auto& lm = c.manifest().landmarks;
  Stats st;
  double sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
  long n = 0;
  for (std::size_t i = 0; i < c.size(); ++i) {
    const CorpusSentence s = c.Load(i, inv);
    std::vector<std::string> header;
    const auto rows = ReadCsv(c.PathOf(c.manifest().sentences[i].tracks), &header);
    EXPECT_EQ(header.back(), "lip_distance");
    const ArticulationModel model(inv);
    const auto loud =
        model.Loudness(s.audio.samples, s.audio.sample_rate, 50.0, static_cast<int>(rows.size()));
    for (std::size_t k = 0; k < rows.size(); ++k) {
      const double x = rows[k].back(), y = loud[k];
      sx += x, sy += y, sxx += x * x, syy += y * y, sxy += x * y, ++n;
    }
    for (const auto& l : s.labels.labels) {
      if (!inv.IsBilabial(l.phone)) continue;
      ++st.bilabials;
      const double centre = (l.start + l.end) / 2e6;
      double true_min = 1e9, cap_min = 1e9;
      for (std::size_t k = 0; k < rows.size(); ++k) {
        if (std::abs(rows[k][0] - centre) <= 0.04 + 1e-9) true_min = std::min(true_min, rows[k].back());
      }
      for (int f = 0; f < s.mesh.num_frames(); ++f) {
        if (std::abs(f / 25.0 - centre) <= 0.04 + 1e-9)
          cap_min = std::min(cap_min, LipDistance(s.mesh, f, lm));
      }
      st.closed_true += true_min <= tolerance ? 1 : 0;
      st.lost += cap_min > tolerance ? 1 : 0;
    }
  }
  st.loudness_corr =
      (sxy / n - sx / n * sy / n) / std::sqrt((sxx / n - sx * sx / n / n) * (syy / n - sy * sy / n / n));
  return st;
}

TEST(DemoCorpus, BehavesLikeThePapersData) {
  test::TempDir dir;
  DemoCorpusOptions o;
  o.out = dir / "demo";
  o.sentences = 20;
  std::vector<std::string> progress;
  const auto sum = SynthesizeDemoCorpus(o, [&](const std::string& l) { progress.push_back(l); });
  EXPECT_EQ(sum.sentences, 20);
  EXPECT_EQ(progress.size(), 20u);
  EXPECT_GE(sum.vertices, 2000);
  const Corpus c = Corpus::Open(o.out);
  const CorpusReport r = c.Check(test::DefaultInventory());
  EXPECT_TRUE(r.problems.empty()) << r.problems[0].ToString();
  EXPECT_EQ(c.MouthRegion().empty(), false);
  // Closed lips: within 2 % of the mouth width (1 mm on this 5.2 cm mouth).
  const auto& V = c.topology().vertices;
  const double width =
      (V.row(c.manifest().landmarks.mouth_right) - V.row(c.manifest().landmarks.mouth_left)).norm();
  const Stats st = Measure(c, 0.02 * width);
  ASSERT_GT(st.bilabials, 20);
  EXPECT_EQ(st.closed_true, st.bilabials);
  // The capture loses some closures at a tolerance above its noise (4 % of the width), but not most.
  const Stats cap = Measure(c, 0.04 * width);
  const double lost = static_cast<double>(cap.lost) / cap.bilabials;
  std::printf(
      "demo corpus: %d bilabials, all closed in the true tracks; capture lost %.0f %% of the closures; "
      "corr(lip distance, loudness) = %.2f\n",
      cap.bilabials, 100.0 * lost, cap.loudness_corr);
  EXPECT_GE(lost, 0.05);
  EXPECT_LE(lost, 0.6);
  EXPECT_GT(cap.loudness_corr, 0.4);
}

// Two runs of the command (fresh processes, as a user runs it) with the same seed write the same bytes.
TEST(DemoCorpus, TheSameSeedGivesTheSameBytes) {
  test::TempDir dir;
  const std::string cmd = std::string(SPEECHMESH_BINARY) + " corpus synth --sentences 3 > /dev/null --out ";
  ASSERT_EQ(std::system((cmd + (dir / "a")).c_str()), 0);
  ASSERT_EQ(std::system((cmd + (dir / "b")).c_str()), 0);
  ASSERT_EQ(std::system((cmd + (dir / "c") + " --seed 2").c_str()), 0);
  int compared = 0;
  for (const auto& e : fs::recursive_directory_iterator(dir / "a")) {
    if (!e.is_regular_file()) continue;
    const std::string rel = fs::relative(e.path(), dir / "a").string();
    EXPECT_EQ(test::ReadText(e.path().string()) == test::ReadText(dir / ("b/" + rel)), true) << rel;
    ++compared;
  }
  EXPECT_GE(compared, 3 * 4 + 3);
  EXPECT_NE(test::ReadText(dir / "a/sentences/s001/frames.npy"),
            test::ReadText(dir / "c/sentences/s001/frames.npy"));
}

TEST(DemoCorpus, WorksOnTheRealMediapipeFace) {
  const std::string obj = test::SharedData("mediapipe-face-geometry/canonical_face_model.obj");
  SPEECHMESH_REQUIRE_DATA(obj);
  test::TempDir dir;
  test::WriteText(dir / "lm.toml",
                  "upper_lip = 13\nlower_lip = 14\nmouth_left = 61\nmouth_right = 291\nchin = 152\n");
  DemoCorpusOptions o;
  o.out = dir / "mp";
  o.sentences = 4;
  o.mesh = obj;
  o.landmarks = dir / "lm.toml";
  SynthesizeDemoCorpus(o, {});
  const Corpus c = Corpus::Open(o.out);
  EXPECT_EQ(c.num_vertices(), 468);
  const CorpusReport r = c.Check(test::DefaultInventory());
  EXPECT_TRUE(r.problems.empty()) << r.problems[0].ToString();
  const auto& V = c.topology().vertices;
  const double width = (V.row(291) - V.row(61)).norm();
  const Stats st = Measure(c, 0.02 * width);
  EXPECT_EQ(st.closed_true, st.bilabials);
  EXPECT_GT(st.bilabials, 3);
}

}  // namespace
}  // namespace speechmesh
