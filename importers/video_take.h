// `corpus import-video`: a video of a person speaking made into takes of a landmark corpus (a mesh corpus
// of the 68 tracked points, z = 0; docs/corpus-format.md, "Landmark corpora"). The video and its audio are
// decoded (importers/video_decoder.h), the face's landmarks tracked in every frame
// (importers/face_tracker.h), and the take pose-normalised, its gaps filled or split, and its rest shape
// replaced by the corpus's (core/face/landmark_take.h). The first take creates the corpus: its rest shape
// is the corpus's topology and neutral face. Each sentence keeps the video's frame rate, and its frame
// times when the rate varies.
//
// Allocates and blocks on file I/O; not thread-safe. Errors name the file.
#pragma once

#include <functional>
#include <span>
#include <string>
#include <vector>

#include "core/face/landmark_take.h"
#include "core/speech/labels.h"
#include "core/speech/phonemes.h"

namespace speechmesh {

struct VideoImportOptions {
  std::string corpus;  // directory; created if it holds no corpus
  std::string video;
  std::string labels;  // optional: the take's phoneme labels (any supported format), on the video's clock
  std::string label_format = "auto", symbol_set;
  bool lenient = false;
  std::string name;        // default: the video's stem; a take split at a long gap adds "-2", "-3", ...
  std::string voice;       // who speaks it; default: the name
  int audio_rate = 16000;  // of a new corpus
  LandmarkTakeOptions take;
  std::string shape_model;  // default: libdlib-data's 68-point model
};

struct VideoImportResult {
  std::vector<std::string> sentences;  // added
  std::vector<int> sentence_frames;
  double fps = 0.0;  // the video's nominal rate
  bool variable_rate = false;
  LandmarkTake take;  // what tracking found (segments emptied once stored)
  std::string video_codec, audio_codec;
  double seconds = 0.0;  // of video decoded
  std::vector<std::string> warnings;
};

// Labels of a stretch of the take's audio (16 kHz), when no labels file is given: the phone recogniser's.
using RecognizeAudio = std::function<LabelSequence(std::span<const float> audio_16k)>;
// Reports (frames decoded so far).
using VideoProgress = std::function<void(int frames)>;

VideoImportResult ImportVideoTake(const VideoImportOptions& options, const PhonemeInventory& inventory,
                                  const RecognizeAudio& recognize, const VideoProgress& progress = {});

// The labels of [from, to) shifted to start at 0; a label across a boundary is cut there.
LabelSequence CutLabels(const LabelSequence& labels, Micros from, Micros to);

}  // namespace speechmesh
