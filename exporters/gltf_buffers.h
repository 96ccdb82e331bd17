// What the glTF writers share: appending data to a model's first buffer as a buffer view, and an accessor
// over a view. Not thread-safe with the model they change.
#pragma once

#include <tiny_gltf.h>

#include <cstddef>
#include <vector>

namespace speechmesh {

// Appends `bytes` of `data` to buffer 0 (4-byte aligned) as a new buffer view (`target` 0: none); returns
// the view's index. Buffer 0 must exist.
int AddView(tinygltf::Model& g, const void* data, std::size_t bytes, int target);
// A new accessor over `view`; returns its index.
int AddAccessor(tinygltf::Model& g, int view, int component, int type, std::size_t count,
                const std::vector<double>& min = {}, const std::vector<double>& max = {});

}  // namespace speechmesh
