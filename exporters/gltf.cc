#include "exporters/gltf.h"

#include <tiny_gltf.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <string>
#include <vector>

#include "core/base/atomic_file.h"
#include "core/base/error.h"
#include "core/face/normals.h"
#include "exporters/gltf_buffers.h"

namespace speechmesh {
namespace {

// The step of the finite difference for component k's normal delta: one standard deviation of its
// coefficient over the training frames; if the model has no variance for it, the animation's largest
// |y_k|; failing that 1.
double NormalStep(const PcaModel& pca, const Tracks& params, int k) {
  const double var = pca.variances().size() > k ? pca.variances()(k) : 0.0;
  if (std::isfinite(var) && var > 0.0) return std::sqrt(var);
  double peak = 0.0;
  for (Eigen::Index f = 0; f < params.rows(); ++f) peak = std::max(peak, std::abs(double{params(f, k)}));
  return std::isfinite(peak) && peak > 0.0 ? peak : 1.0;
}

}  // namespace

void WriteGlb(const std::string& path, const FaceModel& model, const Tracks& params, double fps) {
  const PcaModel& pca = model.pca;
  const int n = pca.size() / 3;
  const int d = pca.dim();
  tinygltf::Model g;
  g.asset.version = "2.0";
  g.asset.generator = "speechmesh";
  g.buffers.resize(1);

  std::vector<float> pos(pca.mean().data(), pca.mean().data() + pca.size());
  std::vector<double> lo(3, 1e30), hi(3, -1e30);
  for (int i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) {
      lo[static_cast<std::size_t>(c)] =
          std::min<double>(lo[static_cast<std::size_t>(c)], pos[static_cast<std::size_t>(3 * i + c)]);
      hi[static_cast<std::size_t>(c)] =
          std::max<double>(hi[static_cast<std::size_t>(c)], pos[static_cast<std::size_t>(3 * i + c)]);
    }
  }
  tinygltf::Primitive prim;
  prim.mode = TINYGLTF_MODE_TRIANGLES;
  prim.attributes["POSITION"] =
      AddAccessor(g, AddView(g, pos.data(), pos.size() * 4, TINYGLTF_TARGET_ARRAY_BUFFER),
                  TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, static_cast<std::size_t>(n), lo, hi);
  if (!model.faces.empty()) {
    std::vector<std::uint32_t> idx;
    for (const auto& f : model.faces)
      idx.insert(idx.end(), {static_cast<std::uint32_t>(f[0]), static_cast<std::uint32_t>(f[1]),
                             static_cast<std::uint32_t>(f[2])});
    prim.indices =
        AddAccessor(g, AddView(g, idx.data(), idx.size() * 4, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER),
                    TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR, idx.size());
  }
  // Normals (only for a mesh with faces; without them a viewer computes flat normals). The base: the
  // mean face's. Target k moves the vertices by basis_k per unit of weight, so its NORMAL delta is the
  // normal's derivative along y_k, a central difference over s_k (NormalStep):
  // (N(mean + s_k basis_k) - N(mean - s_k basis_k)) / (2 s_k).
  const bool normals = !model.faces.empty();
  std::vector<float> base_normal(static_cast<std::size_t>(3 * n));
  if (normals) {
    VertexNormals(pos, model.faces, base_normal);
    prim.attributes["NORMAL"] =
        AddAccessor(g, AddView(g, base_normal.data(), base_normal.size() * 4, TINYGLTF_TARGET_ARRAY_BUFFER),
                    TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, static_cast<std::size_t>(n));
  }
  std::vector<float> plus(pos.size()), minus(pos.size()), n_plus(pos.size()), n_minus(pos.size());
  // One morph target per component: its basis vector as vertex displacements.
  for (int k = 0; k < d; ++k) {
    std::vector<float> disp(static_cast<std::size_t>(3 * n));
    std::vector<double> dlo(3, 1e30), dhi(3, -1e30);
    for (int i = 0; i < 3 * n; ++i) {
      disp[static_cast<std::size_t>(i)] = pca.basis()(i, k);
      dlo[static_cast<std::size_t>(i % 3)] =
          std::min<double>(dlo[static_cast<std::size_t>(i % 3)], disp[static_cast<std::size_t>(i)]);
      dhi[static_cast<std::size_t>(i % 3)] =
          std::max<double>(dhi[static_cast<std::size_t>(i % 3)], disp[static_cast<std::size_t>(i)]);
    }
    const int acc =
        AddAccessor(g, AddView(g, disp.data(), disp.size() * 4, TINYGLTF_TARGET_ARRAY_BUFFER),
                    TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, static_cast<std::size_t>(n), dlo, dhi);
    std::map<std::string, int> target = {{"POSITION", acc}};
    if (normals) {
      const double step = NormalStep(pca, params, k);
      for (int i = 0; i < 3 * n; ++i) {
        const auto u = static_cast<std::size_t>(i);
        plus[u] = static_cast<float>(pos[u] + step * disp[u]);
        minus[u] = static_cast<float>(pos[u] - step * disp[u]);
      }
      VertexNormals(plus, model.faces, n_plus);
      VertexNormals(minus, model.faces, n_minus);
      std::vector<float> delta(pos.size());
      for (std::size_t u = 0; u < delta.size(); ++u)
        delta[u] = static_cast<float>((double{n_plus[u]} - n_minus[u]) / (2.0 * step));
      target["NORMAL"] =
          AddAccessor(g, AddView(g, delta.data(), delta.size() * 4, TINYGLTF_TARGET_ARRAY_BUFFER),
                      TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, static_cast<std::size_t>(n));
    }
    prim.targets.push_back(target);
  }
  tinygltf::Mesh mesh;
  mesh.name = "face";
  mesh.primitives.push_back(prim);
  mesh.weights.assign(static_cast<std::size_t>(d), 0.0);
  // The landmarks (vertex indices) in the mesh's extras, so that a viewer finds the lips (three.js puts
  // extras in the mesh's userData): {"speechmesh_landmarks": {"upper_lip": i, "lower_lip": j, ...}}.
  {
    tinygltf::Value::Object marks;
    const Landmarks& l = model.landmarks;
    for (const auto& [name, v] :
         std::initializer_list<std::pair<const char*, int>>{{"upper_lip", l.upper_lip},
                                                            {"lower_lip", l.lower_lip},
                                                            {"mouth_left", l.mouth_left},
                                                            {"mouth_right", l.mouth_right},
                                                            {"chin", l.chin}}) {
      if (v >= 0 && v < n) marks[name] = tinygltf::Value(v);
    }
    for (const auto& [name, v] : l.extra)
      if (v >= 0 && v < n) marks[name] = tinygltf::Value(v);
    tinygltf::Value::Object extras;
    extras["speechmesh_landmarks"] = tinygltf::Value(marks);
    mesh.extras = tinygltf::Value(extras);
  }
  g.meshes.push_back(mesh);
  tinygltf::Node node;
  node.mesh = 0;
  node.name = "face";
  g.nodes.push_back(node);
  tinygltf::Scene scene;
  scene.nodes.push_back(0);
  g.scenes.push_back(scene);
  g.defaultScene = 0;

  // The animation: morph weights = PCA parameters, one keyframe per frame.
  const auto frames = static_cast<std::size_t>(params.rows());
  std::vector<float> times(frames), weights(frames * static_cast<std::size_t>(d));
  for (std::size_t f = 0; f < frames; ++f) {
    times[f] = static_cast<float>(static_cast<double>(f) / fps);
    for (int k = 0; k < d; ++k)
      weights[f * static_cast<std::size_t>(d) + static_cast<std::size_t>(k)] =
          params(static_cast<Eigen::Index>(f), k);
  }
  const int in = AddAccessor(g, AddView(g, times.data(), times.size() * 4, 0), TINYGLTF_COMPONENT_TYPE_FLOAT,
                             TINYGLTF_TYPE_SCALAR, frames, {0.0}, {frames ? times.back() : 0.0});
  const int out = AddAccessor(g, AddView(g, weights.data(), weights.size() * 4, 0),
                              TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_SCALAR, weights.size());
  tinygltf::Animation anim;
  anim.name = "speech";
  tinygltf::AnimationSampler sampler;
  sampler.input = in;
  sampler.output = out;
  sampler.interpolation = "LINEAR";
  anim.samplers.push_back(sampler);
  tinygltf::AnimationChannel ch;
  ch.sampler = 0;
  ch.target_node = 0;
  ch.target_path = "weights";
  anim.channels.push_back(ch);
  g.animations.push_back(anim);
  g.buffers[0].uri.clear();

  ReplaceFileAtomically(path, [&](const std::string& tmp) {
    tinygltf::TinyGLTF writer;
    if (!writer.WriteGltfSceneToFile(&g, tmp, true, true, false, true)) {
      throw Error("cannot write glTF '" + path + "'");
    }
  });
}

}  // namespace speechmesh
