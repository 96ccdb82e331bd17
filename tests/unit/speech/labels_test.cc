#include "core/speech/labels.h"

#include <gtest/gtest.h>

#include <sstream>

#include "core/base/error.h"
#include "tests/support/test_util.h"

namespace speechmesh {
namespace {

using test::DefaultInventory;
using test::ErrorOf;
using test::Ph;

LabelSequence Parse(const std::string& text, LabelReadOptions o = {}) {
  return ParseLabels(text, "test.lab", DefaultInventory(), o);
}

// Every sequence the readers produce is sorted, gap-free and non-overlapping.
void ExpectWellFormed(const LabelSequence& s) {
  for (std::size_t i = 0; i < s.labels.size(); ++i) {
    EXPECT_LE(s.labels[i].start, s.labels[i].end) << i;
    if (i > 0) {
      EXPECT_EQ(s.labels[i].start, s.labels[i - 1].end) << i;
    }
  }
}

TEST(Labels, HtsFullContextLabelsFromCmuArctic) {
  const std::string path = test::SharedData("cmu-arctic/arctic_a0009_phone.lab");
  SPEECHMESH_REQUIRE_DATA(path);
  const auto s = ReadLabelFile(path, DefaultInventory());
  EXPECT_EQ(s.format, LabelFormat::kHtk);
  ExpectWellFormed(s);
  // Independent reading: whitespace fields, the phone between '-' and '+', times / 10 for microseconds.
  std::istringstream in(test::ReadText(path));
  std::vector<std::tuple<long long, long long, std::string>> ref;
  long long a, b;
  std::string full;
  while (in >> a >> b >> full) {
    const auto m = full.find('-');
    ref.emplace_back(a / 10, b / 10, full.substr(m + 1, full.find('+', m) - m - 1));
  }
  ASSERT_EQ(ref.size(), 40u);
  ASSERT_EQ(s.labels.size(), ref.size());
  for (std::size_t i = 0; i < ref.size(); ++i) {
    EXPECT_EQ(s.labels[i].start, std::get<0>(ref[i]));
    EXPECT_EQ(s.labels[i].end, std::get<1>(ref[i]));
    EXPECT_EQ(s.labels[i].symbol, std::get<2>(ref[i]));
  }
  EXPECT_EQ(s.labels[0].phone, Ph("sil"));
  EXPECT_EQ(s.labels[1].phone, Ph("hh"));  // "x^sil-hh+iy=t..."
  EXPECT_EQ(s.labels[1].start, 130000);
  EXPECT_EQ(s.labels[1].end, 205000);
  EXPECT_EQ(s.end_time(), 3075000);
}

TEST(Labels, HtsStateLabelsMergeIntoTheirPhones) {
  const std::string phones = test::SharedData("cmu-arctic/arctic_a0009_phone.lab");
  const std::string states = test::SharedData("cmu-arctic/arctic_a0009_state.lab");
  SPEECHMESH_REQUIRE_DATA(states);
  const auto p = ReadLabelFile(phones, DefaultInventory());
  const auto s = ReadLabelFile(states, DefaultInventory());
  ASSERT_EQ(s.labels.size(), p.labels.size());  // 200 state lines, 5 per phone
  for (std::size_t i = 0; i < p.labels.size(); ++i) {
    EXPECT_EQ(s.labels[i].phone, p.labels[i].phone) << i;
    EXPECT_EQ(s.labels[i].start, p.labels[i].start) << i;
    EXPECT_EQ(s.labels[i].end, p.labels[i].end) << i;
  }
  const auto noaudio =
      ReadLabelFile(test::SharedData("cmu-arctic/arctic_a0001_phone_align_noaudio.lab"), DefaultInventory());
  EXPECT_EQ(noaudio.labels.size(), 37u);
  EXPECT_EQ(noaudio.labels[1].phone, Ph("ao"));  // "sil^sil-ao+th=er"
}

TEST(Labels, PraatLongTextFormatWithArpabetStress) {
  const std::string path = test::SharedData("praat-textgrids/bobby_phones.TextGrid");
  SPEECHMESH_REQUIRE_DATA(path);
  const auto s = ReadLabelFile(path, DefaultInventory());
  EXPECT_EQ(s.format, LabelFormat::kTextGrid);
  EXPECT_EQ(s.symbol_set, "arpabet");
  ExpectWellFormed(s);
  // The tier starts at 0.01247 s: a silence fills the gap from 0; then its 15 intervals, of which "PT"
  // (in "ripped") is read as p then t, each half of its interval.
  ASSERT_EQ(s.labels.size(), 17u);
  EXPECT_EQ(s.labels[8].phone, Ph("p"));
  EXPECT_EQ(s.labels[9].phone, Ph("t"));
  EXPECT_EQ(s.labels[8].symbol, "PT");
  EXPECT_EQ(s.labels[8].end, s.labels[9].start);
  EXPECT_NEAR(static_cast<double>(s.labels[8].end - s.labels[8].start),
              static_cast<double>(s.labels[9].end - s.labels[9].start), 1.0);
  ASSERT_EQ(s.warnings.size(), 1u);
  EXPECT_NE(s.warnings[0].find("'PT' read as the sequence p t"), std::string::npos) << s.warnings[0];
  EXPECT_EQ(s.labels[0].phone, Ph("sil"));
  EXPECT_EQ(s.labels[0].end, 12472);
  EXPECT_EQ(s.labels[1].symbol, "");
  EXPECT_EQ(s.labels[2].phone, Ph("b"));
  EXPECT_EQ(s.labels[2].start, 64691);
  EXPECT_EQ(s.labels[3].symbol, "AA1");
  EXPECT_EQ(s.labels[3].phone, Ph("aa"));
  EXPECT_EQ(s.labels[5].phone, Ph("iy"));  // IY0
}

TEST(Labels, PraatShortTextFormatIpaWithCrlf) {
  const std::string path = test::SharedData("praat-textgrids/mary.TextGrid");
  SPEECHMESH_REQUIRE_DATA(path);
  const auto s = ReadLabelFile(path, DefaultInventory());
  EXPECT_EQ(s.symbol_set, "ipa");
  ASSERT_EQ(s.labels.size(), 16u);
  const char* expected[] = {"sil", "m",  "ah", "r", "iy", "r", "ow", "l",
                            "d",   "th", "ah", "b", "er", "r", "l",  "sil"};
  for (std::size_t i = 0; i < 16; ++i)
    EXPECT_EQ(DefaultInventory().Name(s.labels[i].phone), expected[i]) << i;
  EXPECT_EQ(s.labels[1].start, 315420);
  EXPECT_EQ(s.end_time(), 1869687);
}

TEST(Labels, PraatShortTextFormatSampaTierPhons) {
  const std::string path = test::SharedData("praat-textgrids/damon_set_test.TextGrid");
  SPEECHMESH_REQUIRE_DATA(path);
  const auto s = ReadLabelFile(path, DefaultInventory());
  EXPECT_EQ(s.symbol_set, "sampa");
  ASSERT_EQ(s.labels.size(), 18u);
  EXPECT_EQ(s.labels[1].phone, Ph("d"));
  EXPECT_EQ(s.labels[2].phone, Ph("ey"));   // eI
  EXPECT_EQ(s.labels[10].phone, Ph("dh"));  // D of "the"
  EXPECT_EQ(s.labels[11].phone, Ph("ah"));  // V
  // Another tier by name: the words are not phonemes.
  LabelReadOptions o;
  o.tier = "words";
  const std::string err = ErrorOf([&] { ReadLabelFile(path, DefaultInventory(), o); });
  EXPECT_NE(err.find("unknown phoneme symbol 'damon'"), std::string::npos) << err;
  EXPECT_NE(err.find("tier 'words', interval 2"), std::string::npos) << err;
  o.lenient = true;
  const auto lenient = ReadLabelFile(path, DefaultInventory(), o);
  EXPECT_EQ(lenient.warnings.size(), 4u);  // damon fried the omelet
  for (const auto& l : lenient.labels) EXPECT_EQ(l.phone, Ph("sil"));
}

TEST(Labels, TextGridWithoutAPhoneTierListsItsTiers) {
  const std::string path = test::SharedData("praat-textgrids/bobby_words.TextGrid");
  SPEECHMESH_REQUIRE_DATA(path);
  const std::string err = ErrorOf([&] { ReadLabelFile(path, DefaultInventory()); });
  EXPECT_NE(err.find("bobby_words.TextGrid"), std::string::npos) << err;
  EXPECT_NE(err.find("'word', 'phrase'"), std::string::npos) << err;
  LabelReadOptions o;
  o.tier = "nope";
  EXPECT_NE(
      ErrorOf([&] { ReadLabelFile(path, DefaultInventory(), o); }).find("no interval tier named 'nope'"),
      std::string::npos);
}

TEST(Labels, PocketsphinxJsonPhoneAlignments) {
  const std::string path =
      test::SharedData("librivox-alignments/sense_and_sensibility_01_austen_64kb-0880.phone.json");
  SPEECHMESH_REQUIRE_DATA(path);
  const auto s = ReadLabelFile(path, DefaultInventory());
  EXPECT_EQ(s.format, LabelFormat::kJson);
  ExpectWellFormed(s);
  ASSERT_EQ(s.labels.size(), 28u);
  EXPECT_EQ(s.labels[0].phone, Ph("sil"));
  EXPECT_EQ(s.labels[0].end, 210000);
  EXPECT_EQ(s.labels[1].phone, Ph("hh"));  // "he"
  EXPECT_EQ(s.labels[2].phone, Ph("iy"));
  EXPECT_EQ(s.labels[2].end, 330000);
  EXPECT_EQ(s.end_time(), 2980000);
  for (const char* id : {"0870", "0890", "0920", "0930"}) {
    const auto other = ReadLabelFile(
        test::SharedData(std::string("librivox-alignments/sense_and_sensibility_01_austen_64kb-") + id +
                         ".phone.json"),
        DefaultInventory());
    ExpectWellFormed(other);
    EXPECT_GT(other.labels.size(), 30u) << id;
  }
}

TEST(Labels, WordLevelJsonAndVadLabelsAreRejectedClearly) {
  const std::string words =
      test::SharedData("librivox-alignments/sense_and_sensibility_01_austen_64kb-0880.json");
  const std::string vad =
      test::SharedData("librivox-alignments/sense_and_sensibility_01_austen_64kb-0880.lab");
  SPEECHMESH_REQUIRE_DATA(words);
  std::string err = ErrorOf([&] { ReadLabelFile(words, DefaultInventory()); });
  EXPECT_NE(err.find("no phone alignment"), std::string::npos) << err;
  err = ErrorOf([&] { ReadLabelFile(vad, DefaultInventory()); });
  EXPECT_NE(err.find("-0880.lab', line 1"), std::string::npos) << err;
  EXPECT_NE(err.find("'speech'"), std::string::npos) << err;
}

TEST(Labels, PlainSecondsWithGapsFilledBySilence) {
  const auto s = Parse("0.10 0.25 m\n0.25 0.40 aa\n0.50 0.60 p\n");
  EXPECT_EQ(s.format, LabelFormat::kPlain);
  ASSERT_EQ(s.labels.size(), 5u);
  EXPECT_EQ(s.labels[0].phone, Ph("sil"));
  EXPECT_EQ(s.labels[0].end, 100000);
  EXPECT_EQ(s.labels[3].phone, Ph("sil"));  // the gap 0.40-0.50
  EXPECT_EQ(s.labels[4].phone, Ph("p"));
  EXPECT_EQ(s.PhoneAt(300000, Ph("sil")), Ph("aa"));
  EXPECT_EQ(s.PhoneAt(250000, Ph("sil")), Ph("aa"));   // start inclusive
  EXPECT_EQ(s.PhoneAt(600000, Ph("sil")), Ph("sil"));  // end exclusive
}

TEST(Labels, FormatDetection) {
  EXPECT_EQ(DetectLabelFormat("0 1300000 sil\n1300000 2000000 a\n"), LabelFormat::kHtk);
  EXPECT_EQ(DetectLabelFormat("0.0 0.13 sil\n"), LabelFormat::kPlain);
  EXPECT_EQ(DetectLabelFormat("  {\"w\": []}"), LabelFormat::kJson);
  EXPECT_EQ(DetectLabelFormat("File type = \"ooTextFile\"\n"), LabelFormat::kTextGrid);
  // Overridable: integer times read as plain seconds.
  LabelReadOptions o;
  o.format = LabelFormat::kPlain;
  const auto s = Parse("0 1 aa\n1 2 b\n", o);
  EXPECT_EQ(s.labels[1].end, 2000000);
}

TEST(Labels, ErrorsNameFileLineAndSymbol) {
  std::string err = ErrorOf([] { Parse("0.0 0.1 sil\n0.1 0.2 qx\n"); });
  EXPECT_NE(err.find("labels 'test.lab', line 2: unknown phoneme symbol 'qx'"), std::string::npos) << err;
  err = ErrorOf([] { Parse("0.0 0.2 aa\n0.1 0.3 b\n"); });
  EXPECT_NE(err.find("overlapping"), std::string::npos) << err;
  EXPECT_NE(err.find("line 2"), std::string::npos) << err;
  err = ErrorOf([] { Parse("0.3 0.2 aa\n"); });
  EXPECT_NE(err.find("negative duration"), std::string::npos) << err;
  err = ErrorOf([] { Parse("0.5 0.6 aa\n0.1 0.2 b\n"); });
  EXPECT_NE(err.find("not sorted"), std::string::npos) << err;
  err = ErrorOf([] { Parse("0.0 x aa\n"); });
  EXPECT_NE(err.find("line 1"), std::string::npos) << err;
  err = ErrorOf([] {
    LabelReadOptions o;
    o.format = LabelFormat::kPlain;
    Parse("0 10 sil extra\n", o);
  });
  EXPECT_NE(err.find("fields"), std::string::npos) << err;
  err = ErrorOf([] { Parse(""); });
  EXPECT_NE(err.find("no labels"), std::string::npos) << err;
  err = ErrorOf([] { ReadLabelFile("/nonexistent/x.lab", DefaultInventory()); });
  EXPECT_NE(err.find("/nonexistent/x.lab"), std::string::npos) << err;
  err = ErrorOf([] {
    Parse(
        "File type = \"ooTextFile\"\nObject class = \"TextGrid\"\n0 1 <exists> 1 \"IntervalTier\" \"phone\" "
        "0 1 2 0 0.5 \"a\"\n");
  });
  EXPECT_NE(err.find("TextGrid ends early"), std::string::npos) << err;
  err = ErrorOf([] { Parse("{\"w\": [{\"t\": \"x\", \"w\": [{\"b\": 0.1, \"t\": \"AA\"}]}]}"); });
  EXPECT_NE(err.find("word 1 'x', phone 1: missing number 'd'"), std::string::npos) << err;
}

TEST(Labels, LenientModeMapsUnknownSymbolsToSilenceWithAWarning) {
  LabelReadOptions o;
  o.lenient = true;
  const auto s = Parse("0.0 0.1 aa\n0.1 0.2 qx\n", o);
  ASSERT_EQ(s.labels.size(), 2u);
  EXPECT_EQ(s.labels[1].phone, Ph("sil"));
  ASSERT_EQ(s.warnings.size(), 1u);
  EXPECT_NE(s.warnings[0].find("line 2"), std::string::npos) << s.warnings[0];
  EXPECT_NE(s.warnings[0].find("'qx'"), std::string::npos) << s.warnings[0];
}

TEST(Labels, TextGridInUtf16IsRead) {
  // Praat writes UTF-16 when a label needs it: build one from a UTF-8 short-format grid.
  const std::string utf8 =
      "File type = \"ooTextFile\"\nObject class = "
      "\"TextGrid\"\n\n0\n1\n<exists>\n1\n\"IntervalTier\"\n\"phone\"\n0\n1\n2\n"
      "0\n0.5\n\"m\"\n0.5\n1\n\"a\"\n";
  std::string utf16 = "\xFF\xFE";
  for (char c : utf8) {
    utf16 += c;
    utf16 += '\0';
  }
  const auto s = Parse(utf16);
  ASSERT_EQ(s.labels.size(), 2u);
  EXPECT_EQ(s.labels[0].phone, Ph("m"));
  EXPECT_EQ(s.labels[1].start, 500000);
}

TEST(Labels, PlainFormatterRoundTrips) {
  const auto s = Parse("0.10 0.25 m\n0.25 0.40 AA1\n");
  const auto again = Parse(FormatPlainLabels(s, DefaultInventory()));
  ASSERT_EQ(again.labels.size(), s.labels.size());
  for (std::size_t i = 0; i < s.labels.size(); ++i) {
    EXPECT_EQ(again.labels[i].start, s.labels[i].start);
    EXPECT_EQ(again.labels[i].phone, s.labels[i].phone);
  }
}

}  // namespace
}  // namespace speechmesh
