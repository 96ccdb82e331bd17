// Fuzz target: what a browser sends `speechmesh web`. The same bytes as a page's WebSocket message
// (protocol::DecodeViewerRequest: a DecodeError is the answer to bad input) and as an HTTP request read the
// way the gateway reads one (Boost.Beast, a header of at most 8 KiB and no body: a beast::error_code is the
// answer); the target of a request that parses, and the raw bytes taken as a target, are routed as the
// gateway routes them. A route to a file must stay lexically inside its root and have a content type, /ws
// and /stats are exactly those paths, and /files/ is served only with a files folder. Anything else (a
// crash, a sanitizer report, another exception, a broken property) is a finding: it aborts.
#include <algorithm>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket/rfc6455.hpp>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>

#include "clients/web_gateway.h"
#include "protocol/messages.h"

namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace fs = std::filesystem;
using speechmesh::clients::RouteWebTarget;
using speechmesh::clients::WebRoute;

[[noreturn]] void Violated(const char* what, std::string_view target, const WebRoute& r) {
  std::fprintf(stderr, "fuzz_web: %s: target '%.*s' -> file '%s' under root '%s'\n", what,
               static_cast<int>(std::min<std::size_t>(target.size(), 300)), target.data(), r.file.c_str(),
               r.root.c_str());
  std::abort();
}

// Whether `path` is `root` followed by at least one more segment, none of them "." or ".." (lexically:
// nothing on disk is looked at).
bool LexicallyInside(const fs::path& path, const fs::path& root) {
  if (root.empty() || !root.is_absolute()) return false;
  auto p = path.begin();
  for (auto q = root.begin(); q != root.end(); ++q, ++p) {
    if (p == path.end() || *p != *q) return false;
  }
  if (p == path.end()) return false;  // the root itself is no file
  for (; p != path.end(); ++p) {
    if (p->empty() || *p == "." || *p == "..") return false;
  }
  return path.string().starts_with(root.string() + "/");
}

void CheckRoute(std::string_view target, const fs::path& viewer, const fs::path& files) {
  const WebRoute r = RouteWebTarget(target, viewer, files);
  const std::string_view path = target.substr(0, target.find_first_of("?#"));
  if (target.size() > 1024 && r.kind != WebRoute::kBadRequest)
    Violated("a target over 1,024 routed", target, r);
  if (r.kind == WebRoute::kWebSocket && path != "/ws") Violated("a WebSocket at another path", target, r);
  if (r.kind == WebRoute::kStats && path != "/stats") Violated("/stats at another path", target, r);
  if (r.kind != WebRoute::kFile) return;
  if (r.content_type.empty()) Violated("a file without a content type", target, r);
  // The root is the viewer's folder (or a package in it) or the files folder, and the file is inside it.
  const bool in_viewer = r.root == viewer || LexicallyInside(r.root, viewer);
  const bool in_files = !files.empty() && r.root == files;
  if (!in_viewer && !in_files) Violated("a root that is neither the viewer's nor the files'", target, r);
  if (!LexicallyInside(r.file, r.root)) Violated("a file outside its root", target, r);
  if (in_files && !path.starts_with("/files/"))
    Violated("the files folder served outside /files/", target, r);
}

void CheckTarget(std::string_view target) {
  CheckRoute(target, "/srv/viewer", "/srv/files");
  CheckRoute(target, "/srv/viewer", "");  // no --files: nothing under /files/
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::span<const std::uint8_t> bytes(data, size);
  // (a) A page's message.
  try {
    speechmesh::protocol::DecodeViewerRequest(bytes);
  } catch (const speechmesh::protocol::DecodeError&) {
  }
  // (b) An HTTP request, parsed as the gateway's sessions parse one.
  http::request_parser<http::empty_body> parser;
  parser.header_limit(8192);
  parser.body_limit(0);
  beast::error_code ec;
  std::size_t used = 0;
  while (!ec && !parser.is_done() && used < size) {
    const std::size_t n = parser.put(boost::asio::const_buffer(data + used, size - used), ec);
    used += n;
    if (ec == http::error::need_more) {
      ec = {};
      break;  // all the bytes are in: the stream ends here
    }
    if (n == 0 && !ec) break;
  }
  if (!ec && !parser.is_done()) parser.put_eof(ec);
  if (!ec && parser.is_done()) {
    const http::request<http::empty_body>& req = parser.get();
    CheckTarget(std::string_view(req.target().data(), req.target().size()));
    (void)beast::websocket::is_upgrade(req);
    (void)req[http::field::host];
    (void)req[http::field::origin];
  }
  // (c) The bytes themselves as a target.
  CheckTarget(std::string_view(reinterpret_cast<const char*>(data), size));
  return 0;
}
