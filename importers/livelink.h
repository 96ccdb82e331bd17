// A Live Link Face take's CSV (exporters/livelink.h describes the layout) read back: the blendshape
// weights per frame, the head and eye rotations, and each frame's time from its timecode.
#pragma once

#include <string>
#include <vector>

#include "core/base/matrix.h"

namespace speechmesh {

struct LiveLinkTake {
  double fps = 0.0;                    // the take's frame rate (given, or inferred from its timecodes)
  std::vector<std::string> names;      // the blendshape columns, in ARKit's spelling ("jawOpen")
  FeatureMatrix weights;               // frames x names.size()
  std::vector<std::string> rotations;  // "HeadYaw", ... (the columns after the blendshapes)
  FeatureMatrix rotation_values;       // frames x rotations.size()
  std::vector<double> times;           // s, from the first frame's timecode
};

// `fps` 0: inferred from the frame numbers (the smallest of 24, 25, 30, 48, 50, 60, 120 above the largest
// FF seen; 60, the app's rate, for a take too short to tell). Throws speechmesh::Error naming the file,
// the line and what is wrong: a header without Timecode and BlendShapeCount first, a column that is not an
// ARKit blendshape or a known rotation, a row of the wrong width, a timecode that is not HH:MM:SS:FF[.mmm]
// or goes backwards, a weight that is not a finite number.
LiveLinkTake ReadLiveLinkCsv(const std::string& path, double fps = 0.0);

// `corpus import-livelink`: one take (its CSV, its audio, its phoneme labels) added as a sentence of a
// channels corpus (core/face/corpus.h), created at the take's frame rate if it does not exist.
struct LiveLinkImportOptions {
  std::string corpus;              // directory
  std::string csv, audio, labels;  // labels may be empty: none
  std::string name;                // default: the CSV's stem
  double fps = 0.0;                // the take's rate; 0: inferred from its timecodes
  bool rotations = false;          // keep the head and eye rotations as channels (default: dropped)
  std::string label_format = "auto", symbol_set, voice;
  bool lenient = false;    // labels: skip unknown phonemes with a warning
  int audio_rate = 16000;  // of a new corpus
};
struct LiveLinkImportResult {
  std::string name;
  int frames = 0;  // stored, at the take's rate
  double fps = 0.0;
  int channels = 0;
  int filled = 0;   // frames missing from the timecodes (dropped by the app), interpolated
  int padded = 0;   // frames added (the last held) so that the take lasts as long as its audio
  int trimmed = 0;  // frames past the audio's end, dropped
  std::vector<std::string> warnings;
};
// The take's frames are put on a uniform grid at its rate by their timecodes (a dropped frame is
// interpolated linearly between its neighbours) and cut or held to the audio's length; training then
// resamples them to 50 fps with the meshes' cubic spline. Throws speechmesh::Error naming the file and
// what is wrong (the reader's errors; a corpus of other channels or another frame rate; a mesh corpus).
LiveLinkImportResult ImportLiveLinkTake(const LiveLinkImportOptions& options);

}  // namespace speechmesh
