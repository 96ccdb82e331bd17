// glTF 2.0 binary (.glb) export through tinygltf: the mean face as the mesh, the D principal components as
// morph targets, and an animation of the morph weights at the frame rate, so Blender, three.js or any
// glTF viewer plays the synthesised face.
#pragma once

#include <string>

#include "core/model/face_model.h"

namespace speechmesh {

void WriteGlb(const std::string& path, const FaceModel& model, const Tracks& params, double fps);

}  // namespace speechmesh
