// `speechmesh proxy`: one set of endpoints in front of several daemons, built on ZeroMQ's own devices.
//  - Frames: an XSUB socket connected to every daemon's PUB endpoint and an XPUB bound for the render
//    clients, joined by zmq_proxy_steerable (subscriptions travel up, frames and status down).
//  - Ingest: a PULL bound for the producers; each message goes to one daemon's ingest by its stream id.
//    A new stream goes to its owner on a consistent-hash ring of the daemons that are up, and stays there
//    (sticky) while that daemon is up, so adding a daemon moves no live stream and few new ones. When its
//    daemon goes down (its ingest connection drops), a stream moves on its next message to the next daemon
//    on the ring, which is first sent the stream's media time (the audio message's `t0`), so its frames go
//    on with the seq and times they had; what was queued to the dead daemon is lost with it.
//  - Control: a ROUTER for REQ clients. `status` asks every daemon at once (status_timeout_ms) and merges
//    the replies (counters summed, streams listed, `daemons` and `daemons_up`); `model` is the first up
//    daemon's reply; `say` is refused (it belongs to a daemon's tts source).
// Every message is decoded (protocol/messages.h) before it is routed: a malformed one is counted in the
// proxy's protocol_errors and dropped, as a daemon would.
//
// Threading: Start() runs three threads (frames, ingest, control); stats() may be called from any thread.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <thread>
#include <unordered_map>
#include <vector>
#include <zmq.hpp>

#include "daemon/log.h"
#include "protocol/messages.h"

namespace speechmesh::daemon {

// One daemon behind the proxy: its three endpoints, and its CURVE public key ("" = the proxy's
// server_key).
struct ProxyBackend {
  std::string publish, ingest, control, server_key;
};
// "PUBLISH,INGEST,CONTROL[,SERVER_KEY]" (the daemon's three endpoints, in its configuration's order, and
// its CURVE public key). Throws Error.
ProxyBackend ParseBackend(std::string_view text);

struct ProxyOptions {
  std::string publish = "tcp://127.0.0.1:5580";
  std::string ingest = "tcp://127.0.0.1:5581";
  std::string control = "tcp://127.0.0.1:5582";
  std::vector<ProxyBackend> daemons;
  std::string server_key;              // the daemons' CURVE public key (Z85); "" = plain TCP to them
  std::string curve_secret_key;        // the proxy's own CURVE secret key for its endpoints; "" = plain
  bool allow_insecure_remote = false;  // a non-loopback bind without curve_secret_key
  int max_message_bytes = 262144;      // per inbound message (ingest, control)
  int max_chunk_samples = 48000;       // per audio message, as the daemons' ingest.max_chunk_samples
  int max_streams = 65536;             // live streams tracked; a new one beyond is refused and counted
  int block_ms = 100;                  // a daemon whose queue is full holds ingest this long, then drops
  int status_timeout_ms = 500;         // how long `status` waits for the daemons
  int publish_hwm = 100000;            // messages queued per subscriber before it misses frames
  int linger_ms = 200;
};

// Consistent hashing: each node stands at `replicas` points of a 64-bit circle; a key belongs to the node
// of the first point at or after the key's hash whose node is up. Adding a node takes over only the keys
// that now fall to its points (about 1 / n of them); removing one moves only its own.
class HashRing {
 public:
  explicit HashRing(const std::vector<std::string>& nodes, int replicas = 160);
  // The index of the node that owns `key` among those up (up[i] for node i), or -1 when none is.
  int Owner(std::string_view key, const std::vector<bool>& up) const;

 private:
  std::vector<std::pair<std::uint64_t, int>> points_;  // sorted by position
  std::size_t nodes_ = 0;
};

// The proxy's `status` reply from the daemons' (nullopt: no reply in time): counters and capacities
// summed, streams and inference loads listed, `daemons` = replies.size(), `daemons_up` = the answers.
// The model's sha256 is the daemons' when they agree, else "mixed". `own` holds the proxy's own
// version, uptime and counters, added in.
protocol::DaemonStatus MergeStatus(const std::vector<std::optional<protocol::DaemonStatus>>& replies,
                                   const protocol::DaemonStatus& own);

struct ProxyStats {
  std::int64_t messages = 0;         // ingest messages received
  std::int64_t forwarded = 0;        // sent on to a daemon
  std::int64_t moves = 0;            // streams moved to another daemon because theirs went down
  std::int64_t dropped = 0;          // no daemon up, or the daemon's queue stayed full for block_ms
  std::int64_t protocol_errors = 0;  // malformed messages
  std::int64_t refused = 0;          // messages of new streams beyond max_streams
  std::int64_t streams = 0;          // live streams being routed
  std::vector<bool> up;              // per daemon: its ingest connection is established
};

class Proxy {
 public:
  // Binds the three endpoints and connects to every daemon. Throws Error naming the endpoint.
  explicit Proxy(ProxyOptions options);
  ~Proxy();
  void Start();
  // Stops the threads and closes the sockets (pending messages are dropped after linger_ms).
  void Stop();
  ProxyStats stats() const;
  const ProxyOptions& options() const { return o_; }

 private:
  struct Route {
    int daemon = -1;
    int rate = 16000;
    std::int64_t last_seq = -1;
    double media_s = 0.0;  // the stream's audio so far
  };
  void IngestLoop();
  void ControlLoop();
  void Handle(zmq::message_t& m);
  bool SendTo(int daemon, zmq::message_t& m);
  void ReadMonitor(std::size_t i);
  std::string HandleControl(std::span<const std::uint8_t> bytes);

  ProxyOptions o_;
  zmq::context_t ctx_;
  zmq::socket_t xsub_, xpub_, steer_, steer_peer_;
  zmq::socket_t pull_, router_;
  zmq::socket_t notices_;  // PUB (inproc) into xsub_: the proxy's own refusals, from the ingest thread
  std::vector<zmq::socket_t> pushes_, monitors_;
  HashRing ring_;
  std::vector<bool> up_;  // ingest thread's view
  std::unique_ptr<std::atomic<bool>[]> up_shared_;
  std::unordered_map<std::string, Route> routes_;
  std::unordered_map<std::string, std::int64_t> told_;  // refused ids: when their producer was last told
  protocol::MsgBuffer notice_buf_;
  std::atomic<std::int64_t> messages_{0}, forwarded_{0}, moves_{0}, dropped_{0}, protocol_errors_{0},
      refused_{0}, streams_{0};
  RateLimitedLog log_;
  std::int64_t start_ns_ = 0;
  std::atomic<bool> stop_{false};
  std::thread frames_thread_, ingest_thread_, control_thread_;
  bool started_ = false, stopped_ = false;
};

}  // namespace speechmesh::daemon
