// Biwi import on fixtures written in the corpus's own binary layout: per-sequence tars of .vl frames (both
// count widths), a template OBJ, 44.1 kHz audio and labels; plus a truncated frame and a wrong count.
#include "importers/biwi.h"

#include <archive.h>
#include <archive_entry.h>
#include <gtest/gtest.h>
#include <sndfile.h>

#include <cmath>
#include <cstring>
#include <filesystem>

#include "core/face/corpus.h"
#include "tests/support/test_util.h"

namespace speechmesh {
namespace {

namespace fs = std::filesystem;
constexpr int kVertices = 23370;  // the Biwi mesh: 190 x 123 grid here

Vertices Grid(float t) {
  Vertices v(kVertices, 3);
  for (int i = 0; i < kVertices; ++i) {
    const float x = static_cast<float>(i % 190) - 95.0f, y = static_cast<float>(i / 190) - 61.0f;
    v(i, 0) = x;
    v(i, 1) = y;
    v(i, 2) = 30.0f * std::exp(-(x * x + y * y) / 3000.0f) + t;
  }
  return v;
}

std::string Vl(const Vertices& v, int width, long count) {
  std::string out(static_cast<std::size_t>(width), '\0');
  const std::uint64_t n = static_cast<std::uint64_t>(count);
  std::memcpy(out.data(), &n, static_cast<std::size_t>(width));
  out.append(reinterpret_cast<const char*>(v.data()), static_cast<std::size_t>(v.size()) * 4);
  return out;
}

void WriteTar(const std::string& path, const std::vector<std::pair<std::string, std::string>>& members) {
  archive* a = archive_write_new();
  archive_write_set_format_ustar(a);
  ASSERT_EQ(archive_write_open_filename(a, path.c_str()), ARCHIVE_OK);
  for (const auto& [name, data] : members) {
    archive_entry* e = archive_entry_new();
    archive_entry_set_pathname(e, name.c_str());
    archive_entry_set_size(e, static_cast<la_int64_t>(data.size()));
    archive_entry_set_filetype(e, AE_IFREG);
    archive_entry_set_perm(e, 0644);
    archive_write_header(a, e);
    archive_write_data(a, data.data(), data.size());
    archive_entry_free(e);
  }
  archive_write_close(a);
  archive_write_free(a);
}

void WriteWav44k(const std::string& path, double seconds) {
  SF_INFO info{};
  info.samplerate = 44100;
  info.channels = 1;
  info.format = SF_FORMAT_WAV | SF_FORMAT_PCM_16;
  SNDFILE* sf = sf_open(path.c_str(), SFM_WRITE, &info);
  ASSERT_NE(sf, nullptr);
  std::vector<float> x(static_cast<std::size_t>(seconds * 44100));
  for (std::size_t i = 0; i < x.size(); ++i)
    x[i] = 0.2f * static_cast<float>(std::sin(0.05 * static_cast<double>(i)));
  sf_writef_float(sf, x.data(), static_cast<sf_count_t>(x.size()));
  sf_close(sf);
}

struct BiwiFixture {
  test::TempDir root;
  BiwiFixture() {
    fs::create_directories(root.path() / "faces" / "M1");
    fs::create_directories(root.path() / "rigid_scans");
    fs::create_directories(root.path() / "audio");
    fs::create_directories(root.path() / "phonemes");
    Mesh t;
    t.vertices = Grid(0.0f);
    for (int i = 0; i + 191 < kVertices; i += 97) t.faces.push_back({i, i + 1, i + 190});
    WriteObj((root.path() / "rigid_scans" / "M1.obj").string(), t);
    // 01: 4-byte counts; 02: 8-byte counts; 03: a truncated frame; 04: a frame of another vertex count.
    for (int seq = 1; seq <= 4; ++seq) {
      std::vector<std::pair<std::string, std::string>> members;
      for (int f = 0; f < 25; ++f) {
        std::string data = Vl(Grid(0.1f * static_cast<float>(f)), seq == 2 ? 8 : 4, kVertices);
        if (seq == 3 && f == 11) data.resize(data.size() - 6);
        if (seq == 4 && f == 5) data = Vl(Grid(0.0f).topRows(100), 4, 100);
        members.emplace_back("0" + std::to_string(seq) + "/frame_" + std::to_string(f) + ".vl", data);
      }
      WriteTar((root.path() / "faces" / "M1" / ("0" + std::to_string(seq) + ".tar")).string(), members);
      WriteWav44k((root.path() / "audio" / ("M1_0" + std::to_string(seq) + "_cut.wav")).string(), 1.0);
      test::WriteText((root.path() / "phonemes" / ("M1_0" + std::to_string(seq) + ".lab")).string(),
                      "0 3000000 sil\n3000000 6000000 m\n6000000 10000000 aa\n");
    }
  }
};

TEST(BiwiImport, ReadsTheRealLayoutAndReportsBrokenSequences) {
  BiwiFixture fx;
  const std::string region = test::SharedData("biwi-regions/lve_mouth_region_indices.txt");
  SPEECHMESH_REQUIRE_DATA(region);
  BiwiImportOptions o;
  o.root = fx.root.path().string();
  o.subject = "M1";
  o.out = fx.root / "corpus";
  o.mouth_region = region;
  o.sequences = {"01", "02", "03", "04"};
  std::vector<std::string> lines;
  const auto r = ImportBiwi(o, [&](const std::string& l) { lines.push_back(l); });
  EXPECT_EQ(r.imported, 2);
  ASSERT_EQ(r.errors.size(), 2u);
  EXPECT_NE(r.errors[0].find("sentence 'M1_03'"), std::string::npos) << r.errors[0];
  EXPECT_NE(r.errors[0].find("03.tar:03/frame_11.vl"), std::string::npos) << r.errors[0];
  EXPECT_NE(r.errors[1].find("frame_5.vl': 100 vertices, the template has 23370"), std::string::npos)
      << r.errors[1];
  EXPECT_FALSE(r.warnings.empty());  // landmarks were estimated

  const Corpus c = Corpus::Open(o.out);
  EXPECT_EQ(c.size(), 2u);
  EXPECT_EQ(c.num_vertices(), kVertices);
  EXPECT_EQ(c.MouthRegion().size(), 4996u);
  const CorpusReport rep = c.Check(test::DefaultInventory());
  EXPECT_TRUE(rep.problems.empty()) << rep.problems[0].ToString();
  for (std::size_t s = 0; s < 2; ++s) {
    const CorpusSentence cs = c.Load(s, test::DefaultInventory());
    ASSERT_EQ(cs.mesh.num_frames(), 25);
    // Frames in natural order (frame_2 before frame_10) with the values written.
    EXPECT_FLOAT_EQ(cs.mesh.frames(10, 2), Grid(1.0f)(0, 2));
    EXPECT_EQ(cs.audio.sample_rate, 16000);
    EXPECT_EQ(cs.labels.labels[1].phone, test::Ph("m"));
  }
}

TEST(BiwiImport, MissingPiecesAreClearErrors) {
  BiwiFixture fx;
  BiwiImportOptions o;
  o.root = fx.root.path().string();
  o.subject = "F9";
  o.out = fx.root / "c1";
  EXPECT_NE(test::ErrorOf([&] { ImportBiwi(o, {}); }).find("rigid_scans/F9.obj': no such file"),
            std::string::npos);
  o.subject = "M1";
  o.landmarks = fx.root / "lm.toml";
  test::WriteText(o.landmarks,
                  "upper_lip = 10\nlower_lip = 11\nmouth_left = 12\nmouth_right = 13\nchin = 14\n");
  o.sequences = {"01", "07"};
  fs::remove(fx.root.path() / "phonemes" / "M1_01.lab");
  const auto r = ImportBiwi(o, {});
  EXPECT_EQ(r.imported, 0);
  ASSERT_EQ(r.errors.size(), 2u);
  EXPECT_NE(r.errors[0].find("no labels 'M1_01.*'"), std::string::npos) << r.errors[0];
  EXPECT_NE(r.errors[1].find("sentence 'M1_07': no frames"), std::string::npos) << r.errors[1];
}

}  // namespace
}  // namespace speechmesh
