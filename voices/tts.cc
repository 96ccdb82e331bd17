#include "voices/tts.h"

#include <cctype>

#include "core/base/error.h"

namespace speechmesh {

VoiceSpec VoiceSpec::Parse(std::string_view text) {
  VoiceSpec s;
  const std::size_t colon = text.find(':');
  if (colon == std::string_view::npos) {
    s.voice = std::string(text);
  } else {
    s.engine = std::string(text.substr(0, colon));
    s.voice = std::string(text.substr(colon + 1));
  }
  if (s.engine != "espeak" && s.engine != "flite") {
    throw Error("voice '" + std::string(text) + "': unknown engine '" + s.engine + "' (espeak or flite)");
  }
  if (s.voice.empty()) throw Error("voice '" + std::string(text) + "': no voice name after the engine");
  for (char c : s.voice) {
    if (std::isspace(static_cast<unsigned char>(c)) || c == ',' || c == '/' || c == '\\') {
      throw Error("voice '" + std::string(text) + "': the voice name holds a space, ',' or a path separator");
    }
  }
  return s;
}

std::string VoiceSpec::ToString() const { return engine + ":" + voice; }

std::string VoiceSpec::Tag() const {
  std::string t = engine + "-";
  for (char c : voice) t += std::isalnum(static_cast<unsigned char>(c)) ? c : '-';
  return t;
}

std::vector<VoiceSpec> ParseVoiceList(std::string_view list) {
  std::vector<VoiceSpec> out;
  std::size_t pos = 0;
  while (pos <= list.size()) {
    const std::size_t comma = std::min(list.find(',', pos), list.size());
    std::string_view item = list.substr(pos, comma - pos);
    while (!item.empty() && item.front() == ' ') item.remove_prefix(1);
    while (!item.empty() && item.back() == ' ') item.remove_suffix(1);
    if (item.empty()) throw Error("voice list '" + std::string(list) + "': an empty entry");
    VoiceSpec s = VoiceSpec::Parse(item);
    for (const auto& o : out) {
      if (o.Tag() == s.Tag())
        throw Error("voice list '" + std::string(list) + "': '" + s.ToString() + "' twice");
    }
    out.push_back(std::move(s));
    pos = comma + 1;
  }
  return out;
}

TtsVoiceEngine::TtsVoiceEngine(const VoiceSpec& spec) : spec_(spec) {
  if (spec.engine == "flite") {
    flite_ = std::make_unique<FliteTts>(spec.voice);
  } else {
    espeak_ = std::make_unique<EspeakTts>(spec.voice);
  }
}

TtsResult TtsVoiceEngine::Synthesize(const std::string& text, TtsVoice prosody) {
  if (flite_) return flite_->Synthesize(text, prosody);
  prosody.name = spec_.voice;
  return espeak_->Synthesize(text, prosody);
}

}  // namespace speechmesh
