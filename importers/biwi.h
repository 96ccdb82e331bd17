// Import of the Biwi 3D Audiovisual Corpus (Fanelli et al. 2010) in its distributed layout:
//   ROOT/faces/<subject>/<seq>.tar   .vl frames (or a folder ROOT/faces/<subject>/<seq>/ of them)
//   ROOT/rigid_scans/<subject>.obj   the subject's neutral template: the topology
//   ROOT/audio/<subject>_<seq>_cut.wav
//   labels: LABELS_DIR/<subject>_<seq>.<lab|TextGrid|txt|json>, read by the pluggable label readers
// Sequences are 01..40 (neutral) and e01..e40 (emotional).
#pragma once

#include <functional>
#include <string>
#include <vector>

namespace speechmesh {

struct BiwiImportOptions {
  std::string root;
  std::string subject;
  bool neutral = true;
  bool emotional = false;
  std::string out;
  std::string labels_dir;    // default ROOT/phonemes, else ROOT/labels
  std::string landmarks;     // TOML; default: estimated from the template and the mouth region
  std::string mouth_region;  // vertex list (lve_mouth_region_indices.txt from CodeTalker)
  int audio_rate = 16000;
  double mesh_fps = 25.0;
  std::vector<std::string> sequences;  // default: all of the chosen kinds that exist
};

struct BiwiImportResult {
  int imported = 0;
  std::vector<std::string> errors;    // one per sequence that could not be imported
  std::vector<std::string> warnings;  // landmarks estimated, missing sequences
};

BiwiImportResult ImportBiwi(const BiwiImportOptions& options,
                            const std::function<void(const std::string&)>& progress);

}  // namespace speechmesh
