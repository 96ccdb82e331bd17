#include "proxy/proxy.h"

#include <zmq.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <optional>

#include "clients/clients.h"
#include "core/base/error.h"
#include "daemon/config.h"
#include "daemon/control_router.h"
#include "daemon/log.h"
#include "daemon/stream.h"
#include "platform/thread_name.h"

namespace speechmesh::daemon {
namespace {

// FNV-1a, then SplitMix64's finaliser: neighbouring names ("d0#1", "d0#2") land far apart on the ring.
std::uint64_t Hash(std::string_view s) {
  std::uint64_t h = 1469598103934665603ull;
  for (const unsigned char c : s) {
    h ^= c;
    h *= 1099511628211ull;
  }
  h ^= h >> 30;
  h *= 0xbf58476d1ce4e5b9ull;
  h ^= h >> 27;
  h *= 0x94d049bb133111ebull;
  h ^= h >> 31;
  return h;
}

}  // namespace

ProxyBackend ParseBackend(std::string_view text) {
  std::vector<std::string> parts;
  for (std::size_t from = 0;;) {
    const std::size_t comma = text.find(',', from);
    parts.emplace_back(text.substr(from, comma == std::string_view::npos ? comma : comma - from));
    if (comma == std::string_view::npos) break;
    from = comma + 1;
  }
  if (parts.size() != 3 && parts.size() != 4) {
    throw Error("--daemon '" + std::string(text) +
                "': PUBLISH,INGEST,CONTROL[,SERVER_KEY] expected (e.g. "
                "tcp://10.0.0.2:5570,tcp://10.0.0.2:5571,tcp://10.0.0.2:5572)");
  }
  for (int i = 0; i < 3; ++i) {
    if (parts[static_cast<std::size_t>(i)].find("://") == std::string::npos) {
      throw Error("--daemon '" + std::string(text) + "': '" + parts[static_cast<std::size_t>(i)] +
                  "' is not a ZeroMQ endpoint");
    }
  }
  if (parts.size() == 4 && parts[3].size() != 40) {
    throw Error("--daemon '" + std::string(text) + "': a Z85 CURVE public key has 40 characters, this one " +
                std::to_string(parts[3].size()));
  }
  return {parts[0], parts[1], parts[2], parts.size() == 4 ? parts[3] : std::string()};
}

HashRing::HashRing(const std::vector<std::string>& nodes, int replicas) : nodes_(nodes.size()) {
  points_.reserve(nodes.size() * static_cast<std::size_t>(replicas));
  for (std::size_t n = 0; n < nodes.size(); ++n) {
    for (int r = 0; r < replicas; ++r)
      points_.emplace_back(Hash(nodes[n] + "#" + std::to_string(r)), static_cast<int>(n));
  }
  std::sort(points_.begin(), points_.end());
}

int HashRing::Owner(std::string_view key, const std::vector<bool>& up) const {
  if (points_.empty()) return -1;
  const std::uint64_t h = Hash(key);
  auto it = std::lower_bound(points_.begin(), points_.end(), std::make_pair(h, -1));
  for (std::size_t k = 0; k < points_.size(); ++k, ++it) {
    if (it == points_.end()) it = points_.begin();
    const int node = it->second;
    if (static_cast<std::size_t>(node) < up.size() && up[static_cast<std::size_t>(node)]) return node;
  }
  return -1;
}

protocol::DaemonStatus MergeStatus(const std::vector<std::optional<protocol::DaemonStatus>>& replies,
                                   const protocol::DaemonStatus& own) {
  protocol::DaemonStatus s = own;
  s.daemons = static_cast<std::int64_t>(replies.size());
  s.daemons_up = 0;
  bool first = true;
  for (const auto& r : replies) {
    if (!r) continue;
    ++s.daemons_up;
    if (first) {
      s.model_sha256 = r->model_sha256;
      first = false;
    } else if (s.model_sha256 != r->model_sha256) {
      s.model_sha256 = "mixed";
    }
    s.protocol_errors += r->protocol_errors;
    s.reloads += r->reloads;
    s.reload_failures += r->reload_failures;
    s.streams_refused += r->streams_refused;
    s.capacity += r->capacity;
    s.capacity_estimate += r->capacity_estimate;
    s.streams_shed += r->streams_shed;
    if (s.daemons_up == 1) {
      s.admission = r->admission;
    } else if (r->admission != s.admission) {
      s.admission = "mixed";
    }
    s.spare_streams += r->spare_streams;
    s.frame_cost_us = std::max(s.frame_cost_us, r->frame_cost_us);
    s.inference_load.insert(s.inference_load.end(), r->inference_load.begin(), r->inference_load.end());
    s.streams.insert(s.streams.end(), r->streams.begin(), r->streams.end());
  }
  return s;
}

Proxy::Proxy(ProxyOptions options)
    : o_(std::move(options)),
      ctx_(1),
      xsub_(ctx_, zmq::socket_type::xsub),
      xpub_(ctx_, zmq::socket_type::xpub),
      steer_(ctx_, zmq::socket_type::pair),
      steer_peer_(ctx_, zmq::socket_type::pair),
      pull_(ctx_, zmq::socket_type::pull),
      router_(ctx_, zmq::socket_type::router),
      notices_(ctx_, zmq::socket_type::pub),
      ring_([&] {
        std::vector<std::string> names;
        for (const ProxyBackend& b : o_.daemons) names.push_back(b.ingest);
        return names;
      }()) {
  if (o_.daemons.empty()) throw Error("proxy: no daemon (--daemon PUBLISH,INGEST,CONTROL, once per daemon)");
  if (!o_.curve_secret_key.empty() && o_.curve_secret_key.size() != 40) {
    throw Error("proxy: a Z85 CURVE secret key has 40 characters, this one " +
                std::to_string(o_.curve_secret_key.size()));
  }
  for (const std::string* e : {&o_.publish, &o_.ingest, &o_.control}) {
    if (IsLoopbackEndpoint(*e) || !o_.curve_secret_key.empty() || o_.allow_insecure_remote) continue;
    throw Error("proxy: '" + *e +
                "' is not a loopback address: give --curve-secret-file (CURVE encryption) or "
                "--allow-insecure-remote");
  }
  // Each daemon's CURVE key (its own, or the shared one): all of them CURVE, or none.
  for (ProxyBackend& b : o_.daemons) {
    if (b.server_key.empty()) b.server_key = o_.server_key;
    if (b.server_key.empty() != o_.daemons.front().server_key.empty()) {
      throw Error("proxy: some daemons have a CURVE key and some not: give every daemon one, or none");
    }
  }
  auto key_of = [](const ProxyBackend& b) { return clients::Security{b.server_key}; };
  auto serve = [&](zmq::socket_t& s, int max_bytes) {
    s.set(zmq::sockopt::linger, o_.linger_ms);
    if (max_bytes > 0) s.set(zmq::sockopt::maxmsgsize, static_cast<std::int64_t>(max_bytes));
    if (!o_.curve_secret_key.empty()) {
      s.set(zmq::sockopt::curve_server, 1);
      s.set(zmq::sockopt::curve_secretkey, o_.curve_secret_key);
    }
  };
  serve(xpub_, 0);
  xpub_.set(zmq::sockopt::sndhwm, o_.publish_hwm);
  serve(pull_, o_.max_message_bytes);
  serve(router_, o_.max_message_bytes);
  xsub_.set(zmq::sockopt::linger, 0);
  xsub_.set(zmq::sockopt::rcvhwm, o_.publish_hwm);
  const std::pair<zmq::socket_t*, const std::string*> binds[] = {
      {&xpub_, &o_.publish}, {&pull_, &o_.ingest}, {&router_, &o_.control}};
  for (const auto& [sock, ep] : binds) {
    try {
      sock->bind(*ep);
    } catch (const zmq::error_t& e) {
      throw Error("proxy: cannot bind '" + *ep + "': " + e.what());
    }
  }
  steer_.bind("inproc://speechmesh-proxy-steer");
  steer_peer_.connect("inproc://speechmesh-proxy-steer");
  // The proxy's own refusals join the daemons' messages in xsub_ (connected before any daemon's CURVE
  // settings are made on it).
  notices_.set(zmq::sockopt::linger, 0);
  notices_.bind("inproc://speechmesh-proxy-notices");
  xsub_.connect("inproc://speechmesh-proxy-notices");
  up_.assign(o_.daemons.size(), false);
  up_shared_ = std::make_unique<std::atomic<bool>[]>(o_.daemons.size());
  for (std::size_t i = 0; i < o_.daemons.size(); ++i) {
    const ProxyBackend& b = o_.daemons[i];
    try {
      // CURVE is set per socket and taken by each connect: the key of this daemon for this connection.
      clients::SecureSocket(xsub_, key_of(b));
      xsub_.connect(b.publish);
      pushes_.emplace_back(ctx_, zmq::socket_type::push);
      zmq::socket_t& push = pushes_.back();
      push.set(zmq::sockopt::linger, o_.linger_ms);
      // Messages go only to a daemon whose connection is up: a dead one's send fails at once.
      push.set(zmq::sockopt::immediate, 1);
      push.set(zmq::sockopt::reconnect_ivl, 100);
      push.set(zmq::sockopt::reconnect_ivl_max, 1000);
      clients::SecureSocket(push, key_of(b));
      // Connection up and down, read by the ingest thread.
      const std::string mon = "inproc://speechmesh-proxy-monitor-" + std::to_string(i);
      if (zmq_socket_monitor(push.handle(), mon.c_str(), ZMQ_EVENT_CONNECTED | ZMQ_EVENT_DISCONNECTED) != 0)
        throw zmq::error_t();
      monitors_.emplace_back(ctx_, zmq::socket_type::pair);
      monitors_.back().connect(mon);
      push.connect(b.ingest);
    } catch (const zmq::error_t& e) {
      throw Error("proxy: daemon " + std::to_string(i) + " ('" + b.ingest + "'): " + e.what());
    }
  }
  start_ns_ = MonotonicNs();
}

Proxy::~Proxy() {
  if (started_) {
    Stop();
  }
}

void Proxy::Start() {
  if (started_) return;
  started_ = true;
  frames_thread_ = std::thread([this] {
    NameThisThread("smp-frames");
    // Frames down, subscriptions up, until TERMINATE arrives on the steering socket.
    zmq::proxy_steerable(zmq::socket_ref(xsub_), zmq::socket_ref(xpub_), zmq::socket_ref(),
                         zmq::socket_ref(steer_));
  });
  ingest_thread_ = std::thread([this] {
    NameThisThread("smp-ingest");
    IngestLoop();
  });
  control_thread_ = std::thread([this] {
    NameThisThread("smp-control");
    ControlLoop();
  });
}

void Proxy::Stop() {
  if (!started_ || stopped_) return;
  stopped_ = true;
  stop_.store(true);
  if (ingest_thread_.joinable()) ingest_thread_.join();
  if (control_thread_.joinable()) control_thread_.join();
  static const char kTerminate[] = "TERMINATE";
  steer_peer_.send(zmq::buffer(kTerminate, sizeof kTerminate - 1), zmq::send_flags::none);
  if (frames_thread_.joinable()) frames_thread_.join();
  for (std::size_t i = 0; i < pushes_.size(); ++i) zmq_socket_monitor(pushes_[i].handle(), nullptr, 0);
  for (zmq::socket_t& m : monitors_) m.close();
  for (zmq::socket_t& p : pushes_) p.close();
  for (zmq::socket_t* s : {&xsub_, &xpub_, &steer_, &steer_peer_, &pull_, &router_, &notices_}) s->close();
}

ProxyStats Proxy::stats() const {
  ProxyStats s;
  s.messages = messages_.load();
  s.forwarded = forwarded_.load();
  s.moves = moves_.load();
  s.dropped = dropped_.load();
  s.protocol_errors = protocol_errors_.load();
  s.refused = refused_.load();
  s.streams = streams_.load();
  for (std::size_t i = 0; i < o_.daemons.size(); ++i) s.up.push_back(up_shared_[i].load());
  return s;
}

// A monitor event is two frames: 6 bytes (uint16 event, uint32 value) and the endpoint.
void Proxy::ReadMonitor(std::size_t i) {
  zmq::message_t ev, addr;
  while (monitors_[i].recv(ev, zmq::recv_flags::dontwait)) {
    if (ev.more()) (void)monitors_[i].recv(addr, zmq::recv_flags::dontwait);
    if (ev.size() < 2) continue;
    std::uint16_t event = 0;
    std::memcpy(&event, ev.data(), sizeof event);
    const bool now = event == ZMQ_EVENT_CONNECTED ? true : event == ZMQ_EVENT_DISCONNECTED ? false : up_[i];
    if (now != up_[i]) {
      spdlog::info("proxy: daemon {} ({}) is {}", i, o_.daemons[i].ingest, now ? "up" : "DOWN");
    }
    up_[i] = now;
    up_shared_[i].store(now);
  }
}

bool Proxy::SendTo(int daemon, zmq::message_t& m) {
  zmq::socket_t& push = pushes_[static_cast<std::size_t>(daemon)];
  if (push.send(m, zmq::send_flags::dontwait)) return true;
  // Full (back-pressure from the daemon) or just disconnected: wait for room up to block_ms.
  zmq::pollitem_t item{static_cast<void*>(push), 0, ZMQ_POLLOUT, 0};
  zmq::poll(&item, 1, std::chrono::milliseconds(o_.block_ms));
  return (item.revents & ZMQ_POLLOUT) != 0 && push.send(m, zmq::send_flags::dontwait);
}

void Proxy::Handle(zmq::message_t& m) {
  messages_.fetch_add(1, std::memory_order_relaxed);
  protocol::IngestMsg msg;
  try {
    msg = protocol::DecodeIngest({static_cast<const std::uint8_t*>(m.data()), m.size()},
                                 static_cast<std::size_t>(o_.max_chunk_samples));
  } catch (const protocol::DecodeError& e) {
    protocol_errors_.fetch_add(1, std::memory_order_relaxed);
    log_.Warn(std::string("proxy: ingest: ") + std::string(protocol::ErrorKindName(e.kind())) + ": " +
              e.what());
    return;
  }
  const std::string& id = std::visit([](const auto& x) -> const std::string& { return x.stream; }, msg);
  auto it = routes_.find(id);
  if (it == routes_.end()) {
    if (routes_.size() >= static_cast<std::size_t>(o_.max_streams)) {
      refused_.fetch_add(1, std::memory_order_relaxed);
      const std::string reason =
          "the proxy has " + std::to_string(o_.max_streams) + " live streams (its --max-streams)";
      // Logged, and its producer told, at the first refused message and then at most once a second.
      const std::int64_t now = MonotonicNs();
      if (told_.size() >= 65536) told_.clear();
      const auto [t, fresh] = told_.try_emplace(id, now);
      if (fresh || now - t->second >= 1000000000) {
        t->second = now;
        log_.Warn("proxy: stream '" + id + "' refused: " + reason);
        const std::string topic = protocol::RefusedTopic(id);
        const std::span<const char> body = protocol::EncodeRefused(id, reason, &notice_buf_);
        if (!notices_.send(zmq::buffer(topic), zmq::send_flags::sndmore | zmq::send_flags::dontwait) ||
            !notices_.send(zmq::buffer(body.data(), body.size()), zmq::send_flags::dontwait)) {
          log_.Warn("proxy: stream '" + id + "': its refusal could not be published");
        }
      }
      return;
    }
    told_.erase(id);
    it = routes_.emplace(id, Route{}).first;
    streams_.store(static_cast<std::int64_t>(routes_.size()), std::memory_order_relaxed);
  }
  Route& r = it->second;
  // Its daemon while that is up, else its owner among those up; told the stream's media time on a move.
  auto assign = [&]() -> int {
    int target = r.daemon;
    if (target < 0 || !up_[static_cast<std::size_t>(target)]) target = ring_.Owner(id, up_);
    if (target < 0 || target == r.daemon) return target;
    if (r.daemon >= 0) {
      moves_.fetch_add(1, std::memory_order_relaxed);
      spdlog::warn("proxy: stream '{}' moves from daemon {} to daemon {} at {:.2f} s", id, r.daemon, target,
                   r.media_s);
    }
    r.daemon = target;
    if (r.media_s > 0.0) {
      // An empty audio chunk with `t0`: the new daemon starts the stream at its media time.
      const std::string origin = protocol::EncodeAudio(id, r.rate, std::max<std::int64_t>(0, r.last_seq),
                                                       std::span<const std::int16_t>(), r.media_s);
      zmq::message_t om(origin.data(), origin.size());
      (void)SendTo(target, om);
    }
    return target;
  };
  int target = assign();
  zmq::message_t copy;
  copy.copy(m);
  bool sent = target >= 0 && SendTo(target, copy);
  if (!sent && target >= 0) {
    // Not taken within block_ms: if its connection has just dropped, once more on the next daemon up.
    ReadMonitor(static_cast<std::size_t>(target));
    if (!up_[static_cast<std::size_t>(target)] && (target = assign()) >= 0) sent = SendTo(target, m);
  }
  // The stream's media time runs on whether or not this chunk got through (its producer's clock does).
  if (const auto* a = std::get_if<protocol::AudioMsg>(&msg)) {
    r.last_seq = a->seq;
    r.rate = a->sample_rate;
    r.media_s += static_cast<double>(a->pcm.size()) / a->sample_rate;
  } else if (std::holds_alternative<protocol::EndMsg>(msg)) {
    routes_.erase(it);  // a later message starts the stream again, from 0, on its ring owner
    streams_.store(static_cast<std::int64_t>(routes_.size()), std::memory_order_relaxed);
  }
  if (!sent) {
    dropped_.fetch_add(1, std::memory_order_relaxed);
    log_.Warn("proxy: stream '" + id + "': " +
              (target < 0 ? std::string("no daemon is up")
                          : "daemon " + std::to_string(target) + " took nothing for " +
                                std::to_string(o_.block_ms) + " ms") +
              ": message dropped");
    return;
  }
  forwarded_.fetch_add(1, std::memory_order_relaxed);
}

void Proxy::IngestLoop() {
  std::vector<zmq::pollitem_t> items;
  items.push_back({static_cast<void*>(pull_), 0, ZMQ_POLLIN, 0});
  for (zmq::socket_t& m : monitors_) items.push_back({static_cast<void*>(m), 0, ZMQ_POLLIN, 0});
  zmq::message_t m;
  while (!stop_.load()) {
    zmq::poll(items.data(), items.size(), std::chrono::milliseconds(50));
    for (std::size_t i = 0; i < monitors_.size(); ++i) {
      if (items[i + 1].revents & ZMQ_POLLIN) ReadMonitor(i);
    }
    if (!(items[0].revents & ZMQ_POLLIN)) continue;
    for (int n = 0; n < 256 && pull_.recv(m, zmq::recv_flags::dontwait); ++n) {
      if (m.more()) {
        protocol_errors_.fetch_add(1, std::memory_order_relaxed);
        log_.Warn("proxy: ingest: a multi-part message (the protocol sends one part): dropped");
        while (m.more() && pull_.recv(m, zmq::recv_flags::dontwait)) {
        }
        continue;
      }
      Handle(m);
    }
  }
}

std::string Proxy::HandleControl(std::span<const std::uint8_t> bytes) {
  protocol::ControlRequest req;
  try {
    req = protocol::DecodeControl(bytes);
  } catch (const protocol::DecodeError& e) {
    protocol_errors_.fetch_add(1, std::memory_order_relaxed);
    return protocol::EncodeError(e.what());
  }
  if (std::holds_alternative<protocol::SayRequest>(req)) {
    return protocol::EncodeError("say: the proxy routes network streams; send say to a daemon's control");
  }
  const bool status = std::holds_alternative<protocol::StatusRequest>(req);
  const std::string request = status ? protocol::EncodeStatusRequest() : protocol::EncodeModelRequest();
  // Every daemon at once, each on a fresh REQ socket (a late reply is left behind with it).
  std::vector<zmq::socket_t> reqs;
  std::vector<zmq::pollitem_t> items;
  for (const ProxyBackend& b : o_.daemons) {
    reqs.emplace_back(ctx_, zmq::socket_type::req);
    reqs.back().set(zmq::sockopt::linger, 0);
    clients::SecureSocket(reqs.back(), clients::Security{b.server_key});
    reqs.back().connect(b.control);
    (void)reqs.back().send(zmq::buffer(request), zmq::send_flags::dontwait);
  }
  for (zmq::socket_t& r : reqs) items.push_back({static_cast<void*>(r), 0, ZMQ_POLLIN, 0});
  std::vector<std::optional<std::string>> replies(reqs.size());
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(o_.status_timeout_ms);
  std::size_t got = 0;
  while (got < reqs.size()) {
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) break;
    for (auto& it : items) it.revents = 0;
    zmq::poll(items.data(), items.size(), left);
    for (std::size_t i = 0; i < reqs.size(); ++i) {
      zmq::message_t reply;
      if (replies[i] || !(items[i].revents & ZMQ_POLLIN) || !reqs[i].recv(reply, zmq::recv_flags::dontwait))
        continue;
      replies[i] = reply.to_string();
      ++got;
      if (!status) return *replies[i];  // the model: the first daemon that answers
    }
  }
  if (!status) return protocol::EncodeError("model: no daemon answered within the proxy's status timeout");
  std::vector<std::optional<protocol::DaemonStatus>> statuses(reqs.size());
  for (std::size_t i = 0; i < reqs.size(); ++i) {
    if (!replies[i]) continue;
    try {
      statuses[i] = protocol::DecodeDaemonStatus(protocol::Bytes(*replies[i]));
    } catch (const protocol::DecodeError& e) {
      log_.Warn("proxy: daemon " + std::to_string(i) + "'s status: " + e.what());
    }
  }
  protocol::DaemonStatus own;
  own.version = std::string("proxy ") + SPEECHMESH_VERSION;
  own.uptime_s = static_cast<double>(MonotonicNs() - start_ns_) / 1e9;
  own.protocol_errors = protocol_errors_.load();
  own.streams_refused = refused_.load();
  return protocol::EncodeDaemonStatus(MergeStatus(statuses, own));
}

void Proxy::ControlLoop() {
  ServeRequests(
      router_, stop_, [this](std::span<const std::uint8_t> body) { return HandleControl(body); },
      [this](const std::string& what) {
        protocol_errors_.fetch_add(1, std::memory_order_relaxed);
        log_.Warn("proxy: control: " + what + ": dropped");
      });
}

}  // namespace speechmesh::daemon
