// Phone recognition from audio alone, as a stream: 16 kHz audio in, in chunks of any size as it arrives;
// phone segments out, in time order, once they are final, with a watermark ("no segment starting before T
// will come"). The segments tile the audio from 0 without gaps; silence and noise are segments too.
//
// An engine sits behind PhoneRecognizer (MakePhoneRecognizer picks it by RecognizerConfig::engine); the
// first is PocketSphinx's phone loop (recognizers/pocketsphinx_recognizer.h). What the caller sees does
// not depend on how the audio was cut into chunks: engines decode in blocks of a fixed length counted from
// the first sample, and decide what is final only at block boundaries.
//
// Not thread-safe: one object, one thread. Engines allocate and may take milliseconds per block; they are
// for a thread of their own (the daemon's recogniser threads) or the offline path, never the inference
// thread.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "core/base/config_schema.h"
#include "core/base/time.h"
#include "core/speech/labels.h"
#include "core/speech/phonemes.h"

namespace speechmesh {

struct RecognizerConfig {
  std::string engine = "pocketsphinx";
  // PocketSphinx: the acoustic model directory and the phone language model (Debian's pocketsphinx-en-us).
  std::string hmm = "/usr/share/pocketsphinx/model/en-us/en-us";
  std::string phone_lm = "/usr/share/pocketsphinx/model/en-us/en-us-phone.lm.bin";
  double beam = 1e-10;           // the HMM beam
  double pbeam = 1e-10;          // the phone-transition beam
  double language_weight = 2.0;  // -lw; the default (6.5 for words) collapses phone decoding
  double stability_ms = 100.0;   // a segment is final once the decoder is this far past its end
  double block_ms = 50.0;        // decoding granularity: finality is decided every block
  // A change of phone is final only once the new phone has lasted this long in the best path (its start
  // this far before the decoded audio); a continuation of the last final phone is final at once (0: off).
  double hold_change_ms = 0.0;
  double max_utterance_ms = 6000;  // the decoder restarts at the last final boundary after this long
  int threads = 1;                 // the daemon's recogniser threads (streams are shared among them)
  int max_streams = 8;             // the most streams the daemon recognises at once (one decoder each)
  void Validate() const;           // throws speechmesh::Error naming the key
};

// The [recognizer] keys, bound to the RecognizerConfig that `ref` finds inside C.
template <class C, class Ref>
void AddRecognizerKeys(ConfigSchema<C>& s, Ref ref) {
  s.String(
      "recognizer.engine", "phone recogniser for audio without labels",
      {"pocketsphinx"}, [ref](C & c) -> auto& { return ref(c).engine; });
  s.String(
      "recognizer.hmm", "PocketSphinx acoustic model directory (Debian's pocketsphinx-en-us)",
      {}, [ref](C & c) -> auto& { return ref(c).hmm; });
  s.String(
      "recognizer.phone_lm", "PocketSphinx phone language model (-allphone)",
      {}, [ref](C & c) -> auto& { return ref(c).phone_lm; });
  s.Number(
      "recognizer.beam", "HMM beam (-beam): smaller keeps more hypotheses, slower", 1e-80,
      1e-2, [ref](C & c) -> auto& { return ref(c).beam; });
  s.Number(
      "recognizer.pbeam", "phone-transition beam (-pbeam)", 1e-80,
      1e-2, [ref](C & c) -> auto& { return ref(c).pbeam; });
  s.Number(
      "recognizer.language_weight", "phone language model weight (-lw)", 0.1,
      20, [ref](C & c) -> auto& { return ref(c).language_weight; });
  s.Number(
      "recognizer.stability_ms",
      "a phone segment is final (sent on) once the decoder has decoded this far past its end", 0,
      2000, [ref](C & c) -> auto& { return ref(c).stability_ms; });
  s.Number(
      "recognizer.hold_change_ms",
      "a change of phone is final only once the new phone has lasted this long in the best path (0: at "
      "once, as stability_ms alone decides)",
      0, 1000, [ref](C & c) -> auto& { return ref(c).hold_change_ms; });
  s.Number(
      "recognizer.block_ms", "decoding block: finality is decided once per block", 10,
      1000, [ref](C & c) -> auto& { return ref(c).block_ms; });
  s.Number(
      "recognizer.max_utterance_ms",
      "the decoder restarts at the last final segment boundary after this much audio (bounds its memory "
      "and the backtrace's cost)",
      1000, 600000, [ref](C & c) -> auto& { return ref(c).max_utterance_ms; });
  s.Number(
      "recognizer.threads", "daemon: recogniser threads; the recognised streams are shared among them", 1,
      64, [ref](C & c) -> auto& { return ref(c).threads; });
  s.Number(
      "recognizer.max_streams", "daemon: the most streams recognised at once (one decoder each)", 0,
      256, [ref](C & c) -> auto& { return ref(c).max_streams; });
}

struct RecognizedPhone {
  Micros start = 0;
  Micros end = 0;
  std::string symbol;  // the engine's symbol (PocketSphinx: ARPAbet, "SIL", fillers "+NSN+" ...)
};

class PhoneRecognizer {
 public:
  virtual ~PhoneRecognizer() = default;
  // 16 kHz mono samples in [-1, 1].
  virtual void AcceptWaveform(std::span<const float> samples) = 0;
  // The audio has ended: every segment becomes final, up to the end of the audio.
  virtual void InputFinished() = 0;
  // Appends the segments that became final since the last call; returns how many.
  virtual std::size_t TakeFinal(std::vector<RecognizedPhone>* out) = 0;
  // No segment starting before this will come (the end of the last final segment).
  virtual Micros watermark() const = 0;
  // Audio accepted so far.
  virtual Micros audio_time() const = 0;
  // The audio on which what is final has been decided (a block boundary; all of it once finished): the
  // segments it has not made final before this are undecided, not absent.
  virtual Micros decided_until() const = 0;
  // The decoding block (RecognizerConfig::block_ms, as the engine rounds it).
  virtual double block_ms() const = 0;
  // Thread CPU time spent decoding, seconds.
  virtual double cpu_seconds() const = 0;
  // Back to the state after construction (the acoustic model stays loaded).
  virtual void Reset() = 0;
  // The symbol set the symbols belong to (in config/phonemes.toml): "arpabet" for PocketSphinx.
  virtual std::string symbol_set() const = 0;
};

// The engine named by config.engine. Throws speechmesh::Error naming the model file that is missing or
// that the engine refuses.
std::unique_ptr<PhoneRecognizer> MakePhoneRecognizer(const RecognizerConfig& config);

// A symbol into the inventory: silence and the engine's fillers to silence, the rest through the
// recogniser's symbol set. Empty when the inventory does not know it.
std::optional<PhoneId> MapRecognizedSymbol(const PhonemeInventory& inventory, const std::string& symbol_set,
                                           const std::string& symbol);

// Recognised segments as labels in the inventory (through MapRecognizedSymbol); unknown symbols become
// silence with a warning in the result.
LabelSequence ToLabelSequence(std::span<const RecognizedPhone> phones, const PhonemeInventory& inventory,
                              const std::string& symbol_set, const std::string& source);

// Recognises a whole recording (the offline path: the very same object as live, fed in one chunk) and
// maps it into the inventory; unknown symbols become silence with a warning in the result.
LabelSequence RecognizeLabels(PhoneRecognizer& recognizer, std::span<const float> audio_16k,
                              const PhonemeInventory& inventory, const std::string& source);

}  // namespace speechmesh

namespace speechmesh {
// The [recognizer] section alone (for `speechmesh recognize --config/--set/--print-config`).
const ConfigSchema<RecognizerConfig>& RecognizerConfigSchema();
}  // namespace speechmesh
