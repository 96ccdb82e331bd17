// Vertex normals of a triangle mesh: each face's normal weighted by its area (the cross product of two
// edges, so a face's weight is twice its area), summed over the faces that use a vertex, normalised.
// The orientation follows the winding: a face (a, b, c) counter-clockwise seen from outside gives
// outward normals, (b - a) x (c - a). A vertex no face touches, or whose sum vanishes (degenerate or
// cancelling faces), gets the normal of the whole mesh (the sum of all area vectors, normalised), or
// +z when that vanishes too: every result is a unit vector, never NaN.
//
// Pure, thread-safe; writes into the caller's buffer and allocates nothing. Throws speechmesh::Error if
// a face names a vertex outside the mesh or the buffers' sizes disagree.
#pragma once

#include <array>
#include <span>

namespace speechmesh {

// `xyz` and `normals` hold 3N floats, x0 y0 z0 x1 ...; `faces` index the N vertices.
void VertexNormals(std::span<const float> xyz, std::span<const std::array<int, 3>> faces,
                   std::span<float> normals);

}  // namespace speechmesh
