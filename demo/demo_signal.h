// A built-in, speech-like test utterance: voiced segments with vowel-like formant spectra, nasal murmurs,
// fricative noise, stop closures and bursts, and silences, together with the phoneme labels that match it.
// It lets a new user run the feature pipeline with no data of their own. Deterministic for a seed.
#pragma once

#include <cstdint>
#include <vector>

#include "core/speech/labels.h"
#include "core/speech/phonemes.h"

namespace speechmesh {

struct DemoUtterance {
  std::vector<float> samples;
  int sample_rate = 16000;
  LabelSequence labels;
};

DemoUtterance MakeDemoUtterance(const PhonemeInventory& inventory, std::uint64_t seed = 1,
                                int sample_rate = 16000);

}  // namespace speechmesh
