// The streaming phone recogniser (recognizers/phone_recognizer.h) against the reference alignments in
// ../shared/data, its streaming contract (chunking invariance, watermark, tiling, utterance restarts,
// Reset), its configuration errors; the phone error rate of core/eval/phone_metrics.h on hand-computed
// cases; and the label writers of exporters/labels.h read back by core/speech/labels.h.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <iostream>
#include <tuple>

#include "core/base/error.h"
#include "core/eval/phone_metrics.h"
#include "core/speech/audio.h"
#include "core/speech/labels.h"
#include "exporters/labels.h"
#include "recognizers/phone_recognizer.h"
#include "tests/support/test_util.h"

namespace speechmesh {
namespace {

namespace fs = std::filesystem;
using test::DefaultInventory;
using test::ErrorOf;
using test::Ph;
using test::SharedData;

// The PocketSphinx model of the default configuration (Debian's pocketsphinx-en-us), or why it is absent.
std::string MissingModel() {
  const RecognizerConfig c;
  if (!fs::exists(fs::path(c.hmm) / "mdef")) return c.hmm;
  if (!fs::exists(c.phone_lm)) return c.phone_lm;
  return "";
}

#define SPEECHMESH_REQUIRE_MODEL()                                                    \
  do {                                                                                \
    if (const std::string m = MissingModel(); !m.empty())                             \
      GTEST_SKIP() << "PocketSphinx model not installed (pocketsphinx-en-us): " << m; \
  } while (0)

struct Recording {
  std::string audio;
  std::string reference;
};

// The recordings with a reference phone alignment: CMU ARCTIC (HTS labels), LibriVox (pocketsphinx JSON),
// praat-textgrids (TextGrids in ARPAbet, IPA and SAMPA).
std::vector<Recording> Recordings() {
  std::vector<Recording> r;
  r.push_back({SharedData("cmu-arctic/arctic_a0009.wav"), SharedData("cmu-arctic/arctic_a0009_phone.lab")});
  for (const char* n : {"0870", "0880", "0890", "0920", "0930"}) {
    const std::string base =
        SharedData(std::string("librivox-alignments/sense_and_sensibility_01_austen_64kb-") + n);
    r.push_back({base + ".wav", base + ".phone.json"});
  }
  r.push_back({SharedData("praat-textgrids/bobby.wav"), SharedData("praat-textgrids/bobby_phones.TextGrid")});
  r.push_back({SharedData("praat-textgrids/mary.wav"), SharedData("praat-textgrids/mary.TextGrid")});
  r.push_back({SharedData("praat-textgrids/damon_set_test.wav"),
               SharedData("praat-textgrids/damon_set_test.TextGrid")});
  return r;
}

#define SPEECHMESH_REQUIRE_RECORDINGS(recs)   \
  do {                                        \
    for (const Recording& rec : (recs)) {     \
      SPEECHMESH_REQUIRE_DATA(rec.audio);     \
      SPEECHMESH_REQUIRE_DATA(rec.reference); \
    }                                         \
  } while (0)

std::vector<float> Read16k(const std::string& path) {
  AudioReadOptions o;
  o.target_rate = 16000;
  Audio a = ReadAudioFile(path, o);
  EXPECT_EQ(a.sample_rate, 16000) << path;
  return std::move(a.samples);
}

// The recogniser's clock: microseconds of n samples at 16 kHz.
Micros DurationOf(std::size_t samples) { return static_cast<Micros>(samples) * 1000 / 16; }

using Segment = std::tuple<Micros, Micros, std::string>;

std::vector<Segment> Segments(const std::vector<RecognizedPhone>& phones) {
  std::vector<Segment> s;
  for (const RecognizedPhone& p : phones) s.emplace_back(p.start, p.end, p.symbol);
  return s;
}

// Equal segment lists, or where they first differ.
testing::AssertionResult SameSegments(const std::vector<Segment>& a, const std::vector<Segment>& b) {
  auto show = [](const Segment& s) {
    return "[" + std::to_string(std::get<0>(s)) + ", " + std::to_string(std::get<1>(s)) + ") " +
           std::get<2>(s);
  };
  for (std::size_t i = 0; i < std::min(a.size(), b.size()); ++i) {
    if (a[i] != b[i]) {
      return testing::AssertionFailure() << "segment " << i << " of " << a.size() << "/" << b.size()
                                         << " differs: " << show(a[i]) << " vs " << show(b[i]);
    }
  }
  if (a.size() != b.size())
    return testing::AssertionFailure() << a.size() << " vs " << b.size() << " segments";
  return testing::AssertionSuccess();
}

// The segments cover [0, duration) without gap or overlap, each of positive length, in time order.
template <class T>
testing::AssertionResult Tiles(const std::vector<T>& segs, Micros duration) {
  if (segs.empty()) return testing::AssertionFailure() << "no segments";
  if (segs.front().start != 0)
    return testing::AssertionFailure() << "first segment starts at " << segs[0].start;
  for (std::size_t i = 0; i < segs.size(); ++i) {
    if (segs[i].end <= segs[i].start) {
      return testing::AssertionFailure()
             << "segment " << i << " [" << segs[i].start << ", " << segs[i].end << ") is empty or reversed";
    }
    if (i > 0 && segs[i].start != segs[i - 1].end) {
      return testing::AssertionFailure() << "segment " << i << " starts at " << segs[i].start
                                         << ", the previous ends at " << segs[i - 1].end;
    }
  }
  if (segs.back().end != duration) {
    return testing::AssertionFailure()
           << "last segment ends at " << segs.back().end << ", the audio at " << duration;
  }
  return testing::AssertionSuccess();
}

struct StreamResult {
  std::vector<RecognizedPhone> phones;
  int violations = 0;  // of the streaming contract, after some chunk
  std::string first_violation;
  std::vector<double> lag_ms;  // audio_time() - watermark() after each chunk
};

// Feeds `audio` in chunks of `chunk` samples as a live source would, taking the final segments after each
// chunk and checking the contract: audio_time() counts the samples, the watermark never decreases and is
// at most audio_time(), the newly final segments start exactly at the previous watermark, follow each
// other without gaps and end at the new watermark.
StreamResult Stream(PhoneRecognizer& r, std::span<const float> audio, std::size_t chunk) {
  StreamResult out;
  Micros prev = r.watermark();
  std::size_t fed = 0;
  auto violation = [&](const std::string& what) {
    if (out.violations++ == 0) out.first_violation = "after " + std::to_string(fed) + " samples: " + what;
  };
  auto check = [&] {
    const std::size_t before = out.phones.size();
    const std::size_t n = r.TakeFinal(&out.phones);
    if (n != out.phones.size() - before) violation("TakeFinal returned " + std::to_string(n));
    const Micros wm = r.watermark();
    if (r.audio_time() != DurationOf(fed)) violation("audio_time " + std::to_string(r.audio_time()));
    if (wm < prev)
      violation("watermark went back from " + std::to_string(prev) + " to " + std::to_string(wm));
    if (wm > r.audio_time()) violation("watermark " + std::to_string(wm) + " beyond the audio");
    Micros at = prev;
    for (std::size_t i = before; i < out.phones.size(); ++i) {
      if (out.phones[i].start != at) {
        violation("a new segment starts at " + std::to_string(out.phones[i].start) + ", expected " +
                  std::to_string(at));
      }
      at = out.phones[i].end;
    }
    if (at != wm)
      violation("the new segments end at " + std::to_string(at) + ", the watermark is " + std::to_string(wm));
    prev = wm;
  };
  for (std::size_t i = 0; i < audio.size(); i += chunk) {
    const std::size_t n = std::min(chunk, audio.size() - i);
    r.AcceptWaveform(audio.subspan(i, n));
    fed += n;
    check();
    out.lag_ms.push_back(static_cast<double>(r.audio_time() - r.watermark()) / 1000.0);
  }
  r.InputFinished();
  check();
  if (r.watermark() != r.audio_time()) violation("after InputFinished the watermark is not the audio's end");
  return out;
}

// Recognised segments mapped into the inventory (as RecognizeLabels does); every symbol must map.
LabelSequence ToLabels(const std::vector<RecognizedPhone>& phones, const std::string& symbol_set) {
  LabelSequence s;
  s.symbol_set = symbol_set;
  for (const RecognizedPhone& p : phones) {
    const auto id = MapRecognizedSymbol(DefaultInventory(), symbol_set, p.symbol);
    EXPECT_TRUE(id.has_value()) << "recognised symbol '" << p.symbol << "' not in the inventory";
    s.labels.push_back({p.start, p.end, id.value_or(DefaultInventory().silence()), p.symbol, 0});
  }
  return s;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// ---------------------------------------------------------------------------------------------------------
// Against the reference alignments.

TEST(Recognizer, PhonesMatchTheReferenceAlignments) {
  SPEECHMESH_REQUIRE_MODEL();
  const auto recs = Recordings();
  SPEECHMESH_REQUIRE_RECORDINGS(recs);
  const PhonemeInventory& inv = DefaultInventory();
  const auto rec = MakePhoneRecognizer(RecognizerConfig{});
  EXPECT_EQ(rec->symbol_set(), "arpabet");
  PhoneComparison total;
  for (const Recording& r : recs) {
    SCOPED_TRACE(r.audio);
    const std::vector<float> audio = Read16k(r.audio);
    rec->Reset();
    const LabelSequence hyp = RecognizeLabels(*rec, audio, inv, r.audio);
    EXPECT_TRUE(Tiles(hyp.labels, DurationOf(audio.size())));
    EXPECT_TRUE(hyp.warnings.empty()) << hyp.warnings.front();
    EXPECT_EQ(hyp.symbol_set, "arpabet");
    const LabelSequence ref = ReadLabelFile(r.reference, inv);
    const PhoneComparison c = ComparePhones(hyp, ref, inv);
    std::cout << "  " << fs::path(r.audio).filename().string() << ": PER " << c.per << " ("
              << c.reference_phones << " phones: " << c.substitutions << " sub, " << c.deletions << " del, "
              << c.insertions << " ins), boundary median " << c.boundary_median_ms << " ms, p/b/m "
              << c.bilabials_found << "/" << c.bilabials << "\n";
    if (r.audio.find("arctic_a0009") != std::string::npos) {
      EXPECT_EQ(c.reference_phones, 38);
      EXPECT_LE(c.per, 0.45);
    }
    total.Add(c);
  }
  std::cout << "  all: PER " << total.per << " (" << total.reference_phones << " phones), boundary median "
            << total.boundary_median_ms << " ms, mean " << total.boundary_mean_ms << " ms, p/b/m found "
            << total.bilabials_found << "/" << total.bilabials << ", precision " << total.bilabial_precision
            << "\n";
  // The bounds leave a margin over what the default (stability_ms 100, block_ms 50) and 200, 100 give.
  EXPECT_EQ(total.reference_phones, 331);
  EXPECT_EQ(total.bilabials, 38);
  EXPECT_LE(total.per, 0.50);
  EXPECT_GT(total.boundaries, 300);  // the boundary statistics stand on most of the phones
  EXPECT_LE(total.boundary_median_ms, 25.0);
  EXPECT_LE(total.boundary_mean_ms, 30.0);
  EXPECT_GE(total.bilabials_found, 0.6 * total.bilabials);
  EXPECT_GE(total.bilabial_precision, 0.6);
}

// ---------------------------------------------------------------------------------------------------------
// The streaming contract.

TEST(Recognizer, SegmentsDoNotDependOnTheChunking) {
  SPEECHMESH_REQUIRE_MODEL();
  const std::string path = SharedData("cmu-arctic/arctic_a0009.wav");
  SPEECHMESH_REQUIRE_DATA(path);
  const std::vector<float> audio = Read16k(path);
  ASSERT_GT(audio.size(), 3u * 16000u);
  // The default configuration (no restart in 3.1 s), and restarts every second of audio.
  RecognizerConfig restarting;
  restarting.max_utterance_ms = 1000;
  for (const RecognizerConfig& config : {RecognizerConfig{}, restarting}) {
    SCOPED_TRACE("max_utterance_ms " + std::to_string(config.max_utterance_ms));
    const auto rec = MakePhoneRecognizer(config);
    const StreamResult whole = Stream(*rec, audio, audio.size());
    EXPECT_EQ(whole.violations, 0) << whole.first_violation;
    EXPECT_TRUE(Tiles(whole.phones, DurationOf(audio.size())));
    const std::vector<Segment> expected = Segments(whole.phones);
    ASSERT_GT(expected.size(), 20u);  // a0009 has 38 reference phones
    const bool restarts = config.max_utterance_ms < 3000;
    for (const std::size_t chunk :
         restarts ? std::vector<std::size_t>{37, 320} : std::vector<std::size_t>{1, 37, 320, 16000}) {
      SCOPED_TRACE("chunks of " + std::to_string(chunk) + " samples");
      const auto fresh = MakePhoneRecognizer(config);
      const StreamResult s = Stream(*fresh, audio, chunk);
      EXPECT_EQ(s.violations, 0) << s.first_violation;
      EXPECT_TRUE(SameSegments(Segments(s.phones), expected));
      if (chunk == 320) {
        // Live: the segments became final while the audio came, not only at its end.
        EXPECT_LE(Median(s.lag_ms), 1000.0);
        EXPECT_LE(*std::max_element(s.lag_ms.begin(), s.lag_ms.end()), 3000.0);
      }
    }
  }
}

// recognizer.hold_change_ms: at stability 0 and 20 ms blocks (the live budget's recogniser) a change of
// phone is final only once the decoder has heard the new phone for the hold, measured from where it
// starts; the streaming contract holds, and the whole output is the same whatever the chunking.
TEST(Recognizer, AHeldChangeIsFinalOnlyOnceTheNewPhoneHasLastedTheHold) {
  SPEECHMESH_REQUIRE_MODEL();
  const std::string path = SharedData("librivox-alignments/sense_and_sensibility_01_austen_64kb-0870.wav");
  SPEECHMESH_REQUIRE_DATA(path);
  const std::vector<float> audio = Read16k(path);
  RecognizerConfig held;
  held.stability_ms = 0;
  held.block_ms = 20;
  held.hold_change_ms = 100;
  const auto rec = MakePhoneRecognizer(held);
  std::vector<RecognizedPhone> phones;
  std::string last;
  int changes = 0, early = 0;
  auto pause = [](const std::string& s) { return s == "SIL" || (!s.empty() && s.front() == '+'); };
  for (std::size_t i = 0; i < audio.size(); i += 320) {
    rec->AcceptWaveform(
        std::span<const float>(audio).subspan(i, std::min<std::size_t>(320, audio.size() - i)));
    const std::size_t before = phones.size();
    rec->TakeFinal(&phones);
    for (std::size_t k = before; k < phones.size(); ++k) {
      const std::string symbol = pause(phones[k].symbol) ? "SIL" : phones[k].symbol;
      if (symbol != last) {
        ++changes;
        early += rec->decided_until() - phones[k].start < 100000;
      }
      last = symbol;
    }
  }
  EXPECT_GT(changes, 30) << "0870 has 76 reference phones";
  EXPECT_EQ(early, 0) << "changes made final less than 100 ms after they start";
  const auto whole = MakePhoneRecognizer(held), chunked = MakePhoneRecognizer(held);
  const StreamResult a = Stream(*whole, audio, audio.size()), b = Stream(*chunked, audio, 37);
  EXPECT_EQ(b.violations, 0) << b.first_violation;
  EXPECT_TRUE(Tiles(b.phones, DurationOf(audio.size())));
  EXPECT_TRUE(SameSegments(Segments(a.phones), Segments(b.phones)));
}

// Four recordings (17.4 s) one after the other, as from a microphone that never stops, and one reference:
// each recording's labels shifted by its offset.
struct Concatenation {
  std::vector<float> audio;
  LabelSequence reference;
  std::vector<std::vector<float>> pieces;
  std::vector<LabelSequence> references;
};

std::vector<Recording> ConcatenatedRecordings() {
  const std::string l = "librivox-alignments/sense_and_sensibility_01_austen_64kb-";
  return {
      {SharedData("cmu-arctic/arctic_a0009.wav"), SharedData("cmu-arctic/arctic_a0009_phone.lab")},
      {SharedData(l + "0870.wav"), SharedData(l + "0870.phone.json")},
      {SharedData(l + "0890.wav"), SharedData(l + "0890.phone.json")},
      {SharedData("praat-textgrids/mary.wav"), SharedData("praat-textgrids/mary.TextGrid")},
  };
}

Concatenation Concatenate(const std::vector<Recording>& recs) {
  Concatenation c;
  for (const Recording& r : recs) {
    c.pieces.push_back(Read16k(r.audio));
    c.references.push_back(ReadLabelFile(r.reference, DefaultInventory()));
    const std::vector<float>& piece = c.pieces.back();
    const Micros offset = DurationOf(c.audio.size());
    const Micros end = DurationOf(c.audio.size() + piece.size());
    c.audio.insert(c.audio.end(), piece.begin(), piece.end());
    for (PhoneLabel p : c.references.back().labels) {
      p.start = std::min(p.start + offset, end);
      p.end = std::min(p.end + offset, end);
      if (p.end > p.start) c.reference.labels.push_back(p);
    }
  }
  return c;
}

// The baseline: each recording alone, in one utterance (none is longer than 7.1 s), pooled.
PhoneComparison PerPieceBaseline(const Concatenation& c) {
  RecognizerConfig one_utterance;
  one_utterance.max_utterance_ms = 600000;
  PhoneComparison total;
  for (std::size_t k = 0; k < c.pieces.size(); ++k) {
    const auto rec = MakePhoneRecognizer(one_utterance);
    const LabelSequence hyp = RecognizeLabels(*rec, c.pieces[k], DefaultInventory(), "piece");
    EXPECT_TRUE(Tiles(hyp.labels, DurationOf(c.pieces[k].size()))) << k;
    total.Add(ComparePhones(hyp, c.references[k], DefaultInventory()));
  }
  return total;
}

TEST(Recognizer, UtteranceRestartsKeepTheContractAndTheAccuracy) {
  SPEECHMESH_REQUIRE_MODEL();
  const auto recs = ConcatenatedRecordings();
  SPEECHMESH_REQUIRE_RECORDINGS(recs);
  const Concatenation c = Concatenate(recs);
  ASSERT_GE(c.audio.size(), 15u * 16000u);
  const Micros duration = DurationOf(c.audio.size());
  const PhoneComparison baseline = PerPieceBaseline(c);

  // The decoder restarts (at the last final boundary) once its utterance holds 3 s of audio: about five
  // times in 17.4 s.
  RecognizerConfig restarting;
  restarting.max_utterance_ms = 3000;
  const auto rec = MakePhoneRecognizer(restarting);
  const StreamResult s = Stream(*rec, c.audio, 320);
  EXPECT_EQ(s.violations, 0) << s.first_violation;
  EXPECT_TRUE(Tiles(s.phones, duration));
  EXPECT_LE(Median(s.lag_ms), 1000.0);
  EXPECT_LE(*std::max_element(s.lag_ms.begin(), s.lag_ms.end()), 3000.0);
  const PhoneComparison cmp =
      ComparePhones(ToLabels(s.phones, rec->symbol_set()), c.reference, DefaultInventory());
  std::cout << "  restarting every 3 s: " << s.phones.size() << " segments, PER " << cmp.per << " ("
            << cmp.reference_phones << " phones), boundary median " << cmp.boundary_median_ms
            << " ms; each recording alone: PER " << baseline.per << ", boundary median "
            << baseline.boundary_median_ms << " ms\n";
  EXPECT_EQ(cmp.reference_phones, 38 + 76 + 51 + 14);
  EXPECT_EQ(baseline.reference_phones, cmp.reference_phones);
  EXPECT_NEAR(cmp.per, baseline.per, 0.10);
  EXPECT_LE(cmp.boundary_median_ms, 25.0);
  EXPECT_GE(cmp.bilabials_found, 0.6 * cmp.bilabials);
}

// The same recording in one utterance (max_utterance_ms far beyond it). Fails today: once an utterance is
// longer than about 1030 frames (10.3 s), PocketSphinx's phone segments come back shifted by +1033 frames
// (the utterance's first phones again, 10.3 s late; the segments run to 27.7 s of a 17.4 s recording).
// Reproduced with PocketSphinx alone; gone with "-remove_silence no" (its voice activity detector, on by
// default in 5prealpha), which pocketsphinx_recognizer.cc does not pass.
TEST(Recognizer, OneLongUtteranceKeepsItsTimes) {
  SPEECHMESH_REQUIRE_MODEL();
  const auto recs = ConcatenatedRecordings();
  SPEECHMESH_REQUIRE_RECORDINGS(recs);
  const Concatenation c = Concatenate(recs);
  RecognizerConfig one_utterance;
  one_utterance.max_utterance_ms = 600000;
  const auto rec = MakePhoneRecognizer(one_utterance);
  const StreamResult s = Stream(*rec, c.audio, 320);
  EXPECT_EQ(s.violations, 0) << s.first_violation;
  EXPECT_TRUE(Tiles(s.phones, DurationOf(c.audio.size())));
  const PhoneComparison cmp =
      ComparePhones(ToLabels(s.phones, rec->symbol_set()), c.reference, DefaultInventory());
  std::cout << "  one utterance: " << s.phones.size() << " segments, PER " << cmp.per << " ("
            << cmp.reference_phones << " phones), boundary median " << cmp.boundary_median_ms << " ms\n";
  // As the restarting run (and each recording alone) do, with the same margins.
  EXPECT_LE(cmp.per, 0.55);
  EXPECT_LE(cmp.boundary_median_ms, 25.0);
}

// Fails today: Reset() restores the live CMN with cmn_live_set(), which also sets its frame count to
// CMN_WIN (500) and its sum to 500 times the mean, where a new decoder starts from 0 frames and a zero sum;
// after Reset() the CMN window shifts (at 800 frames) 500 frames early, and the segments of a0009 differ
// from a new object's near its end (L ends at 3.01 s, not 3.00 s).
TEST(Recognizer, ResetGivesTheOutputOfAFreshObject) {
  SPEECHMESH_REQUIRE_MODEL();
  const std::string path = SharedData("cmu-arctic/arctic_a0009.wav");
  const std::string other = SharedData("praat-textgrids/bobby.wav");
  SPEECHMESH_REQUIRE_DATA(path);
  SPEECHMESH_REQUIRE_DATA(other);
  const std::vector<float> audio = Read16k(path);
  const std::vector<float> noise = Read16k(other);
  const auto rec = MakePhoneRecognizer(RecognizerConfig{});
  const std::vector<Segment> first = Segments(Stream(*rec, audio, 320).phones);
  ASSERT_FALSE(first.empty());
  // Finished: more audio is an error until Reset().
  EXPECT_NE(ErrorOf([&] { rec->AcceptWaveform(std::span<const float>(audio.data(), 10)); }), "<no error>");

  rec->Reset();
  EXPECT_EQ(rec->watermark(), 0);
  EXPECT_EQ(rec->audio_time(), 0);
  EXPECT_EQ(rec->cpu_seconds(), 0.0);
  std::vector<RecognizedPhone> none;
  EXPECT_EQ(rec->TakeFinal(&none), 0u);
  EXPECT_TRUE(SameSegments(Segments(Stream(*rec, audio, 320).phones), first));

  // Reset in the middle of another recording (an utterance open, segments not taken, the CMN moved).
  rec->Reset();
  rec->AcceptWaveform(std::span<const float>(noise.data(), noise.size() * 3 / 4));
  rec->Reset();
  EXPECT_TRUE(SameSegments(Segments(Stream(*rec, audio, 320).phones), first));

  const auto fresh = MakePhoneRecognizer(RecognizerConfig{});
  EXPECT_TRUE(SameSegments(Segments(Stream(*fresh, audio, 320).phones), first));
}

// ---------------------------------------------------------------------------------------------------------
// Configuration errors.

TEST(Recognizer, MissingModelFilesAreNamed) {
  RecognizerConfig c;
  c.hmm = "/nonexistent/speechmesh-test/en-us";
  std::string err = ErrorOf([&] { MakePhoneRecognizer(c); });
  EXPECT_NE(err.find("recognizer.hmm"), std::string::npos) << err;
  EXPECT_NE(err.find("/nonexistent/speechmesh-test/en-us"), std::string::npos) << err;

  // A directory that is not an acoustic model.
  const test::TempDir dir;
  c.hmm = dir.path().string();
  err = ErrorOf([&] { MakePhoneRecognizer(c); });
  EXPECT_NE(err.find(dir.path().string()), std::string::npos) << err;
  EXPECT_NE(err.find("mdef"), std::string::npos) << err;

  SPEECHMESH_REQUIRE_MODEL();
  c = RecognizerConfig{};
  c.phone_lm = dir / "no-such-phone.lm.bin";
  err = ErrorOf([&] { MakePhoneRecognizer(c); });
  EXPECT_NE(err.find("recognizer.phone_lm"), std::string::npos) << err;
  EXPECT_NE(err.find(dir / "no-such-phone.lm.bin"), std::string::npos) << err;
}

TEST(Recognizer, ValidateRejectsBeamsOutsideTheUnitInterval) {
  RecognizerConfig c;
  EXPECT_NO_THROW(c.Validate());
  for (const double beam : {1.0, 2.0, 0.0, -1e-10}) {
    c.beam = beam;
    const std::string err = ErrorOf([&] { c.Validate(); });
    EXPECT_NE(err.find("recognizer.beam"), std::string::npos) << beam << ": " << err;
    // The factory validates before it loads anything.
    EXPECT_NE(ErrorOf([&] { MakePhoneRecognizer(c); }).find("recognizer.beam"), std::string::npos) << beam;
  }
  c.beam = 0.5;
  EXPECT_NO_THROW(c.Validate());
  c.pbeam = 1.0;
  EXPECT_NE(ErrorOf([&] { c.Validate(); }).find("recognizer.pbeam"), std::string::npos);
  c.pbeam = 1e-10;
  c.max_utterance_ms = 500;
  EXPECT_NE(ErrorOf([&] { c.Validate(); }).find("recognizer.max_utterance_ms"), std::string::npos);
}

// ---------------------------------------------------------------------------------------------------------
// The phone error rate and boundary error on hand-built labels.

LabelSequence Seq(std::initializer_list<std::tuple<const char*, Micros, Micros>> labels) {
  LabelSequence s;
  for (const auto& [name, start, end] : labels) s.labels.push_back({start, end, Ph(name), name, 0});
  return s;
}

TEST(PhoneMetrics, SubstitutionInsertionAndBoundariesByHand) {
  const LabelSequence ref = Seq({{"sil", 0, 100000},
                                 {"p", 100000, 180000},
                                 {"ae", 180000, 300000},
                                 {"t", 300000, 380000},
                                 {"sil", 380000, 500000}});
  const LabelSequence hyp = Seq({{"sil", 0, 90000},
                                 {"b", 90000, 170000},
                                 {"ae", 170000, 230000},
                                 {"ae", 230000, 305000},
                                 {"t", 305000, 400000},
                                 {"k", 400000, 440000},
                                 {"sil", 440000, 500000}});
  // Without silence, runs merged: reference p ae t (3), recognised b ae[170,305) t k (4). The best
  // alignment: p/b substituted, ae and t matched, k inserted: S 1, D 0, I 1, PER 2/3.
  const PhoneComparison c = ComparePhones(hyp, ref, DefaultInventory());
  EXPECT_EQ(c.reference_phones, 3);
  EXPECT_EQ(c.recognized_phones, 4);
  EXPECT_EQ(c.substitutions, 1);
  EXPECT_EQ(c.deletions, 0);
  EXPECT_EQ(c.insertions, 1);
  EXPECT_NEAR(c.per, 2.0 / 3.0, 1e-12);
  // Matched boundaries: ae start |180-170| = 10 ms, ae end |300-305| = 5, t start |300-305| = 5, t end
  // |380-400| = 20: {5, 5, 10, 20}, mean 10, median (5 + 10) / 2 = 7.5.
  EXPECT_EQ(c.boundaries, 4);
  EXPECT_NEAR(c.boundary_mean_ms, 10.0, 1e-9);
  EXPECT_NEAR(c.boundary_median_ms, 7.5, 1e-9);
  // The reference p [100,180) is overlapped by the recognised b [90,170): found, onset error 10 ms; that b
  // is the only recognised bilabial and it hits: precision 1.
  EXPECT_EQ(c.bilabials, 1);
  EXPECT_EQ(c.bilabials_found, 1);
  EXPECT_NEAR(c.bilabial_onset_mean_ms, 10.0, 1e-9);
  EXPECT_NEAR(c.bilabial_precision, 1.0, 1e-12);

  // Identical sequences: no errors, every boundary exact.
  const PhoneComparison same = ComparePhones(ref, ref, DefaultInventory());
  EXPECT_EQ(same.per, 0.0);
  EXPECT_EQ(same.boundaries, 6);
  EXPECT_EQ(same.boundary_mean_ms, 0.0);
  EXPECT_EQ(same.bilabials_found, 1);
}

TEST(PhoneMetrics, DeletionMissedBilabialAndPoolingByHand) {
  const LabelSequence ref1 = Seq({{"sil", 0, 100000},
                                  {"p", 100000, 180000},
                                  {"ae", 180000, 300000},
                                  {"t", 300000, 380000},
                                  {"sil", 380000, 500000}});
  const LabelSequence hyp1 = Seq({{"sil", 0, 90000},
                                  {"b", 90000, 170000},
                                  {"ae", 170000, 230000},
                                  {"ae", 230000, 305000},
                                  {"t", 305000, 400000},
                                  {"k", 400000, 440000},
                                  {"sil", 440000, 500000}});
  const LabelSequence ref2 = Seq({{"sil", 0, 50000},
                                  {"m", 50000, 120000},
                                  {"aa", 120000, 250000},
                                  {"n", 250000, 300000},
                                  {"sil", 300000, 400000}});
  const LabelSequence hyp2 =
      Seq({{"sil", 0, 130000}, {"aa", 130000, 260000}, {"p", 260000, 300000}, {"sil", 300000, 400000}});
  // Reference m aa n, recognised aa p: m deleted, aa matched, n/p substituted (the only alignment of
  // cost 2): S 1, D 1, I 0, PER 2/3. Boundaries of aa: |120-130| = 10, |250-260| = 10 ms.
  const PhoneComparison c2 = ComparePhones(hyp2, ref2, DefaultInventory());
  EXPECT_EQ(c2.reference_phones, 3);
  EXPECT_EQ(c2.recognized_phones, 2);
  EXPECT_EQ(c2.substitutions, 1);
  EXPECT_EQ(c2.deletions, 1);
  EXPECT_EQ(c2.insertions, 0);
  EXPECT_NEAR(c2.per, 2.0 / 3.0, 1e-12);
  EXPECT_EQ(c2.boundaries, 2);
  EXPECT_NEAR(c2.boundary_median_ms, 10.0, 1e-9);
  // The reference m [50,120) meets no recognised bilabial (silence there): not found. The recognised p
  // [260,300) overlaps only the reference n: precision 0.
  EXPECT_EQ(c2.bilabials, 1);
  EXPECT_EQ(c2.bilabials_found, 0);
  EXPECT_EQ(c2.bilabial_precision, 0.0);

  // Pooled: 6 reference phones, S 2, D 1, I 1: PER 4/6. Boundaries {5, 5, 10, 20, 10, 10}: mean 10,
  // median (10 + 10) / 2 = 10. p/b/m found 1 of 2 (onset 10 ms); 1 of 2 recognised ones right.
  PhoneComparison total;
  total.Add(ComparePhones(hyp1, ref1, DefaultInventory()));
  total.Add(c2);
  EXPECT_EQ(total.reference_phones, 6);
  EXPECT_EQ(total.recognized_phones, 6);
  EXPECT_EQ(total.substitutions, 2);
  EXPECT_EQ(total.deletions, 1);
  EXPECT_EQ(total.insertions, 1);
  EXPECT_NEAR(total.per, 4.0 / 6.0, 1e-12);
  EXPECT_EQ(total.boundaries, 6);
  EXPECT_NEAR(total.boundary_mean_ms, 10.0, 1e-9);
  EXPECT_NEAR(total.boundary_median_ms, 10.0, 1e-9);
  EXPECT_EQ(total.bilabials, 2);
  EXPECT_EQ(total.bilabials_found, 1);
  EXPECT_NEAR(total.bilabial_onset_mean_ms, 10.0, 1e-9);
  EXPECT_NEAR(total.bilabial_precision, 0.5, 1e-12);

  // A silence between two runs of one phone keeps them apart: "ae sil ae" is two phones, "ae ae" one.
  const LabelSequence apart = Seq({{"ae", 0, 100000}, {"sil", 100000, 150000}, {"ae", 150000, 250000}});
  const LabelSequence merged = Seq({{"ae", 0, 100000}, {"ae", 100000, 250000}});
  const PhoneComparison m = ComparePhones(merged, apart, DefaultInventory());
  EXPECT_EQ(m.reference_phones, 2);
  EXPECT_EQ(m.recognized_phones, 1);
  EXPECT_EQ(m.deletions + m.substitutions + m.insertions, 1);
}

// ---------------------------------------------------------------------------------------------------------
// Label writers, read back.

TEST(LabelWriters, EveryFormatReadsBackToTheSameLabels) {
  const PhonemeInventory& inv = DefaultInventory();
  // Every phoneme of the inventory once, with durations that are no round number of anything.
  LabelSequence labels;
  Micros t = 0;
  for (PhoneId id = 0; id < inv.size(); ++id) {
    const Micros d = 10007 + 3331 * id + (id % 3);
    labels.labels.push_back({t, t + d, id, inv.Name(id), 0});
    t += d;
  }
  labels.labels.push_back({t, t + 1, inv.silence(), "sil", 0});  // one microsecond long
  const test::TempDir dir;
  struct Case {
    const char* name;
    LabelFormat format;
    Micros tolerance;
  };
  for (const Case& k : {Case{"a.lab", LabelFormat::kHtk, 0}, Case{"a.TextGrid", LabelFormat::kTextGrid, 1},
                        Case{"a.json", LabelFormat::kJson, 1}, Case{"a.txt", LabelFormat::kPlain, 1}}) {
    SCOPED_TRACE(k.name);
    const std::string path = dir / k.name;
    WriteLabelFile(path, labels, inv);
    const LabelSequence back = ReadLabelFile(path, inv);
    EXPECT_EQ(back.format, k.format);
    EXPECT_TRUE(back.warnings.empty());
    ASSERT_EQ(back.labels.size(), labels.labels.size());
    for (std::size_t i = 0; i < labels.labels.size(); ++i) {
      EXPECT_EQ(back.labels[i].phone, labels.labels[i].phone) << i;
      EXPECT_NEAR(back.labels[i].start, labels.labels[i].start, k.tolerance) << i;
      EXPECT_NEAR(back.labels[i].end, labels.labels[i].end, k.tolerance) << i;
    }
  }
  // An unwritable place is named.
  const std::string bad = dir / "no-such-dir/a.lab";
  EXPECT_NE(ErrorOf([&] { WriteLabelFile(bad, labels, inv); }).find(bad), std::string::npos);
}

TEST(LabelWriters, RecognizedLabelsReadBackAsTheyWereRecognized) {
  SPEECHMESH_REQUIRE_MODEL();
  const std::string path = SharedData("praat-textgrids/bobby.wav");
  SPEECHMESH_REQUIRE_DATA(path);
  const PhonemeInventory& inv = DefaultInventory();
  const auto rec = MakePhoneRecognizer(RecognizerConfig{});
  const LabelSequence hyp = RecognizeLabels(*rec, Read16k(path), inv, path);
  const test::TempDir dir;
  for (const char* name : {"b.lab", "b.textgrid", "b.JSON", "b.labels"}) {
    SCOPED_TRACE(name);
    WriteLabelFile(dir / name, hyp, inv);
    const LabelSequence back = ReadLabelFile(dir / name, inv);
    ASSERT_EQ(back.labels.size(), hyp.labels.size());
    for (std::size_t i = 0; i < hyp.labels.size(); ++i) {
      EXPECT_EQ(back.labels[i].phone, hyp.labels[i].phone) << i;
      EXPECT_NEAR(back.labels[i].start, hyp.labels[i].start, 1) << i;
      EXPECT_NEAR(back.labels[i].end, hyp.labels[i].end, 1) << i;
    }
    EXPECT_EQ(ComparePhones(back, hyp, inv).per, 0.0);
  }
}

}  // namespace
}  // namespace speechmesh
