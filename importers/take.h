// A take's audio and phoneme labels as `corpus import` and `corpus import-livelink` read them: the audio at
// its own rate (the corpus resamples it), the labels in the given (or detected) format and symbol set.
// Errors name the file (the readers' own).
#pragma once

#include <string>

#include "core/speech/audio.h"
#include "core/speech/labels.h"
#include "core/speech/phonemes.h"

namespace speechmesh {

struct TakeFiles {
  std::string audio, labels;  // labels may be empty: none (a channels corpus's take)
  std::string label_format = "auto";
  std::string symbol_set;  // empty: detected
  bool lenient = false;    // skip unknown phonemes with a warning (in labels.warnings)
};
struct Take {
  Audio audio;
  LabelSequence labels;
};
Take ReadTake(const TakeFiles& files, const PhonemeInventory& inventory);
// A take's labels alone, read as ReadTake reads them (files.audio is not read).
LabelSequence ReadTakeLabels(const TakeFiles& files, const PhonemeInventory& inventory);

}  // namespace speechmesh
