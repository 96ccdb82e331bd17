#include "core/face/normals.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "core/base/error.h"

namespace speechmesh {
namespace {

// Unit `v` into out, or false if it is too short (or not finite) to have a direction.
bool Normalise(const double v[3], float* out) {
  const double len = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  if (!(len > static_cast<double>(std::numeric_limits<float>::min())) || !std::isfinite(len)) return false;
  for (int c = 0; c < 3; ++c) out[c] = static_cast<float>(v[c] / len);
  return true;
}

}  // namespace

void VertexNormals(std::span<const float> xyz, std::span<const std::array<int, 3>> faces,
                   std::span<float> normals) {
  if (xyz.size() % 3 != 0 || normals.size() != xyz.size()) {
    throw Error("vertex normals: " + std::to_string(xyz.size()) + " coordinates and " +
                std::to_string(normals.size()) + " normal components (both must be 3N)");
  }
  const auto n = static_cast<long>(xyz.size() / 3);
  std::fill(normals.begin(), normals.end(), 0.0f);
  double total[3] = {0.0, 0.0, 0.0};
  for (std::size_t f = 0; f < faces.size(); ++f) {
    const auto& t = faces[f];
    for (int v : t) {
      if (v < 0 || v >= n) {
        throw Error("vertex normals: face " + std::to_string(f) + " names vertex " + std::to_string(v) +
                    " of a mesh with " + std::to_string(n));
      }
    }
    const float* a = &xyz[3 * static_cast<std::size_t>(t[0])];
    const float* b = &xyz[3 * static_cast<std::size_t>(t[1])];
    const float* c = &xyz[3 * static_cast<std::size_t>(t[2])];
    const double e1[3] = {double{b[0]} - a[0], double{b[1]} - a[1], double{b[2]} - a[2]};
    const double e2[3] = {double{c[0]} - a[0], double{c[1]} - a[1], double{c[2]} - a[2]};
    const double cross[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                             e1[0] * e2[1] - e1[1] * e2[0]};
    for (int k = 0; k < 3; ++k) {
      total[k] += cross[k];
      for (int v : t)
        normals[3 * static_cast<std::size_t>(v) + static_cast<std::size_t>(k)] +=
            static_cast<float>(cross[k]);
    }
  }
  float fallback[3] = {0.0f, 0.0f, 1.0f};
  Normalise(total, fallback);
  for (std::size_t i = 0; i < normals.size(); i += 3) {
    const double sum[3] = {normals[i], normals[i + 1], normals[i + 2]};
    if (!Normalise(sum, &normals[i]))
      std::copy(fallback, fallback + 3, normals.begin() + static_cast<long>(i));
  }
}

}  // namespace speechmesh
