// The inference threads' messages on their way to the one public PUB socket, when there is more than one
// inference thread (a ZeroMQ socket is used by one thread only). Each thread puts its messages, a topic and
// a payload each, into its own lock-free ring (no lock, no allocation, no system call: a message that does
// not fit is refused, and counted by the caller like one the socket refused); the forwarder thread takes
// them out in the order each thread put them and sends them. A thread wakes the forwarder once per pass
// over its streams, not once per message, so that a message costs no ZeroMQ signal (an eventfd write and a
// getpid each) and no poll by the forwarder.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string_view>
#include <vector>

#include "platform/spsc_ring.h"
#include "platform/wake_word.h"

namespace speechmesh {

class Outboxes {
 public:
  // `threads` rings of `bytes` each (mapped at once). A message is at most `max_message` bytes of topic
  // and payload together.
  Outboxes(std::size_t threads, std::size_t bytes, std::size_t max_message);

  std::size_t size() const { return rings_.size(); }
  // Thread k's side (one thread per k). False when the message does not fit now (or ever).
  bool Put(std::size_t k, std::string_view topic, std::span<const char> payload);
  // After a pass that put messages: wakes the forwarder if it sleeps (no system call when it does not).
  void Notify();

  // The forwarder's side. The wake count to wait on, read before taking.
  std::uint32_t wake_count() const { return wake_.count(); }
  // Takes every message now in the rings, thread by thread, calling send(topic, payload) for each; returns
  // how many. The spans are valid during the call only.
  template <typename Send>
  std::size_t Take(Send&& send) {
    std::size_t n = 0;
    for (auto& r : rings_) {
      Header h;
      while (r->size() >= sizeof h) {
        PopInto(*r, reinterpret_cast<std::uint8_t*>(&h), sizeof h);
        PopInto(*r, scratch_.data(), h.topic + h.payload);
        send(std::string_view(reinterpret_cast<const char*>(scratch_.data()), h.topic),
             std::span<const std::uint8_t>(scratch_.data() + h.topic, h.payload));
        ++n;
      }
    }
    return n;
  }
  // Sleeps until a Notify() after wake_count() returned `seen` (at once if one came since).
  void Wait(std::uint32_t seen) const { wake_.Wait(seen); }

 private:
  struct Header {
    std::uint32_t topic = 0, payload = 0;
  };
  static void PopInto(SpscRing<std::uint8_t>& r, std::uint8_t* out, std::size_t n) {
    (void)r.Pop(std::span<std::uint8_t>(out, n));  // the whole message was published at once
  }
  std::vector<std::unique_ptr<SpscRing<std::uint8_t>>> rings_;
  std::vector<std::uint8_t> scratch_;  // the forwarder's
  std::size_t max_message_;
  alignas(64) WakeWord wake_;
};

}  // namespace speechmesh
