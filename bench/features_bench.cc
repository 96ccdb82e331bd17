// Benchmarks of the feature front end: MFCC throughput (offline, and streaming in 20 ms chunks) against a
// naive direct-DFT MFCC measured in the same run, and the per-frame cost of building X, C, S and P in the
// streaming path. Prints Google Benchmark's table, then a summary of medians and ratios.
//
//   build/bench/features_bench                          # 5 repetitions, medians
//   build/bench/features_bench --benchmark_filter=Mfcc  # a subset
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <numbers>
#include <string>
#include <vector>

#include "core/speech/features.h"
#include "core/speech/mfcc.h"
#include "demo/demo_signal.h"

namespace speechmesh {
namespace {

const PhonemeInventory& Inventory() {
  static const PhonemeInventory inv =
      PhonemeInventory::Load(std::string(SPEECHMESH_CONFIG_DIR) + "/phonemes.toml",
                             std::string(SPEECHMESH_CONFIG_DIR) + "/phone-maps");
  return inv;
}

// About 10 s of the built-in speech-like utterance, with its labels.
const DemoUtterance& Speech() {
  static const DemoUtterance u = [] {
    DemoUtterance one = MakeDemoUtterance(Inventory(), 1);
    DemoUtterance out = one;
    while (out.samples.size() < 16000u * 10u) {
      const Micros shift = out.labels.end_time();
      out.samples.insert(out.samples.end(), one.samples.begin(), one.samples.end());
      for (auto l : one.labels.labels) {
        l.start += shift;
        l.end += shift;
        out.labels.labels.push_back(l);
      }
    }
    return out;
  }();
  return u;
}

double AudioSeconds() { return static_cast<double>(Speech().samples.size()) / 16000.0; }

void BM_MfccOffline(benchmark::State& state) {
  const auto& x = Speech().samples;
  for (auto _ : state) {
    auto m = ComputeMfcc(x, {});
    benchmark::DoNotOptimize(m.data());
  }
  state.counters["x_realtime"] = benchmark::Counter(AudioSeconds() * static_cast<double>(state.iterations()),
                                                    benchmark::Counter::kIsRate);
}
BENCHMARK(BM_MfccOffline)->Unit(benchmark::kMillisecond);

void BM_MfccStreaming20ms(benchmark::State& state) {
  const auto& x = Speech().samples;
  MfccStream s({});
  for (auto _ : state) {
    s.Reset();
    for (std::size_t at = 0; at + 320 <= x.size(); at += 320) {
      s.AcceptWaveform(std::span<const float>(x).subspan(at, 320));
      benchmark::DoNotOptimize(s.Frame(s.end_frame() - 1).data());
    }
  }
  state.counters["x_realtime"] = benchmark::Counter(AudioSeconds() * static_cast<double>(state.iterations()),
                                                    benchmark::Counter::kIsRate);
}
BENCHMARK(BM_MfccStreaming20ms)->Unit(benchmark::kMillisecond);

// Baseline: the same MFCC with a direct O(N^2) DFT in place of the FFT and a dense filterbank, as one would
// write it first. Measured on 1 s of audio.
void BM_MfccNaiveDftBaseline(benchmark::State& state) {
  const std::vector<float> x(Speech().samples.begin(), Speech().samples.begin() + 16000);
  const int n = 640, nfft = 1024, bins = 513, nf = 26;
  std::vector<double> cosv(static_cast<std::size_t>(nfft)), sinv(static_cast<std::size_t>(nfft));
  for (int i = 0; i < nfft; ++i) {
    cosv[static_cast<std::size_t>(i)] = std::cos(2 * std::numbers::pi * i / nfft);
    sinv[static_cast<std::size_t>(i)] = std::sin(2 * std::numbers::pi * i / nfft);
  }
  MfccComputer ref({});
  std::vector<double> fb(static_cast<std::size_t>(nf * bins));
  for (int f = 0; f < nf; ++f) {
    for (int k = 0; k < bins; ++k) fb[static_cast<std::size_t>(f * bins + k)] = ref.FilterWeight(f, k);
  }
  std::vector<double> frame(static_cast<std::size_t>(n)), power(static_cast<std::size_t>(bins)),
      lm(static_cast<std::size_t>(nf));
  for (auto _ : state) {
    double sink = 0.0;
    for (std::size_t c = 0; c <= x.size(); c += 320) {
      for (int i = 0; i < n; ++i) {
        const auto at = static_cast<std::ptrdiff_t>(c) - 320 + i;
        const double v = at >= 0 && at < static_cast<std::ptrdiff_t>(x.size())
                             ? x[static_cast<std::size_t>(at)] -
                                   (at > 0 ? 0.97 * x[static_cast<std::size_t>(at - 1)] : 0.0)
                             : 0.0;
        frame[static_cast<std::size_t>(i)] = v * (0.54 - 0.46 * std::cos(2 * std::numbers::pi * i / (n - 1)));
      }
      for (int k = 0; k < bins; ++k) {
        double re = 0, im = 0;
        for (int i = 0; i < n; ++i) {
          const auto idx = static_cast<std::size_t>((k * i) % nfft);
          re += frame[static_cast<std::size_t>(i)] * cosv[idx];
          im -= frame[static_cast<std::size_t>(i)] * sinv[idx];
        }
        power[static_cast<std::size_t>(k)] = re * re + im * im;
      }
      for (int f = 0; f < nf; ++f) {
        double e = 0;
        for (int k = 0; k < bins; ++k)
          e += fb[static_cast<std::size_t>(f * bins + k)] * power[static_cast<std::size_t>(k)];
        lm[static_cast<std::size_t>(f)] = std::log(std::max(e, 1e-10));
      }
      for (int i = 0; i < 13; ++i) {
        double s = 0;
        for (int j = 0; j < nf; ++j)
          s += lm[static_cast<std::size_t>(j)] * std::cos(std::numbers::pi * i * (j + 0.5) / nf);
        sink += s;
      }
    }
    benchmark::DoNotOptimize(sink);
  }
  state.counters["x_realtime"] =
      benchmark::Counter(1.0 * static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_MfccNaiveDftBaseline)->Unit(benchmark::kMillisecond);

// One 20 ms hop of the live path: accept 320 samples, push the labels that started, compute the frame.
void FrameStep(benchmark::State& state, FeatureSet set) {
  const auto& u = Speech();
  FeatureConfig c;
  c.set = set;
  FeatureStream fs(c, Inventory().size(), Inventory().silence());
  std::vector<float> row(static_cast<std::size_t>(fs.dim()));
  std::size_t at = 0, label = 0;
  std::int64_t next = 0;
  for (auto _ : state) {
    if (at + 320 > u.samples.size()) {
      state.PauseTiming();
      fs.Reset();
      at = label = 0;
      next = 0;
      state.ResumeTiming();
    }
    fs.AcceptWaveform(std::span<const float>(u.samples).subspan(at, 320));
    at += 320;
    const Micros now = static_cast<Micros>(at) * 1000000 / 16000;
    // Labels known up to 300 ms ahead of the audio (a TTS or an aligner with look-ahead).
    while (label < u.labels.labels.size() && u.labels.labels[label].start < now + 300000) {
      const auto& l = u.labels.labels[label++];
      fs.PushLabel({l.start, l.end, l.phone});
    }
    fs.SetLabelWatermark(label < u.labels.labels.size() ? u.labels.labels[label].start : now + 300000);
    for (; next < fs.end_frame(); ++next) fs.ComputeFrame(next, row);
    benchmark::DoNotOptimize(row.data());
  }
}
void BM_FrameX(benchmark::State& s) { FrameStep(s, FeatureSet::kX); }
void BM_FrameC(benchmark::State& s) { FrameStep(s, FeatureSet::kC); }
void BM_FrameS(benchmark::State& s) { FrameStep(s, FeatureSet::kS); }
void BM_FrameP(benchmark::State& s) { FrameStep(s, FeatureSet::kP); }
BENCHMARK(BM_FrameX)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_FrameC)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_FrameS)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_FrameP)->Unit(benchmark::kMicrosecond);

// Collects the medians for the summary printed after Google Benchmark's own table.
class SummaryReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const auto& r : runs) {
      const bool median = r.run_type == Run::RT_Aggregate && r.aggregate_name == "median";
      const bool single = r.run_type == Run::RT_Iteration && r.repetitions <= 1;
      if (!median && !single) continue;
      Row row;
      row.cpu = r.GetAdjustedCPUTime();
      row.unit = benchmark::GetTimeUnitString(r.time_unit);
      if (auto it = r.counters.find("x_realtime"); it != r.counters.end()) row.x_realtime = it->second.value;
      medians_[r.run_name.function_name] = row;
    }
  }
  void PrintSummary() const {
    auto get = [&](const char* name) -> const Row* {
      auto it = medians_.find(name);
      return it == medians_.end() ? nullptr : &it->second;
    };
    std::printf("\nsummary (medians, one core):\n");
    const Row* off = get("BM_MfccOffline");
    const Row* str = get("BM_MfccStreaming20ms");
    const Row* naive = get("BM_MfccNaiveDftBaseline");
    if (off) std::printf("  MFCC offline            %10.0f x real time\n", off->x_realtime);
    if (str) std::printf("  MFCC streaming (20 ms)  %10.0f x real time\n", str->x_realtime);
    if (naive) std::printf("  MFCC naive DFT baseline %10.1f x real time\n", naive->x_realtime);
    if (off && naive)
      std::printf("  offline / naive baseline:   %.0fx\n", off->x_realtime / naive->x_realtime);
    if (off && str) std::printf("  streaming / offline:        %.2f\n", str->x_realtime / off->x_realtime);
    for (const char* f : {"BM_FrameX", "BM_FrameC", "BM_FrameS", "BM_FrameP"}) {
      if (const Row* r = get(f)) {
        std::printf("  %-10s per 20 ms hop: %7.2f %s (%.0fx faster than real time)\n", f + 3, r->cpu,
                    r->unit.c_str(), 20000.0 / (r->unit == "us" ? r->cpu : r->cpu * 1000.0));
      }
    }
    if (const Row* x = get("BM_FrameX"); x && get("BM_FrameC")) {
      std::printf("  X / C per frame:            %.2f\n", x->cpu / get("BM_FrameC")->cpu);
    }
  }

 private:
  struct Row {
    double cpu = 0.0;
    std::string unit;
    double x_realtime = 0.0;
  };
  std::map<std::string, Row> medians_;
};

}  // namespace
}  // namespace speechmesh

int main(int argc, char** argv) {
  std::vector<char*> args(argv, argv + argc);
  bool has_reps = false;
  for (int i = 1; i < argc; ++i) has_reps |= std::string(argv[i]).rfind("--benchmark_repetitions", 0) == 0;
  static char reps[] = "--benchmark_repetitions=5";
  static char agg[] = "--benchmark_report_aggregates_only=true";
  if (!has_reps) {
    args.push_back(reps);
    args.push_back(agg);
  }
  int n = static_cast<int>(args.size());
  benchmark::Initialize(&n, args.data());
  if (benchmark::ReportUnrecognizedArguments(n, args.data())) return 1;
  speechmesh::SummaryReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  reporter.PrintSummary();
  benchmark::Shutdown();
  return 0;
}
