// The live budget's latency/quality curve. Each point is a model, with recogniser settings over its own;
// each runs the daemon's recognised-stream path offline (recognizers/live_synthesis.h) on the nine human
// recordings of ../shared/data (no phoneme labels given: the recogniser's, as a microphone gets). The first
// point is the baseline (the paper window's model), measured in the same run.
//
//   build/bench/live_bench --point NAME=MODEL[,recognizer.key=value...] ... [--data DIR]
//
// Per point:
// - mouth to face, media time: for every frame, how far past t_k the recogniser had heard when the frame
//   could leave (p50, p99, max over all frames), plus the post-processing the model holds it for;
// - the frames computed before their labels were final (a live budget's forced frames);
// - p/b/m closed at the recordings' reference labels (closed %, hold %: means over the recordings, as
//   scripts/check-sync.sh prints them);
// - r with the demo rig's own face on the recording (what a model of the demo face should do), mean;
// - the ratio of each figure to the baseline's.
// A point whose model is not live-budget waits for its labels as the daemon does for such a model
// (recognizer.label_wait_ms, 600 ms of audio past what a frame needs).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "core/base/error.h"
#include "core/base/percentile.h"
#include "core/eval/evaluation.h"
#include "core/model/model_io.h"
#include "core/speech/audio.h"
#include "demo/corpus_synth.h"
#include "platform/config_paths.h"
#include "recognizers/live_synthesis.h"

namespace {

using namespace speechmesh;

struct Point {
  std::string name, model;
  std::vector<std::string> settings;
};

struct Recording {
  std::string audio, labels;
};

struct Row {
  double p50 = 0, p99 = 0, max = 0, forced_pct = 0, closed = 0, hold = 0, rig_r = 0, seconds = 0;
  int bilabials = 0;
};

std::vector<Recording> NineRecordings(const std::string& d) {
  std::vector<Recording> r{{d + "/cmu-arctic/arctic_a0009.wav", d + "/cmu-arctic/arctic_a0009_phone.lab"}};
  const std::string l = d + "/librivox-alignments/sense_and_sensibility_01_austen_64kb-";
  for (const char* n : {"0870", "0880", "0890", "0920", "0930"})
    r.push_back({l + n + ".wav", l + n + ".phone.json"});
  const std::string t = d + "/praat-textgrids/";
  r.push_back({t + "bobby.wav", t + "bobby_phones.TextGrid"});
  r.push_back({t + "mary.wav", t + "mary.TextGrid"});
  r.push_back({t + "damon_set_test.wav", t + "damon_set_test.TextGrid"});
  return r;
}

Row Measure(const Point& p, const std::vector<Recording>& recs, const PhonemeInventory& inv) {
  const FaceModel m = LoadModel(p.model);
  std::unique_ptr<PhoneRecognizer> rec = MakePhoneRecognizer(RecognizerConfigFor(m, p.settings));
  // The daemon's options for a recognised stream of this model (daemon/engine_model.cc), at the defaults.
  const StreamOptions o = RecognizedStreamOptions(m, {}, 600.0);
  const Micros hop = MillisToMicros(m.features.mfcc.hop_ms);
  // A frame leaves after the post-processing's frames are in too: its release time counts them.
  std::vector<double> lat;
  Row row;
  std::int64_t forced = 0, frames = 0;
  const auto t0 = std::chrono::steady_clock::now();
  int n = 0;
  for (const Recording& r : recs) {
    AudioReadOptions ao;
    ao.target_rate = 16000;
    const Audio audio = ReadAudioFile(r.audio, ao);
    const LabelSequence ref = ReadLabelFile(r.labels, inv);
    rec->Reset();
    const LiveSynthesis l = SynthesizeRecognized(m, audio.samples, *rec, inv, o, r.audio);
    for (std::size_t k = 0; k < l.released_at.size(); ++k) {
      if (l.released_at[k] < 0) continue;  // released by the end of the input: no live latency
      lat.push_back(static_cast<double>(l.released_at[k] - static_cast<Micros>(k) * hop) / 1000.0);
    }
    for (const char d : l.degraded) forced += d;
    frames += static_cast<std::int64_t>(l.degraded.size());
    const std::vector<double> opening = MouthOpening(m.pca, m.lips(), l.y);
    const ClosureMetrics cm = MeasureClosure(opening, ref, inv, ClosedThreshold(m), m.visual_fps, m.bilabial);
    const std::vector<double> rig = RigMouthOpening(ref, audio.samples, audio.sample_rate, inv, m.visual_fps,
                                                    static_cast<int>(l.y.rows()));
    row.bilabials += cm.bilabials;
    row.closed += std::isfinite(cm.closed_pct) ? cm.closed_pct : 0.0;
    row.hold += std::isfinite(cm.closure_hold_pct) ? cm.closure_hold_pct : 0.0;
    row.rig_r += Pearson(rig, opening);
    ++n;
  }
  row.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  row.closed /= n;
  row.hold /= n;
  row.rig_r /= n;
  row.p50 = Percentile(lat, 50);
  row.p99 = Percentile(lat, 99);
  row.max = Percentile(lat, 100);
  row.forced_pct = frames > 0 ? 100.0 * static_cast<double>(forced) / static_cast<double>(frames) : 0.0;
  return row;
}

}  // namespace

int main(int argc, char** argv) {
  std::string data = "../shared/data";
  std::vector<Point> points;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (std::strcmp(argv[i], "--data") == 0) {
      data = argv[i + 1];
    } else if (std::strcmp(argv[i], "--point") == 0) {
      const std::string spec = argv[i + 1];
      const auto eq = spec.find('=');
      if (eq == std::string::npos) {
        std::fprintf(stderr, "live_bench: --point NAME=MODEL[,key=value...], not '%s'\n", spec.c_str());
        return 2;
      }
      Point p;
      p.name = spec.substr(0, eq);
      std::string rest = spec.substr(eq + 1);
      for (std::size_t at = 0; at <= rest.size();) {
        const auto comma = std::min(rest.find(',', at), rest.size());
        const std::string part = rest.substr(at, comma - at);
        if (p.model.empty()) {
          p.model = part;
        } else if (!part.empty()) {
          p.settings.push_back(part);
        }
        at = comma + 1;
      }
      points.push_back(p);
    } else {
      std::fprintf(stderr, "live_bench: unknown option '%s'\n", argv[i]);
      return 2;
    }
  }
  if (points.empty()) {
    std::fprintf(stderr,
                 "usage: live_bench --point NAME=MODEL[,recognizer.key=value...] ... [--data DIR]; the first "
                 "point is the baseline\n");
    return 2;
  }
  if (!std::filesystem::is_directory(data + "/librivox-alignments")) {
    std::printf("live_bench: skipped: %s/librivox-alignments is absent (the nine recordings)\n",
                data.c_str());
    return 0;
  }
  try {
    const PhonemeInventory inv = LoadInventory();
    const std::vector<Recording> recs = NineRecordings(data);
    std::printf(
        "| point | live bound ms | mouth to face p50 / p99 / max ms | frames forced | p/b/m closed %% | hold "
        "%% | "
        "r with the rig | p50, p99, closed, r vs the first |\n|---|---|---|---|---|---|---|---|\n");
    Row base;
    for (std::size_t i = 0; i < points.size(); ++i) {
      const Row r = Measure(points[i], recs, inv);
      if (i == 0) base = r;
      const FaceModel m = LoadModel(points[i].model);
      std::printf(
          "| %s | %.0f | %.0f / %.0f / %.0f | %.1f %% | %.0f | %.0f | %.3f | %.2f, %.2f, %.2f, %.2f |\n",
          points[i].name.c_str(), LiveLatencyMs(m), r.p50, r.p99, r.max, r.forced_pct, r.closed, r.hold,
          r.rig_r, r.p50 / base.p50, r.p99 / base.p99, base.closed > 0 ? r.closed / base.closed : 0.0,
          base.rig_r != 0 ? r.rig_r / base.rig_r : 0.0);
      std::fflush(stdout);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "live_bench: %s\n", e.what());
    return 1;
  }
  return 0;
}
