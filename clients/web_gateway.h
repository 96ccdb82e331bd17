// speechmesh web: the gateway between speechmeshd and browsers.
//
// It subscribes to the daemon's frames, polls its control socket for the stream list and the model (fetched
// again when the model's sha256 changes, after a reload), and serves over HTTP the viewer page
// (clients/viewer) with its pinned three.js and msgpack modules, and over WebSocket (/ws) the model and the
// frames of the streams a page subscribes to, as the daemon's own msgpack payloads in binary messages.
//
// Threads: one runs the HTTP/WebSocket server (Boost.Beast on one Asio io_context, so sessions need no
// locks), one receives frames (ZeroMQ SUB), one talks to the control socket. A slow or stalled page never
// holds up the others or the daemon: each page has a bounded queue and loses frames (counted) when it is
// full, and a page whose queue stays full for `stall_close_s` is closed. Frames waiting for the server
// thread are bounded as well.
//
// Bounds on what a peer sends: the HTTP request header (`max_header_bytes`), no request body, a target of
// at most 1,024 characters of [A-Za-z0-9._/-] plus a query, WebSocket messages of at most
// protocol::kMaxViewerMessageBytes, `max_clients` pages. A WebSocket whose Origin is not allowed, and (when
// listening on loopback) a request whose Host is not the listening address, is refused with 403.
#pragma once

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>  // std::exchange, which Boost.Asio 1.74 uses without including it
#include <vector>

#include "clients/clients.h"

namespace speechmesh::clients {

struct WebGatewayOptions {
  std::string listen = "127.0.0.1:8090";  // host:port; port 0 picks a free one (see WebGateway::port)
  std::string control = "tcp://127.0.0.1:5572";
  std::string publish = "tcp://127.0.0.1:5570";
  Security security;
  std::string viewer_dir;  // the viewer page and its node_modules; "" = the source tree's clients/viewer
  std::string files_dir;   // served read-only at /files/ (e.g. demo-out, for ?glb=); "" = none
  std::vector<std::string> allowed_origins;  // besides http://<listen address> (and localhost's names)
  bool allow_remote = false;                 // listening on a non-loopback address needs this
  std::size_t max_clients = 64;              // WebSocket pages at once
  std::size_t client_queue = 256;            // messages waiting per page before frames are dropped
  double stall_close_s = 10.0;               // a page whose queue stays full this long is closed
  std::size_t max_header_bytes = 8192;
  double status_interval_s = 1.0;  // polling the daemon's status (streams, model sha256)
  int socket_send_buffer = 0;      // SO_SNDBUF of page sockets; 0 = the kernel's default
};

struct WebGatewayStats {
  std::int64_t http_requests = 0, http_refused = 0;  // refused: 4xx/5xx answers
  std::int64_t ws_accepted = 0, ws_refused = 0, ws_open = 0, ws_closed_stalled = 0;
  std::int64_t bad_page_messages = 0;  // malformed, oversized or unknown messages from pages
  std::int64_t frames_in = 0, bad_frames = 0;
  std::int64_t frames_sent = 0;            // frame messages written to pages (one per page)
  std::int64_t frames_dropped = 0;         // a page's queue was full
  std::int64_t frames_dropped_server = 0;  // the server thread was this far behind
  std::int64_t model_fetches = 0, control_failures = 0;
  bool daemon_reachable = false;
  std::string model_sha256;
  // Frame published by the daemon (t_publish_ns) -> written to a page's socket, over the last 65,536 sends.
  double send_latency_p50_us = 0, send_latency_p99_us = 0, send_latency_max_us = 0;
  std::int64_t latency_samples = 0;
};

// What an HTTP target maps to. Pure: used by the server and by the tests and the fuzzer.
struct WebRoute {
  enum Kind { kFile, kWebSocket, kStats, kNotFound, kBadRequest } kind = kNotFound;
  std::filesystem::path file;  // kFile: root / relative path (not yet checked on disk)
  std::filesystem::path root;  // kFile: the root it must stay inside
  std::string content_type;
};
WebRoute RouteWebTarget(std::string_view target, const std::filesystem::path& viewer_dir,
                        const std::filesystem::path& files_dir);

class WebGateway {
 public:
  // Binds the listening socket and checks the viewer's files; throws speechmesh::Error naming what is wrong.
  explicit WebGateway(WebGatewayOptions options);
  ~WebGateway();
  WebGateway(const WebGateway&) = delete;
  WebGateway& operator=(const WebGateway&) = delete;

  void Start();  // starts the three threads
  void Stop();   // stops and joins them; also done by the destructor
  int port() const;
  std::string url() const;  // http://host:port/
  WebGatewayStats stats() const;

  struct Impl;  // the server's sessions live in web_gateway.cc

 private:
  std::unique_ptr<Impl> impl_;
};

// The source tree's clients/viewer, where scripts/install-deps.sh installs the page's npm packages.
std::string DefaultViewerDir();

}  // namespace speechmesh::clients
