// The streaming phone recogniser's cost: real-time factor (thread CPU time per second of audio) and the
// time of one 20 ms chunk's AcceptWaveform() (what a recogniser thread spends per chunk), for the default
// configuration and for a wider beam (1e-20) as the baseline, measured in the same run; medians over
// repetitions. The audio: a recording given on the command line, else CMU ARCTIC a0009 from ../shared/data.
//
//   build/bench/recognizer_bench [--audio FILE] [--repeat N]
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "core/base/percentile.h"
#include "core/speech/audio.h"
#include "recognizers/phone_recognizer.h"

namespace {

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

struct Result {
  double rtf = 0.0, chunk_p50_us = 0.0, chunk_p99_us = 0.0;
};

Result Run(const speechmesh::RecognizerConfig& config, const std::vector<float>& audio, int repeat) {
  std::unique_ptr<speechmesh::PhoneRecognizer> rec = speechmesh::MakePhoneRecognizer(config);
  std::vector<double> rtf, chunk_us;
  for (int r = 0; r < repeat; ++r) {
    rec->Reset();
    for (std::size_t i = 0; i < audio.size(); i += 320) {
      const std::size_t n = std::min<std::size_t>(320, audio.size() - i);
      const auto t0 = std::chrono::steady_clock::now();
      rec->AcceptWaveform(std::span<const float>(audio.data() + i, n));
      chunk_us.push_back(
          std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
    }
    rec->InputFinished();
    rtf.push_back(rec->cpu_seconds() / (static_cast<double>(audio.size()) / 16000.0));
  }
  return {Median(rtf), speechmesh::Percentile(chunk_us, 50), speechmesh::Percentile(chunk_us, 99)};
}

}  // namespace

int main(int argc, char** argv) {
  std::string path = "../shared/data/cmu-arctic/arctic_a0009.wav";
  int repeat = 5;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (std::strcmp(argv[i], "--audio") == 0) path = argv[i + 1];
    if (std::strcmp(argv[i], "--repeat") == 0) repeat = std::max(1, std::atoi(argv[i + 1]));
  }
  try {
    speechmesh::AudioReadOptions ao;
    ao.target_rate = 16000;
    const std::vector<float> audio = speechmesh::ReadAudioFile(path, ao).samples;
    std::printf("recognizer_bench: '%s' (%.2f s), %d repetitions, 20 ms chunks\n", path.c_str(),
                static_cast<double>(audio.size()) / 16000.0, repeat);
    speechmesh::RecognizerConfig base;
    base.beam = base.pbeam = 1e-20;
    speechmesh::RecognizerConfig def;
    speechmesh::RecognizerConfig slow = def;
    slow.stability_ms = 200;
    slow.block_ms = 100;
    const Result b = Run(base, audio, repeat);
    std::printf("%-44s real-time factor %.3f, chunk p50 %7.0f us p99 %7.0f us\n", "baseline: beams 1e-20",
                b.rtf, b.chunk_p50_us, b.chunk_p99_us);
    for (const auto& [name, c] :
         {std::pair<const char*, speechmesh::RecognizerConfig>{"default: beams 1e-10, block 50 ms", def},
          {"beams 1e-10, block 100 ms, stability 200 ms", slow}}) {
      const Result r = Run(c, audio, repeat);
      std::printf("%-44s real-time factor %.3f, chunk p50 %7.0f us p99 %7.0f us; %.2f x the baseline's CPU\n",
                  name, r.rtf, r.chunk_p50_us, r.chunk_p99_us, b.rtf > 0 ? r.rtf / b.rtf : 0.0);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "recognizer_bench: %s\n", e.what());
    return 1;
  }
  return 0;
}
