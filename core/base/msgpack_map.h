// Small helpers for msgpack maps with string keys, shared by the model file and the wire protocol:
// writing a key or a binary array, and a reader whose accessors name what is missing or malformed
// (every failure throws speechmesh::Error prefixed with where the map was found).
#pragma once

#include <cstdint>
#include <cstring>
#include <msgpack.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "core/base/error.h"

namespace speechmesh::msgpack_map {

template <typename Packer>
void Key(Packer& p, std::string_view k) {
  p.pack_str(static_cast<std::uint32_t>(k.size()));
  p.pack_str_body(k.data(), static_cast<std::uint32_t>(k.size()));
}

template <typename Packer, typename T>
void Bin(Packer& p, const T* data, std::size_t count) {
  p.pack_bin(static_cast<std::uint32_t>(count * sizeof(T)));
  p.pack_bin_body(reinterpret_cast<const char*>(data), static_cast<std::uint32_t>(count * sizeof(T)));
}

inline bool KeyIs(const msgpack::object& k, std::string_view key) {
  return k.type == msgpack::type::STR && std::string_view(k.via.str.ptr, k.via.str.size) == key;
}

// Typed accessors that name what is missing or malformed.
class Reader {
 public:
  Reader(const msgpack::object& o, std::string where) : o_(o), where_(std::move(where)) {
    if (o_.type != msgpack::type::MAP) Fail("is not a map");
  }
  [[noreturn]] void Fail(const std::string& why) const { throw Error(where_ + ": " + why); }
  const msgpack::object& Get(const char* key) const {
    for (std::uint32_t i = 0; i < o_.via.map.size; ++i) {
      const auto& kv = o_.via.map.ptr[i];
      if (KeyIs(kv.key, key)) return kv.val;
    }
    Fail(std::string("'") + key + "' is missing");
  }
  bool Has(const char* key) const {
    for (std::uint32_t i = 0; i < o_.via.map.size; ++i) {
      const auto& kv = o_.via.map.ptr[i];
      if (KeyIs(kv.key, key)) return true;
    }
    return false;
  }
  std::string Str(const char* key) const { return Convert<std::string>(key); }
  double Num(const char* key) const {
    const auto& v = Get(key);
    if (v.type == msgpack::type::FLOAT32 || v.type == msgpack::type::FLOAT64) return v.via.f64;
    if (v.type == msgpack::type::POSITIVE_INTEGER) return static_cast<double>(v.via.u64);
    if (v.type == msgpack::type::NEGATIVE_INTEGER) return static_cast<double>(v.via.i64);
    Fail(std::string("'") + key + "' is not a number");
  }
  std::int64_t Int(const char* key) const {
    const auto& v = Get(key);
    if (v.type == msgpack::type::POSITIVE_INTEGER) return static_cast<std::int64_t>(v.via.u64);
    if (v.type == msgpack::type::NEGATIVE_INTEGER) return v.via.i64;
    Fail(std::string("'") + key + "' is not an integer");
  }
  template <typename T>
  T Convert(const char* key) const {
    try {
      return Get(key).as<T>();
    } catch (const msgpack::type_error&) {
      Fail(std::string("'") + key + "' has the wrong type");
    }
  }
  template <typename T>
  std::vector<T> BinVec(const char* key, std::size_t expected = static_cast<std::size_t>(-1)) const {
    const auto& v = Get(key);
    if (v.type != msgpack::type::BIN || v.via.bin.size % sizeof(T) != 0)
      Fail(std::string("'") + key + "' is not a binary array");
    std::vector<T> out(v.via.bin.size / sizeof(T));
    if (!out.empty()) std::memcpy(out.data(), v.via.bin.ptr, v.via.bin.size);  // an empty bin has no pointer
    if (expected != static_cast<std::size_t>(-1) && out.size() != expected) {
      Fail(std::string("'") + key + "' holds " + std::to_string(out.size()) + " values, expected " +
           std::to_string(expected));
    }
    return out;
  }
  Reader Sub(const char* key) const { return Reader(Get(key), where_ + "." + key); }

 private:
  const msgpack::object& o_;
  std::string where_;
};

}  // namespace speechmesh::msgpack_map
