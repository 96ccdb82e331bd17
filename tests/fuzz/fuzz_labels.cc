// Fuzz target: every label format (HTK lab, TextGrid, JSON alignment, plain) and the detection, through
// the installed inventory; what parses is also streamed into S, as a daemon would.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "core/base/error.h"
#include "core/speech/features.h"
#include "core/speech/labels.h"
#include "core/speech/phonemes.h"

namespace {
const speechmesh::PhonemeInventory& Inventory() {
  static const auto inv = speechmesh::PhonemeInventory::Load(SPEECHMESH_CONFIG_DIR "/phonemes.toml",
                                                             SPEECHMESH_CONFIG_DIR "/phone-maps");
  return inv;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace speechmesh;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  for (LabelFormat f : {LabelFormat::kAuto, LabelFormat::kHtk, LabelFormat::kPlain, LabelFormat::kTextGrid,
                        LabelFormat::kJson}) {
    try {
      LabelReadOptions o;
      o.format = f;
      const LabelSequence l = ParseLabels(text, "fuzz", Inventory(), o);
      if (!l.labels.empty() && l.labels.back().end < 600 * 1000000LL) {
        const auto frames = static_cast<std::int64_t>(l.labels.back().end / 20000) + 1;
        ComputeSpv(l, frames, FeatureConfig{}, Inventory());
      }
    } catch (const Error&) {
    }
  }
  return 0;
}
