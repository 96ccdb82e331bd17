// glTF 2.0 binary (.glb) export through tinygltf: the mean face as the mesh, the D principal components as
// morph targets, and an animation of the morph weights at the frame rate, so Blender, three.js or any
// glTF viewer plays the synthesised face.
//
// The weights are the face parameters y_k, and target k's POSITION is basis_k: the viewer's blend
// mean + sum_k y_k basis_k is the PCA reconstruction. A model with faces also carries vertex normals
// (core/face/normals.h): NORMAL on the primitive, the mean face's, and on each target the normal's
// derivative along y_k (a central difference over one standard deviation of y_k in the training frames),
// so that normalize(N + sum_k y_k dN_k), as viewers shade, follows the moving face to first order.
// Written atomically; throws speechmesh::Error if the file cannot be written.
#pragma once

#include <string>

#include "core/model/face_model.h"

namespace speechmesh {

void WriteGlb(const std::string& path, const FaceModel& model, const Tracks& params, double fps);

}  // namespace speechmesh
