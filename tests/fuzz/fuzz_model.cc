// Fuzz target: the model file reader (header, checksum, payload). speechmesh::Error is the expected
// answer to a bad file.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "core/base/error.h"
#include "core/model/model_io.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    const speechmesh::FaceModel m =
        speechmesh::DeserializeModel(std::string_view(reinterpret_cast<const char*>(data), size), "fuzz");
    (void)m;
  } catch (const speechmesh::Error&) {
  }
  return 0;
}
