#include "voices/flite_tts.h"

extern "C" {
#include <flite/flite.h>
// Each voice library exports its registration function; flite ships no header declaring them.
cst_voice* register_cmu_us_slt(const char* voxdir);
cst_voice* register_cmu_us_rms(const char* voxdir);
cst_voice* register_cmu_us_awb(const char* voxdir);
cst_voice* register_cmu_us_kal16(const char* voxdir);
cst_voice* register_cmu_us_kal(const char* voxdir);
}

#include <algorithm>
#include <cmath>
#include <map>
#include <mutex>

#include "core/base/error.h"

namespace speechmesh {
namespace {

std::mutex& EngineMutex() {
  static std::mutex m;
  return m;
}

// A registered voice and the prosody it came with (guarded by EngineMutex).
struct Registered {
  cst_voice* voice = nullptr;
  float f0_mean = 100.0f;
  float f0_stddev = 10.0f;
};

std::map<std::string, Registered>& Voices() {
  static std::map<std::string, Registered> voices;
  return voices;
}

cst_voice* Register(const std::string& name) {
  if (name == "slt") return register_cmu_us_slt(nullptr);
  if (name == "rms") return register_cmu_us_rms(nullptr);
  if (name == "awb") return register_cmu_us_awb(nullptr);
  if (name == "kal16") return register_cmu_us_kal16(nullptr);
  if (name == "kal") return register_cmu_us_kal(nullptr);
  return nullptr;
}

}  // namespace

const std::vector<std::string>& FliteVoiceNames() {
  static const std::vector<std::string> kNames = {"slt", "rms", "awb", "kal16", "kal"};
  return kNames;
}

FliteTts::FliteTts(const std::string& voice) : voice_(voice) {
  std::lock_guard<std::mutex> lock(EngineMutex());
  static const bool initialised = [] {
    flite_init();
    return true;
  }();
  (void)initialised;
  auto it = Voices().find(voice);
  if (it == Voices().end()) {
    cst_voice* v = Register(voice);
    if (v == nullptr) {
      std::string list;
      for (const auto& n : FliteVoiceNames()) list += (list.empty() ? "" : ", ") + n;
      throw Error("text-to-speech: flite has no voice '" + voice + "' (voices: " + list + ")");
    }
    Registered r;
    r.voice = v;
    r.f0_mean = flite_get_param_float(v->features, "int_f0_target_mean", 100.0f);
    r.f0_stddev = flite_get_param_float(v->features, "int_f0_target_stddev", 10.0f);
    it = Voices().emplace(voice, r).first;
  }
  engine_voice_ = it->second.voice;
  sample_rate_ = voice == "kal" ? 8000 : 16000;
}

TtsResult FliteTts::Synthesize(const std::string& text, const TtsVoice& prosody) {
  std::lock_guard<std::mutex> lock(EngineMutex());
  const Registered& reg = Voices().at(voice_);
  cst_voice* v = reg.voice;
  const double rate = std::clamp(prosody.rate_wpm, 80, 450);
  const double octaves = (std::clamp(prosody.pitch, 0, 100) - 50) / 100.0;
  const double spread = std::clamp(prosody.range, 0, 100) / 50.0;
  flite_feat_set_float(v->features, "duration_stretch", static_cast<float>(175.0 / rate));
  flite_feat_set_float(v->features, "int_f0_target_mean",
                       static_cast<float>(reg.f0_mean * std::exp2(octaves)));
  flite_feat_set_float(v->features, "int_f0_target_stddev",
                       static_cast<float>(reg.f0_stddev * std::exp2(octaves) * spread));
  cst_utterance* u = flite_synth_text(text.c_str(), v);
  if (u == nullptr) throw Error("text-to-speech: flite voice '" + voice_ + "' failed on \"" + text + "\"");
  TtsResult r;
  r.symbol_set = "festival";
  r.stops_at_release = false;
  const cst_wave* w = utt_wave(u);
  if (w == nullptr || w->num_samples <= 0 || w->num_channels != 1) {
    delete_utterance(u);
    throw Error("text-to-speech: flite voice '" + voice_ + "' produced no mono audio for \"" + text + "\"");
  }
  r.sample_rate = w->sample_rate;
  const float gain = static_cast<float>(std::clamp(prosody.volume, 0, 200)) / 100.0f / 32768.0f;
  r.samples.resize(static_cast<std::size_t>(w->num_samples));
  for (int i = 0; i < w->num_samples; ++i) r.samples[static_cast<std::size_t>(i)] = w->samples[i] * gain;
  long start = 0;
  for (cst_item* s = relation_head(utt_relation(u, "Segment")); s != nullptr; s = item_next(s)) {
    const long end = std::lround(ffeature_float(s, "end") * r.sample_rate);
    r.phonemes.push_back({start, item_feat_string(s, "name")});
    start = std::max(start, end);
  }
  r.phonemes.push_back({start, "_"});
  delete_utterance(u);
  return r;
}

}  // namespace speechmesh
