// Clients of speechmeshd, as functions the `speechmesh` tool (sub, replay, say) and the tests call:
//  - Subscribe: records frames from the PUB endpoint, with live statistics (fps, gaps, latency).
//  - Replay: feeds the network source like a live talker or a TTS engine: 20 ms chunks at real-time
//    pace (or faster), each phoneme event sent `label_lead_ms` before the audio reaches it, with the
//    watermark, then "end".
//  - Request: one control request and its reply.
// Each opens its own ZeroMQ context and sockets; none is thread-safe with itself.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "protocol/messages.h"

namespace zmq {
class socket_t;
}

namespace speechmesh::clients {

// CURVE on the client side: the server's public key (Z85), or empty for plain TCP.
struct Security {
  std::string server_key;
};

// Sets a socket up as a CURVE client of `sec.server_key` with a fresh key pair; nothing when the key is
// empty.
void SecureSocket(zmq::socket_t& s, const Security& sec);

struct SubscribeOptions {
  std::string endpoint = "tcp://127.0.0.1:5570";
  std::string stream;         // "" = every stream
  std::int64_t count = 0;     // frames to record; 0 = until the stream ends (status inactive) or timeout
  double timeout_s = 0.0;     // 0 = none
  double idle_timeout_s = 0;  // stop after this long without a frame (0 = never)
  std::string out;            // .jsonl or .csv; "" = none
  bool vertices = false;      // write vertices (needs the control endpoint's model)
  std::string control = "tcp://127.0.0.1:5572";
  bool quiet = false;
  Security security;
  // Called once the subscription is in place (the tests start their input then).
  std::function<void()> on_subscribed;
  // Called with every frame as it arrives (the VMC bridge); keep_frames = false keeps none in the result.
  std::function<void(const protocol::FrameMsg&)> on_frame;
  bool keep_frames = true;
  const std::atomic<bool>* stop = nullptr;  // set: return (checked every 20 ms)
};

struct SubscribeResult {
  std::vector<protocol::FrameMsg> frames;                             // (none with keep_frames = false)
  std::int64_t received = 0;                                          // frames received
  std::int64_t gaps = 0;                                              // seq jumps
  std::int64_t duplicates = 0;                                        // seq repeated or going back
  double latency_p50_us = 0, latency_p99_us = 0, latency_max_us = 0;  // t_publish - t_capture
  double transit_p50_us = 0, transit_p99_us = 0;                      // receive - t_publish
  double seconds = 0;
  std::vector<protocol::StreamStatus> statuses;  // the last status of each stream seen
};

SubscribeResult Subscribe(const SubscribeOptions& options);

struct ReplayOptions {
  std::string audio;
  std::string labels;  // "" = none
  std::string to = "tcp://127.0.0.1:5571";
  std::string stream = "replay";
  double speed = 1.0;  // 0 = as fast as possible
  double label_lead_ms = 500.0;
  int chunk_samples = 320;  // at 16 kHz
  bool send_end = true;
  std::string inventory;  // for reading the labels; "" = the installed one
  Security security;
  int linger_ms = 30000;        // how long the end waits for what is still queued to be delivered
  int send_timeout_ms = 30000;  // a send that cannot go out for this long is an error (no daemon there)
  // The daemon's (or proxy's) PUB endpoint, to hear a refusal of the stream (refused.<stream>): the
  // replay then stops with an Error giving the daemon's reason. It waits `notice_wait_ms` for its
  // subscription before the first chunk and for a late refusal after the last. "" = not listened for.
  std::string notices;
  int notice_wait_ms = 300;
};
struct ReplayResult {
  // CLOCK_MONOTONIC (steady_clock) ns when the first chunk went out: at speed s, chunk i (media
  // [i, i + 1) x chunk) goes out no earlier than start_ns + i x chunk / s.
  std::int64_t start_ns = 0;
  std::int64_t chunks = 0;
  std::int64_t samples = 0;
  std::int64_t events = 0;
  double seconds = 0;
};
ReplayResult Replay(const ReplayOptions& options);

// Sends `request` to a REP endpoint and returns the reply; throws speechmesh::Error on timeout.
std::string Request(const std::string& endpoint, const std::string& request, double timeout_s = 5.0,
                    const Security& security = {});

}  // namespace speechmesh::clients
