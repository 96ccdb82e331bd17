// What a request target names: a viewer file, a served file, or nothing (RouteWebTarget).
#include <filesystem>
#include <string>
#include <string_view>

#include "clients/web_gateway.h"

#ifndef SPEECHMESH_VIEWER_DIR
#define SPEECHMESH_VIEWER_DIR "clients/viewer"
#endif

namespace speechmesh::clients {
namespace {

namespace fs = std::filesystem;

constexpr std::size_t kMaxTarget = 1024;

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

}  // namespace speechmesh::clients
