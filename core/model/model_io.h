// The model file: one self-describing, versioned msgpack document, written atomically.
//
//   [ {"format": "speechmesh-model", "version": 1, "sha256": HEX}, PAYLOAD ]
//
// PAYLOAD is a msgpack binary holding a map with every setting used (feature set, feature configuration as
// TOML, inventory, rates), the PCA (mean, basis, variances), the regressor (forest nodes or ridge weights),
// the low-pass cut-offs, the landmarks, the neutral face, the topology and a training summary. The SHA-256
// of PAYLOAD is checked at load. A truncated, corrupt, wrong-version or wrong-kind file gives a
// speechmesh::Error naming the file and what is wrong.
#pragma once

#include <string>
#include <string_view>

#include "core/model/face_model.h"

namespace speechmesh {

inline constexpr int kModelVersion = 1;

std::string SerializeModel(const FaceModel& model);
FaceModel DeserializeModel(std::string_view bytes, const std::string& name);
void SaveModel(const std::string& path, const FaceModel& model);
FaceModel LoadModel(const std::string& path);
// The checksum recorded in a model file's header (no full load).
std::string ModelChecksum(const std::string& path);

}  // namespace speechmesh
