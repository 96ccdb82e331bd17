#include "exporters/gltf_buffers.h"

#include <cstring>

namespace speechmesh {

int AddView(tinygltf::Model& g, const void* data, std::size_t bytes, int target) {
  auto& buf = g.buffers[0].data;
  while (buf.size() % 4 != 0) buf.push_back(0);
  const std::size_t offset = buf.size();
  buf.resize(offset + bytes);
  std::memcpy(buf.data() + offset, data, bytes);
  tinygltf::BufferView v;
  v.buffer = 0;
  v.byteOffset = offset;
  v.byteLength = bytes;
  if (target != 0) v.target = target;
  g.bufferViews.push_back(v);
  return static_cast<int>(g.bufferViews.size() - 1);
}

int AddAccessor(tinygltf::Model& g, int view, int component, int type, std::size_t count,
                const std::vector<double>& min, const std::vector<double>& max) {
  tinygltf::Accessor a;
  a.bufferView = view;
  a.componentType = component;
  a.type = type;
  a.count = count;
  a.minValues = min;
  a.maxValues = max;
  g.accessors.push_back(a);
  return static_cast<int>(g.accessors.size() - 1);
}

}  // namespace speechmesh
