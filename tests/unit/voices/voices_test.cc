// The text-to-speech voices: voice names parse and reject what they should, flite's four ARCTIC voices
// speak with phone timing that matches their own audio (silence where the labels say pau, onset where the
// first phone starts), prosody moves rate, pitch (of the diphone voice) and volume as asked (F0 measured by a
// naive autocorrelation here), and the demo corpus speaks every sentence with each voice, each with its own
// timing and face motion.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <numeric>

#include "core/face/corpus.h"
#include "demo/corpus_synth.h"
#include "tests/support/test_util.h"
#include "voices/tts.h"

namespace speechmesh {
namespace {

const char* kText = "The birch canoe slid on the smooth planks; bump the map.";

TEST(Voices, NamesParseAndBadOnesAreNamed) {
  const VoiceSpec a = VoiceSpec::Parse("flite:slt");
  EXPECT_EQ(a.engine, "flite");
  EXPECT_EQ(a.voice, "slt");
  EXPECT_EQ(a.Tag(), "flite-slt");
  const VoiceSpec b = VoiceSpec::Parse("en-us+f3");
  EXPECT_EQ(b.engine, "espeak");
  EXPECT_EQ(b.ToString(), "espeak:en-us+f3");
  EXPECT_EQ(b.Tag(), "espeak-en-us-f3");
  EXPECT_NE(test::ErrorOf([] { VoiceSpec::Parse("festival:kal"); }).find("unknown engine 'festival'"),
            std::string::npos);
  EXPECT_NE(test::ErrorOf([] { VoiceSpec::Parse("flite:"); }).find("no voice name"), std::string::npos);
  EXPECT_EQ(ParseVoiceList("espeak:en-us, flite:rms").size(), 2u);
  EXPECT_NE(test::ErrorOf([] { ParseVoiceList("flite:rms,flite:rms"); }).find("twice"), std::string::npos);
  EXPECT_NE(test::ErrorOf([] { ParseVoiceList("flite:rms,,flite:slt"); }).find("empty entry"),
            std::string::npos);
  const std::string unknown = test::ErrorOf([] { FliteTts t("bogus"); });
  EXPECT_NE(unknown.find("no voice 'bogus'"), std::string::npos) << unknown;
  EXPECT_NE(unknown.find("slt, rms, awb, kal16"), std::string::npos) << unknown;
}

// RMS of [a, b) seconds.
double Rms(const TtsResult& r, double a, double b) {
  const auto i0 = static_cast<std::size_t>(std::max(0.0, a) * r.sample_rate);
  const auto i1 = std::min(r.samples.size(), static_cast<std::size_t>(b * r.sample_rate));
  double s = 0.0;
  for (std::size_t i = i0; i < i1; ++i) s += static_cast<double>(r.samples[i]) * r.samples[i];
  return i1 > i0 ? std::sqrt(s / static_cast<double>(i1 - i0)) : 0.0;
}

TEST(Voices, FliteVoicesSpeakWithPhoneTimingThatMatchesTheirAudio) {
  const PhonemeInventory& inv = test::DefaultInventory();
  for (const char* name : {"slt", "rms", "awb", "kal16"}) {
    SCOPED_TRACE(name);
    FliteTts tts(name);
    const TtsResult r = tts.Synthesize(kText, TtsVoice{});
    ASSERT_EQ(r.sample_rate, 16000);
    ASSERT_GT(r.samples.size(), 16000u);
    EXPECT_EQ(r.symbol_set, "festival");
    const LabelSequence labels = LabelsFromTts(r, inv, {}, name);
    ASSERT_FALSE(labels.labels.empty());
    // The labels tile the audio.
    EXPECT_EQ(labels.labels.front().start, 0);
    for (std::size_t i = 1; i < labels.labels.size(); ++i)
      EXPECT_EQ(labels.labels[i].start, labels.labels[i - 1].end);
    EXPECT_NEAR(static_cast<double>(labels.labels.back().end) / 1e6,
                static_cast<double>(r.samples.size()) / r.sample_rate, 1e-3);
    // The phones of "bump the map" in order: b ah m p ... m ae p.
    std::string seq;
    for (const auto& l : labels.labels) seq += inv.Name(l.phone) + " ";
    EXPECT_NE(seq.find("b ah m p dh ah m ae p"), std::string::npos) << seq;
    // Silence is quiet and vowels are loud: mean RMS over pau labels far below that over vowels.
    double quiet = 0.0, loud = 0.0;
    int nq = 0, nl = 0;
    for (const auto& l : labels.labels) {
      const double rms = Rms(r, l.start / 1e6 + 0.01, l.end / 1e6 - 0.01);
      const std::string& p = inv.Name(l.phone);
      if (l.phone == inv.silence()) {
        quiet += rms;
        ++nq;
      } else if (p == "aa" || p == "ae" || p == "ah" || p == "uw" || p == "er") {
        loud += rms;
        ++nl;
      }
    }
    ASSERT_GT(nq, 0);
    ASSERT_GT(nl, 3);
    EXPECT_LT(quiet / nq, 0.1 * loud / nl);
    // The audio's onset (first 10 ms above -30 dB of the peak) is where the first phone starts, +-40 ms.
    double peak = 0.0;
    for (double t = 0.0; t < r.samples.size() / 16000.0; t += 0.01)
      peak = std::max(peak, Rms(r, t, t + 0.01));
    double onset = 0.0;
    while (Rms(r, onset, onset + 0.01) < peak * std::pow(10.0, -30.0 / 20.0)) onset += 0.01;
    const auto first = std::find_if(labels.labels.begin(), labels.labels.end(),
                                    [&](const PhoneLabel& l) { return l.phone != inv.silence(); });
    EXPECT_NEAR(first->start / 1e6, onset, 0.04);
  }
}

// F0 by autocorrelation over the voiced 40 ms frames (lag 2.5 .. 20 ms, peak above 0.5): the median.
double MedianF0(const TtsResult& r) {
  const int n = r.sample_rate / 25;
  std::vector<double> f0;
  double peak = 0.0;
  for (std::size_t s = 0; s + n < r.samples.size(); s += n / 2)
    peak = std::max(peak, Rms(r, s / 16000.0, (s + n) / 16000.0));
  for (std::size_t s = 0; s + n < r.samples.size(); s += n / 2) {
    if (Rms(r, s / 16000.0, (s + n) / 16000.0) < 0.3 * peak) continue;
    const float* x = r.samples.data() + s;
    double e0 = 0.0;
    for (int i = 0; i < n; ++i) e0 += x[i] * x[i];
    int best = 0;
    double best_c = 0.5;
    for (int lag = r.sample_rate / 400; lag <= r.sample_rate / 50; ++lag) {
      double c = 0.0;
      for (int i = 0; i + lag < n; ++i) c += x[i] * x[i + lag];
      c /= e0;
      if (c > best_c) {
        best_c = c;
        best = lag;
      }
    }
    if (best > 0) f0.push_back(static_cast<double>(r.sample_rate) / best);
  }
  if (f0.empty()) return 0.0;
  std::nth_element(f0.begin(), f0.begin() + f0.size() / 2, f0.end());
  return f0[f0.size() / 2];
}

TEST(Voices, FliteProsodyMovesRateAndPitch) {
  FliteTts tts("rms");
  TtsVoice slow, fast, low, high;
  slow.rate_wpm = 120;
  fast.rate_wpm = 240;
  low.pitch = 20;
  high.pitch = 80;
  const double d_slow = static_cast<double>(tts.Synthesize(kText, slow).samples.size());
  const double d_fast = static_cast<double>(tts.Synthesize(kText, fast).samples.size());
  EXPECT_GT(d_slow / d_fast, 1.5);  // 2x asked; pauses do not all stretch
  // Pitch moves the diphone voice; flite 2.2's clustergen voices (slt, rms, awb) keep their own F0.
  FliteTts kal("kal16");
  const double f_low = MedianF0(kal.Synthesize(kText, low));
  const double f_high = MedianF0(kal.Synthesize(kText, high));
  ASSERT_GT(f_low, 50.0);
  EXPECT_GT(f_high / f_low, 1.3) << f_low << " Hz -> " << f_high << " Hz (asked: 0.6 octave, 1.52x)";
  // Volume is a gain.
  TtsVoice quiet;
  quiet.volume = 50;
  const TtsResult a = tts.Synthesize(kText, TtsVoice{});
  const TtsResult b = tts.Synthesize(kText, quiet);
  ASSERT_EQ(a.samples.size(), b.samples.size());
  EXPECT_NEAR(Rms(b, 0, 10) / Rms(a, 0, 10), 0.5, 0.01);
}

TEST(Voices, TheDemoCorpusSpeaksEverySentenceWithEachVoice) {
  test::TempDir dir;
  DemoCorpusOptions o;
  o.out = (dir.path() / "c").string();
  o.sentences = 2;
  o.voices = "espeak:en-us,espeak:en-us+f3,flite:slt,flite:awb";
  const DemoCorpusSummary s = SynthesizeDemoCorpus(o, nullptr);
  EXPECT_EQ(s.sentences, 8);
  EXPECT_EQ(s.voices, 4);
  const Corpus c = Corpus::Open(o.out);
  ASSERT_EQ(c.size(), 8u);
  EXPECT_EQ(c.manifest().sentences[0].name, "s001-espeak-en-us");
  EXPECT_EQ(c.manifest().sentences[0].voice, "espeak:en-us");
  EXPECT_EQ(c.manifest().sentences[6].name, "s002-flite-slt");
  EXPECT_EQ(c.manifest().sentences[6].voice, "flite:slt");
  EXPECT_TRUE(c.Check(test::DefaultInventory()).problems.empty());
  // The same sentence in two voices: its own timing (label count or boundaries differ) and its own face.
  const CorpusSentence a = c.Load(2, test::DefaultInventory());
  const CorpusSentence b = c.Load(3, test::DefaultInventory());
  EXPECT_EQ(a.labels.labels.size() > 0, true);
  bool timing_differs = a.labels.labels.size() != b.labels.labels.size();
  for (std::size_t i = 0; !timing_differs && i < a.labels.labels.size(); ++i)
    timing_differs = std::llabs(a.labels.labels[i].end - b.labels.labels[i].end) > 20000;
  EXPECT_TRUE(timing_differs);
  EXPECT_NE(a.mesh.num_frames(), 0);
  const int frames = std::min(a.mesh.num_frames(), b.mesh.num_frames());
  EXPECT_GT((a.mesh.frames.topRows(frames) - b.mesh.frames.topRows(frames)).cwiseAbs().maxCoeff(), 0.05f);
}

}  // namespace
}  // namespace speechmesh
