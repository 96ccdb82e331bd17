// A face rig's take set as a channels corpus (importers/channel_take.h, `corpus import --channels`): the
// real FACEGOOD takes from ../shared/data/facegood (116 named weights from a .npy, no labels), their
// channel-name files in both formats, training without labels, and eval --real-faces on a held-out take,
// other tools' tracks (--peer-tracks) judged beside it.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/face/corpus.h"
#include "core/face/mesh.h"
#include "importers/channel_take.h"
#include "tests/support/test_util.h"

namespace speechmesh {
namespace {

std::string Facegood(const std::string& f) { return test::SharedData("facegood/" + f); }

// A .npy of '<U3' strings written by hand: 'ab' and 'xyz', UTF-32LE, NUL-padded.
std::string StringNpy() {
  std::string header = "{'descr': '<U3', 'fortran_order': False, 'shape': (2L,), }";
  while ((10 + header.size() + 1) % 64 != 0) header += ' ';
  header += '\n';
  std::string b = "\x93NUMPY";
  b += '\x01';
  b += '\x00';
  b += static_cast<char>(header.size() & 0xff);
  b += static_cast<char>(header.size() >> 8);
  b += header;
  for (const char* s : {"ab", "xyz"}) {
    for (int k = 0; k < 3; ++k) {
      const char c = k < static_cast<int>(std::strlen(s)) ? s[k] : '\0';
      b += c;
      b.append(3, '\0');
    }
  }
  return b;
}

TEST(ChannelNames, TextAndNumpyListsReadAlike) {
  EXPECT_EQ(ParseNpyStrings(StringNpy(), "hand.npy"), (std::vector<std::string>{"ab", "xyz"}));
  std::string bad = StringNpy();
  bad.pop_back();
  EXPECT_NE(test::ErrorOf([&] { ParseNpyStrings(bad, "hand.npy"); }).find("hand.npy"), std::string::npos);

  const std::string txt = Facegood("bsname.txt"), npy = Facegood("shirley_1119_bs_name.npy");
  SPEECHMESH_REQUIRE_DATA(txt);
  SPEECHMESH_REQUIRE_DATA(npy);
  const std::vector<std::string> a = ReadChannelNames(txt), b = ReadChannelNames(npy);
  ASSERT_EQ(a.size(), 116U);  // its first line, "116", is the count
  EXPECT_EQ(a.front(), "brow_lower_l");
  EXPECT_EQ(a, b);  // the same list in the two formats
  const std::vector<std::string> c = ReadChannelNames(Facegood("shirley_1015_bs_name.npy"));
  ASSERT_EQ(c.size(), 116U);
  EXPECT_NE(c, a);  // the other order

  test::TempDir dir;
  test::WriteText(dir / "dup.txt", "jawOpen\nmouthClose\njawOpen\n");
  EXPECT_NE(test::ErrorOf([&] { ReadChannelNames(dir / "dup.txt"); }).find("'jawOpen' is listed twice"),
            std::string::npos);
  test::WriteText(dir / "none.txt", "3\n\n");
  EXPECT_NE(test::ErrorOf([&] { ReadChannelNames(dir / "none.txt"); }).find("none found"), std::string::npos);
}

TEST(ChannelsCorpus, FacegoodTakesWithoutLabelsTrainACModelAndAreJudgedOnAHeldOutTake) {
  const std::string names = Facegood("shirley_1015_bs_name.npy");
  SPEECHMESH_REQUIRE_DATA(names);
  test::TempDir dir;
  const std::string corpus = dir / "fg";
  const std::string common =
      " --channels " + names + " --fps 30 --lip-open mouth_stretch_c --lip-close mouth_chew_c";
  for (const char* take : {"3_15", "3_16"}) {
    const auto r =
        test::RunCommand(test::CliBinary() + " corpus import --corpus " + corpus + common + " --frames " +
                         Facegood(std::string("bs_value_1114_") + take + ".npy") + " --audio " +
                         Facegood(std::string("1114_") + take + ".wav") + " --name " + take);
    ASSERT_EQ(r.status, 0) << r.out;
    EXPECT_NE(r.out.find("without labels"), std::string::npos) << r.out;
  }
  const Corpus c = Corpus::Open(corpus);
  ASSERT_TRUE(c.manifest().is_channels());
  EXPECT_EQ(c.manifest().channels.size(), 116U);
  EXPECT_EQ(c.manifest().channels[static_cast<std::size_t>(c.manifest().landmarks.upper_lip)],
            "mouth_stretch_c");
  const CorpusSentence s = c.Load(0, test::DefaultInventory());
  EXPECT_FALSE(s.labelled);
  EXPECT_EQ(s.mesh.num_frames(), 1472);
  EXPECT_EQ(test::RunCommand(test::CliBinary() + " corpus info " + corpus).status, 0);

  // Bad input names what is wrong: a lip channel the rig lacks; frames of another width.
  auto r = test::RunCommand(test::CliBinary() + " corpus import --corpus " + (dir / "x") + " --channels " +
                            names + " --frames " + Facegood("bs_value_1114_3_16.npy") + " --audio " +
                            Facegood("1114_3_16.wav"));
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.out.find("lip_open = 'jawOpen' is not among the channels"), std::string::npos) << r.out;
  test::WriteText(dir / "short.txt", "a\nb\nc\n");
  r = test::RunCommand(test::CliBinary() + " corpus import --corpus " + (dir / "y") + " --channels " +
                       (dir / "short.txt") + " --frames " + Facegood("bs_value_1114_3_16.npy") + " --audio " +
                       Facegood("1114_3_16.wav"));
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.out.find("(frames, 3) expected"), std::string::npos) << r.out;

  // An x model needs labels: the error names the corpus's first unlabelled sentence, once; c trains.
  r = test::RunCommand(test::CliBinary() + " train --corpus " + corpus + " --trees 4 --out " +
                       (dir / "x.smm"));
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.out.find("2 sentence(s) of corpus"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("(the first: '3_15')"), std::string::npos) << r.out;
  r = test::RunCommand(test::CliBinary() + " train --corpus " + corpus + " --features c --trees 4 --out " +
                       (dir / "c.smm"));
  ASSERT_EQ(r.status, 0) << r.out;

  // Judged on the held-out take: the rig's jaw follows the loudness (at a frame's lag); every setup has a
  // row; the mouth error is in weights.
  r = test::RunCommand(test::CliBinary() + " eval --real-faces --corpus " + corpus +
                       " --test-sentences 3_16 --trees 4 --out " + (dir / "eval"));
  ASSERT_EQ(r.status, 0) << r.out;
  const std::string md = test::ReadText(dir / "eval/real-faces.md");
  for (const char* row : {"| loudness |", "| mean | 0.000", "| c |", "| c-ridge |", "mouth error (weight)"})
    EXPECT_NE(md.find(row), std::string::npos) << row << "\n" << md;
  const auto at = md.find("| loudness | ");
  ASSERT_NE(at, std::string::npos);
  EXPECT_GT(std::stod(md.substr(at + 13, 5)), 0.4) << md;
}

// Other tools' tracks judged beside the setups (eval --peer-tracks): tracks made here from the held-out
// take's own rig opening, |mouth_stretch_c - mouth_chew_c| at its 30 fps frames, follow it at r 1 (up to
// the 50 fps grid the tracks are read on), negated at r -1, 200 ms late at a lag of 200 ms; the closures
// counted are the rig's own runs at or below 0.04, computed here. A malformed track is an error naming it.
TEST(ChannelsCorpus, PeerTracksAreJudgedBesideTheSetupsOnTheSameTruth) {
  const std::string names = Facegood("shirley_1015_bs_name.npy");
  SPEECHMESH_REQUIRE_DATA(names);
  test::TempDir dir;
  const std::string corpus = dir / "fg";
  for (const char* take : {"3_15", "3_16"}) {  // the first only as the fold's training take
    const auto r =
        test::RunCommand(test::CliBinary() + " corpus import --corpus " + corpus + " --channels " + names +
                         " --fps 30 --lip-open mouth_stretch_c --lip-close mouth_chew_c --frames " +
                         Facegood(std::string("bs_value_1114_") + take + ".npy") + " --audio " +
                         Facegood(std::string("1114_") + take + ".wav") + " --name " + take);
    ASSERT_EQ(r.status, 0) << r.out;
  }
  const Corpus c = Corpus::Open(corpus);
  const CorpusSentence s = c.Load(c.IndexOf("3_16"), test::DefaultInventory());
  const int open = c.manifest().landmarks.upper_lip, close = c.manifest().landmarks.lower_lip;
  std::vector<double> truth;
  for (Eigen::Index f = 0; f < s.mesh.frames.rows(); ++f)
    truth.push_back(std::abs(s.mesh.frames(f, 3 * open) - s.mesh.frames(f, 3 * close)));
  int true_closures = 0;
  for (std::size_t f = 0; f < truth.size(); ++f)
    true_closures += truth[f] <= 0.04 && (f == 0 || truth[f - 1] > 0.04) ? 1 : 0;
  ASSERT_GT(true_closures, 5);
  const auto write = [&](const std::string& peer, double shift_s, double sign, bool closes) {
    std::filesystem::create_directories(dir / ("peers/" + peer));
    std::ostringstream o;
    o << "t,opening,closed\n";
    for (std::size_t f = 0; f < truth.size(); ++f)
      o << f / 30.0 + shift_s << ',' << sign * truth[f] << ',' << (closes && truth[f] <= 0.04 ? 1 : 0)
        << '\n';
    test::WriteText(dir / ("peers/" + peer + "/3_16.csv"), o.str());
  };
  write("same", 0.0, 1.0, true);
  write("negated", 0.0, -1.0, false);
  write("late", 0.2, 1.0, true);
  {  // the same track written with CRLF line ends reads alike
    std::string crlf;
    for (const char ch : test::ReadText(dir / "peers/same/3_16.csv"))
      crlf += ch == '\n' ? std::string("\r\n") : std::string(1, ch);
    std::filesystem::create_directories(dir / "peers/same-crlf");
    test::WriteText(dir / "peers/same-crlf/3_16.csv", crlf);
  }
  const auto e = test::RunCommand(test::CliBinary() + " eval --real-faces --corpus " + corpus +
                                  " --test-sentences 3_16 --setups loudness --peer-tracks " +
                                  (dir / "peers") + " --out " + (dir / "eval"));
  ASSERT_EQ(e.status, 0) << e.out;
  const auto j = nlohmann::json::parse(test::ReadText(dir / "eval/real-faces.json"));
  const auto& sum = j.at("summary");
  EXPECT_GT(sum.at("same").at("r").get<double>(), 0.98) << sum.dump();
  EXPECT_NEAR(sum.at("same").at("lag_ms").get<double>(), 0.0, 20.0) << sum.dump();
  EXPECT_EQ(sum.at("same").at("closures").get<int>(), true_closures);
  EXPECT_EQ(sum.at("same").at("closures_found").get<int>(), true_closures);
  EXPECT_EQ(sum.at("same-crlf").at("r").get<double>(), sum.at("same").at("r").get<double>());
  EXPECT_LT(sum.at("negated").at("r").get<double>(), -0.98) << sum.dump();
  EXPECT_EQ(sum.at("negated").at("closures_found").get<int>(), 0);
  EXPECT_NEAR(sum.at("late").at("lag_ms").get<double>(), 200.0, 20.0) << sum.dump();
  EXPECT_NE(test::ReadText(dir / "eval/real-faces.md").find("| same | "), std::string::npos);

  test::WriteText(dir / "peers/late/3_16.csv", "t,opening,closed\n0.0,0.1,0\n0.02,x,0\n");
  const auto bad = test::RunCommand(test::CliBinary() + " eval --real-faces --corpus " + corpus +
                                    " --test-sentences 3_16 --setups loudness --peer-tracks " +
                                    (dir / "peers") + " --out " + (dir / "eval2"));
  EXPECT_NE(bad.status, 0);
  EXPECT_NE(bad.out.find("peer track '" + (dir / "peers/late/3_16.csv") + "', line 3"), std::string::npos)
      << bad.out;
}

// The real Live Link Face take, without labels, judged on its held-out last fifth: the split cuts a
// channels corpus on a frame as it does a mesh corpus.
TEST(ChannelsCorpus, ALiveLinkTakeWithoutLabelsIsJudgedOnItsTail) {
  const std::string csv = test::SharedData("livelink-take/take.csv"),
                    wav = test::SharedData("livelink-take/audio.wav");
  SPEECHMESH_REQUIRE_DATA(csv);
  test::TempDir dir;
  auto r = test::RunCommand(test::CliBinary() + " corpus import-livelink --corpus " + (dir / "ll") +
                            " --csv " + csv + " --audio " + wav);
  ASSERT_EQ(r.status, 0) << r.out;
  r = test::RunCommand(test::CliBinary() + " eval --real-faces --corpus " + (dir / "ll") +
                       " --test-split 0.2 --trees 4 --out " + (dir / "eval"));
  ASSERT_EQ(r.status, 0) << r.out;
  const Corpus whole = Corpus::Open(dir / "ll"), split = Corpus::Open(dir / "eval/split-corpus");
  ASSERT_TRUE(split.manifest().is_channels());
  const CorpusSentence s = whole.Load(0, test::DefaultInventory()),
                       head = split.Load(split.IndexOf("take-head"), test::DefaultInventory()),
                       tail = split.Load(split.IndexOf("take-tail"), test::DefaultInventory());
  EXPECT_FALSE(tail.labelled);
  EXPECT_EQ(head.mesh.num_frames() + tail.mesh.num_frames(), s.mesh.num_frames());
  EXPECT_EQ(tail.mesh.frames.row(0), s.mesh.frames.row(head.mesh.num_frames()));
  const std::string md = test::ReadText(dir / "eval/real-faces.md");
  EXPECT_NE(md.find("Held-out tail (20 %)"), std::string::npos) << md;
  EXPECT_NE(md.find("mouth error (weight)"), std::string::npos) << md;
}

}  // namespace
}  // namespace speechmesh
