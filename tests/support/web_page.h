// A page, as a program: a WebSocket client of `speechmesh web` (Boost.Beast, synchronous, header-only),
// with a receive timeout and optionally a tiny receive buffer (to play a stalled browser). The tests and
// the gateway benchmark use it; a script could too.
#pragma once

#include <sys/socket.h>
#include <sys/time.h>

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <chrono>
#include <string>
#include <vector>

#include "clients/web_gateway.h"
#include "protocol/messages.h"

namespace speechmesh::clients {

namespace web {
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
}  // namespace web

inline void ReceiveTimeout(int fd, int seconds) {
  timeval tv{seconds, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
}

// A page: a WebSocket client of the gateway.
class WebPage {
  using tcp = web::tcp;

 public:
  explicit WebPage(int port, const std::string& origin = "", int receive_buffer = 0) : ws_(ioc_) {
    tcp::socket& s = ws_.next_layer();
    s.open(tcp::v4());
    if (receive_buffer > 0) s.set_option(web::net::socket_base::receive_buffer_size(receive_buffer));
    s.connect({web::net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)});
    ReceiveTimeout(s.native_handle(), 15);
    ws_.set_option(web::websocket::stream_base::decorator([origin](web::websocket::request_type& r) {
      if (!origin.empty()) r.set(web::http::field::origin, origin);
    }));
    ws_.handshake(response_, "127.0.0.1:" + std::to_string(port), "/ws", ec_);
    ws_.binary(true);
  }
  bool open() const { return !ec_; }
  std::string error() const { return ec_.message(); }
  void Send(const std::string& bytes) { ws_.write(web::net::buffer(bytes)); }
  void Subscribe(std::vector<std::string> streams) {
    protocol::ViewerSubscribe s;
    for (auto& n : streams) {
      if (n == "*") {
        s.all = true;
      } else {
        s.streams.push_back(n);
      }
    }
    Send(protocol::EncodeViewerSubscribe(s));
  }
  // The next message; "" when the connection ended or nothing came within the receive timeout.
  std::string Read() {
    web::beast::flat_buffer b;
    boost::system::error_code ec;
    ws_.read(b, ec);
    if (ec) return {};
    return web::beast::buffers_to_string(b.data());
  }
  // Messages until one of `type` (returned), the end or 15 s ("").
  std::string ReadType(const std::string& type) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(15);
    while (std::chrono::steady_clock::now() < deadline) {
      const std::string m = Read();
      if (m.empty() || protocol::DecodeReplyHeader(protocol::Bytes(m)).type == type) return m;
    }
    return {};
  }

 private:
  web::net::io_context ioc_;
  web::websocket::stream<tcp::socket> ws_;
  web::websocket::response_type response_;
  boost::system::error_code ec_;
};

inline std::string GatewayOrigin(const WebGateway& g) {
  return "http://127.0.0.1:" + std::to_string(g.port());
}

}  // namespace speechmesh::clients
