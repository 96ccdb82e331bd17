// An HTTP session: files, the stats page, and the upgrade to a WebSocket.
// Part of the gateway's one translation unit: only clients/web_gateway.cc includes this (Boost.Beast is
// compiled once).
#pragma once

#include "clients/web_socket_session.h"

namespace speechmesh::clients::web {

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

}  // namespace speechmesh::clients::web
