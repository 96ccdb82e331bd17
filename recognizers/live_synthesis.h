// The daemon's recognised-stream path, offline: one recording through a phone recogniser and a
// FrameSynthesizer in lockstep, as the daemon runs them on a live stream without labels.
//
// The audio goes to both a recogniser block (RecognizerConfig::block_ms) at a time. After each block the
// segments the recogniser made final go to the synthesizer as labels, then its watermark and its heard
// time (PhoneRecognizer::decided_until), and the frames the synthesizer releases are collected with the
// heard time at which each came out. That release time is the frame's latency in media time: how far past
// t_k the voice had gone when the face of t_k could leave.
//
// For a live-budget model (StreamOptions::heard_label_wait_ms, counted on the heard time) the frames equal
// what speechmeshd publishes for the same audio: the daemon takes each block's labels and heard time in
// that order, after the block's audio, and computes frames between blocks (daemon/engine_service.cc).
#pragma once

#include <span>
#include <string>
#include <vector>

#include "core/model/stream_synth.h"
#include "recognizers/phone_recognizer.h"

namespace speechmesh {

struct LiveSynthesis {
  Tracks y;                         // frames x D
  std::vector<Micros> released_at;  // per frame: the audio heard when it was released; -1: at the end
  std::vector<char> degraded;       // per frame: computed before its labels were all in
  LabelSequence labels;             // the recogniser's final segments, whole, in the inventory
  StreamCounters counters;
};

// `recognizer` must be fresh (Reset) and configured as the model asks (ApplyLiveTiming). Throws
// speechmesh::Error for a model that uses no labels, or one that is not 16 kHz.
LiveSynthesis SynthesizeRecognized(const FaceModel& model, std::span<const float> audio_16k,
                                   PhoneRecognizer& recognizer, const PhonemeInventory& inventory,
                                   const StreamOptions& options, const std::string& source);

// The stream options the daemon runs a recognised stream of `model` with: `base` (its stream.* settings),
// the audio-time wait `recognizer_wait_ms` (recognizer.label_wait_ms) and, for a live-budget model, the
// model's heard-time wait.
StreamOptions RecognizedStreamOptions(const FaceModel& model, StreamOptions base, double recognizer_wait_ms);

// The recogniser settings a live-budget model was made for, over `config` (unchanged for other models).
void ApplyLiveTiming(const FaceModel& model, RecognizerConfig* config);
// The recogniser to run `model` with: the defaults, the model's live timing over them, then `settings`
// ("recognizer.key=value") over that. Throws speechmesh::Error naming a bad setting.
RecognizerConfig RecognizerConfigFor(const FaceModel& model, const std::vector<std::string>& settings);

}  // namespace speechmesh
