#include "core/face/mesh.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstring>
#include <random>
#include <vector>

#include "core/base/error.h"
#include "core/face/normals.h"
#include "tests/support/test_util.h"

namespace speechmesh {
namespace {

using test::ErrorOf;

Mesh SmallMesh() {
  Mesh m;
  m.vertices.resize(4, 3);
  m.vertices << 0, 0, 0, 1, 0, 0, 1, 1, 0.5f, 0, 1, -0.25f;
  m.faces = {{0, 1, 2}, {0, 2, 3}};
  return m;
}

std::string VlBytes(const Vertices& v, int count_width) {
  std::string out(static_cast<std::size_t>(count_width), '\0');
  const std::uint64_t n = static_cast<std::uint64_t>(v.rows());
  std::memcpy(out.data(), &n, static_cast<std::size_t>(count_width));
  out.append(reinterpret_cast<const char*>(v.data()), static_cast<std::size_t>(v.size()) * 4);
  return out;
}

TEST(Mesh, RealMediapipeFaceObj) {
  const std::string path = test::SharedData("mediapipe-face-geometry/canonical_face_model.obj");
  SPEECHMESH_REQUIRE_DATA(path);
  const Mesh m = ReadMesh(path);
  EXPECT_EQ(m.num_vertices(), 468);
  EXPECT_EQ(m.faces.size(), 898u);
  // Landmarks from the data's README: the inner lips are 0.55 apart, corner 61 has x < 0 and 291 x > 0.
  EXPECT_NEAR((m.vertices.row(13) - m.vertices.row(14)).norm(), 0.55, 0.05);
  EXPECT_LT(m.vertices(61, 0), 0.0f);
  EXPECT_GT(m.vertices(291, 0), 0.0f);
  const Mesh iris = ReadMesh(test::SharedData("mediapipe-face-geometry/face_model_with_iris.obj"));
  EXPECT_EQ(iris.num_vertices(), 478);
}

TEST(Mesh, ObjAndPlyRoundTrips) {
  test::TempDir dir;
  const Mesh m = SmallMesh();
  WriteObj(dir / "a.obj", m);
  WritePly(dir / "b.ply", m, true);
  WritePly(dir / "c.ply", m, false);
  for (const char* f : {"a.obj", "b.ply", "c.ply"}) {
    const Mesh r = ReadMesh(dir / f);
    EXPECT_TRUE(r.vertices.isApprox(m.vertices)) << f;
    EXPECT_EQ(r.faces, m.faces) << f;
  }
}

TEST(Mesh, ObjPolygonsNegativeIndicesAndTextureRefs) {
  const Mesh m =
      ParseObj("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/1 4/1\nf -4 -3 -2\n", "q.obj");
  ASSERT_EQ(m.faces.size(), 3u);
  EXPECT_EQ(m.faces[0], (std::array<int, 3>{0, 1, 2}));
  EXPECT_EQ(m.faces[1], (std::array<int, 3>{0, 2, 3}));
  EXPECT_EQ(m.faces[2], (std::array<int, 3>{0, 1, 2}));
  EXPECT_NE(ErrorOf([] { ParseObj("v 0 0 0\nv 1 x 0\n", "bad.obj"); }).find("'bad.obj', line 2"),
            std::string::npos);
  EXPECT_NE(ErrorOf([] { ParseObj("v 0 0 0\nf 1 2 3\n", "f.obj"); }).find("refers to vertex 1 of 1"),
            std::string::npos);
  EXPECT_NE(ErrorOf([] { ParseObj("# nothing\n", "e.obj"); }).find("no vertices"), std::string::npos);
}

TEST(Mesh, PlyWithExtraPropertiesAndQuads) {
  const std::string ascii =
      "ply\nformat ascii 1.0\ncomment x\nelement vertex 4\nproperty float x\nproperty float y\nproperty "
      "float z\n"
      "property uchar red\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
      "0 0 0 255\n1 0 0 0\n1 1 0 0\n0 1 0 9\n4 0 1 2 3\n";
  const Mesh m = ParsePly(ascii, "q.ply");
  EXPECT_EQ(m.num_vertices(), 4);
  EXPECT_EQ(m.faces.size(), 2u);
  EXPECT_FLOAT_EQ(m.vertices(3, 1), 1.0f);
  // Binary with a double property before x and a short list count.
  std::string bin =
      "ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty double w\nproperty float x\nproperty "
      "float y\n"
      "property float z\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n";
  for (int i = 0; i < 2; ++i) {
    const double w = 7.0;
    const float xyz[3] = {static_cast<float>(i), 2.0f, 3.0f};
    bin.append(reinterpret_cast<const char*>(&w), 8);
    bin.append(reinterpret_cast<const char*>(xyz), 12);
  }
  const Mesh b = ParsePly(bin, "b.ply");
  EXPECT_FLOAT_EQ(b.vertices(1, 0), 1.0f);
  EXPECT_FLOAT_EQ(b.vertices(1, 2), 3.0f);
  EXPECT_NE(ErrorOf([&] { ParsePly(bin.substr(0, bin.size() - 3), "t.ply"); }).find("truncated"),
            std::string::npos);
  EXPECT_NE(ErrorOf([] {
              ParsePly("ply\nformat binary_big_endian 1.0\nend_header\n", "be.ply");
            }).find("not supported"),
            std::string::npos);
}

TEST(Mesh, BiwiVlWithBothCountWidths) {
  Vertices v(3, 3);
  v << 1, 2, 3, 4, 5, 6, 7, 8, 9;
  for (int width : {4, 8}) {
    const Vertices r = ParseVl(VlBytes(v, width), "f.vl");
    EXPECT_EQ(r, v) << width;
  }
  std::string truncated = VlBytes(v, 4);
  truncated.pop_back();
  EXPECT_NE(ErrorOf([&] { ParseVl(truncated, "t.vl"); }).find("'t.vl'"), std::string::npos);
  std::string wrong = VlBytes(v, 4);
  const std::uint32_t bad = 5;
  std::memcpy(wrong.data(), &bad, 4);
  EXPECT_NE(ErrorOf([&] { ParseVl(wrong, "w.vl"); }).find("reads 5"), std::string::npos);
}

TEST(Mesh, NpyRoundTripAndErrors) {
  test::TempDir dir;
  MeshSequence s;
  s.num_vertices = 2;
  s.frames.resize(3, 6);
  for (int i = 0; i < 18; ++i) s.frames.data()[i] = 0.5f * static_cast<float>(i);
  WriteSequenceNpy(dir / "s.npy", s);
  const MeshSequence r = ReadSequenceNpy(dir / "s.npy");
  EXPECT_EQ(r.num_vertices, 2);
  EXPECT_EQ(r.frames, s.frames);
  EXPECT_EQ(r.Frame(2)(1, 2), 8.5f);
  // The header is padded so the data is 64-byte aligned, as NumPy does.
  const std::string bytes = test::ReadText(dir / "s.npy");
  EXPECT_EQ((bytes.size() - 18 * 4) % 64, 0u);
  EXPECT_NE(bytes.find("'shape': (3,2,3)"), std::string::npos);
  EXPECT_NE(ErrorOf([&] { ParseNpy(bytes.substr(0, bytes.size() - 4), "cut.npy"); }).find("truncated"),
            std::string::npos);
  std::string f8 = "\x93NUMPY\x01";
  f8 += '\0';
  std::string hdr = "{'descr': '<f8', 'fortran_order': False, 'shape': (2,), }";
  hdr.append(128 - 10 - hdr.size() - 1, ' ');
  hdr += '\n';
  f8 += static_cast<char>(hdr.size());
  f8 += '\0';
  f8 += hdr;
  const double d[2] = {1.25, -3.5};
  f8.append(reinterpret_cast<const char*>(d), 16);
  const NpyArray a = ParseNpy(f8, "d.npy");
  ASSERT_EQ(a.data.size(), 2u);
  EXPECT_EQ(a.data[1], -3.5f);
}

// Vertex normals: hand-computed cases, then properties on a bumpy closed-ish surface.
using Faces = std::vector<std::array<int, 3>>;

std::vector<float> NormalsOf(const std::vector<float>& xyz, const Faces& faces) {
  std::vector<float> n(xyz.size());
  VertexNormals(xyz, faces, n);
  return n;
}

void ExpectNormal(const std::vector<float>& normals, int vertex, double x, double y, double z) {
  const double len = std::sqrt(x * x + y * y + z * z);
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(normals[static_cast<std::size_t>(3 * vertex + c)],
                (c == 0   ? x
                 : c == 1 ? y
                          : z) /
                    len,
                1e-6)
        << "vertex " << vertex << " component " << c;
  }
}

Faces Reversed(Faces faces) {
  for (auto& f : faces) std::swap(f[1], f[2]);
  return faces;
}

TEST(Normals, FlatSquareFacesAlongItsWinding) {
  const std::vector<float> square = {0, 0, 0, 2, 0, 0, 2, 2, 0, 0, 2, 0};
  const Faces ccw = {{0, 1, 2}, {0, 2, 3}};  // counter-clockwise seen from +z
  const auto up = NormalsOf(square, ccw);
  const auto down = NormalsOf(square, Reversed(ccw));
  for (int v = 0; v < 4; ++v) {
    ExpectNormal(up, v, 0, 0, 1);
    ExpectNormal(down, v, 0, 0, -1);
  }
}

TEST(Normals, RegularTetrahedronPointsOutward) {
  // Centred on the origin: by symmetry each vertex normal is the vertex's direction.
  const std::vector<float> tet = {1, 1, 1, 1, -1, -1, -1, 1, -1, -1, -1, 1};
  const Faces outward = {{1, 3, 2}, {0, 2, 3}, {0, 3, 1}, {0, 1, 2}};
  const auto out = NormalsOf(tet, outward);
  const auto in = NormalsOf(tet, Reversed(outward));
  for (int v = 0; v < 4; ++v) {
    const float* p = &tet[static_cast<std::size_t>(3 * v)];
    ExpectNormal(out, v, p[0], p[1], p[2]);
    ExpectNormal(in, v, -p[0], -p[1], -p[2]);
  }
}

TEST(Normals, FacesWeighByArea) {
  // Vertex 0 is shared by a triangle of area 2 in the xy plane (normal +z) and one of area 1/2 in the xz
  // plane (normal +y): the sum of the cross products is (0, 1, 4), where equal or angle weights (both
  // corners are right angles) would give (0, 1, 1).
  const std::vector<float> xyz = {0, 0, 0, 2, 0, 0, 0, 2, 0, 0, 0, 1, 1, 0, 0};
  const auto n = NormalsOf(xyz, {{0, 1, 2}, {0, 3, 4}});
  ExpectNormal(n, 0, 0, 1, 4);
  ExpectNormal(n, 1, 0, 0, 1);
  ExpectNormal(n, 3, 0, 1, 0);
}

TEST(Normals, LonelyDegenerateAndCancellingVerticesGetUnitNormals) {
  // Vertex 4 is in no face: it takes the mesh's normal (+z here).
  const std::vector<float> square = {0, 0, 0, 2, 0, 0, 2, 2, 0, 0, 2, 0, 5, 5, 5};
  ExpectNormal(NormalsOf(square, {{0, 1, 2}, {0, 2, 3}}), 4, 0, 0, 1);
  // Collinear points: every face is degenerate, the mesh has no normal either: +z.
  const std::vector<float> line = {0, 0, 0, 1, 1, 1, 2, 2, 2};
  const auto l = NormalsOf(line, {{0, 1, 2}});
  for (int v = 0; v < 3; ++v) ExpectNormal(l, v, 0, 0, 1);
  // A triangle and its reverse cancel; a NaN coordinate leaves no direction. Nothing is NaN.
  const std::vector<float> tri = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  const auto c = NormalsOf(tri, {{0, 1, 2}, {0, 2, 1}});
  for (int v = 0; v < 3; ++v) ExpectNormal(c, v, 0, 0, 1);
  std::vector<float> bad = tri;
  bad[0] = std::nanf("");
  for (float x : NormalsOf(bad, {{0, 1, 2}})) EXPECT_TRUE(std::isfinite(x));
  // Bad input is named.
  EXPECT_NE(ErrorOf([&] { NormalsOf(tri, {{0, 1, 3}}); }).find("names vertex 3"), std::string::npos);
  std::vector<float> short_out(6);
  EXPECT_NE(ErrorOf([&] { VertexNormals(tri, {}, short_out); }).find("3N"), std::string::npos);
}

TEST(Normals, UnitOutwardOnABumpyTubeAndCovariantWithRotation) {
  // A sphere without its caps (polar angle 0.3..pi-0.3, all longitudes), radius jittered by up to 10%,
  // wound so that (b - a) x (c - a) points outward: every vertex normal is a unit vector facing away
  // from the centre.
  const int rings = 12, sectors = 24;
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> jitter(0.9f, 1.1f);
  std::vector<float> xyz;
  for (int i = 0; i < rings; ++i) {
    const double theta = 0.3 + (3.14159265358979 - 0.6) * i / (rings - 1);
    for (int j = 0; j < sectors; ++j) {
      const double phi = 2 * 3.14159265358979 * j / sectors;
      const double r = jitter(rng);
      xyz.insert(xyz.end(), {static_cast<float>(r * std::sin(theta) * std::cos(phi)),
                             static_cast<float>(r * std::sin(theta) * std::sin(phi)),
                             static_cast<float>(r * std::cos(theta))});
    }
  }
  Faces faces;
  for (int i = 0; i + 1 < rings; ++i) {
    for (int j = 0; j < sectors; ++j) {
      const int a = i * sectors + j, b = (i + 1) * sectors + j, c = (i + 1) * sectors + (j + 1) % sectors,
                d = i * sectors + (j + 1) % sectors;
      faces.push_back({a, b, c});
      faces.push_back({a, c, d});
    }
  }
  const auto n = NormalsOf(xyz, faces);
  const auto flipped = NormalsOf(xyz, Reversed(faces));
  // A rotation about z by 0.7 rad and a uniform scale: the normals rotate and do not scale.
  const float co = std::cos(0.7f), si = std::sin(0.7f);
  std::vector<float> moved(xyz.size());
  for (std::size_t v = 0; v < xyz.size(); v += 3) {
    moved[v] = 3.0f * (co * xyz[v] - si * xyz[v + 1]);
    moved[v + 1] = 3.0f * (si * xyz[v] + co * xyz[v + 1]);
    moved[v + 2] = 3.0f * xyz[v + 2];
  }
  const auto nm = NormalsOf(moved, faces);
  for (std::size_t v = 0; v < xyz.size(); v += 3) {
    const double len = std::sqrt(n[v] * n[v] + n[v + 1] * n[v + 1] + n[v + 2] * n[v + 2]);
    EXPECT_NEAR(len, 1.0, 1e-6);
    EXPECT_GT(n[v] * xyz[v] + n[v + 1] * xyz[v + 1] + n[v + 2] * xyz[v + 2], 0.0f)
        << "vertex " << v / 3 << " faces inward";
    for (int c = 0; c < 3; ++c) EXPECT_FLOAT_EQ(flipped[v + static_cast<std::size_t>(c)], -n[v + c]);
    EXPECT_NEAR(nm[v], co * n[v] - si * n[v + 1], 1e-5);
    EXPECT_NEAR(nm[v + 1], si * n[v] + co * n[v + 1], 1e-5);
    EXPECT_NEAR(nm[v + 2], n[v + 2], 1e-5);
  }
}

}  // namespace
}  // namespace speechmesh
