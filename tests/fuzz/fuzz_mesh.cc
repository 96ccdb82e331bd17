// Fuzz target: every mesh reader (OBJ, PLY ASCII and binary, Biwi .vl, NumPy .npy).
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "core/base/error.h"
#include "core/face/mesh.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace speechmesh;
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  try {
    ParseObj(bytes, "fuzz.obj");
  } catch (const Error&) {
  }
  try {
    ParsePly(bytes, "fuzz.ply");
  } catch (const Error&) {
  }
  try {
    ParseVl(bytes, "fuzz.vl");
  } catch (const Error&) {
  }
  try {
    ParseNpy(bytes, "fuzz.npy");
  } catch (const Error&) {
  }
  return 0;
}
