// PocketSphinx 5prealpha (Debian's libpocketsphinx-dev) as a streaming phone recogniser: the phone-loop
// search (-allphone with the phone language model), fed 16 kHz audio in blocks of RecognizerConfig::block_ms
// counted from the first sample, with live cepstral mean normalisation (-cmn live, the model's -cmninit as
// its start). After each block the best partial path is traced back; a segment whose end lies at least
// stability_ms before the decoded audio is final and is never revised: a later path that moves the
// boundary is cut at it. With hold_change_ms, a segment of another phone than the last final one is
// final only once its start lies that far before the decoded audio (until then later paths may relabel
// it); a continuation of the last final phone is final at once. After max_utterance_ms the decoder ends its
// utterance and starts a new one at the last final boundary, decoding again the audio since (kept for that),
// so memory and the backtrace stay bounded on a microphone that never stops.
//
// One decoder per object (PocketSphinx loads its acoustic model per decoder: an object is large). Not
// thread-safe; objects in different threads are independent (PocketSphinx's log is silenced once per
// process).
#pragma once

#include "recognizers/phone_recognizer.h"

struct ps_decoder_s;

namespace speechmesh {

class PocketSphinxRecognizer final : public PhoneRecognizer {
 public:
  explicit PocketSphinxRecognizer(const RecognizerConfig& config);
  ~PocketSphinxRecognizer() override;
  PocketSphinxRecognizer(const PocketSphinxRecognizer&) = delete;
  PocketSphinxRecognizer& operator=(const PocketSphinxRecognizer&) = delete;

  void AcceptWaveform(std::span<const float> samples) override;
  void InputFinished() override;
  std::size_t TakeFinal(std::vector<RecognizedPhone>* out) override;
  Micros watermark() const override { return SamplesToMicros(final_until_); }
  Micros audio_time() const override { return SamplesToMicros(total_samples_); }
  Micros decided_until() const override {
    return SamplesToMicros(finished_ ? total_samples_ : decoded_samples_);
  }
  double block_ms() const override { return static_cast<double>(block_samples_) / 16.0; }
  double cpu_seconds() const override { return cpu_seconds_; }
  void Reset() override;
  std::string symbol_set() const override { return "arpabet"; }

 private:
  static Micros SamplesToMicros(std::int64_t n) { return n * 1000 / 16; }
  void DecodeBlock(std::span<const std::int16_t> block);
  void StartUtterance(std::int64_t at_sample);
  // Traces the best path back and moves what is final (all of it when `all`) to final_.
  void Harvest(bool all);

  RecognizerConfig config_;
  ps_decoder_s* ps_ = nullptr;
  std::int64_t block_samples_ = 1600;
  std::int64_t stability_samples_ = 3200;
  std::int64_t hold_samples_ = 0;  // RecognizerConfig::hold_change_ms
  std::int64_t max_utterance_samples_ = 96000;
  std::vector<std::int16_t> pending_;    // samples not yet a whole block
  std::vector<std::int16_t> utterance_;  // the current utterance's audio, for a restart
  std::int64_t utterance_start_ = 0;     // sample of the utterance's first sample
  std::int64_t total_samples_ = 0;       // accepted
  std::int64_t decoded_samples_ = 0;     // fed to the decoder
  std::int64_t final_until_ = 0;         // end of the last final segment, samples
  bool in_utterance_ = false;
  bool finished_ = false;
  std::vector<RecognizedPhone> final_;
  std::string last_symbol_;  // of the last final segment (pauses as "SIL")
  double cpu_seconds_ = 0.0;
  std::vector<float> cmn_init_;  // mfcc_t is float in Debian's build (static_assert in the .cc)
};

}  // namespace speechmesh
