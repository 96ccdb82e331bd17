#include "core/face/mesh.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <sstream>

#include "core/base/atomic_file.h"
#include "core/base/error.h"
#include "core/base/text.h"

namespace speechmesh {
namespace {

[[noreturn]] void Fail(const std::string& what, const std::string& name, const std::string& why,
                       int line = 0) {
  std::string msg = what + " '" + name + "'";
  if (line > 0) msg += ", line " + std::to_string(line);
  throw Error(msg + ": " + why);
}

bool ToFloat(std::string_view s, float* v) {
  const char* b = s.data();
  if (!s.empty() && *b == '+') ++b;
  auto [p, ec] = std::from_chars(b, s.data() + s.size(), *v);
  return ec == std::errc() && p == s.data() + s.size();
}

bool ToLong(std::string_view s, long* v) {
  const char* b = s.data();
  if (!s.empty() && *b == '+') ++b;
  auto [p, ec] = std::from_chars(b, s.data() + s.size(), *v);
  return ec == std::errc() && p == s.data() + s.size();
}

void CheckFaces(const Mesh& m, const std::string& what, const std::string& name) {
  const int n = m.num_vertices();
  for (std::size_t i = 0; i < m.faces.size(); ++i) {
    for (int v : m.faces[i]) {
      if (v < 0 || v >= n) {
        Fail(what, name,
             "face " + std::to_string(i + 1) + " refers to vertex " + std::to_string(v) + " of " +
                 std::to_string(n));
      }
    }
  }
}

}  // namespace

Vertices MeshSequence::Frame(int f) const {
  Vertices v(num_vertices, 3);
  std::memcpy(v.data(), frames.row(f).data(), sizeof(float) * 3 * static_cast<std::size_t>(num_vertices));
  return v;
}

Mesh ParseObj(std::string_view text, const std::string& name) {
  std::vector<float> xyz;
  Mesh m;
  ForEachLine(text, [&](std::string_view line, int n) {
    const auto f = SplitFields(line);
    if (f.empty() || f[0].front() == '#') return;
    if (f[0] == "v") {
      if (f.size() < 4) Fail("OBJ", name, "vertex needs x y z", n);
      for (int i = 1; i <= 3; ++i) {
        float v = 0.0f;
        if (!ToFloat(f[static_cast<std::size_t>(i)], &v)) {
          Fail("OBJ", name, "bad coordinate '" + std::string(f[static_cast<std::size_t>(i)]) + "'", n);
        }
        xyz.push_back(v);
      }
    } else if (f[0] == "f") {
      if (f.size() < 4) Fail("OBJ", name, "face needs at least 3 vertices", n);
      std::vector<int> idx;
      const long count = static_cast<long>(xyz.size() / 3);
      for (std::size_t i = 1; i < f.size(); ++i) {
        const std::string_view tok = f[i].substr(0, f[i].find('/'));
        long v = 0;
        if (!ToLong(tok, &v) || v == 0) Fail("OBJ", name, "bad face index '" + std::string(f[i]) + "'", n);
        const long zero_based = v > 0 ? v - 1 : count + v;  // negative indices count back
        if (zero_based < 0)
          Fail("OBJ", name, "face index " + std::to_string(v) + " before the first vertex", n);
        idx.push_back(static_cast<int>(zero_based));
      }
      for (std::size_t i = 1; i + 1 < idx.size(); ++i) m.faces.push_back({idx[0], idx[i], idx[i + 1]});
    }
  });
  if (xyz.empty()) Fail("OBJ", name, "no vertices");
  m.vertices = Eigen::Map<const Vertices>(xyz.data(), static_cast<Eigen::Index>(xyz.size() / 3), 3);
  CheckFaces(m, "OBJ", name);
  return m;
}

Mesh ParsePly(std::string_view bytes, const std::string& name) {
  // Header: "ply", "format ascii|binary_little_endian 1.0", elements with properties, "end_header".
  struct Property {
    std::string name, type, count_type;  // count_type set for lists
  };
  struct Element {
    std::string name;
    long count = 0;
    std::vector<Property> props;
  };
  std::vector<Element> elements;
  std::string format;
  std::size_t at = 0;
  int line_no = 0;
  bool ended = false;
  while (at < bytes.size()) {
    std::size_t nl = bytes.find('\n', at);
    if (nl == std::string_view::npos) Fail("PLY", name, "header not terminated");
    const std::string_view line = bytes.substr(at, nl - at);
    at = nl + 1;
    ++line_no;
    const auto f = SplitFields(line);
    if (line_no == 1) {
      if (f.empty() || f[0] != "ply") Fail("PLY", name, "does not start with 'ply'", 1);
      continue;
    }
    if (f.empty() || f[0] == "comment" || f[0] == "obj_info") continue;
    if (f[0] == "format") {
      if (f.size() < 2) Fail("PLY", name, "bad format line", line_no);
      format = std::string(f[1]);
    } else if (f[0] == "element") {
      long c = 0;
      if (f.size() < 3 || !ToLong(f[2], &c) || c < 0) Fail("PLY", name, "bad element line", line_no);
      elements.push_back({std::string(f[1]), c, {}});
    } else if (f[0] == "property") {
      if (elements.empty()) Fail("PLY", name, "property before any element", line_no);
      if (f.size() >= 5 && f[1] == "list") {
        elements.back().props.push_back({std::string(f[4]), std::string(f[3]), std::string(f[2])});
      } else if (f.size() >= 3) {
        elements.back().props.push_back({std::string(f[2]), std::string(f[1]), ""});
      } else {
        Fail("PLY", name, "bad property line", line_no);
      }
    } else if (f[0] == "end_header") {
      ended = true;
      break;
    }
  }
  if (!ended) Fail("PLY", name, "no end_header");
  // Every row of an element takes at least one byte of the body: a count beyond that is corrupt (and
  // must not be looped over).
  for (const auto& e : elements) {
    if (e.count > 0 && e.props.empty())
      Fail("PLY", name, "element '" + e.name + "' has rows but no properties");
    if (static_cast<std::size_t>(e.count) > bytes.size() - std::min(bytes.size(), at)) {
      Fail("PLY", name,
           "element '" + e.name + "' claims " + std::to_string(e.count) + " rows, more than the " +
               std::to_string(bytes.size() - std::min(bytes.size(), at)) + " bytes after the header");
    }
  }
  const bool ascii = format == "ascii";
  if (!ascii && format != "binary_little_endian") {
    Fail("PLY", name, "format '" + format + "' is not supported (ascii or binary_little_endian)");
  }
  auto type_size = [&](const std::string& t) -> int {
    if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
    if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
    if (t == "int" || t == "uint" || t == "int32" || t == "uint32" || t == "float" || t == "float32")
      return 4;
    if (t == "double" || t == "float64") return 8;
    Fail("PLY", name, "unknown property type '" + t + "'");
  };
  auto read_binary = [&](const std::string& t) -> double {
    const int n = type_size(t);
    if (at + static_cast<std::size_t>(n) > bytes.size()) Fail("PLY", name, "truncated binary data");
    const char* p = bytes.data() + at;
    at += static_cast<std::size_t>(n);
    if (t == "char" || t == "int8") return static_cast<std::int8_t>(*p);
    if (t == "uchar" || t == "uint8") return static_cast<std::uint8_t>(*p);
    auto get = [&](auto v) {
      std::memcpy(&v, p, sizeof(v));
      return static_cast<double>(v);
    };
    if (t == "short" || t == "int16") return get(std::int16_t{});
    if (t == "ushort" || t == "uint16") return get(std::uint16_t{});
    if (t == "int" || t == "int32") return get(std::int32_t{});
    if (t == "uint" || t == "uint32") return get(std::uint32_t{});
    if (t == "float" || t == "float32") return get(float{});
    return get(double{});
  };
  // ASCII body: a stream of numbers.
  std::size_t body_line = static_cast<std::size_t>(line_no);
  auto read_ascii = [&]() -> double {
    while (at < bytes.size() && std::isspace(static_cast<unsigned char>(bytes[at]))) {
      if (bytes[at] == '\n') ++body_line;
      ++at;
    }
    std::size_t j = at;
    while (j < bytes.size() && !std::isspace(static_cast<unsigned char>(bytes[j]))) ++j;
    if (j == at) Fail("PLY", name, "data ends early", static_cast<int>(body_line));
    float v = 0.0f;
    const std::string_view tok = bytes.substr(at, j - at);
    if (!ToFloat(tok, &v))
      Fail("PLY", name, "bad number '" + std::string(tok) + "'", static_cast<int>(body_line));
    at = j;
    return v;
  };
  auto read = [&](const std::string& t) { return ascii ? read_ascii() : read_binary(t); };

  Mesh m;
  bool have_vertices = false;
  for (const auto& e : elements) {
    if (e.name == "vertex") {
      int ix = -1, iy = -1, iz = -1;
      for (std::size_t i = 0; i < e.props.size(); ++i) {
        if (e.props[i].name == "x") ix = static_cast<int>(i);
        if (e.props[i].name == "y") iy = static_cast<int>(i);
        if (e.props[i].name == "z") iz = static_cast<int>(i);
      }
      if (ix < 0 || iy < 0 || iz < 0) Fail("PLY", name, "vertex element lacks x, y or z");
      if (e.count > 100'000'000) Fail("PLY", name, "implausible vertex count " + std::to_string(e.count));
      m.vertices.resize(e.count, 3);
      for (long v = 0; v < e.count; ++v) {
        for (std::size_t i = 0; i < e.props.size(); ++i) {
          const auto& p = e.props[i];
          if (!p.count_type.empty()) {
            const double count = read(p.count_type);
            if (!(count >= 0.0 && count <= 1000.0))
              Fail("PLY", name, "bad list length in vertex " + std::to_string(v + 1));
            for (long k = 0; k < static_cast<long>(count); ++k) read(p.type);
            continue;
          }
          const double val = read(p.type);
          if (static_cast<int>(i) == ix) m.vertices(v, 0) = static_cast<float>(val);
          if (static_cast<int>(i) == iy) m.vertices(v, 1) = static_cast<float>(val);
          if (static_cast<int>(i) == iz) m.vertices(v, 2) = static_cast<float>(val);
        }
      }
      have_vertices = true;
    } else {
      const bool faces = e.name == "face";
      if (faces && e.count > 200'000'000) Fail("PLY", name, "implausible face count");
      for (long r = 0; r < e.count; ++r) {
        for (const auto& p : e.props) {
          if (p.count_type.empty()) {
            read(p.type);
            continue;
          }
          const double count = read(p.count_type);  // a float count type can hold anything
          if (!(count >= 0.0 && count <= 1000.0))
            Fail("PLY", name, "bad list length in row " + std::to_string(r + 1));
          const auto n = static_cast<long>(count);
          std::vector<int> idx(static_cast<std::size_t>(n));
          for (auto& v : idx) {
            const double d = read(p.type);
            if (!(d >= 0.0 && d <= 2147483647.0))
              Fail("PLY", name, "bad vertex index in row " + std::to_string(r + 1));
            v = static_cast<int>(d);
          }
          if (faces && (p.name == "vertex_indices" || p.name == "vertex_index")) {
            if (n < 3) Fail("PLY", name, "face " + std::to_string(r + 1) + " has fewer than 3 vertices");
            for (std::size_t i = 1; i + 1 < idx.size(); ++i) m.faces.push_back({idx[0], idx[i], idx[i + 1]});
          }
        }
      }
    }
  }
  if (!have_vertices) Fail("PLY", name, "no vertex element");
  CheckFaces(m, "PLY", name);
  return m;
}

Vertices ParseVl(std::string_view bytes, const std::string& name) {
  // A count of 4 or 8 bytes, then count x 3 float32; the file size tells which.
  auto try_width = [&](std::size_t width) -> long long {
    if (bytes.size() < width) return -1;
    std::uint64_t n = 0;
    std::memcpy(&n, bytes.data(), width);  // little-endian host
    if (width == 4) n &= 0xFFFFFFFFULL;
    if (n > 100'000'000ULL) return -1;
    return bytes.size() == width + 12 * n ? static_cast<long long>(n) : -1;
  };
  std::size_t width = 4;
  long long n = try_width(4);
  if (n < 0) {
    width = 8;
    n = try_width(8);
  }
  if (n < 0) {
    std::uint32_t c4 = 0;
    if (bytes.size() >= 4) std::memcpy(&c4, bytes.data(), 4);
    Fail(".vl frame", name,
         std::to_string(bytes.size()) +
             " bytes fit neither a 4- nor an 8-byte vertex count followed by float32 "
             "triples (the 4-byte count reads " +
             std::to_string(c4) + "): truncated or not a .vl file");
  }
  if (n == 0) Fail(".vl frame", name, "holds no vertices");
  Vertices v(n, 3);
  std::memcpy(v.data(), bytes.data() + width, static_cast<std::size_t>(n) * 12);
  return v;
}

Mesh ReadMesh(const std::string& path) {
  const std::string ext = AsciiLower(std::filesystem::path(path).extension().string());
  if (ext == ".obj") return ParseObj(ReadFileBytes(path, "OBJ"), path);
  if (ext == ".ply") return ParsePly(ReadFileBytes(path, "PLY"), path);
  if (ext == ".vl") {
    Mesh m;
    m.vertices = ParseVl(ReadFileBytes(path, ".vl frame"), path);
    return m;
  }
  throw Error("mesh '" + path + "': unknown mesh format (expected .obj, .ply or .vl)");
}

std::string FormatObj(const Mesh& mesh) {
  std::string out;
  out.reserve(static_cast<std::size_t>(mesh.num_vertices()) * 40 + mesh.faces.size() * 24);
  char buf[96];
  for (Eigen::Index i = 0; i < mesh.vertices.rows(); ++i) {
    std::snprintf(buf, sizeof(buf), "v %.7g %.7g %.7g\n", mesh.vertices(i, 0), mesh.vertices(i, 1),
                  mesh.vertices(i, 2));
    out += buf;
  }
  for (const auto& f : mesh.faces) {
    std::snprintf(buf, sizeof(buf), "f %d %d %d\n", f[0] + 1, f[1] + 1, f[2] + 1);
    out += buf;
  }
  return out;
}

void WriteObj(const std::string& path, const Mesh& mesh) { WriteFileAtomically(path, FormatObj(mesh)); }

void WritePly(const std::string& path, const Mesh& mesh, bool binary) {
  std::string out = "ply\nformat ";
  out += binary ? "binary_little_endian 1.0\n" : "ascii 1.0\n";
  out += "comment written by speechmesh\n";
  out += "element vertex " + std::to_string(mesh.num_vertices()) + "\n";
  out += "property float x\nproperty float y\nproperty float z\n";
  out += "element face " + std::to_string(mesh.faces.size()) + "\n";
  out += "property list uchar int vertex_indices\nend_header\n";
  char buf[96];
  for (Eigen::Index i = 0; i < mesh.vertices.rows(); ++i) {
    if (binary) {
      out.append(reinterpret_cast<const char*>(mesh.vertices.row(i).data()), 12);
    } else {
      std::snprintf(buf, sizeof(buf), "%.7g %.7g %.7g\n", mesh.vertices(i, 0), mesh.vertices(i, 1),
                    mesh.vertices(i, 2));
      out += buf;
    }
  }
  for (const auto& f : mesh.faces) {
    if (binary) {
      out += static_cast<char>(3);
      out.append(reinterpret_cast<const char*>(f.data()), 12);
    } else {
      std::snprintf(buf, sizeof(buf), "3 %d %d %d\n", f[0], f[1], f[2]);
      out += buf;
    }
  }
  WriteFileAtomically(path, out);
}

namespace {

struct NpyHeader {
  std::string descr;
  std::vector<std::int64_t> shape;
  std::int64_t total = 1;  // elements
  std::size_t data_at = 0;
};

// The header of a C-order .npy: its dtype, shape (a Python 2 writer's "116L" read as 116) and where the
// data starts.
NpyHeader ParseNpyHeader(std::string_view bytes, const std::string& name) {
  if (bytes.size() < 10 || bytes.substr(0, 6) != "\x93NUMPY") Fail("NumPy array", name, "not a .npy file");
  const int major = static_cast<unsigned char>(bytes[6]);
  std::size_t header_len = 0;
  std::size_t at = 0;
  if (major == 1) {
    header_len = static_cast<unsigned char>(bytes[8]) |
                 (static_cast<std::size_t>(static_cast<unsigned char>(bytes[9])) << 8);
    at = 10;
  } else if (major == 2 || major == 3) {
    if (bytes.size() < 12) Fail("NumPy array", name, "truncated header");
    std::uint32_t l = 0;
    std::memcpy(&l, bytes.data() + 8, 4);
    header_len = l;
    at = 12;
  } else {
    Fail("NumPy array", name, "unsupported .npy version " + std::to_string(major));
  }
  if (at + header_len > bytes.size()) Fail("NumPy array", name, "truncated header");
  const std::string header(bytes.substr(at, header_len));
  at += header_len;
  auto value_of = [&](const std::string& key) -> std::string {
    const std::size_t k = header.find("'" + key + "'");
    if (k == std::string::npos) Fail("NumPy array", name, "header lacks '" + key + "'");
    std::size_t c = header.find(':', k);
    if (c == std::string::npos) Fail("NumPy array", name, "malformed header");
    ++c;
    while (c < header.size() && header[c] == ' ') ++c;
    std::size_t e = c;
    if (header[c] == '(') {
      e = header.find(')', c);
      if (e == std::string::npos) Fail("NumPy array", name, "malformed shape");
      return header.substr(c + 1, e - c - 1);
    }
    while (e < header.size() && header[e] != ',' && header[e] != '}') ++e;
    return header.substr(c, e - c);
  };
  NpyHeader h;
  h.descr = value_of("descr");
  if (value_of("fortran_order").find("False") == std::string::npos) {
    Fail("NumPy array", name, "Fortran order is not supported");
  }
  std::stringstream shape(value_of("shape"));
  std::string dim;
  while (std::getline(shape, dim, ',')) {
    dim.erase(std::remove(dim.begin(), dim.end(), ' '), dim.end());
    if (!dim.empty() && dim.back() == 'L') dim.pop_back();
    if (dim.empty()) continue;
    long v = 0;
    if (!ToLong(dim, &v) || v < 0) Fail("NumPy array", name, "bad shape entry '" + dim + "'");
    h.shape.push_back(v);
    // Checked before multiplying: two large entries must not overflow the product (found by fuzzing).
    if (v > 0 && h.total > (1LL << 34) / v) Fail("NumPy array", name, "implausibly large");
    h.total *= v;
  }
  h.data_at = at;
  return h;
}

}  // namespace

NpyArray ParseNpy(std::string_view bytes, const std::string& name) {
  const NpyHeader h = ParseNpyHeader(bytes, name);
  const std::string& descr = h.descr;
  const std::size_t at = h.data_at;
  const std::int64_t total = h.total;
  const bool f4 = descr.find("<f4") != std::string::npos;
  const bool f8 = descr.find("<f8") != std::string::npos;
  if (!f4 && !f8) Fail("NumPy array", name, "dtype " + descr + " is not little-endian float32 or float64");
  NpyArray a;
  a.shape = h.shape;
  const std::size_t elem = f4 ? 4 : 8;
  if (bytes.size() - at != static_cast<std::size_t>(total) * elem) {
    Fail("NumPy array", name,
         "holds " + std::to_string(bytes.size() - at) + " data bytes, the shape needs " +
             std::to_string(static_cast<std::size_t>(total) * elem) + " (truncated?)");
  }
  a.data.resize(static_cast<std::size_t>(total));
  if (f4 && !a.data.empty()) {  // an empty array has no data pointer to copy to
    std::memcpy(a.data.data(), bytes.data() + at, a.data.size() * 4);
  } else if (!f4) {
    for (std::size_t i = 0; i < a.data.size(); ++i) {
      double d = 0.0;
      std::memcpy(&d, bytes.data() + at + 8 * i, 8);
      a.data[i] = static_cast<float>(d);
    }
  }
  return a;
}

std::vector<std::string> ParseNpyStrings(std::string_view bytes, const std::string& name) {
  const NpyHeader h = ParseNpyHeader(bytes, name);
  // '<Uk': k UTF-32LE code units an element, NUL-padded.
  const std::size_t u = h.descr.find("<U");
  long k = 0;
  std::string width = u == std::string::npos ? "" : h.descr.substr(u + 2);
  while (!width.empty() && !std::isdigit(static_cast<unsigned char>(width.back()))) width.pop_back();
  if (u == std::string::npos || !ToLong(width, &k) || k <= 0 || k > 4096)
    Fail("NumPy array", name, "dtype " + h.descr + " is not a little-endian string array (<U)");
  if (h.shape.size() != 1) Fail("NumPy array", name, "a string array must be one-dimensional");
  const std::size_t need = static_cast<std::size_t>(h.total) * static_cast<std::size_t>(k) * 4;
  if (bytes.size() - h.data_at != need) {
    Fail("NumPy array", name,
         "holds " + std::to_string(bytes.size() - h.data_at) + " data bytes, the shape needs " +
             std::to_string(need));
  }
  std::vector<std::string> out;
  for (std::int64_t i = 0; i < h.total; ++i) {
    std::string v;
    for (long c = 0; c < k; ++c) {
      std::uint32_t cp = 0;
      std::memcpy(&cp, bytes.data() + h.data_at + (static_cast<std::size_t>(i) * k + c) * 4, 4);
      if (cp == 0) break;
      if (cp >= 0x80) Fail("NumPy array", name, "string " + std::to_string(i) + " is not ASCII");
      v += static_cast<char>(cp);
    }
    out.push_back(v);
  }
  return out;
}

NpyArray ReadNpy(const std::string& path) { return ParseNpy(ReadFileBytes(path, "NumPy array"), path); }

std::string FormatNpy(std::span<const std::int64_t> shape, std::span<const float> data) {
  std::string dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (";
  for (std::size_t i = 0; i < shape.size(); ++i)
    dict += std::to_string(shape[i]) + (shape.size() == 1 || i + 1 < shape.size() ? "," : "");
  dict += "), }";
  // Pad so that the data starts on a 64-byte boundary; the header ends with '\n'.
  std::size_t total = 10 + dict.size() + 1;
  dict.append((64 - total % 64) % 64, ' ');
  dict += '\n';
  std::string out = "\x93NUMPY";
  out += '\x01';
  out += '\x00';
  out += static_cast<char>(dict.size() & 0xFF);
  out += static_cast<char>((dict.size() >> 8) & 0xFF);
  out += dict;
  out.append(reinterpret_cast<const char*>(data.data()), data.size() * sizeof(float));
  return out;
}

void WriteNpy(const std::string& path, std::span<const std::int64_t> shape, std::span<const float> data) {
  WriteFileAtomically(path, FormatNpy(shape, data));
}

MeshSequence ReadSequenceNpy(const std::string& path) {
  NpyArray a = ReadNpy(path);
  if (a.shape.size() != 3 || a.shape[2] != 3) {
    throw Error("mesh sequence '" + path + "': expected shape (frames, vertices, 3)");
  }
  MeshSequence s;
  s.num_vertices = static_cast<int>(a.shape[1]);
  s.frames = Eigen::Map<const FeatureMatrix>(a.data.data(), a.shape[0], 3 * a.shape[1]);
  return s;
}

void WriteSequenceNpy(const std::string& path, const MeshSequence& seq) {
  const std::int64_t shape[] = {seq.frames.rows(), seq.num_vertices, 3};
  WriteNpy(path, shape,
           std::span<const float>(seq.frames.data(), static_cast<std::size_t>(seq.frames.size())));
}

}  // namespace speechmesh
