// Text-to-speech through flite 2.2 and its voices built from CMU ARCTIC speakers, with the phone timing of
// the utterance's Segment relation.
//
// flite keeps process-wide state (its language and lexicon registrations): every FliteTts shares one
// engine, guarded by a mutex, so calls from several threads are serialised. Synthesize() allocates and
// blocks until the utterance is synthesised; the same text and prosody give the same samples.
#pragma once

#include <string>
#include <vector>

#include "voices/espeak_tts.h"

namespace speechmesh {

// The flite voices linked in: "slt" (female, US), "rms" (male, US), "awb" (male, Scottish), "kal16" (male,
// US, diphone, 16 kHz), "kal" (the same at 8 kHz).
const std::vector<std::string>& FliteVoiceNames();

class FliteTts {
 public:
  // Registers `voice` (once per process). Throws speechmesh::Error naming it when it is not one of
  // FliteVoiceNames().
  explicit FliteTts(const std::string& voice);
  // Speaks `text` with `prosody`'s rate (words per minute, 175 = the voice's own duration), pitch (0 .. 100,
  // 50 = the voice's own mean, +-50 = +-half an octave), range (0 .. 100, 50 = the voice's own F0 spread) and
  // volume (0 .. 200 %, a gain). Pitch and range reach only the diphone voices (kal16, kal): flite 2.2's
  // clustergen voices (slt, rms, awb) ignore the F0 targets and keep their own intonation. prosody.name is
  // ignored. Phone events sit at each Segment's start (the previous one's `end`), named in Festival's phone
  // set (symbol set "festival"), followed by an "_" end marker; stops include their closure (stops_at_release
  // is false).
  TtsResult Synthesize(const std::string& text, const TtsVoice& prosody);
  const std::string& voice() const { return voice_; }
  int sample_rate() const { return sample_rate_; }

 private:
  std::string voice_;
  void* engine_voice_ = nullptr;  // cst_voice*, owned by flite for the process's life
  int sample_rate_ = 16000;
};

}  // namespace speechmesh
