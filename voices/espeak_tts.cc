#include "voices/espeak_tts.h"

#include <espeak-ng/speak_lib.h>

#include <algorithm>
#include <cmath>
#include <mutex>

#include "core/base/error.h"

namespace speechmesh {
namespace {

std::mutex& EngineMutex() {
  static std::mutex m;
  return m;
}

int g_engine_rate = 0;  // espeak-ng's output rate once initialised (guarded by EngineMutex)

int SynthCallback(short* wav, int numsamples, espeak_EVENT* events) {
  if (events == nullptr) return 0;
  auto* out = static_cast<TtsResult*>(events->user_data);
  if (out == nullptr) return 0;
  for (int i = 0; i < numsamples && wav != nullptr; ++i)
    out->samples.push_back(static_cast<float>(wav[i]) / 32768.0f);
  for (espeak_EVENT* e = events; e->type != espeakEVENT_LIST_TERMINATED; ++e) {
    if (e->type == espeakEVENT_PHONEME) {
      // id.string holds up to 8 bytes, not always terminated.
      const char* s = e->id.string;
      std::size_t n = 0;
      while (n < 8 && s[n] != '\0') ++n;
      out->phonemes.push_back({static_cast<long>(e->sample), std::string(s, n)});
    }
  }
  return 0;
}

}  // namespace

EspeakTts::EspeakTts(const std::string& voice) {
  std::lock_guard<std::mutex> lock(EngineMutex());
  if (g_engine_rate == 0) {
    const int rate = espeak_Initialize(AUDIO_OUTPUT_SYNCHRONOUS, 200, nullptr,
                                       espeakINITIALIZE_PHONEME_EVENTS | espeakINITIALIZE_DONT_EXIT);
    if (rate <= 0)
      throw Error("text-to-speech: espeak-ng could not be initialised (espeak-ng-data missing?)");
    espeak_SetSynthCallback(SynthCallback);
    g_engine_rate = rate;
  }
  sample_rate_ = g_engine_rate;
  if (espeak_SetVoiceByName(voice.c_str()) != EE_OK) {
    throw Error("text-to-speech: espeak-ng has no voice '" + voice + "'");
  }
}

TtsResult EspeakTts::Synthesize(const std::string& text, const TtsVoice& voice) {
  std::lock_guard<std::mutex> lock(EngineMutex());
  if (espeak_SetVoiceByName(voice.name.c_str()) != EE_OK) {
    throw Error("text-to-speech: espeak-ng has no voice '" + voice.name + "'");
  }
  espeak_SetParameter(espeakRATE, std::clamp(voice.rate_wpm, 80, 450), 0);
  espeak_SetParameter(espeakPITCH, std::clamp(voice.pitch, 0, 100), 0);
  espeak_SetParameter(espeakRANGE, std::clamp(voice.range, 0, 100), 0);
  espeak_SetParameter(espeakVOLUME, std::clamp(voice.volume, 0, 200), 0);
  TtsResult r;
  r.sample_rate = sample_rate_;
  const espeak_ERROR err =
      espeak_Synth(text.c_str(), text.size() + 1, 0, POS_CHARACTER, 0, espeakCHARS_UTF8, nullptr, &r);
  if (err != EE_OK) throw Error("text-to-speech: espeak-ng failed on \"" + text + "\"");
  espeak_Synchronize();
  if (r.samples.empty()) throw Error("text-to-speech: espeak-ng produced no audio for \"" + text + "\"");
  return r;
}

LabelSequence LabelsFromTts(const TtsResult& tts, const PhonemeInventory& inventory,
                            const TtsLabelOptions& options, const std::string& source) {
  const SymbolSet* set = inventory.FindSet(tts.symbol_set);
  if (set == nullptr) {
    throw Error("text-to-speech: the phoneme inventory has no '" + tts.symbol_set + "' symbol set");
  }
  const long n = static_cast<long>(tts.samples.size());
  struct Ev {
    long start;
    PhoneId phone;
    std::string symbol;
  };
  std::vector<Ev> evs;
  std::vector<std::string> unknown;
  for (const auto& e : tts.phonemes) {
    if (e.mnemonic == "_") continue;  // zero-length end marker
    const auto id = inventory.Map(e.mnemonic, set);
    if (!id) {
      if (std::find(unknown.begin(), unknown.end(), e.mnemonic) == unknown.end())
        unknown.push_back(e.mnemonic);
      continue;
    }
    evs.push_back({std::clamp(e.sample, 0L, n), *id, e.mnemonic});
  }
  if (!unknown.empty()) {
    std::string list;
    for (const auto& u : unknown) list += (list.empty() ? "'" : ", '") + u + "'";
    throw Error("labels '" + source + "': phonemes without a mapping in config/phone-maps/" + tts.symbol_set +
                ".tsv: " + list);
  }
  std::stable_sort(evs.begin(), evs.end(), [](const Ev& a, const Ev& b) { return a.start < b.start; });

  // Short-time RMS in 5 ms frames, to find the closure silence before voiceless stops.
  const long hop = std::max(1L, static_cast<long>(tts.sample_rate / 200));
  std::vector<float> rms(static_cast<std::size_t>(n / hop + 1), 0.0f);
  float peak = 0.0f;
  for (std::size_t f = 0; f < rms.size(); ++f) {
    double s = 0.0;
    long c = 0;
    for (long i = static_cast<long>(f) * hop; i < std::min(n, (static_cast<long>(f) + 1) * hop); ++i, ++c) {
      s += static_cast<double>(tts.samples[static_cast<std::size_t>(i)]) *
           tts.samples[static_cast<std::size_t>(i)];
    }
    rms[f] = c ? static_cast<float>(std::sqrt(s / c)) : 0.0f;
    peak = std::max(peak, rms[f]);
  }
  const float quiet = peak * static_cast<float>(std::pow(10.0, options.silence_db / 20.0));
  const long max_shift = static_cast<long>(options.max_closure_shift_ms * tts.sample_rate / 1000.0);
  for (std::size_t i = 1; i < evs.size() && max_shift > 0 && tts.stops_at_release; ++i) {
    const std::string& s = evs[i].symbol;
    if (s != "p" && s != "t" && s != "k" && s != "tS") continue;
    long f = evs[i].start / hop - 1;
    const long limit = std::max(evs[i - 1].start + hop, evs[i].start - max_shift);
    long gap_start = evs[i].start;
    while (f >= 0 && f * hop >= limit && rms[static_cast<std::size_t>(f)] < quiet) {
      gap_start = f * hop;
      --f;
    }
    evs[i].start = gap_start;
  }

  LabelSequence seq;
  seq.source = source;
  seq.format = LabelFormat::kPlain;
  seq.symbol_set = tts.symbol_set;
  const double us_per_sample = 1e6 / tts.sample_rate;
  Micros prev_end = 0;
  for (std::size_t i = 0; i < evs.size(); ++i) {
    const long end_sample = i + 1 < evs.size() ? evs[i + 1].start : n;
    const Micros start = std::max(prev_end, static_cast<Micros>(std::llround(evs[i].start * us_per_sample)));
    const Micros end = static_cast<Micros>(std::llround(end_sample * us_per_sample));
    if (end <= start) continue;  // zero-length events carry no time
    if (start > prev_end) seq.labels.push_back({prev_end, start, inventory.silence(), "", 0});
    seq.labels.push_back({start, end, evs[i].phone, evs[i].symbol, 0});
    prev_end = end;
  }
  const Micros total = static_cast<Micros>(std::llround(n * us_per_sample));
  if (prev_end < total) seq.labels.push_back({prev_end, total, inventory.silence(), "", 0});
  return seq;
}

}  // namespace speechmesh
