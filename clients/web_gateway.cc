#include "clients/web_gateway.h"

#include <time.h>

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

#include "core/base/error.h"
#include "protocol/messages.h"

#ifndef SPEECHMESH_VIEWER_DIR
#define SPEECHMESH_VIEWER_DIR "clients/viewer"
#endif

namespace speechmesh::clients {
namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
namespace fs = std::filesystem;

constexpr std::size_t kMaxTarget = 1024;
constexpr std::size_t kLatencyWindow = 65536;
constexpr std::int64_t kMaxServerBacklog = 20000;  // frames waiting for the server thread to fan them out
constexpr std::size_t kMaxHttpSessions = 256;

std::int64_t NowNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

bool EndsWith(std::string_view s, std::string_view suffix) {
  return s.size() >= suffix.size() && s.substr(s.size() - suffix.size()) == suffix;
}

std::string ContentType(std::string_view name) {
  static const std::pair<std::string_view, std::string_view> kTypes[] = {
      {".html", "text/html; charset=utf-8"},
      {".js", "text/javascript; charset=utf-8"},
      {".mjs", "text/javascript; charset=utf-8"},
      {".css", "text/css; charset=utf-8"},
      {".png", "image/png"},
      {".svg", "image/svg+xml"},
      {".json", "application/json"},
      {".glb", "model/gltf-binary"},
      {".wav", "audio/wav"},
      {".flac", "audio/flac"},
      {".ogg", "audio/ogg"},
      {".csv", "text/csv; charset=utf-8"},
      {".jsonl", "application/jsonl"},
      {".lab", "text/plain; charset=utf-8"},
      {".txt", "text/plain; charset=utf-8"},
  };
  for (const auto& [ext, type] : kTypes)
    if (EndsWith(name, ext)) return std::string(type);
  return "application/octet-stream";
}

// A relative path of segments of [A-Za-z0-9._-], none empty, none starting with '.'.
bool SafeRelative(std::string_view rel) {
  if (rel.empty()) return false;
  std::size_t start = 0;
  while (start <= rel.size()) {
    const std::size_t slash = rel.find('/', start);
    const std::string_view seg =
        rel.substr(start, slash == std::string_view::npos ? rel.npos : slash - start);
    if (seg.empty() || seg[0] == '.') return false;
    for (char c : seg) {
      const bool ok = (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') ||
                      c == '.' || c == '_' || c == '-';
      if (!ok) return false;
    }
    if (slash == std::string_view::npos) break;
    start = slash + 1;
  }
  return true;
}

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(std::ceil(p / 100.0 * static_cast<double>(v.size())));
  return v[std::min(v.size() - 1, i == 0 ? 0 : i - 1)];
}

bool IsLoopbackName(std::string_view host) { return host == "localhost"; }

}  // namespace

std::string DefaultViewerDir() { return SPEECHMESH_VIEWER_DIR; }

WebRoute RouteWebTarget(std::string_view target, const fs::path& viewer_dir, const fs::path& files_dir) {
  WebRoute r;
  if (target.empty() || target.size() > kMaxTarget || target[0] != '/') {
    r.kind = WebRoute::kBadRequest;
    return r;
  }
  // The query (?stream=..., ?glb=...) is the page's business, not the server's.
  const std::string_view path = target.substr(0, target.find_first_of("?#"));
  auto file = [&](const fs::path& root, std::string_view rel) {
    if (!SafeRelative(rel)) {
      r.kind = WebRoute::kBadRequest;
      return r;
    }
    r.kind = WebRoute::kFile;
    r.root = root;
    r.file = root / std::string(rel);
    r.content_type = ContentType(rel);
    return r;
  };
  auto starts = [&](std::string_view prefix) { return path.substr(0, prefix.size()) == prefix; };
  if (path == "/" || path == "/index.html") return file(viewer_dir, "index.html");
  if (path == "/ws") {
    r.kind = WebRoute::kWebSocket;
    return r;
  }
  if (path == "/stats") {
    r.kind = WebRoute::kStats;
    return r;
  }
  if (starts("/viewer/")) {
    // Only the page's own files: one level, no package.json or node_modules.
    const std::string_view rel = path.substr(8);
    const bool asset = EndsWith(rel, ".html") || EndsWith(rel, ".js") || EndsWith(rel, ".css") ||
                       EndsWith(rel, ".png") || EndsWith(rel, ".svg");
    if (rel.find('/') != std::string_view::npos || !asset) return r;  // not found
    return file(viewer_dir, rel);
  }
  if (starts("/vendor/three/")) {
    const std::string_view rel = path.substr(14);
    if ((rel.substr(0, 6) != "build/" && rel.substr(0, 13) != "examples/jsm/") || !EndsWith(rel, ".js"))
      return r;
    return file(viewer_dir / "node_modules" / "three", rel);
  }
  if (starts("/vendor/msgpack/")) {
    const std::string_view rel = path.substr(16);
    if (!EndsWith(rel, ".mjs")) return r;
    return file(viewer_dir / "node_modules" / "@msgpack" / "msgpack" / "dist.esm", rel);
  }
  if (starts("/files/") && !files_dir.empty()) return file(files_dir, path.substr(7));
  return r;
}

// ---- the server ----------------------------------------------------------------------------------------

namespace {

// One message to a page: the bytes, shared by every page that gets it.
struct OutMsg {
  std::shared_ptr<const std::string> bytes;
  std::int64_t t_publish_ns = 0;  // > 0 for frames
};

class WsSession;

}  // namespace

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
  std::unordered_map<std::uint64_t, std::weak_ptr<WsSession>> pages;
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
  std::deque<std::pair<std::string, OutMsg>> inbox;
  bool fanout_posted = false;  // a FanoutNext is queued on the server thread

  explicit Impl(WebGatewayOptions opt);
  void Accept();
  void Fanout(const std::string& stream, const OutMsg& msg);
  void FanoutNext();
  void Broadcast(const OutMsg& msg);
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

namespace {

// A page's WebSocket: a bounded queue of messages, one write at a time, and its subscription.
class WsSession : public std::enable_shared_from_this<WsSession> {
 public:
  WsSession(WebGateway::Impl& g, beast::tcp_stream&& stream) : g_(g), ws_(std::move(stream)) {}

  void Start(http::request<http::empty_body> req) {
    beast::get_lowest_layer(ws_).expires_never();
    // A page that only watches sends nothing after its subscribe: the gateway pings it at half the idle
    // timeout, and its pong (which browsers send by themselves) keeps the connection.
    auto timeouts = websocket::stream_base::timeout::suggested(beast::role_type::server);
    timeouts.keep_alive_pings = true;
    ws_.set_option(timeouts);
    ws_.set_option(websocket::stream_base::decorator(
        [](websocket::response_type& res) { res.set(http::field::server, "speechmesh-web"); }));
    ws_.read_message_max(protocol::kMaxViewerMessageBytes);
    ws_.binary(true);
    beast::error_code ec;
    // Frames are small and due now: no Nagle delay (with a small send buffer it held frames for ACKs).
    beast::get_lowest_layer(ws_).socket().set_option(tcp::no_delay(true), ec);
    if (g_.o.socket_send_buffer > 0) {
      beast::get_lowest_layer(ws_).socket().set_option(
          net::socket_base::send_buffer_size(g_.o.socket_send_buffer), ec);
    }
    ws_.async_accept(req, [self = shared_from_this()](beast::error_code ec) { self->OnAccept(ec); });
  }

  bool Wants(const std::string& stream) const {
    return open_ &&
           (sub_.all || std::find(sub_.streams.begin(), sub_.streams.end(), stream) != sub_.streams.end());
  }
  bool open() const { return open_; }
  std::int64_t dropped() const { return dropped_; }

  // Frames are dropped (and counted) when the queue is full; other messages always go in, and a page
  // whose queue stays full for stall_close_s, or holds twice its bound, is closed.
  void Send(const OutMsg& msg) {
    if (!open_) return;
    const bool frame = msg.t_publish_ns > 0;
    const std::int64_t now = NowNs();
    if (queue_.size() >= g_.o.client_queue) {
      if (full_since_ == 0) full_since_ = now;
      const bool stalled = static_cast<double>(now - full_since_) > g_.o.stall_close_s * 1e9 ||
                           queue_.size() >= 2 * g_.o.client_queue;
      if (stalled) {
        ++g_.st.ws_closed_stalled;
        Close();
        return;
      }
      if (frame) {
        ++dropped_;
        ++g_.st.frames_dropped;
        return;
      }
    } else {
      full_since_ = 0;
    }
    queue_.push_back(msg);
    if (!writing_) WriteNext();
  }

  void Close() {
    if (!open_) return;
    open_ = false;
    queue_.clear();
    --g_.st.ws_open;
    beast::error_code ec;
    beast::get_lowest_layer(ws_).socket().shutdown(tcp::socket::shutdown_both, ec);
    beast::get_lowest_layer(ws_).socket().close(ec);
  }

 private:
  void OnAccept(beast::error_code ec) {
    if (ec) return;  // the handshake failed; nothing was counted open
    open_ = true;
    ++g_.st.ws_open;
    ++g_.st.ws_accepted;
    if (g_.model) Send({g_.model, 0});
    if (g_.streams) Send({g_.streams, 0});
    Read();
  }

  void Read() {
    ws_.async_read(in_, [self = shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec) {
        if (ec == websocket::error::message_too_big) ++self->g_.st.bad_page_messages;
        self->Close();
        return;
      }
      if (!self->open_) return;
      const auto data = self->in_.cdata();
      const std::span<const std::uint8_t> bytes(static_cast<const std::uint8_t*>(data.data()), data.size());
      try {
        self->sub_ = protocol::DecodeViewerRequest(bytes);
        self->Send(
            {std::make_shared<const std::string>(protocol::EncodeViewerSubscribe(self->sub_, "subscribed")),
             0});
      } catch (const protocol::DecodeError&) {
        ++self->g_.st.bad_page_messages;  // the page keeps its subscription and its connection
      }
      self->in_.consume(self->in_.size());
      self->Read();
    });
  }

  // The message being written is held apart from the queue, which Close() may clear meanwhile.
  void WriteNext() {
    if (queue_.empty() || !open_) {
      writing_ = false;
      return;
    }
    writing_ = true;
    inflight_ = std::move(queue_.front());
    queue_.pop_front();
    ws_.async_write(
        net::buffer(*inflight_.bytes), [self = shared_from_this()](beast::error_code ec, std::size_t) {
          if (ec) {
            self->writing_ = false;
            self->Close();
            return;
          }
          if (self->inflight_.t_publish_ns > 0) {
            ++self->g_.st.frames_sent;
            self->g_.RecordLatency(static_cast<double>(NowNs() - self->inflight_.t_publish_ns) / 1000.0);
          }
          self->inflight_ = {};
          self->WriteNext();
        });
  }

  WebGateway::Impl& g_;
  websocket::stream<beast::tcp_stream> ws_;
  beast::flat_buffer in_;
  std::deque<OutMsg> queue_;
  OutMsg inflight_;
  bool writing_ = false, open_ = false;
  protocol::ViewerSubscribe sub_;
  std::int64_t dropped_ = 0, full_since_ = 0;
};

// One HTTP connection: requests read with bounded headers and no body, files, /stats, or the upgrade to
// a WebSocket.
class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(WebGateway::Impl& g, tcp::socket&& socket) : g_(g), stream_(std::move(socket)) {
    ++g_.http_sessions;
  }
  ~HttpSession() { --g_.http_sessions; }

  void Start() { Read(); }

 private:
  void Read() {
    parser_.emplace();
    parser_->header_limit(static_cast<std::uint32_t>(g_.o.max_header_bytes));
    parser_->body_limit(0);
    stream_.expires_after(std::chrono::seconds(30));
    http::async_read(
        stream_, buffer_, *parser_, [self = shared_from_this()](beast::error_code ec, std::size_t) {
          if (ec) {
            if (ec != http::error::end_of_stream && ec != beast::error::timeout &&
                ec != net::error::operation_aborted && ec != net::error::connection_reset &&
                ec != net::error::eof) {
              // Malformed or over a bound: answered 400 (counted in http_refused), then the connection is
              // closed.
              self->Reply(http::status::bad_request, "bad request: " + ec.message() + "\n", false);
              return;
            }
            self->Shutdown();
            return;
          }
          self->Handle(self->parser_->release());
        });
  }

  void Handle(http::request<http::empty_body> req) {
    ++g_.st.http_requests;
    const std::string host(req[http::field::host]);
    if (!g_.HostAllowed(host)) {
      Reply(http::status::forbidden, "forbidden: Host '" + host.substr(0, 100) + "' is not this server\n",
            false);
      return;
    }
    const WebRoute route = RouteWebTarget(std::string_view(req.target().data(), req.target().size()),
                                          g_.viewer_root, g_.files_root);
    if (route.kind == WebRoute::kWebSocket) {
      if (!websocket::is_upgrade(req)) {
        Reply(http::status::upgrade_required, "/ws is a WebSocket\n", req.keep_alive());
        return;
      }
      const std::string origin(req[http::field::origin]);
      if (!g_.OriginAllowed(origin)) {
        ++g_.st.ws_refused;
        Reply(http::status::forbidden, "forbidden: Origin '" + origin.substr(0, 100) + "' is not allowed\n",
              false);
        return;
      }
      if (static_cast<std::size_t>(g_.st.ws_open) >= g_.o.max_clients) {
        ++g_.st.ws_refused;
        Reply(http::status::service_unavailable,
              "too many viewers (" + std::to_string(g_.o.max_clients) + "); try again later\n", false);
        return;
      }
      auto ws = std::make_shared<WsSession>(g_, std::move(stream_));
      g_.pages.emplace(g_.next_page++, ws);
      ws->Start(std::move(req));
      return;
    }
    if (req.method() != http::verb::get && req.method() != http::verb::head) {
      Reply(http::status::method_not_allowed, "only GET and HEAD\n", req.keep_alive());
      return;
    }
    const bool head = req.method() == http::verb::head;
    if (route.kind == WebRoute::kBadRequest) {
      Reply(http::status::bad_request, "bad request target\n", req.keep_alive());
      return;
    }
    if (route.kind == WebRoute::kStats) {
      Reply(http::status::ok, g_.StatsJson(), req.keep_alive(), "application/json", head);
      return;
    }
    if (route.kind == WebRoute::kFile) {
      std::error_code fec;
      const fs::path real = fs::weakly_canonical(route.file, fec);
      const fs::path root = fs::weakly_canonical(route.root, fec);
      const auto [end, unused] = std::mismatch(root.begin(), root.end(), real.begin(), real.end());
      (void)unused;
      if (!fec && end == root.end() && fs::is_regular_file(real, fec)) {
        SendFile(real, route.content_type, req.keep_alive(), head);
        return;
      }
    }
    Reply(http::status::not_found, "not found\n", req.keep_alive());
  }

  void SendFile(const fs::path& path, const std::string& type, bool keep_alive, bool head) {
    http::file_body::value_type body;
    beast::error_code ec;
    body.open(path.c_str(), beast::file_mode::scan, ec);
    if (ec) {
      Reply(http::status::not_found, "not found\n", keep_alive);
      return;
    }
    auto res = std::make_shared<http::response<http::file_body>>(http::status::ok, 11);
    res->set(http::field::server, "speechmesh-web");
    res->set(http::field::content_type, type);
    res->set(http::field::cache_control, "no-cache");
    res->set("X-Content-Type-Options", "nosniff");
    res->keep_alive(keep_alive);
    const std::uint64_t size = body.size();
    if (!head) res->body() = std::move(body);
    res->content_length(size);
    Write(res, keep_alive);
  }

  void Reply(http::status status, std::string text, bool keep_alive,
             const char* type = "text/plain; charset=utf-8", bool head = false) {
    if (static_cast<int>(status) >= 400) ++g_.st.http_refused;
    auto res = std::make_shared<http::response<http::string_body>>(status, 11);
    res->set(http::field::server, "speechmesh-web");
    res->set(http::field::content_type, type);
    res->set(http::field::cache_control, "no-cache");
    res->set("X-Content-Type-Options", "nosniff");
    res->keep_alive(keep_alive);
    const std::size_t size = text.size();
    if (!head) res->body() = std::move(text);
    res->content_length(size);
    Write(res, keep_alive);
  }

  template <class Res>
  void Write(std::shared_ptr<Res> res, bool keep_alive) {
    stream_.expires_after(std::chrono::seconds(30));
    http::async_write(stream_, *res,
                      [self = shared_from_this(), res, keep_alive](beast::error_code ec, std::size_t) {
                        if (ec || !keep_alive) {
                          self->Shutdown();
                          return;
                        }
                        self->Read();
                      });
  }

  void Shutdown() {
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
  }

  WebGateway::Impl& g_;
  beast::tcp_stream stream_;
  beast::flat_buffer buffer_{8192};
  std::optional<http::request_parser<http::empty_body>> parser_;
};

}  // namespace

WebGateway::Impl::Impl(WebGatewayOptions opt) : o(std::move(opt)) {
  if (o.viewer_dir.empty()) o.viewer_dir = DefaultViewerDir();
  std::error_code ec;
  viewer_root = fs::weakly_canonical(o.viewer_dir, ec);
  for (const char* need : {"index.html", "viewer.js", "node_modules/three/build/three.module.js",
                           "node_modules/@msgpack/msgpack/dist.esm/index.mjs"}) {
    if (!fs::is_regular_file(viewer_root / need, ec)) {
      throw Error("web: the viewer's '" + (viewer_root / need).string() +
                  "' is missing (scripts/install-deps.sh installs the page's npm packages with `npm ci` in " +
                  o.viewer_dir + "; or pass --viewer-dir)");
    }
  }
  if (!o.files_dir.empty()) {
    if (!fs::is_directory(o.files_dir, ec))
      throw Error("web: --files '" + o.files_dir + "' is not a directory");
    files_root = fs::weakly_canonical(o.files_dir, ec);
  }
  if (o.client_queue < 2) throw Error("web: the page queue must hold at least 2 messages");
  // host:port, host an IP address or localhost ([v6] in brackets).
  const std::size_t colon = o.listen.rfind(':');
  if (colon == std::string::npos) throw Error("web: --listen '" + o.listen + "' is not host:port");
  std::string host = o.listen.substr(0, colon);
  const std::string port_text = o.listen.substr(colon + 1);
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') host = host.substr(1, host.size() - 2);
  int port = -1;
  try {
    std::size_t used = 0;
    port = std::stoi(port_text, &used);
    if (used != port_text.size()) port = -1;
  } catch (const std::exception&) {
  }
  if (port < 0 || port > 65535) throw Error("web: --listen '" + o.listen + "': the port is not 0-65535");
  net::ip::address addr;
  if (IsLoopbackName(host)) {
    addr = net::ip::address_v4::loopback();
  } else {
    boost::system::error_code aec;
    addr = net::ip::make_address(host, aec);
    if (aec)
      throw Error("web: --listen '" + o.listen + "': '" + host + "' is not an IP address or localhost");
  }
  loopback = addr.is_loopback();
  if (!loopback && !o.allow_remote) {
    throw Error("web: --listen '" + o.listen +
                "' is not loopback: pass --allow-remote to serve other machines (the gateway has no "
                "authentication; put it behind a proxy with TLS)");
  }
  boost::system::error_code bec;
  acceptor.open(addr.is_v6() ? tcp::v6() : tcp::v4(), bec);
  if (!bec) acceptor.set_option(net::socket_base::reuse_address(true), bec);
  if (!bec) acceptor.bind(tcp::endpoint(addr, static_cast<unsigned short>(port)), bec);
  if (!bec) acceptor.listen(net::socket_base::max_listen_connections, bec);
  if (bec) throw Error("web: cannot listen on '" + o.listen + "': " + bec.message());
  bound = acceptor.local_endpoint();
  const std::string p = std::to_string(bound.port());
  const std::string shown = addr.is_v6() ? "[" + addr.to_string() + "]" : addr.to_string();
  allowed_hosts = {shown + ":" + p};
  if (loopback) {
    for (const char* name : {"localhost", "127.0.0.1", "[::1]"})
      allowed_hosts.push_back(std::string(name) + ":" + p);
  }
  for (const auto& h : allowed_hosts) allowed_origins.push_back("http://" + h);
  for (const auto& extra : o.allowed_origins) allowed_origins.push_back(extra);
  latency.reserve(kLatencyWindow);
}

void WebGateway::Impl::Accept() {
  acceptor.async_accept([this](beast::error_code ec, tcp::socket socket) {
    if (ec) {
      if (ec == net::error::operation_aborted) return;
    } else if (http_sessions >= kMaxHttpSessions) {
      ++st.http_refused;  // too many connections: this one is closed unanswered
    } else {
      std::make_shared<HttpSession>(*this, std::move(socket))->Start();
    }
    Accept();
  });
}

void WebGateway::Impl::Fanout(const std::string& stream, const OutMsg& msg) {
  for (auto it = pages.begin(); it != pages.end();) {
    const auto page = it->second.lock();
    if (!page || (!page->open() && page.use_count() <= 1)) {
      it = pages.erase(it);
      continue;
    }
    if (page->Wants(stream)) page->Send(msg);
    ++it;
  }
}

void WebGateway::Impl::Broadcast(const OutMsg& msg) {
  for (auto& [id, weak] : pages)
    if (auto page = weak.lock()) page->Send(msg);
}

void WebGateway::Impl::Tick() {
  tick.expires_after(std::chrono::seconds(1));
  tick.async_wait([this](beast::error_code ec) {
    if (ec) return;
    const std::int64_t now = NowNs();
    for (auto it = pages.begin(); it != pages.end();) {
      const auto page = it->second.lock();
      if (!page) {
        it = pages.erase(it);
        continue;
      }
      page->Send(
          {std::make_shared<const std::string>(protocol::EncodeViewerGateway(now, page->dropped())), 0});
      ++it;
    }
    Tick();
  });
}

std::string WebGateway::Impl::StatsJson() const {
  const WebGatewayStats s = Snapshot();
  nlohmann::json j = {{"http_requests", s.http_requests},
                      {"http_refused", s.http_refused},
                      {"ws_accepted", s.ws_accepted},
                      {"ws_refused", s.ws_refused},
                      {"ws_open", s.ws_open},
                      {"ws_closed_stalled", s.ws_closed_stalled},
                      {"bad_page_messages", s.bad_page_messages},
                      {"frames_in", s.frames_in},
                      {"bad_frames", s.bad_frames},
                      {"frames_sent", s.frames_sent},
                      {"frames_dropped", s.frames_dropped},
                      {"frames_dropped_server", s.frames_dropped_server},
                      {"model_fetches", s.model_fetches},
                      {"control_failures", s.control_failures},
                      {"daemon_reachable", s.daemon_reachable},
                      {"model_sha256", s.model_sha256},
                      {"send_latency_us",
                       {{"p50", s.send_latency_p50_us},
                        {"p99", s.send_latency_p99_us},
                        {"max", s.send_latency_max_us},
                        {"samples", s.latency_samples}}}};
  return j.dump() + "\n";
}

void WebGateway::Impl::FrameLoop() {
  zmq::context_t ctx(1);
  zmq::socket_t sub(ctx, zmq::socket_type::sub);
  sub.set(zmq::sockopt::linger, 0);
  sub.set(zmq::sockopt::rcvtimeo, 100);
  sub.set(zmq::sockopt::rcvhwm, 100000);
  SecureSocket(sub, o.security);
  sub.connect(o.publish);
  sub.set(zmq::sockopt::subscribe, std::string("frame."));
  while (!stop.load()) {
    zmq::message_t topic, payload;
    if (!sub.recv(topic)) continue;
    if (!topic.more() || !sub.recv(payload)) {
      bad_frames.fetch_add(1);
      while (sub.get(zmq::sockopt::rcvmore)) (void)sub.recv(payload);
      continue;
    }
    if (payload.more()) {  // not a frame of ours: skip the message's other parts
      bad_frames.fetch_add(1);
      zmq::message_t rest;
      while (sub.get(zmq::sockopt::rcvmore) && sub.recv(rest)) {
      }
      continue;
    }
    frames_in.fetch_add(1);
    protocol::FrameMsg f;
    try {
      f = protocol::DecodeFrame(
          std::span<const std::uint8_t>(static_cast<const std::uint8_t*>(payload.data()), payload.size()));
    } catch (const protocol::DecodeError&) {
      bad_frames.fetch_add(1);
      continue;
    }
    OutMsg msg{std::make_shared<const std::string>(static_cast<const char*>(payload.data()), payload.size()),
               std::max<std::int64_t>(1, f.t_publish_ns)};
    bool post = false;
    {
      std::lock_guard lock(inbox_m);
      if (static_cast<std::int64_t>(inbox.size()) >= kMaxServerBacklog) {
        dropped_server.fetch_add(1);
        continue;
      }
      inbox.emplace_back(std::move(f.stream), std::move(msg));
      post = !std::exchange(fanout_posted, true);
    }
    if (post) net::post(ioc, [this] { FanoutNext(); });
  }
}

// One frame a turn. The writes it starts complete by handlers queued behind this one, so they run before
// the next frame is fanned out: a burst from the daemon (it catches up after a stall, or a replay runs
// as fast as it can) passes through the queue of a page that keeps up instead of filling it at once.
void WebGateway::Impl::FanoutNext() {
  std::pair<std::string, OutMsg> next;
  bool more = false;
  {
    std::lock_guard lock(inbox_m);
    next = std::move(inbox.front());
    inbox.pop_front();
    more = !inbox.empty();
    fanout_posted = more;
  }
  Fanout(next.first, next.second);
  if (more) net::post(ioc, [this] { FanoutNext(); });
}

void WebGateway::Impl::ControlLoop() {
  std::string have_sha;
  bool reachable = false;
  while (!stop.load()) {
    try {
      const std::string reply = Request(o.control, protocol::EncodeStatusRequest(), 2.0, o.security);
      const protocol::DaemonStatus status = protocol::DecodeDaemonStatus(protocol::Bytes(reply));
      std::shared_ptr<const std::string> model_bytes;
      if (status.model_sha256 != have_sha) {
        auto bytes = std::make_shared<const std::string>(
            Request(o.control, protocol::EncodeModelRequest(), 5.0, o.security));
        const protocol::ModelInfo info = protocol::DecodeModelReply(protocol::Bytes(*bytes));
        have_sha = info.sha256;
        model_bytes = std::move(bytes);
        model_fetches.fetch_add(1);
      }
      std::vector<protocol::ViewerStream> list;
      for (const auto& s : status.streams) list.push_back({s.stream, s.source, s.labels, s.active});
      auto streams_bytes =
          std::make_shared<const std::string>(protocol::EncodeViewerStreams(list, status.model_sha256));
      reachable = true;
      net::post(ioc, [this, model_bytes, streams_bytes, sha = have_sha] {
        st.daemon_reachable = true;
        st.model_sha256 = sha;
        if (model_bytes) {
          model = model_bytes;
          Broadcast({model, 0});
        }
        streams = streams_bytes;
        Broadcast({streams, 0});
      });
    } catch (const std::exception& e) {
      control_failures.fetch_add(1);
      if (reachable) {
        net::post(ioc, [this] { st.daemon_reachable = false; });
      }
      reachable = false;
    }
    std::unique_lock lock(m);
    cv.wait_for(lock, std::chrono::duration<double>(o.status_interval_s), [this] { return stop.load(); });
  }
}

WebGateway::WebGateway(WebGatewayOptions options) : impl_(std::make_unique<Impl>(std::move(options))) {}

WebGateway::~WebGateway() { Stop(); }

void WebGateway::Start() {
  Impl& g = *impl_;
  if (g.started.exchange(true)) return;
  g.Accept();
  g.Tick();
  g.server = std::thread([&g] { g.ioc.run(); });
  g.frames = std::thread([&g] { g.FrameLoop(); });
  g.control = std::thread([&g] { g.ControlLoop(); });
}

void WebGateway::Stop() {
  Impl& g = *impl_;
  if (!g.started.load() || g.stop.exchange(true)) return;
  {
    std::lock_guard lock(g.m);
    g.cv.notify_all();
  }
  g.frames.join();
  g.control.join();
  g.ioc.stop();
  g.server.join();
}

int WebGateway::port() const { return impl_->bound.port(); }

std::string WebGateway::url() const { return "http://" + impl_->allowed_hosts.front() + "/"; }

WebGatewayStats WebGateway::stats() const {
  Impl& g = *impl_;
  if (!g.started.load() || g.stop.load()) return g.Snapshot();
  std::promise<WebGatewayStats> p;
  auto f = p.get_future();
  net::post(g.ioc, [&g, &p] { p.set_value(g.Snapshot()); });
  return f.get();
}

}  // namespace speechmesh::clients
