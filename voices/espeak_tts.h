// Text-to-speech through libespeak-ng, with sample-accurate phoneme events.
//
// espeak-ng keeps process-wide state: every EspeakTts shares one engine, guarded by a mutex, so calls from
// several threads are serialised. Synthesize() allocates and blocks until the utterance is synthesised.
// The engine carries state from one utterance into the next (the same text can come out a few samples
// different after other utterances), so output is reproducible for the same sequence of calls in a fresh
// process, not for one call in isolation.
#pragma once

#include <string>
#include <vector>

#include "core/speech/labels.h"
#include "core/speech/phonemes.h"

namespace speechmesh {

struct TtsVoice {
  std::string name = "en-us";
  int rate_wpm = 175;  // espeak-ng: 80 .. 450
  int pitch = 50;      // 0 .. 100
  int range = 50;      // pitch range 0 .. 100
  int volume = 100;    // 0 .. 200
};

struct TtsPhonemeEvent {
  long sample = 0;       // position in the synthesised audio, in samples
  std::string mnemonic;  // espeak-ng's phoneme name, e.g. "@2", "t#", "_:"
};

struct TtsResult {
  std::vector<float> samples;
  int sample_rate = 0;
  std::vector<TtsPhonemeEvent> phonemes;
  std::string symbol_set = "espeak";  // the phone-map (config/phone-maps/<name>.tsv) the mnemonics use
  // espeak-ng puts a voiceless stop's event at its release burst (its closure counted in the phoneme
  // before); flite's segments include the closure.
  bool stops_at_release = true;
};

class EspeakTts {
 public:
  // Initialises espeak-ng (once per process) and checks that `voice` exists. Throws speechmesh::Error.
  explicit EspeakTts(const std::string& voice = "en-us");
  TtsResult Synthesize(const std::string& text, const TtsVoice& voice);
  int sample_rate() const { return sample_rate_; }

 private:
  int sample_rate_ = 22050;
};

struct TtsLabelOptions {
  // Voiceless stops and the affricate (espeak-ng's p t k tS): espeak-ng places their event at the release
  // burst, with the closure silence counted in the previous phoneme. Move their start back to the start of
  // that silent gap, by at most this much (0 disables).
  double max_closure_shift_ms = 80.0;
  double silence_db = -35.0;  // frames this far below the utterance's peak RMS count as the silent gap
};

// Turns phoneme events into a label sequence over [0, samples): each event lasts until the next; "_"
// markers and zero-length events are dropped; mnemonics map through the inventory's symbol set named by
// tts.symbol_set. The closure shift applies only where tts.stops_at_release. Unknown mnemonics are an
// error naming them.
LabelSequence LabelsFromTts(const TtsResult& tts, const PhonemeInventory& inventory,
                            const TtsLabelOptions& options, const std::string& source);

}  // namespace speechmesh
