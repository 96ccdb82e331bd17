#include "core/speech/phonemes.h"

#include <gtest/gtest.h>

#include "core/base/error.h"
#include "tests/support/test_util.h"

namespace speechmesh {
namespace {

using test::DefaultInventory;
using test::Ph;

std::string MapName(const char* symbol, const char* set) {
  const auto& inv = DefaultInventory();
  const auto id = inv.Map(symbol, inv.FindSet(set));
  return id ? inv.Name(*id) : "<unknown>";
}

TEST(Inventory, DefaultIsThe39ArpabetPhonemesPlusSilence) {
  const auto& inv = DefaultInventory();
  EXPECT_EQ(inv.size(), 40);
  EXPECT_EQ(inv.Name(inv.silence()), "sil");
  const char* cmudict[] = {"aa", "ae", "ah", "ao", "aw", "ay", "b",  "ch", "d", "dh", "eh", "er", "ey",
                           "f",  "g",  "hh", "ih", "iy", "jh", "k",  "l",  "m", "n",  "ng", "ow", "oy",
                           "p",  "r",  "s",  "sh", "t",  "th", "uh", "uw", "v", "w",  "y",  "z",  "zh"};
  for (const char* p : cmudict) EXPECT_TRUE(inv.Find(p).has_value()) << p;
  for (int id = 0; id < inv.size(); ++id) {
    const std::string& n = inv.Name(id);
    EXPECT_EQ(inv.IsBilabial(id), n == "p" || n == "b" || n == "m") << n;
  }
}

TEST(Inventory, ArpabetIgnoresStressAndCase) {
  EXPECT_EQ(MapName("AA1", "arpabet"), "aa");
  EXPECT_EQ(MapName("iy0", "arpabet"), "iy");
  EXPECT_EQ(MapName("ER2", "arpabet"), "er");
  EXPECT_EQ(MapName("ax", "arpabet"), "ah");
  EXPECT_EQ(MapName("QQ", "arpabet"), "<unknown>");
}

TEST(Inventory, TimitFoldsTo39AndClosuresToTheirStop) {
  EXPECT_EQ(MapName("pcl", "timit"), "p");
  EXPECT_EQ(MapName("bcl", "timit"), "b");
  EXPECT_EQ(MapName("ax-h", "timit"), "ah");
  EXPECT_EQ(MapName("ix", "timit"), "ih");
  EXPECT_EQ(MapName("em", "timit"), "m");
  EXPECT_EQ(MapName("h#", "timit"), "sil");
  EXPECT_EQ(MapName("epi", "timit"), "sil");
}

TEST(Inventory, MrpaIpaSampaEspeak) {
  EXPECT_EQ(MapName("@@", "mrpa"), "er");
  EXPECT_EQ(MapName("uh", "mrpa"), "ah");  // MRPA uh is the STRUT vowel, unlike ARPAbet UH
  EXPECT_EQ(MapName("tʃ", "ipa"), "ch");
  EXPECT_EQ(MapName("t͡ʃ", "ipa"), "ch");
  EXPECT_EQ(MapName("iː", "ipa"), "iy");
  EXPECT_EQ(MapName("ˈæ", "ipa"), "ae");
  EXPECT_EQ(MapName("ə", "ipa"), "ah");
  EXPECT_EQ(MapName("D", "sampa"), "dh");  // case matters in SAMPA
  EXPECT_EQ(MapName("d", "sampa"), "d");
  EXPECT_EQ(MapName("{", "sampa"), "ae");
  // The espeak-ng mnemonics measured in ../shared/data/README.md.
  EXPECT_EQ(MapName("@2", "espeak"), "ah");
  EXPECT_EQ(MapName("3:", "espeak"), "er");
  EXPECT_EQ(MapName("t#", "espeak"), "t");
  EXPECT_EQ(MapName("n-", "espeak"), "n");
  EXPECT_EQ(MapName("aI3", "espeak"), "ay");
  EXPECT_EQ(MapName("O2", "espeak"), "ao");
  EXPECT_EQ(MapName("tS", "espeak"), "ch");
  EXPECT_EQ(MapName("_:", "espeak"), "sil");
  EXPECT_EQ(MapName("_", "espeak"), "sil");
  EXPECT_EQ(MapName("?", "espeak"), "sil");
}

TEST(Inventory, SilenceMarkersInEverySet) {
  for (const auto& set : DefaultInventory().symbol_sets()) {
    for (const char* s : {"", "  ", "sil", "SIL", "sp", "pau", "<sil>"}) {
      const auto id = DefaultInventory().Map(s, &set);
      ASSERT_TRUE(id.has_value()) << set.name << " '" << s << "'";
      EXPECT_EQ(*id, DefaultInventory().silence()) << set.name << " '" << s << "'";
    }
  }
}

TEST(Inventory, DetectsTheSymbolSetOfAFile) {
  const auto& inv = DefaultInventory();
  std::vector<std::string> unknown;
  const std::vector<std::string> sampa = {"d", "eI", "m", "@", "n", "f", "r", "aI", "D", "V", "A", "l", "t"};
  EXPECT_EQ(inv.DetectSet(sampa, &unknown)->name, "sampa");
  EXPECT_TRUE(unknown.empty());
  const std::vector<std::string> ipa = {"m", "ə", "r", "i", "o", "l", "d", "θ", "b", "œ"};
  EXPECT_EQ(inv.DetectSet(ipa, &unknown)->name, "ipa");
  const std::vector<std::string> arpa = {"B", "AA1", "IY0", "R", "IH1", "P", "T", "DH", "AH0"};
  EXPECT_EQ(inv.DetectSet(arpa, &unknown)->name, "arpabet");
  const std::vector<std::string> bad = {"AA", "xyzzy"};
  inv.DetectSet(bad, &unknown);
  EXPECT_EQ(unknown, std::vector<std::string>{"xyzzy"});
}

TEST(Inventory, EveryTableEntryMapsIntoTheInventory) {
  // The constructor rejects tables with targets outside the inventory; check it does.
  SymbolSet bad;
  bad.name = "bad";
  bad.to_inventory = {{"x", "not-a-phoneme"}};
  EXPECT_THROW(PhonemeInventory("t", {"sil", "a"}, "sil", {}, {}, {bad}), Error);
  EXPECT_THROW(PhonemeInventory("t", {"sil", "a", "A"}, "sil", {}, {}, {}), Error);  // duplicate
  EXPECT_THROW(PhonemeInventory("t", {"a"}, "sil", {}, {}, {}), Error);              // no silence
}

TEST(Inventory, SymbolTableErrorsNameTheLine) {
  try {
    PhonemeInventory::ParseSymbolTable("# c\na\tb\nlonely\n", "x", "x.tsv");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("x.tsv', line 3"), std::string::npos) << e.what();
  }
  EXPECT_THROW(PhonemeInventory::ParseSymbolTable("a b\na c\n", "x", "x.tsv"), Error);
}

TEST(Inventory, LoadReportsAMissingFile) {
  EXPECT_THROW(PhonemeInventory::Load("/nonexistent/phonemes.toml", "/nonexistent"), Error);
}

}  // namespace
}  // namespace speechmesh
