// A user's own avatar (.glb or .gltf with morph targets) animated by speech: the mouth's weights
// (core/face/mouth_channels.h) drive the morph targets named after them, in a new animation
// ("speechmesh") of the nodes' `weights`. A target's name is read from its mesh's `extras.targetNames`
// (what Blender, three.js and VRoid write; glTF itself names no targets) and matched without regard to
// case: ARKit's (jawOpen or JawOpen, mouthClose, ...), VRM's visemes (A, I, U, E, O) and Meta's (sil, PP,
// ..., ou, also as viseme_PP, the Ready Player Me and Oculus spelling). Every other
// target keeps the mesh's default weight. The rest of the file (meshes, skins, materials, other
// animations) is kept as it was.
#pragma once

#include <string>
#include <vector>

#include "core/base/matrix.h"

namespace speechmesh {

struct AvatarResult {
  std::vector<std::string> driven;  // the targets animated, "mesh/target"
  int meshes = 0;                   // meshes with at least one driven target
};

// `weights` (frames x names.size()) at `fps`. Written atomically as .glb; throws speechmesh::Error naming
// the file when it cannot be read, or when none of its morph targets carries one of `names`.
AvatarResult AnimateAvatar(const std::string& avatar, const std::string& out,
                           const std::vector<std::string>& names, const FeatureMatrix& weights, double fps);

}  // namespace speechmesh
