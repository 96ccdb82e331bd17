// The network source: audio chunks and phoneme events pushed by any client to the PULL (ingest)
// endpoint, one stream per stream id. Each message is decoded strictly (protocol/messages.h); a bad one
// is counted on its stream (or globally when it names none), logged at a limited rate and dropped,
// and every other stream goes on. Audio at any rate is resampled to 16 kHz here, off the inference
// thread. A full stream queue holds the socket for up to ingest.block_ms (back-pressure to the sender),
// then the audio is dropped and counted as an overrun.
//
// Threading: Run() is the ingest thread and the only producer of the network streams.
#pragma once

#include <atomic>
#include <memory>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <zmq.hpp>

#include "core/speech/audio.h"
#include "daemon/engine.h"
#include "daemon/log.h"
#include "daemon/recognition.h"

namespace speechmesh::daemon {

// A phoneme symbol through the inventory: its own names first, then each symbol set (ARPAbet, IPA,
// SAMPA, espeak ...). Empty when unknown.
std::optional<PhoneId> MapPhoneme(const PhonemeInventory& inventory, std::string_view symbol);

class Ingest {
 public:
  // `reserved` is the stream id of the local source (mic, file, tts), which the network may not feed.
  // `recognizers` (may be null): a new stream whose first message is audio gets a recogniser until its
  // first phoneme message; one that opens with phonemes (or its end) brings its own labels and takes none.
  // With `recognize_all` (a model trained on recognised labels, whose phoneme messages are ignored) every
  // stream gets one, for ever.
  Ingest(const DaemonConfig& config, Engine* engine, zmq::socket_t* pull, std::string reserved,
         RateLimitedLog* log, RecognizerPool* recognizers = nullptr, bool recognize_all = false);
  void Run(const std::atomic<bool>& stop);
  std::int64_t messages() const { return messages_.load(); }

 private:
  struct Peer {
    Stream* stream = nullptr;
    std::unique_ptr<Resampler> resampler;
    int rate = 0;
    std::int64_t last_seq = -1;
    std::int64_t samples = 0;  // 16 kHz samples of this incarnation
    bool ended = false;
    bool shed = false;  // ended by admission (its thread fell behind): refused until there is room again
    std::vector<float> in, out;
  };
  void Handle(std::span<const std::uint8_t> bytes);
  // The stream of `id`, created on its first message; nullptr when refused (`why` says why; `report`
  // false when it was refused less than a second ago and not tried again).
  // `audio`: the message is audio (a stream that opens with it needs recognised labels).
  Peer* PeerFor(const std::string& id, bool audio, std::string* why, bool* report);
  bool WantsRecognizer(bool audio) const { return recognizers_ != nullptr && (audio || recognize_all_); }
  void Error(Stream* s, const std::string& what);
  bool WaitForRoom(Stream* s, std::size_t samples, std::size_t commands);
  void Restart(Peer& p);
  // A new stream found no free recogniser: the first of a second is logged by name, the others are
  // counted and reported together by ReportUnrecognized() once that second is over.
  void NoFreeRecognizer(const std::string& id, std::int64_t now);
  void ReportUnrecognized(std::int64_t now);
  void AttachRecognizer(const std::string& id, Stream* s);
  // Admission by measured load (Engine::UpdateAdmission): ends the streams it sheds, tells their producers
  // why on refused.<id> and logs one line per shedding.
  void Admit(std::int64_t now);
  // A refused id's try: counted once in streams_refused (if `count`), its producer told why (the first
  // time and once a second after).
  void Refuse(const std::string& id, const std::string& why, std::int64_t now, bool count = true);

  DaemonConfig config_;
  Engine* engine_;
  zmq::socket_t* pull_;
  std::string reserved_;
  RateLimitedLog* log_;
  RecognizerPool* recognizers_;
  bool recognize_all_;
  std::unordered_map<std::string, Peer> peers_;
  // Ids refused since (counted once each), and when they were last tried (and their producer told why).
  std::unordered_map<std::string, std::int64_t> refused_;
  std::atomic<std::int64_t> messages_{0};
  const std::atomic<bool>* stop_ = nullptr;
  std::int64_t unrecognized_since_ns_ = 0;  // the open second of NoFreeRecognizer(); 0: none
  std::int64_t unrecognized_pending_ = 0;   // streams counted in it, not yet reported
};

}  // namespace speechmesh::daemon
