// What the message families share (protocol/ only; users include protocol/messages.h): parsing with
// bounds, the header, and field tables.
//
// A message's field table lists each key once, with how it is packed, how it is read, whether it is sent
// (optional fields are left out when unset) and whether a reader may do without it. The packer and the
// reader both walk the same table, so a map's size is never counted by hand. Tables are tuples of
// generic lambdas: one table serves a borrowed shape for packing (string_view, span) and an owning one
// for reading (string, vector).
#pragma once

#include <cstdint>
#include <msgpack.hpp>
#include <span>
#include <string>
#include <string_view>
#include <tuple>
#include <utility>

#include "core/base/msgpack_map.h"
#include "protocol/messages.h"

namespace speechmesh::protocol::wire {

using msgpack_map::Bin;
using msgpack_map::Key;
using msgpack_map::Reader;

// The message as a msgpack map, checked against bounds on every size (throws DecodeError).
msgpack::object_handle Parse(std::span<const std::uint8_t> bytes, const char* what);
// Checks "v" (`version_optional`: requests may leave it out) and returns "type".
std::string Header(const Reader& r, const char* what, bool version_optional);
// "stream", checked to be a valid stream id.
std::string StreamField(const Reader& r, const char* what);
// A time in seconds, finite and in [0, 1e7].
double FiniteTime(const Reader& r, const char* key, const char* what);

// Runs a decoder, turning any error that is not a DecodeError into a malformed-message one.
template <typename F>
auto Guard(F&& f) {
  try {
    return f();
  } catch (const DecodeError&) {
    throw;
  } catch (const std::exception& e) {
    throw DecodeError(ErrorKind::kMalformed, std::string(e.what()));
  }
}

struct Always {
  template <typename M>
  constexpr bool operator()(const M&) const {
    return true;
  }
};

// pack(packer, message) writes the value; read(reader, key, message) reads it; sent(message) says whether
// the packer writes it; `optional`: a reader accepts a message without it.
template <typename P, typename R, typename S>
struct Field {
  const char* key;
  P pack;
  R read;
  S sent;
  bool optional;
};

// Always sent, always read.
template <typename P, typename R>
constexpr auto Required(const char* key, P pack, R read) {
  return Field<P, R, Always>{key, pack, read, Always{}, false};
}
// Always sent; read when present (peers older than the field leave it out).
template <typename P, typename R>
constexpr auto Optional(const char* key, P pack, R read) {
  return Field<P, R, Always>{key, pack, read, Always{}, true};
}
// Sent when sent(message) holds; read when present.
template <typename S, typename P, typename R>
constexpr auto When(const char* key, S sent, P pack, R read) {
  return Field<P, R, S>{key, pack, read, sent, true};
}

inline void PackValue(auto& p, std::string_view v) { Key(p, v); }
inline void PackValue(auto& p, const std::string& v) { Key(p, v); }
inline void PackValue(auto& p, std::int64_t v) { p.pack(v); }
inline void PackValue(auto& p, int v) { p.pack(v); }
inline void PackValue(auto& p, double v) { p.pack(v); }
inline void PackValue(auto& p, float v) { p.pack_float(v); }
inline void PackValue(auto& p, bool v) { p.pack(v); }

inline void ReadValue(const Reader& r, const char* k, std::string& v) { v = r.Str(k); }
inline void ReadValue(const Reader& r, const char* k, std::int64_t& v) { v = r.Int(k); }
inline void ReadValue(const Reader& r, const char* k, int& v) { v = static_cast<int>(r.Int(k)); }
inline void ReadValue(const Reader& r, const char* k, double& v) { v = r.Num(k); }
inline void ReadValue(const Reader& r, const char* k, bool& v) { v = r.Convert<bool>(k); }

// A field that is one member of the message, packed and read as its type.
template <auto Member>
constexpr auto Value(const char* key, bool optional = false) {
  auto pack = [](auto& p, const auto& m) { PackValue(p, m.*Member); };
  auto read = [](const Reader& r, const char* k, auto& m) { ReadValue(r, k, m.*Member); };
  return Field<decltype(pack), decltype(read), Always>{key, pack, read, Always{}, optional};
}

template <typename Table, typename F>
void ForEachField(const Table& table, F&& f);
template <typename Table, typename M>
void PackMap(auto& p, const Table& table, const M& m);
template <typename Table, typename M>
void ReadFields(const Reader& r, const Table& table, M& m);

// A map inside the message whose fields are members of the message too (`table` is over the same type).
template <typename Table>
constexpr auto Nested(const char* key, Table table, bool optional = false) {
  auto pack = [table](auto& p, const auto& m) { PackMap(p, table, m); };
  auto read = [table](const Reader& r, const char* k, auto& m) { ReadFields(r.Sub(k), table, m); };
  return Field<decltype(pack), decltype(read), Always>{key, pack, read, Always{}, optional};
}

template <typename Table, typename F>
void ForEachField(const Table& table, F&& f) {
  std::apply([&](const auto&... field) { (f(field), ...); }, table);
}

template <typename Table, typename M>
std::uint32_t CountSent(const Table& table, const M& m) {
  std::uint32_t n = 0;
  ForEachField(table, [&](const auto& f) { n += f.sent(m) ? 1 : 0; });
  return n;
}

// The sent fields, key then value, without a map header.
template <typename Table, typename M>
void PackFields(auto& p, const Table& table, const M& m) {
  ForEachField(table, [&](const auto& f) {
    if (!f.sent(m)) return;
    Key(p, f.key);
    f.pack(p, m);
  });
}

// A map of the sent fields.
template <typename Table, typename M>
void PackMap(auto& p, const Table& table, const M& m) {
  p.pack_map(CountSent(table, m));
  PackFields(p, table, m);
}

// A whole message: "v", "type", then the sent fields.
template <typename Table, typename M>
void PackMessage(auto& p, std::string_view type, const Table& table, const M& m) {
  p.pack_map(CountSent(table, m) + 2);
  Key(p, "v");
  p.pack(kVersion);
  Key(p, "type");
  Key(p, type);
  PackFields(p, table, m);
}

template <typename Table, typename M>
std::string EncodeMessage(std::string_view type, const Table& table, const M& m) {
  msgpack::sbuffer b;
  msgpack::packer<msgpack::sbuffer> p(b);
  PackMessage(p, type, table, m);
  return {b.data(), b.size()};
}

// Reads every field of the table into `m`, in the table's order; a missing required field throws.
template <typename Table, typename M>
void ReadFields(const Reader& r, const Table& table, M& m) {
  ForEachField(table, [&](const auto& f) {
    if (!f.optional || r.Has(f.key)) f.read(r, f.key, m);
  });
}

// A non-negative msgpack number as a double in *out; false when `o` is no such number.
inline bool NumberOf(const msgpack::object& o, double* out) {
  if (o.type == msgpack::type::FLOAT32 || o.type == msgpack::type::FLOAT64) {
    *out = o.via.f64;
  } else if (o.type == msgpack::type::POSITIVE_INTEGER) {
    *out = static_cast<double>(o.via.u64);
  } else {
    return false;
  }
  return true;
}

}  // namespace speechmesh::protocol::wire
