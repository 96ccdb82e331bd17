// Synthesised face-parameter tracks written in the format the path names: .csv (t,y1..yD), .npy (frames x D
// float32), .glb (glTF with the components as morph targets, exporters/gltf.h), or, for a path without an
// extension, a directory of OBJ frames (frame_00000.obj, ...: the tracks projected back to vertices).
// A blendshape model (FaceModel::channels) writes its weights instead: .csv (t, then its channel names) or
// .npy (frames x channels float32).
// Each file is written atomically; a directory's frames are written one by one.
#pragma once

#include <string>

#include "core/model/face_model.h"

namespace speechmesh {

// Throws Error naming `path` when the extension is none of these or the directory cannot be made.
void WriteTracks(const std::string& path, const FaceModel& model, const Tracks& params);

}  // namespace speechmesh
