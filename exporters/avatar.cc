#include "exporters/avatar.h"

#include <tiny_gltf.h>

#include <algorithm>
#include <cctype>
#include <cstring>

#include "core/base/atomic_file.h"
#include "core/base/error.h"
#include "exporters/gltf_buffers.h"

namespace speechmesh {
namespace {

bool SameName(const std::string& a, const std::string& b) {
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](char x, char y) {
           return std::tolower(static_cast<unsigned char>(x)) == std::tolower(static_cast<unsigned char>(y));
         });
}

std::vector<std::string> TargetNames(const tinygltf::Mesh& mesh) {
  std::vector<std::string> out;
  const tinygltf::Value* names = nullptr;
  if (mesh.extras.Has("targetNames")) {
    names = &mesh.extras.Get("targetNames");
  } else if (!mesh.primitives.empty() && mesh.primitives[0].extras.Has("targetNames")) {
    names = &mesh.primitives[0].extras.Get("targetNames");
  }
  if (names == nullptr || !names->IsArray()) return out;
  for (std::size_t i = 0; i < names->ArrayLen(); ++i) {
    const tinygltf::Value& v = names->Get(static_cast<int>(i));
    out.push_back(v.IsString() ? v.Get<std::string>() : std::string());
  }
  return out;
}

int AddFloats(tinygltf::Model& g, const std::vector<float>& data, std::size_t count,
              const std::vector<double>& min = {}, const std::vector<double>& max = {}) {
  if (g.buffers.empty()) g.buffers.emplace_back();
  const int view = AddView(g, data.data(), data.size() * sizeof(float), 0);
  return AddAccessor(g, view, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_SCALAR, count, min, max);
}

}  // namespace

AvatarResult AnimateAvatar(const std::string& avatar, const std::string& out,
                           const std::vector<std::string>& names, const FeatureMatrix& weights, double fps) {
  tinygltf::Model g;
  tinygltf::TinyGLTF loader;
  std::string err, warn;
  const bool binary = avatar.size() > 4 && SameName(avatar.substr(avatar.size() - 4), ".glb");
  const bool ok = binary ? loader.LoadBinaryFromFile(&g, &err, &warn, avatar)
                         : loader.LoadASCIIFromFile(&g, &err, &warn, avatar);
  if (!ok) throw Error("avatar '" + avatar + "': not a glTF file tinygltf can read: " + err.substr(0, 200));
  if (weights.cols() != static_cast<Eigen::Index>(names.size()) || weights.rows() == 0 || !(fps > 0.0)) {
    throw Error("avatar '" + avatar + "': no frames to animate");
  }
  const auto frames = static_cast<std::size_t>(weights.rows());
  std::vector<float> times(frames);
  for (std::size_t k = 0; k < frames; ++k) times[k] = static_cast<float>(static_cast<double>(k) / fps);
  int input = -1;  // the time accessor, shared by every sampler
  tinygltf::Animation anim;
  anim.name = "speechmesh";
  AvatarResult result;
  for (std::size_t m = 0; m < g.meshes.size(); ++m) {
    const tinygltf::Mesh& mesh = g.meshes[m];
    const std::size_t targets = mesh.primitives.empty() ? 0 : mesh.primitives[0].targets.size();
    if (targets == 0) continue;
    const std::vector<std::string> target_names = TargetNames(mesh);
    std::vector<int> source(targets, -1);  // which weight column drives each target
    for (std::size_t t = 0; t < targets && t < target_names.size(); ++t) {
      // Meta's visemes are named viseme_PP, viseme_aa, ... on Ready Player Me and Oculus avatars.
      const std::string& tn = target_names[t];
      const std::string bare = tn.size() > 7 && SameName(tn.substr(0, 7), "viseme_") ? tn.substr(7) : tn;
      for (std::size_t c = 0; c < names.size(); ++c) {
        if (SameName(tn, names[c]) || SameName(bare, names[c])) source[t] = static_cast<int>(c);
      }
      if (source[t] >= 0)
        result.driven.push_back((mesh.name.empty() ? "mesh" + std::to_string(m) : mesh.name) + "/" +
                                target_names[t]);
    }
    if (std::all_of(source.begin(), source.end(), [](int s) { return s < 0; })) continue;
    ++result.meshes;
    std::vector<float> out_weights(frames * targets);
    for (std::size_t k = 0; k < frames; ++k) {
      for (std::size_t t = 0; t < targets; ++t) {
        const float rest = t < mesh.weights.size() ? static_cast<float>(mesh.weights[t]) : 0.0f;
        out_weights[k * targets + t] =
            source[t] >= 0 ? weights(static_cast<Eigen::Index>(k), source[t]) : rest;
      }
    }
    if (input < 0) {
      input = AddFloats(g, times, frames, {0.0}, {static_cast<double>(times.back())});
    }
    tinygltf::AnimationSampler sampler;
    sampler.input = input;
    sampler.output = AddFloats(g, out_weights, out_weights.size());
    sampler.interpolation = "LINEAR";
    anim.samplers.push_back(sampler);
    for (std::size_t n = 0; n < g.nodes.size(); ++n) {
      if (g.nodes[n].mesh != static_cast<int>(m)) continue;
      tinygltf::AnimationChannel ch;
      ch.sampler = static_cast<int>(anim.samplers.size() - 1);
      ch.target_node = static_cast<int>(n);
      ch.target_path = "weights";
      anim.channels.push_back(ch);
    }
  }
  if (result.driven.empty()) {
    throw Error(
        "avatar '" + avatar +
        "': none of its morph targets is named like the mouth's channels (ARKit's jawOpen, mouthClose, "
        "...; VRM's A, I, U, E, O), read from each mesh's extras.targetNames");
  }
  g.animations.push_back(anim);
  for (auto& b : g.buffers) b.uri.clear();
  ReplaceFileAtomically(out, [&](const std::string& tmp) {
    tinygltf::TinyGLTF writer;
    if (!writer.WriteGltfSceneToFile(&g, tmp, true, true, false, true))
      throw Error("cannot write glTF '" + out + "'");
  });
  return result;
}

}  // namespace speechmesh
