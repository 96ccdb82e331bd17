// The streaming synthesizer against independent references: the whole-track chain (batch prediction, the
// linear-phase low-pass over the whole track, the bilabial constraint with every frame known), chunking
// invariance, closure held through every occlusion, the label-wait policy, and a finite face for hostile
// audio.
#include "core/model/stream_synth.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "core/base/error.h"
#include "tests/support/trained_model.h"

namespace speechmesh {
namespace {

using test::DefaultInventory;

struct Sentence {
  std::vector<float> audio;
  LabelSequence labels;
};

const Sentence& HeldOut() {
  static const Sentence s = [] {
    const auto& t = test::SharedTrainedModel();
    const Corpus c = Corpus::Open(t.corpus);
    CorpusSentence cs = c.Load(c.IndexOf("s008"), DefaultInventory(), 16000);
    return Sentence{cs.audio.samples, cs.labels};
  }();
  return s;
}

// Streams audio in chunks of `chunk` samples, each label sent `lead_ms` before the audio reaches its start.
Tracks Stream(const FaceModel& m, const Sentence& s, std::size_t chunk, double lead_ms, StreamOptions o,
              std::vector<bool>* degraded = nullptr, StreamCounters* counters = nullptr,
              std::vector<float>* closure = nullptr) {
  FrameSynthesizer synth(m, DefaultInventory(), o);
  std::vector<std::vector<float>> rows;
  std::size_t next_label = 0;
  SynthFrame f;
  auto drain = [&] {
    while (synth.Next(&f)) {
      EXPECT_EQ(f.index, static_cast<std::int64_t>(rows.size()));
      rows.emplace_back(f.coeffs.begin(), f.coeffs.end());
      if (degraded != nullptr) degraded->push_back(f.degraded);
      if (closure != nullptr) closure->push_back(f.closure);
    }
  };
  for (std::size_t at = 0; at < s.audio.size(); at += chunk) {
    const std::size_t n = std::min(chunk, s.audio.size() - at);
    const Micros audio_end = static_cast<Micros>((at + n) * 1000000 / 16000);
    if (lead_ms >= 0.0) {
      while (next_label < s.labels.labels.size() &&
             s.labels.labels[next_label].start <= audio_end + MillisToMicros(lead_ms)) {
        const auto& l = s.labels.labels[next_label++];
        EXPECT_EQ(synth.PushLabel({l.start, l.end, l.phone}), LabelStream::Status::kOk);
      }
      if (next_label < s.labels.labels.size()) synth.SetLabelWatermark(s.labels.labels[next_label].start);
    }
    synth.AcceptWaveform({s.audio.data() + at, n});
    drain();
  }
  synth.InputFinished();
  if (lead_ms >= 0.0) {
    for (; next_label < s.labels.labels.size(); ++next_label) {
      const auto& l = s.labels.labels[next_label];
      synth.PushLabel({l.start, l.end, l.phone});
    }
    synth.LabelsFinished();
  }
  drain();
  EXPECT_TRUE(synth.Done());
  if (counters != nullptr) *counters = synth.counters();
  Tracks y(static_cast<Eigen::Index>(rows.size()), synth.dim());
  for (std::size_t i = 0; i < rows.size(); ++i) {
    for (int d = 0; d < synth.dim(); ++d)
      y(static_cast<Eigen::Index>(i), d) = rows[i][static_cast<std::size_t>(d)];
  }
  return y;
}

TEST(StreamSynth, EqualsTheWholeTrackChainWithItsBoundedLookahead) {
  const FaceModel& m = test::SharedTrainedModel().model;
  const Sentence& s = HeldOut();
  ASSERT_EQ(m.bilabial.rule, ClosureRule::kHold);
  for (int half : {3, 1, 0, 6}) {
    // The reference, written independently of the ring buffers: batch features and prediction, the FIR
    // over the whole track, then the constraint with every frame known.
    Tracks ref =
        m.regressor->PredictBatch(ComputeFeatures(s.audio, &s.labels, m.features, DefaultInventory()));
    ref = FirSmoother(m.lowpass.cutoff_hz(), m.visual_fps, half).Smooth(ref);
    const BilabialReport rep = ApplyBilabialConstraint(&ref, s.labels, DefaultInventory(), m.pca, m.lips(),
                                                       m.closed_lip, m.rest_lip, m.visual_fps, m.bilabial);
    ASSERT_GT(rep.bilabials, 0);
    StreamOptions o;
    o.smoother_frames = half;
    StreamCounters c;
    const Tracks y = Stream(m, s, 320, 500.0, o, nullptr, &c);
    ASSERT_EQ(y.rows(), ref.rows());
    EXPECT_LT((y - ref).cwiseAbs().maxCoeff(), 1e-4) << "L = " << half;
    EXPECT_EQ(c.bilabials, rep.bilabials);
    EXPECT_EQ(c.bilabials_late, 0);
    EXPECT_EQ(c.degraded, 0);
    EXPECT_EQ(c.frames, ref.rows());
    // The post-processing holds L + 1 frames: the 160 ms of audio context plus (L + 1) x 20 ms.
    EXPECT_EQ(FrameSynthesizer(m, DefaultInventory(), o).lookahead_us(), 160000 + (half + 1) * 20000);
  }
}

TEST(StreamSynth, AnyChunkingGivesIdenticalFramesAndSynthCausalIsTheSameObject) {
  const FaceModel& m = test::SharedTrainedModel().model;
  const Sentence& s = HeldOut();
  const Tracks a = Stream(m, s, 1, 500.0, {});
  for (std::size_t chunk : {37u, 320u, 4800u}) {
    const Tracks b = Stream(m, s, chunk, 500.0, {});
    ASSERT_EQ(a.rows(), b.rows());
    EXPECT_EQ((a - b).cwiseAbs().maxCoeff(), 0.0f) << "chunk " << chunk;
  }
  SynthOptions so;
  so.causal = true;
  const Tracks causal = Synthesize(m, s.audio, &s.labels, DefaultInventory(), so);
  ASSERT_EQ(causal.rows(), a.rows());
  EXPECT_LT((causal - a).cwiseAbs().maxCoeff(), 1e-5);
  EXPECT_EQ(a.rows(), 1 + static_cast<Eigen::Index>(s.audio.size()) / 320);
  // The offline path (whole-track code) gives the live frames: no lag, no difference.
  const Tracks offline = Synthesize(m, s.audio, &s.labels, DefaultInventory(), {});
  ASSERT_EQ(offline.rows(), a.rows());
  EXPECT_LT((offline - a).cwiseAbs().maxCoeff(), 1e-4);
}

// The daemon builds a stream's synthesizer as a copy of a fresh one: a copy must go on from the state it
// was copied in, with the same bits, and own every buffer it writes (the original run to its end before
// the copy runs leaves the copy's frames as they would be).
TEST(StreamSynth, ACopyGoesOnFromTheStateItWasCopiedInWithTheSameBits) {
  const FaceModel& m = test::SharedTrainedModel().model;
  const Sentence& s = HeldOut();
  auto push_labels = [&](FrameSynthesizer& x) {
    for (const auto& l : s.labels.labels)
      ASSERT_EQ(x.PushLabel({l.start, l.end, l.phone}), LabelStream::Status::kOk);
    x.LabelsFinished();
  };
  auto run = [&](FrameSynthesizer& x, std::size_t from, std::size_t to, std::vector<float>* out) {
    SynthFrame f;
    for (std::size_t at = from; at < to; at += 320) {
      x.AcceptWaveform({s.audio.data() + at, std::min<std::size_t>(320, to - at)});
      while (x.Next(&f)) out->insert(out->end(), f.coeffs.begin(), f.coeffs.end());
    }
    if (to == s.audio.size()) {
      x.InputFinished();
      while (x.Next(&f)) out->insert(out->end(), f.coeffs.begin(), f.coeffs.end());
      EXPECT_TRUE(x.Done());
    }
  };
  const std::size_t end = s.audio.size();
  FrameSynthesizer fresh(m, DefaultInventory(), {});
  FrameSynthesizer copy_of_fresh(fresh);
  std::vector<float> whole, whole_of_copy;
  push_labels(fresh);
  run(fresh, 0, end, &whole);
  push_labels(copy_of_fresh);
  run(copy_of_fresh, 0, end, &whole_of_copy);
  ASSERT_EQ(whole.size(), static_cast<std::size_t>(1 + end / 320) * static_cast<std::size_t>(m.pca.dim()));
  EXPECT_TRUE(whole == whole_of_copy);

  // Copied midway: the original and the copy each finish the utterance with the frames of the whole run.
  const std::size_t mid = (end / 2 / 320) * 320;
  FrameSynthesizer x(m, DefaultInventory(), {});
  push_labels(x);
  std::vector<float> head;
  run(x, 0, mid, &head);
  FrameSynthesizer y(x);
  std::vector<float> tail_x, tail_y;
  run(x, mid, end, &tail_x);
  run(y, mid, end, &tail_y);
  ASSERT_FALSE(tail_y.empty());
  EXPECT_TRUE(tail_x == tail_y);
  head.insert(head.end(), tail_y.begin(), tail_y.end());
  EXPECT_TRUE(head == whole);
}

TEST(StreamSynth, HoldsTheLipsClosedThroughEveryOcclusion) {
  const FaceModel& m = test::SharedTrainedModel().model;
  const Sentence& s = HeldOut();
  const Tracks y = Stream(m, s, 320, 500.0, {});
  const double target = m.closed_lip + m.bilabial.tolerance * (m.rest_lip - m.closed_lip);
  int labels = 0, frames = 0;
  for (const auto& l : s.labels.labels) {
    if (!DefaultInventory().IsBilabial(l.phone)) continue;
    ++labels;
    // The occlusion, from the label's timing: a nasal's whole label, a stop's without its last 20 ms
    // (at most half of it); frames whose times fall inside, and the frame nearest the label's centre.
    const bool stop = DefaultInventory().Name(l.phone) != "m";
    const Micros close_end = stop ? l.end - std::min<Micros>(20000, (l.end - l.start) / 2) : l.end;
    const auto centre = static_cast<Eigen::Index>(std::llround(((l.start + l.end) / 2) / 20000.0));
    for (Eigen::Index k = 0; k < y.rows(); ++k) {
      const Micros t = k * 20000;
      if ((t < l.start || t >= close_end) && k != centre) continue;
      ++frames;
      const Eigen::VectorXf row = y.row(k).transpose();
      EXPECT_LE(LipDistance(m.pca, {row.data(), static_cast<std::size_t>(row.size())}, m.lips()),
                target + 1e-4)
          << DefaultInventory().Name(l.phone) << " at " << l.start << " us, frame " << k;
    }
  }
  ASSERT_GT(labels, 0);
  EXPECT_GT(frames, labels);  // most occlusions span several frames
}

// The closure weight each frame reports, against the labels alone: 1 at the frame nearest the middle of
// every p, b and m (and through a nasal's whole label), above 0 on every frame inside one, and 0 on every
// frame farther from all of them than the closed frames (at most half a frame outside the label) plus
// the ramps (the model's spread_frames).
TEST(StreamSynth, FramesReportTheClosureWeightOneAtEveryBilabialAndZeroFarFromThem) {
  const FaceModel& m = test::SharedTrainedModel().model;
  const Sentence& s = HeldOut();
  std::vector<float> closure;
  const Tracks y = Stream(m, s, 320, 500.0, {}, nullptr, nullptr, &closure);
  ASSERT_EQ(closure.size(), static_cast<std::size_t>(y.rows()));
  const Micros hop = 20000;
  const Micros reach = (m.bilabial.spread_frames + 1) * hop;
  ASSERT_GT(m.bilabial.spread_frames, 0);
  std::vector<bool> near(closure.size(), false);
  int bilabials = 0, inside = 0;
  for (const auto& l : s.labels.labels) {
    if (!DefaultInventory().IsBilabial(l.phone)) continue;
    ++bilabials;
    const std::string name(DefaultInventory().Name(l.phone));
    const auto middle = static_cast<std::size_t>(std::llround(((l.start + l.end) / 2) / 20000.0));
    ASSERT_LT(middle, closure.size());
    EXPECT_EQ(closure[middle], 1.0f) << name << " at " << l.start << " us, frame " << middle;
    for (std::size_t k = 0; k < closure.size(); ++k) {
      const Micros t = static_cast<Micros>(k) * hop;
      if (t >= l.start - reach && t <= l.end + reach) near[k] = true;
      if (t < l.start || t >= l.end) continue;
      ++inside;
      EXPECT_GT(closure[k], 0.0f) << name << " at " << l.start << " us, frame " << k;
      if (name == "m") {
        EXPECT_EQ(closure[k], 1.0f) << "m at " << l.start << " us, frame " << k;
      }
    }
  }
  ASSERT_GT(bilabials, 0);
  EXPECT_GT(inside, bilabials);
  int far = 0, touched = 0;
  for (std::size_t k = 0; k < closure.size(); ++k) {
    EXPECT_TRUE(closure[k] >= 0.0f && closure[k] <= 1.0f) << "frame " << k << ": " << closure[k];
    if (closure[k] > 0.0f) ++touched;
    if (near[k]) continue;
    ++far;
    EXPECT_EQ(closure[k], 0.0f) << "frame " << k << " is far from every p/b/m";
  }
  EXPECT_GT(far, static_cast<int>(closure.size()) / 4);  // the sentence is not all bilabials
  EXPECT_GE(touched, inside);
  // Without post-processing, nothing is closed.
  StreamOptions raw;
  raw.post = false;
  std::vector<float> none;
  Stream(m, s, 320, 500.0, raw, nullptr, nullptr, &none);
  ASSERT_EQ(none.size(), closure.size());
  EXPECT_EQ(*std::max_element(none.begin(), none.end()), 0.0f);
}

TEST(StreamSynth, AModelWithoutLabelsClosesNothing) {
  const auto& t = test::SharedTrainedModel();
  TrainOptions o;
  o.features.set = FeatureSet::kC;
  o.regressor = "ridge";
  o.exclude = {"s008"};
  const FaceModel c = TrainFaceModel(Corpus::Open(t.corpus), DefaultInventory(), o, {}, ThreadPoolFor(2));
  ASSERT_FALSE(c.needs_labels());
  const Sentence& s = HeldOut();
  std::vector<float> closure;
  StreamCounters counters;
  Stream(c, s, 320, 500.0, {}, nullptr, &counters, &closure);  // its labels are sent, and ignored
  ASSERT_EQ(closure.size(), 1 + s.audio.size() / 320);
  EXPECT_EQ(*std::max_element(closure.begin(), closure.end()), 0.0f);
  EXPECT_EQ(counters.bilabials, 0);
}

TEST(LatencyBudget, SplitsTheBudgetBetweenContextLowPassAndClosure) {
  // budget (ms) -> audio and label look-ahead A (ms), the low-pass's L, the ramps: hand-computed from
  // B = budget / 20 ms, L = min(3, (B - 2) / 3), A = min(8 frames, B - L - 1), ramps min(3, A + L).
  struct Case {
    double budget, future;
    int half, ramp;
    Micros total;
  };
  for (const Case c :
       {Case{240, 160, 3, 3, 240000}, Case{120, 80, 1, 3, 120000}, Case{60, 40, 0, 2, 60000},
        Case{40, 20, 0, 1, 40000}, Case{400, 160, 3, 3, 240000}, Case{130, 80, 1, 3, 120000}}) {
    TrainOptions o;
    ApplyLatencyBudget(c.budget, &o);
    EXPECT_DOUBLE_EQ(o.features.context.future_ms, c.future) << c.budget;
    EXPECT_DOUBLE_EQ(o.features.spv.future_ms, c.future) << c.budget;
    EXPECT_EQ(o.smoother_frames, c.half) << c.budget;
    EXPECT_EQ(o.bilabial.spread_frames, c.ramp) << c.budget;
    // The live total, as the stream computes it: the features' look-ahead plus L + 1 frames.
    const Lookahead la = FeatureLookahead(o.features);
    EXPECT_EQ(std::max(la.audio_us, la.labels_us) + (c.half + 1) * 20000, c.total) << c.budget;
  }
  TrainOptions o;
  EXPECT_THROW(ApplyLatencyBudget(30.0, &o), Error);
  EXPECT_DOUBLE_EQ(LatencyBudgetMs("paper"), 240.0);
  EXPECT_DOUBLE_EQ(LatencyBudgetMs("medium"), 120.0);
  EXPECT_DOUBLE_EQ(LatencyBudgetMs("low"), 60.0);
  EXPECT_DOUBLE_EQ(LatencyBudgetMs("90"), 90.0);
  EXPECT_THROW(LatencyBudgetMs("fast"), Error);
  EXPECT_THROW(LatencyBudgetMs("-5"), Error);
}

TEST(LiveBudget, SplitsTheBudgetAndBoundsMouthToFaceWithTheRecogniser) {
  // The defaults: audio 80 ms, labels 40 ms, L = 1, wait 80 ms counted on the recogniser, blocks 20 ms.
  TrainOptions o;
  ApplyLiveBudget({}, &o);
  EXPECT_DOUBLE_EQ(o.features.context.future_ms, 80.0);
  EXPECT_DOUBLE_EQ(o.features.spv.future_ms, 40.0);
  EXPECT_EQ(o.smoother_frames, 1);
  EXPECT_EQ(o.bilabial.spread_frames, 3);
  EXPECT_DOUBLE_EQ(o.live.label_wait_ms, 80.0);
  EXPECT_DOUBLE_EQ(o.live.stability_ms, 0.0);
  EXPECT_DOUBLE_EQ(o.live.block_ms, 20.0);
  FaceModel m;
  m.feature_set = "x";
  m.features = o.features;
  m.smoother_frames = o.smoother_frames;
  // Hand-computed: max(80, 40 + 80) + (L + 1) x 20 + the wait for the next decision (a 50 ms block on the
  // 20 ms grid: up to 40 ms) = 200 ms; 20 ms blocks add nothing (160 ms); 100 ms blocks add 80 (240 ms).
  EXPECT_DOUBLE_EQ(LiveLatencyMs(m), 0.0);  // not a live model
  for (const auto& [block, total] : {std::pair{50.0, 200.0}, {20.0, 160.0}, {100.0, 240.0}}) {
    m.live = {80.0, 0.0, block};
    EXPECT_DOUBLE_EQ(LiveLatencyMs(m), total) << block;
  }
  // The audio side can be the later one: 160 ms of audio, labels 0 + 40 ms wait.
  LiveBudget wide;
  wide.audio_ms = 160.0;
  wide.labels_ms = 0.0;
  wide.timing = {40.0, 0.0, 20.0};
  ApplyLiveBudget(wide, &o);
  m.features = o.features;
  m.smoother_frames = o.smoother_frames;
  m.live = o.live;
  EXPECT_DOUBLE_EQ(LiveLatencyMs(m), 160.0 + 40.0);
  // A c model has no labels to wait for.
  m.feature_set = "c";
  EXPECT_DOUBLE_EQ(LiveLatencyMs(m), 0.0);
  LiveBudget bad;
  bad.audio_ms = 10.0;
  EXPECT_THROW(ApplyLiveBudget(bad, &o), Error);
  bad = {};
  bad.labels_ms = 100.0;  // beyond the audio's 80
  EXPECT_THROW(ApplyLiveBudget(bad, &o), Error);
  bad = {};
  bad.timing.label_wait_ms = -1.0;
  EXPECT_THROW(ApplyLiveBudget(bad, &o), Error);
  bad = {};
  bad.timing.block_ms = 5.0;
  EXPECT_THROW(ApplyLiveBudget(bad, &o), Error);
}

TEST(StreamSynth, AWaitOnTheHeardTimeForcesEachFrameAtItsDeadline) {
  // The shared model needs labels 140 ms past t_k (uncut S) and holds frames L + 1 = 4 more. With a
  // 60 ms wait on the heard time and none on the audio, frame k is computed once the heard time reaches
  // t_k + 200 ms, whatever the audio did.
  const FaceModel& m = test::SharedTrainedModel().model;
  const Sentence& s = HeldOut();
  StreamOptions o;
  o.max_label_wait_ms = -1.0;
  o.heard_label_wait_ms = 60.0;
  FrameSynthesizer synth(m, DefaultInventory(), o);
  synth.AcceptWaveform(s.audio);
  SynthFrame f;
  std::int64_t out = 0;
  while (synth.Next(&f)) ++out;
  EXPECT_EQ(out, 0) << "no labels and nothing heard: every frame waits";
  // Heard 1,000 ms: frames 0..40 (20 k + 200 <= 1000) computed, 41 - 4 = 37 released.
  synth.SetLabelHeard(1000000);
  while (synth.Next(&f)) {
    EXPECT_TRUE(f.degraded);
    ++out;
  }
  EXPECT_EQ(out, 37);
  synth.SetLabelHeard(1019999);
  while (synth.Next(&f)) ++out;
  EXPECT_EQ(out, 37) << "frame 41's deadline is 1,020 ms";
  synth.SetLabelHeard(1020000);
  while (synth.Next(&f)) ++out;
  EXPECT_EQ(out, 38);
  synth.SetLabelHeard(0);  // never backwards
  synth.SetLabelHeard(1020000);
  while (synth.Next(&f)) ++out;
  EXPECT_EQ(out, 38);
  EXPECT_THROW(
      [] {
        StreamOptions bad;
        bad.heard_label_wait_ms = 1e9;
        bad.Validate();
      }(),
      Error);
}

TEST(StreamSynth, LabelsThatNeverArriveDegradeFramesButNeverStallThem) {
  const FaceModel& m = test::SharedTrainedModel().model;
  const Sentence& s = HeldOut();
  StreamOptions o;
  o.max_label_wait_ms = 100.0;
  std::vector<bool> degraded;
  StreamCounters c;
  FrameSynthesizer synth(m, DefaultInventory(), o);
  SynthFrame f;
  std::int64_t out = 0;
  // Audio only, in 20 ms chunks: after each chunk, frames lag the audio by at most the context, the
  // wait and the bilabial delay.
  const Micros max_lag = synth.audio_lookahead_us() + MillisToMicros(100.0) + 20000;
  for (std::size_t at = 0; at + 320 <= s.audio.size(); at += 320) {
    synth.AcceptWaveform({s.audio.data() + at, 320});
    while (synth.Next(&f)) {
      EXPECT_TRUE(f.degraded);
      EXPECT_EQ(f.index, out++);
      for (float v : f.coeffs) EXPECT_TRUE(std::isfinite(v));
    }
    const Micros audio_t = static_cast<Micros>((at + 320) * 1000000 / 16000);
    EXPECT_GE(out * 20000, audio_t - max_lag) << "at " << audio_t;
  }
  synth.InputFinished();
  while (synth.Next(&f)) ++out;
  EXPECT_TRUE(synth.Done());
  EXPECT_EQ(out, 1 + static_cast<std::int64_t>(s.audio.size()) / 320);
  EXPECT_EQ(synth.counters().degraded, out);
}

TEST(StreamSynth, HostileAudioGivesAFiniteFace) {
  const FaceModel& m = test::SharedTrainedModel().model;
  const float inf = std::numeric_limits<float>::infinity(), nan = std::numeric_limits<float>::quiet_NaN();
  for (const float value : {0.0f, 1.0f, -1.0f, 0.5f, nan, inf, -inf}) {
    Sentence s;
    s.audio.assign(16000, value);
    for (std::size_t i = 0; i < s.audio.size() && value == 1.0f; ++i) s.audio[i] = (i / 8) % 2 ? 1.0f : -1.0f;
    s.labels.labels.push_back({0, 1000000, DefaultInventory().silence(), "", 0});
    const Tracks y = Stream(m, s, 320, 500.0, {});
    ASSERT_EQ(y.rows(), 51);
    EXPECT_TRUE(y.allFinite()) << "audio value " << value;
  }
}

}  // namespace
}  // namespace speechmesh
