// `corpus import --channels NAMES`: a take of named blendshape weights (a face rig's, such as FACEGOOD's
// 116 channels animated from an actor's video) from a (frames, channels) .npy and its audio, added to a
// channels corpus (core/face/corpus.h), created if it does not exist. Labels are optional: a corpus
// without them trains models without phoneme features (c). The lips the closure rule closes are the two
// channels named lip_open and lip_close (default ARKit's jawOpen and mouthClose).
//
// Allocates and blocks on file I/O; not thread-safe. Errors name the file.
#pragma once

#include <string>
#include <vector>

#include "core/speech/phonemes.h"

namespace speechmesh {

// Channel names from a text file (one a line; a first line that is only a number, the count, is
// skipped) or a NumPy string array (.npy). Throws Error naming the file when one is empty or repeated.
std::vector<std::string> ReadChannelNames(const std::string& path);

struct ChannelImportOptions {
  std::string corpus, frames, names, audio;
  std::string labels;  // optional
  std::string label_format = "auto", symbol_set;
  bool lenient = false;
  std::string name, voice;
  double fps =
      30.0;  // the frames' rate (of a new corpus; another take's must agree, or is stored as its own)
  std::string lip_open = "jawOpen", lip_close = "mouthClose";
  int audio_rate = 16000;
};
struct ChannelImportResult {
  std::string name;
  int frames = 0, channels = 0;
  bool labelled = false;
};
ChannelImportResult ImportChannelTake(const ChannelImportOptions& options, const PhonemeInventory& inventory);

}  // namespace speechmesh
