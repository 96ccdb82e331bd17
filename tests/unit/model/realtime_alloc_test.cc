// The real-time path must not allocate: this binary replaces the global operator new with a counting one
// and checks the per-chunk and per-frame steps after warm-up.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <new>
#include <random>

#include "core/face/visual.h"
#include "core/model/regressor.h"
#include "core/model/stream_synth.h"
#include "core/speech/features.h"
#include "core/speech/mfcc.h"
#include "tests/support/test_util.h"
#include "tests/support/trained_model.h"

// GCC, inlining the replaced operators (as the sanitizer builds' -O2 -g does), takes the malloc/free
// pair for a mismatch; it is the documented way to replace them.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif

namespace {
std::atomic<long> g_allocations{0};
}

void* operator new(std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
// The nothrow forms too (std::stable_sort's buffer uses them), so that every new is paired with its delete.
void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return std::malloc(n == 0 ? 1 : n);
}
void* operator new[](std::size_t n, const std::nothrow_t& t) noexcept { return operator new(n, t); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }

namespace speechmesh {
namespace {

TEST(RealtimeAllocation, CountingWorks) {
  const long before = g_allocations.load();
  auto* v = new std::vector<int>(100);
  // Both allocations escape (the compiler may otherwise elide a new-expression paired with its delete).
  asm volatile("" : : "g"(v), "g"(v->data()) : "memory");
  delete v;
  EXPECT_GE(g_allocations.load() - before, 2);
}

TEST(RealtimeAllocation, MfccStreamAllocatesNothingPerChunk) {
  std::vector<float> x(16000 * 2);
  std::mt19937 rng(1);
  for (auto& v : x) v = std::uniform_real_distribution<float>(-0.5f, 0.5f)(rng);
  // Raw, and with the cepstral normalisation (its running estimate and speech gate).
  NormConfig norm;
  norm.mode = NormMode::kMvn;
  norm.prior_mean.assign(13, 0.0f);
  norm.prior_var.assign(13, 1.0f);
  const NormConfig* const configs[] = {nullptr, &norm};
  for (const NormConfig* n : configs) {
    MfccStream s({}, 0, 512, n);
    s.AcceptWaveform(std::span<const float>(x).first(4000));  // warm-up
    const long before = g_allocations.load();
    for (std::size_t at = 4000; at + 160 <= x.size(); at += 160)
      s.AcceptWaveform(std::span<const float>(x).subspan(at, 160));
    s.AcceptWaveform(std::span<const float>(x).first(1));
    s.InputFinished(7);
    EXPECT_EQ(g_allocations.load() - before, 0) << (n ? "normalised" : "raw");
    EXPECT_GT(s.end_frame(), 90);
  }
}

TEST(RealtimeAllocation, FeatureFramesAllocateNothing) {
  const auto& inv = test::DefaultInventory();
  FeatureConfig c;  // X = [C, S]
  FeatureStream fs(c, inv.size(), inv.silence());
  std::vector<float> chunk(320, 0.01f);
  std::vector<float> row(static_cast<std::size_t>(fs.dim()));
  for (int i = 0; i < 20; ++i) fs.AcceptWaveform(chunk);  // warm-up
  const long before = g_allocations.load();
  std::int64_t next = 0;
  for (int i = 0; i < 500; ++i) {
    fs.AcceptWaveform(chunk);
    const Micros t = (20 + i) * 20000;
    if (i % 5 == 0) fs.PushLabel({t, kUnknownEnd, static_cast<PhoneId>(1 + i % 30)});
    fs.SetLabelWatermark(t);
    for (; next < fs.end_frame(); ++next)
      ASSERT_EQ(fs.ComputeFrame(next, row), FeatureStream::FrameStatus::kOk);
  }
  EXPECT_EQ(g_allocations.load() - before, 0);
  EXPECT_GT(next, 400);
}

TEST(RealtimeAllocation, ForestPredictionAndTheLinearPhaseSmootherAllocateNothing) {
  std::mt19937 rng(2);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  FeatureMatrix x(300, 20), y(300, 17);
  for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = u(rng);
  for (Eigen::Index i = 0; i < y.size(); ++i) y.data()[i] = u(rng);
  ForestOptions o;
  o.n_trees = 10;
  const RandomForest forest = RandomForest::Train(x, y, o);
  const FirSmoother fir(std::vector<double>(17, 4.0), 50.0, 3);
  std::vector<float> pred(300 * 17), out(17);
  const long before = g_allocations.load();
  for (Eigen::Index r = 0; r < x.rows(); ++r) {
    forest.Predict({x.row(r).data(), 20}, {pred.data() + r * 17, 17});
    if (r >= 6)
      fir.Apply(
          r - 3, [&](std::int64_t j) { return pred.data() + j * 17; }, out.data());
  }
  EXPECT_EQ(g_allocations.load() - before, 0);
  EXPECT_TRUE(std::all_of(out.begin(), out.end(), [](float v) { return std::isfinite(v); }));
}

TEST(RealtimeAllocation, TheWholeFrameChainAllocatesNothing) {
  // A trained model on a real sentence: MFCC hop, S, forest, linear-phase low-pass, bilabial constraint.
  const auto& t = test::SharedTrainedModel();
  const Corpus c = Corpus::Open(t.corpus);
  const CorpusSentence s = c.Load(c.IndexOf("s008"), test::DefaultInventory(), 16000);
  FrameSynthesizer synth(t.model, test::DefaultInventory());
  SynthFrame f;
  std::size_t next_label = 0;
  std::int64_t frames = 0;
  const long before = g_allocations.load();
  for (std::size_t at = 0; at + 320 <= s.audio.samples.size(); at += 320) {
    const Micros audio_end = static_cast<Micros>((at + 320) * 1000000 / 16000);
    while (next_label < s.labels.labels.size() && s.labels.labels[next_label].start <= audio_end + 500000) {
      const auto& l = s.labels.labels[next_label++];
      synth.PushLabel({l.start, l.end, l.phone});
    }
    synth.AcceptWaveform({s.audio.samples.data() + at, 320});
    while (synth.Next(&f)) ++frames;
  }
  synth.InputFinished();
  synth.LabelsFinished();
  while (synth.Next(&f)) ++frames;
  EXPECT_EQ(g_allocations.load() - before, 0);
  EXPECT_TRUE(synth.Done());
  EXPECT_EQ(frames, 1 + static_cast<std::int64_t>(s.audio.samples.size()) / 320);
  EXPECT_GT(synth.counters().bilabials, 0);
}

}  // namespace
}  // namespace speechmesh
