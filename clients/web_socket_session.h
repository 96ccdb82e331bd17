// A page's WebSocket session.
// Part of the gateway's one translation unit: only clients/web_gateway.cc includes this (Boost.Beast is
// compiled once).
#pragma once

#include "clients/web_gateway_impl.h"

namespace speechmesh::clients::web {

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
    const std::int64_t now = MonotonicNs();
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
    ws_.async_write(net::buffer(*inflight_.bytes), [self = shared_from_this()](beast::error_code ec,
                                                                               std::size_t) {
      if (ec) {
        self->writing_ = false;
        self->Close();
        return;
      }
      if (self->inflight_.t_publish_ns > 0) {
        ++self->g_.st.frames_sent;
        self->g_.RecordLatency(static_cast<double>(MonotonicNs() - self->inflight_.t_publish_ns) / 1000.0);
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

}  // namespace speechmesh::clients::web
