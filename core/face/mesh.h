// Triangle meshes and mesh sequences: OBJ (vertices and faces; polygons are fan-triangulated), PLY (ASCII
// and binary little-endian), Biwi .vl frames (vertex count of 4 or 8 bytes, decided by the file size,
// then float32 triples), and NumPy .npy arrays for whole sequences.
//
// Readers allocate and throw speechmesh::Error naming the file and what is wrong; writers are atomic.
// Thread-safe (no shared state).
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/base/matrix.h"
#include "core/base/text.h"

namespace speechmesh {

using Vertices = Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>;

struct Mesh {
  Vertices vertices;
  std::vector<std::array<int, 3>> faces;  // 0-based triangles
  int num_vertices() const { return static_cast<int>(vertices.rows()); }
};

// A registered sequence: every frame has the same vertex count and shares one topology. Row f holds frame
// f's vertices as x0 y0 z0 x1 y1 z1 ...
struct MeshSequence {
  int num_vertices = 0;
  FeatureMatrix frames;  // frames x 3N
  int num_frames() const { return static_cast<int>(frames.rows()); }
  Vertices Frame(int f) const;
};

Mesh ParseObj(std::string_view text, const std::string& name);
Mesh ParsePly(std::string_view bytes, const std::string& name);
// A .vl frame: returns its vertices. Throws if the size fits neither count width.
Vertices ParseVl(std::string_view bytes, const std::string& name);

// Reads OBJ, PLY or .vl by extension (a .vl has no faces).
Mesh ReadMesh(const std::string& path);

void WriteObj(const std::string& path, const Mesh& mesh);
void WritePly(const std::string& path, const Mesh& mesh, bool binary = true);
std::string FormatObj(const Mesh& mesh);

// .npy (format 1.0/2.0, little-endian float32 or float64, C order). Returns the shape and the data as
// float32.
struct NpyArray {
  std::vector<std::int64_t> shape;
  std::vector<float> data;
};
NpyArray ParseNpy(std::string_view bytes, const std::string& name);
NpyArray ReadNpy(const std::string& path);
// A one-dimensional array of ASCII strings (dtype '<Uk', NumPy's str): a channel-name list.
std::vector<std::string> ParseNpyStrings(std::string_view bytes, const std::string& name);
std::string FormatNpy(std::span<const std::int64_t> shape, std::span<const float> data);
void WriteNpy(const std::string& path, std::span<const std::int64_t> shape, std::span<const float> data);

// Sequences as a (frames, N, 3) float32 .npy.
MeshSequence ReadSequenceNpy(const std::string& path);
void WriteSequenceNpy(const std::string& path, const MeshSequence& seq);

}  // namespace speechmesh
