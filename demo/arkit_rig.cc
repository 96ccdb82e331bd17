#include "demo/arkit_rig.h"

#include <algorithm>

#include "core/base/error.h"

namespace speechmesh {

const std::vector<std::string>& DemoArkitChannels() {
  static const std::vector<std::string> names = {
      "jawOpen",          "mouthClose",        "mouthFunnel",        "mouthPucker",
      "mouthRollLower",   "mouthRollUpper",    "mouthPressLeft",     "mouthPressRight",
      "mouthStretchLeft", "mouthStretchRight", "mouthSmileLeft",     "mouthSmileRight",
      "mouthUpperUpLeft", "mouthUpperUpRight", "mouthLowerDownLeft", "mouthLowerDownRight",
      "eyeBlinkLeft",     "eyeBlinkRight",     "browInnerUp",        "browOuterUpLeft",
      "browOuterUpRight"};
  return names;
}

void DemoArkitWeights(const Articulation& a, std::span<float> out) {
  if (out.size() != DemoArkitChannels().size())
    throw Error("demo ARKit weights: " + std::to_string(DemoArkitChannels().size()) + " channels");
  const auto c = [](double v) { return std::clamp(v, 0.0, 1.0); };
  const double jaw = c(a.jaw), close = c(a.close), round = c(a.round), spread = c(a.spread);
  const double press = c(a.press), raise = c(a.raise), tuck = c(a.tuck), blink = c(a.blink), brow = c(a.brow);
  const double values[] = {jaw,
                           jaw * close,
                           round * jaw,
                           round * (1.0 - jaw),
                           tuck,
                           press / 2,
                           press,
                           press,
                           spread,
                           spread,
                           0.4 * spread,
                           0.4 * spread,
                           raise,
                           raise,
                           0.3 * jaw * (1.0 - close),
                           0.3 * jaw * (1.0 - close),
                           blink,
                           blink,
                           brow,
                           brow,
                           brow};
  static_assert(std::size(values) == 21);
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = static_cast<float>(c(values[i]));
}

}  // namespace speechmesh
