// The gateway's state (WebGateway::Impl) and the names its sessions share.
// Part of the gateway's one translation unit: only clients/web_gateway.cc includes this (Boost.Beast is
// compiled once).
#pragma once

#include <algorithm>
#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <future>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>
#include <unordered_map>
#include <utility>
#include <zmq.hpp>

#include "clients/web_gateway.h"
#include "core/base/error.h"
#include "core/base/percentile.h"
#include "platform/clock.h"
#include "protocol/messages.h"

namespace speechmesh::clients {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
namespace fs = std::filesystem;

constexpr std::size_t kLatencyWindow = 65536;
constexpr std::int64_t kMaxServerBacklog = 20000;  // frames waiting for the server thread to fan them out
constexpr std::size_t kMaxHttpSessions = 256;

namespace web {

// One message to a page: the bytes, shared by every page that gets it.
struct OutMsg {
  std::shared_ptr<const std::string> bytes;
  std::int64_t t_publish_ns = 0;  // > 0 for frames
};

class WsSession;

}  // namespace web

struct WebGateway::Impl {
  WebGatewayOptions o;
  fs::path viewer_root, files_root;  // canonical
  std::size_t http_sessions = 0;     // before ioc: the sessions its destruction destroys count themselves out
  WebGatewayStats st;                // the server thread's counters
  net::io_context ioc{1};
  tcp::acceptor acceptor{ioc};
  tcp::endpoint bound;
  bool loopback = true;
  std::vector<std::string> allowed_hosts, allowed_origins;
  net::steady_timer tick{ioc};

  // Server thread only.
  std::unordered_map<std::uint64_t, std::weak_ptr<web::WsSession>> pages;
  std::uint64_t next_page = 1;
  std::shared_ptr<const std::string> model, streams;
  std::vector<double> latency;  // ring of the last kLatencyWindow sends, microseconds
  std::size_t latency_next = 0;
  double latency_max = 0;

  // Other threads.
  std::atomic<std::int64_t> frames_in{0}, bad_frames{0}, dropped_server{0};
  std::atomic<std::int64_t> model_fetches{0}, control_failures{0};
  std::atomic<bool> stop{false}, started{false};
  std::mutex m;
  std::condition_variable cv;
  std::thread server, frames, control;
  // Frames from the daemon (FrameLoop) waiting for the server thread (FanoutNext), at most kMaxServerBacklog.
  std::mutex inbox_m;
  std::deque<std::pair<std::string, web::OutMsg>> inbox;
  bool fanout_posted = false;  // a FanoutNext is queued on the server thread

  explicit Impl(WebGatewayOptions opt);
  void Accept();
  void Fanout(const std::string& stream, const web::OutMsg& msg);
  void FanoutNext();
  void Broadcast(const web::OutMsg& msg);
  void Tick();
  void FrameLoop();
  void ControlLoop();
  void RecordLatency(double us) {
    if (latency.size() < kLatencyWindow) {
      latency.push_back(us);
    } else {
      latency[latency_next] = us;
      latency_next = (latency_next + 1) % kLatencyWindow;
    }
    latency_max = std::max(latency_max, us);
    ++st.latency_samples;
  }
  WebGatewayStats Snapshot() const {
    WebGatewayStats s = st;
    s.frames_in = frames_in.load();
    s.bad_frames = bad_frames.load();
    s.frames_dropped_server = dropped_server.load();
    s.model_fetches = model_fetches.load();
    s.control_failures = control_failures.load();
    s.send_latency_p50_us = Percentile(latency, 50);
    s.send_latency_p99_us = Percentile(latency, 99);
    s.send_latency_max_us = latency_max;
    return s;
  }
  std::string StatsJson() const;
  bool HostAllowed(std::string_view host) const {
    if (!loopback) return true;  // a remote listener is reached by whatever name the network gives it
    return std::find(allowed_hosts.begin(), allowed_hosts.end(), host) != allowed_hosts.end();
  }
  bool OriginAllowed(std::string_view origin) const {
    if (origin.empty()) return true;  // not a browser (browsers always send Origin on a WebSocket)
    return std::find(allowed_origins.begin(), allowed_origins.end(), origin) != allowed_origins.end();
  }
};

}  // namespace speechmesh::clients
