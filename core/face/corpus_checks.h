// Checks shared by the corpus reader and writer (core/face/ only).
#pragma once

#include <string>

namespace speechmesh::corpus_checks {

// Throws when one of the 3n coordinates at `v` is not finite, naming the sentence, file and frame.
void CheckFinite(const float* v, int n, const std::string& sentence, const std::string& file, int frame);

// Throws when the frames and the audio last more than one frame apart.
void CheckDurations(const std::string& sentence, const std::string& frames_what, int frames, double fps,
                    const std::string& audio_what, double audio_s);

}  // namespace speechmesh::corpus_checks
