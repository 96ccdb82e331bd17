#include "clients/web_gateway.h"

#include "clients/web_gateway_impl.h"
#include "clients/web_http_session.h"
#include "clients/web_socket_session.h"

namespace speechmesh::clients {
namespace {

bool IsLoopbackName(std::string_view host) { return host == "localhost"; }

}  // namespace

using web::HttpSession;
using web::OutMsg;
using web::WsSession;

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
    const std::int64_t now = MonotonicNs();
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
