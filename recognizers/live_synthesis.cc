#include "recognizers/live_synthesis.h"

#include <algorithm>
#include <cmath>

#include "core/base/error.h"

namespace speechmesh {

StreamOptions RecognizedStreamOptions(const FaceModel& model, StreamOptions base, double recognizer_wait_ms) {
  base.max_label_wait_ms = recognizer_wait_ms;
  base.heard_label_wait_ms = model.live.enabled() ? model.live.label_wait_ms : -1.0;
  return base;
}

void ApplyLiveTiming(const FaceModel& model, RecognizerConfig* config) {
  if (!model.live.enabled()) return;
  config->stability_ms = model.live.stability_ms;
  config->block_ms = model.live.block_ms;
}

RecognizerConfig RecognizerConfigFor(const FaceModel& model, const std::vector<std::string>& settings) {
  RecognizerConfig config;
  ApplyLiveTiming(model, &config);
  for (const auto& s : settings) RecognizerConfigSchema().ApplySetting(s, &config);
  config.Validate();
  return config;
}

LiveSynthesis SynthesizeRecognized(const FaceModel& model, std::span<const float> audio,
                                   PhoneRecognizer& recognizer, const PhonemeInventory& inventory,
                                   const StreamOptions& options, const std::string& source) {
  if (!model.needs_labels()) throw Error(source + ": a '" + model.feature_set + "' model takes no labels");
  if (model.features.mfcc.sample_rate != 16000)
    throw Error(source + ": the phone recogniser takes 16 kHz audio; the model is " +
                std::to_string(model.features.mfcc.sample_rate) + " Hz");
  FrameSynthesizer synth(model, inventory, options);
  const std::int64_t hop = model.features.mfcc.hop_samples();
  const std::int64_t total = 1 + static_cast<std::int64_t>(audio.size()) / hop;
  LiveSynthesis out;
  out.y = Tracks::Zero(total, synth.dim());
  out.released_at.assign(static_cast<std::size_t>(total), -1);
  out.degraded.assign(static_cast<std::size_t>(total), 0);
  std::vector<RecognizedPhone> phones, all;
  auto push = [&] {
    phones.clear();
    recognizer.TakeFinal(&phones);
    for (const RecognizedPhone& p : phones) {
      if (p.end <= p.start) continue;
      // As the daemon's feed maps them (daemon/recognition.cc): unknown symbols are silence.
      const PhoneId id =
          MapRecognizedSymbol(inventory, recognizer.symbol_set(), p.symbol).value_or(inventory.silence());
      synth.PushLabel({p.start, p.end, id});
    }
    all.insert(all.end(), phones.begin(), phones.end());
    synth.SetLabelWatermark(recognizer.watermark());
    synth.SetLabelHeard(recognizer.decided_until());
  };
  SynthFrame f;
  auto drain = [&](Micros heard) {
    while (synth.Next(&f)) {
      if (f.index >= total) throw Error(source + ": frame " + std::to_string(f.index) + " past the end");
      out.y.row(f.index) =
          Eigen::Map<const Eigen::RowVectorXf>(f.coeffs.data(), static_cast<Eigen::Index>(f.coeffs.size()));
      out.released_at[static_cast<std::size_t>(f.index)] = heard;
      out.degraded[static_cast<std::size_t>(f.index)] = f.degraded ? 1 : 0;
    }
  };
  // The recogniser's own block length: what it decides on (RecognizerConfig::block_ms, at least 10 ms).
  const auto block =
      static_cast<std::size_t>(std::max<std::int64_t>(160, std::llround(recognizer.block_ms() * 16.0)));
  for (std::size_t at = 0; at < audio.size(); at += block) {
    const auto chunk = audio.subspan(at, std::min(block, audio.size() - at));
    recognizer.AcceptWaveform(chunk);
    synth.AcceptWaveform(chunk);
    push();
    drain(recognizer.audio_time());
  }
  recognizer.InputFinished();
  synth.InputFinished();
  push();
  synth.LabelsFinished();
  drain(-1);
  if (!synth.Done())
    throw Error(source + ": stalled at frame " + std::to_string(synth.frames_out()) + " of " +
                std::to_string(total));
  out.labels = ToLabelSequence(all, inventory, recognizer.symbol_set(), source);
  out.counters = synth.counters();
  return out;
}

}  // namespace speechmesh
