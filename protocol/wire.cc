#include "protocol/wire.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "core/base/error.h"

namespace speechmesh::protocol {
namespace wire {
namespace {

// Bounds on what one message may hold: no array, map or string beyond these is even built
// (and none may claim more elements than the message has bytes).
msgpack::unpack_limit Limits(std::size_t size) {
  const auto n = static_cast<std::size_t>(std::min<std::size_t>(size, 1u << 26));
  return msgpack::unpack_limit(/*array=*/std::min<std::size_t>(n, 1u << 20), /*map=*/64,
                               /*str=*/std::min<std::size_t>(n, 1u << 16), /*bin=*/n, /*ext=*/0, /*depth=*/8);
}

}  // namespace

msgpack::object_handle Parse(std::span<const std::uint8_t> bytes, const char* what) {
  if (bytes.empty()) throw DecodeError(ErrorKind::kMalformed, std::string(what) + ": empty message");
  std::size_t off = 0;
  bool referenced = false;
  msgpack::object_handle h;
  try {
    h = msgpack::unpack(reinterpret_cast<const char*>(bytes.data()), bytes.size(), off, referenced, nullptr,
                        nullptr, Limits(bytes.size()));
  } catch (const msgpack::size_overflow& e) {
    throw DecodeError(ErrorKind::kOversized, std::string(what) + ": a field is too large (" + e.what() + ")");
  } catch (const std::exception& e) {
    throw DecodeError(ErrorKind::kMalformed, std::string(what) + ": not msgpack (" + e.what() + ")");
  }
  if (off != bytes.size()) {
    throw DecodeError(ErrorKind::kMalformed, std::string(what) + ": " + std::to_string(bytes.size() - off) +
                                                 " bytes after the message");
  }
  if (h.get().type != msgpack::type::MAP) {
    throw DecodeError(ErrorKind::kMalformed, std::string(what) + ": not a map");
  }
  return h;
}

std::string Header(const Reader& r, const char* what, bool version_optional) {
  if (r.Has("v") || !version_optional) {
    const std::int64_t v = r.Int("v");
    if (v != kVersion) {
      throw DecodeError(ErrorKind::kVersion, std::string(what) + ": protocol version " + std::to_string(v) +
                                                 " (this daemon speaks 1)");
    }
  }
  return r.Str("type");
}

std::string StreamField(const Reader& r, const char* what) {
  std::string s = r.Str("stream");
  if (!ValidStreamId(s)) {
    throw DecodeError(ErrorKind::kInvalid,
                      std::string(what) + ": 'stream' must be 1-64 characters of A-Z a-z 0-9 _ . - (got " +
                          std::to_string(s.size()) + " characters)");
  }
  return s;
}

double FiniteTime(const Reader& r, const char* key, const char* what) {
  const double t = r.Num(key);
  if (!std::isfinite(t) || t < 0.0 || t > 1e7) {
    throw DecodeError(ErrorKind::kInvalid,
                      std::string(what) + ": '" + key + "' must be a time in seconds >= 0");
  }
  return t;
}

}  // namespace wire

std::string_view ErrorKindName(ErrorKind kind) {
  switch (kind) {
    case ErrorKind::kMalformed:
      return "malformed";
    case ErrorKind::kVersion:
      return "version";
    case ErrorKind::kUnknownType:
      return "unknown-type";
    case ErrorKind::kOversized:
      return "oversized";
    case ErrorKind::kInvalid:
      return "invalid";
  }
  return "?";
}

bool ValidStreamId(std::string_view id) {
  if (id.empty() || id.size() > kMaxStreamIdLength) return false;
  for (char c : id) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' ||
                    c == '.' || c == '-';
    if (!ok) return false;
  }
  return true;
}

void MsgBuffer::write(const char* data, std::size_t n) {
  if (n == 0) return;
  if (size_ + n > buf_.size()) buf_.resize(std::max(2 * buf_.size(), size_ + n));
  std::memcpy(buf_.data() + size_, data, n);
  size_ += n;
}

}  // namespace speechmesh::protocol
