#include "core/face/mesh.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "core/base/error.h"
#include "tests/test_util.h"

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

}  // namespace
}  // namespace speechmesh
