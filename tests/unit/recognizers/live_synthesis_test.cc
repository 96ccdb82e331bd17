// The daemon's recognised-stream path offline (recognizers/live_synthesis.h) against independent
// references: the streaming synthesis with the same recognised labels all known in advance, and the
// live-budget model's bound (LiveLatencyMs).
#include "recognizers/live_synthesis.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "tests/support/trained_model.h"

namespace speechmesh {
namespace {

namespace fs = std::filesystem;
using test::DefaultInventory;

#define SPEECHMESH_REQUIRE_RECOGNIZER_MODEL()                                                    \
  do {                                                                                           \
    const RecognizerConfig c;                                                                    \
    if (!fs::exists(fs::path(c.hmm) / "mdef") || !fs::exists(c.phone_lm))                        \
      GTEST_SKIP() << "PocketSphinx model not installed (pocketsphinx-en-us): " << c.hmm << ", " \
                   << c.phone_lm;                                                                \
  } while (0)

std::vector<float> HeldOutAudio() {
  const Corpus c = Corpus::Open(test::SharedTrainedModel().corpus);
  return c.Load(c.IndexOf("s008"), DefaultInventory(), 16000).audio.samples;
}

TEST(LiveSynthesis, AModelThatWaitsForItsLabelsGetsTheWholeLabelsFace) {
  SPEECHMESH_REQUIRE_RECOGNIZER_MODEL();
  // The shared model is not live: without an audio-time wait its frames wait for every label, so each
  // equals the streaming synthesis with the recogniser's labels known in advance.
  const FaceModel& m = test::SharedTrainedModel().model;
  const std::vector<float> audio = HeldOutAudio();
  auto rec = MakePhoneRecognizer({});
  const LiveSynthesis l =
      SynthesizeRecognized(m, audio, *rec, DefaultInventory(), RecognizedStreamOptions(m, {}, -1.0), "s008");
  ASSERT_GT(l.labels.labels.size(), 5u);
  const Tracks whole = SynthesizeStreaming(m, audio, &l.labels, DefaultInventory());
  ASSERT_EQ(l.y.rows(), whole.rows());
  EXPECT_EQ(l.counters.degraded, 0);
  EXPECT_LE((l.y - whole).cwiseAbs().maxCoeff(), 1e-5f);
  // Each frame left once the recogniser had decided its labels: at least the model's look-ahead after it.
  const Micros lookahead = StreamLookahead(m, {});
  for (std::size_t k = 0; k < l.released_at.size(); ++k) {
    if (l.released_at[k] < 0) continue;
    EXPECT_GE(l.released_at[k] - static_cast<Micros>(k) * 20000, lookahead) << k;
  }
}

TEST(LiveSynthesis, ALiveBudgetModelLeavesWithinItsBoundAndItsFinalFramesAreTheWholeLabels) {
  SPEECHMESH_REQUIRE_RECOGNIZER_MODEL();
  const auto& t = test::SharedTrainedModel();
  TrainOptions o;
  o.forest.n_trees = 10;
  o.exclude = {"s008"};
  ApplyLiveBudget({}, &o);
  const FaceModel m = TrainFaceModel(Corpus::Open(t.corpus), DefaultInventory(), o, {}, ThreadPoolFor(2));
  ASSERT_TRUE(m.live.enabled());
  const std::vector<float> audio = HeldOutAudio();
  RecognizerConfig rc;
  rc.block_ms = 100.0;  // replaced by the model's
  ApplyLiveTiming(m, &rc);
  EXPECT_DOUBLE_EQ(rc.block_ms, m.live.block_ms);
  auto rec = MakePhoneRecognizer(rc);
  const LiveSynthesis l =
      SynthesizeRecognized(m, audio, *rec, DefaultInventory(), RecognizedStreamOptions(m, {}, -1.0), "s008");
  const Tracks whole = SynthesizeStreaming(m, audio, &l.labels, DefaultInventory());
  ASSERT_EQ(l.y.rows(), whole.rows());
  const auto bound = static_cast<Micros>(LiveLatencyMs(m) * 1000.0);
  const Micros lookahead = StreamLookahead(m, {});
  int compared = 0, late = 0;
  const int reach = m.smoother_frames + 1;
  const int ramp = m.bilabial.spread_frames + 2;
  for (Eigen::Index k = 0; k < l.y.rows(); ++k) {
    const Micros at = l.released_at[static_cast<std::size_t>(k)];
    if (at >= 0) {
      const Micros delay = at - k * 20000;
      EXPECT_LE(delay, bound) << "frame " << k;
      EXPECT_GE(delay, lookahead) << "frame " << k;
      late += delay > bound ? 1 : 0;
    }
    // A frame whose neighbours in the low-pass were all computed with their labels final, and no p/b/m
    // near enough for its closure ramp, is the whole-labels frame.
    bool clean = true;
    for (Eigen::Index j = std::max<Eigen::Index>(0, k - reach); j <= std::min(l.y.rows() - 1, k + reach); ++j)
      clean = clean && l.degraded[static_cast<std::size_t>(j)] == 0;
    for (const auto& lab : l.labels.labels) {
      if (DefaultInventory().IsBilabial(lab.phone) && lab.start - ramp * 20000 <= k * 20000 &&
          k * 20000 <= lab.end + ramp * 20000)
        clean = false;
    }
    if (!clean) continue;
    ++compared;
    EXPECT_LE((l.y.row(k) - whole.row(k)).cwiseAbs().maxCoeff(), 1e-5f) << "frame " << k;
  }
  EXPECT_EQ(late, 0);
  EXPECT_GT(compared, l.y.rows() / 3) << "too few frames to compare";
  // A c model takes no labels: named.
  FaceModel c;
  c.feature_set = "c";
  EXPECT_THROW(SynthesizeRecognized(c, audio, *rec, DefaultInventory(), {}, "s008"), Error);
}

}  // namespace
}  // namespace speechmesh
