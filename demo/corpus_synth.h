// The demo corpus: a synthetic performance capture built to behave like the paper's data (speech from
// espeak-ng or flite, a face, an articulatory rig driven by coarticulated phoneme targets and loudness,
// captured at 25 fps with noise, temporal smoothing and jitter), deterministic for a seed.
#pragma once

#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include "core/speech/labels.h"
#include "core/speech/phonemes.h"

namespace speechmesh {

struct DemoCorpusOptions {
  std::string out;
  int sentences = 40;
  std::uint64_t seed = 1;
  std::string voice = "en-us";  // the one voice when `voices` is empty (voices/tts.h names; bare = espeak-ng)
  // Speak every sentence with each of these voices ("espeak:en-us,flite:slt"): sentence names then carry
  // the voice (s001-flite-slt), each utterance with its own timing, prosody and so face motion.
  std::string voices;
  std::string mesh;       // an OBJ face; empty builds the procedural head
  std::string landmarks;  // TOML landmarks of `mesh`
  std::string text_file;  // one sentence per line; empty: config/harvard-sentences.txt
  // "arkit": a channels corpus of the rig's ARKit weights (demo/arkit_rig.h) instead of meshes, with the
  // same speech, labels, motion and capture (smoothing, timing jitter, `noise` as weight noise).
  std::string channels;
  double mesh_fps = 25.0;
  int audio_rate = 16000;
  double noise = 0.01;            // per-vertex capture noise, as a share of the mouth width
  double smoothing_ms = 40.0;     // sigma of the capture's temporal smoothing (loses short closures)
  double jitter = 0.003;          // per-frame whole-face jitter, as a share of the mouth width
  double lead_silence_s = 0.30;   // silence added before the speech
  double trail_silence_s = 0.35;  // and after it (espeak-ng's audio ends at the last phoneme)
};

struct DemoCorpusSummary {
  int sentences = 0;
  int frames = 0;
  double seconds = 0.0;
  int vertices = 0;
  int voices = 0;
};

// The demo generator's own mouth opening for a recording: the lip-centre distance of the procedural face
// (cm) that the rig, driven by these labels and this audio's loudness as in the demo corpus's true tracks,
// gives at frames k / fps, k = 0 .. frames - 1. A reference for real speech, which has no captured face:
// what a model trained on the demo corpus should reproduce.
std::vector<double> RigMouthOpening(const LabelSequence& labels, std::span<const float> audio, int rate,
                                    const PhonemeInventory& inventory, double fps, int frames);

// Builds the corpus in options.out (which must not hold one). `progress` gets one line per sentence.
DemoCorpusSummary SynthesizeDemoCorpus(const DemoCorpusOptions& options,
                                       const std::function<void(const std::string&)>& progress);

}  // namespace speechmesh
