// One name for every text-to-speech voice speechmesh can speak with, and one call to speak with it.
//
// A voice is written "engine:voice": "espeak:en-us", "espeak:en-us+f3" (espeak-ng's voice with a variant),
// "espeak:en+m3" (espeak-ng's "en" is British), "flite:slt", "flite:rms", "flite:awb", "flite:kal16",
// "flite:kal". A bare name without an engine ("en-us") is espeak-ng's. Thread-safety as the engines' (each
// serialises its own calls).
#pragma once

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "voices/espeak_tts.h"
#include "voices/flite_tts.h"

namespace speechmesh {

struct VoiceSpec {
  std::string engine = "espeak";  // "espeak" or "flite"
  std::string voice = "en-us";

  // Throws speechmesh::Error naming `text` when the engine is unknown or the voice is empty.
  static VoiceSpec Parse(std::string_view text);
  // "engine:voice".
  std::string ToString() const;
  // The voice as it can sit in a sentence name: "espeak-en-us-f3", "flite-slt" (letters, digits, '-').
  std::string Tag() const;
};

// Parses a comma-separated list ("espeak:en-us,flite:slt"); duplicates and an empty list are errors.
std::vector<VoiceSpec> ParseVoiceList(std::string_view list);

// A voice ready to speak: opens the engine and checks the voice exists (throws speechmesh::Error naming it).
class TtsVoiceEngine {
 public:
  explicit TtsVoiceEngine(const VoiceSpec& spec);
  // `prosody.name` is replaced by the spec's voice for espeak-ng.
  TtsResult Synthesize(const std::string& text, TtsVoice prosody);
  const VoiceSpec& spec() const { return spec_; }

 private:
  VoiceSpec spec_;
  std::unique_ptr<EspeakTts> espeak_;
  std::unique_ptr<FliteTts> flite_;
};

}  // namespace speechmesh
