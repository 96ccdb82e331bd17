// A minimal avatar for the tests: one triangle whose mesh has morph targets with the given names (in
// extras.targetNames, as Blender and VRoid write them) and default weights, written as a .glb. Built by
// the test with tinygltf, independent of the exporter under test.
#pragma once

#include <tiny_gltf.h>

#include <algorithm>
#include <cstring>
#include <stdexcept>
#include <string>
#include <vector>

namespace speechmesh::test {

inline void WriteAvatarFixture(const std::string& path, const std::vector<std::string>& target_names,
                               const std::vector<double>& default_weights) {
  tinygltf::Model g;
  g.asset.version = "2.0";
  g.buffers.resize(1);
  const std::vector<float> pos = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  auto add = [&](const std::vector<float>& v, int type, std::size_t count) {
    auto& b = g.buffers[0].data;
    const std::size_t off = b.size();
    b.resize(off + v.size() * 4);
    std::memcpy(b.data() + off, v.data(), v.size() * 4);
    tinygltf::BufferView bv;
    bv.buffer = 0;
    bv.byteOffset = off;
    bv.byteLength = v.size() * 4;
    g.bufferViews.push_back(bv);
    tinygltf::Accessor a;
    a.bufferView = static_cast<int>(g.bufferViews.size() - 1);
    a.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
    a.type = type;
    a.count = count;
    a.minValues = {1e30, 1e30, 1e30};  // the bounds glTF requires, of the data itself
    a.maxValues = {-1e30, -1e30, -1e30};
    for (std::size_t i = 0; i < v.size(); ++i) {
      a.minValues[i % 3] = std::min(a.minValues[i % 3], static_cast<double>(v[i]));
      a.maxValues[i % 3] = std::max(a.maxValues[i % 3], static_cast<double>(v[i]));
    }
    g.accessors.push_back(a);
    return static_cast<int>(g.accessors.size() - 1);
  };
  tinygltf::Primitive prim;
  prim.mode = TINYGLTF_MODE_TRIANGLES;  // a valid glTF fixture (the validator requires a mode)
  prim.attributes["POSITION"] = add(pos, TINYGLTF_TYPE_VEC3, 3);
  for (std::size_t k = 0; k < target_names.size(); ++k)
    prim.targets.push_back({{"POSITION", add({0, 0, 0, 0, 0, 0, 0, 0.1f * static_cast<float>(k + 1), 0},
                                             TINYGLTF_TYPE_VEC3, 3)}});
  tinygltf::Mesh mesh;
  mesh.name = "face";
  mesh.primitives.push_back(prim);
  mesh.weights = default_weights;
  tinygltf::Value::Array names;
  for (const std::string& n : target_names) names.emplace_back(n);
  tinygltf::Value::Object extras;
  extras["targetNames"] = tinygltf::Value(names);
  mesh.extras = tinygltf::Value(extras);
  g.meshes.push_back(mesh);
  tinygltf::Node node;
  node.mesh = 0;
  g.nodes.push_back(node);
  g.scenes.push_back({});
  g.scenes[0].nodes = {0};
  g.defaultScene = 0;
  tinygltf::TinyGLTF io;
  if (!io.WriteGltfSceneToFile(&g, path, true, true, false, true))
    throw std::runtime_error("avatar fixture: cannot write " + path);
}

}  // namespace speechmesh::test
