#include "core/face/mouth_channels.h"

#include <algorithm>
#include <array>
#include <string>
#include <vector>

#include "core/base/error.h"

namespace speechmesh {
namespace {

constexpr std::array<std::string_view, 8> kArkit = {
    "jawOpen",          "mouthClose",        "mouthFunnel",        "mouthPucker",
    "mouthStretchLeft", "mouthStretchRight", "mouthLowerDownLeft", "mouthLowerDownRight"};
constexpr std::array<std::string_view, 5> kVrm = {"A", "I", "U", "E", "O"};

constexpr std::array<std::string_view, 52> kArkitAll = {"eyeBlinkLeft",
                                                        "eyeLookDownLeft",
                                                        "eyeLookInLeft",
                                                        "eyeLookOutLeft",
                                                        "eyeLookUpLeft",
                                                        "eyeSquintLeft",
                                                        "eyeWideLeft",
                                                        "eyeBlinkRight",
                                                        "eyeLookDownRight",
                                                        "eyeLookInRight",
                                                        "eyeLookOutRight",
                                                        "eyeLookUpRight",
                                                        "eyeSquintRight",
                                                        "eyeWideRight",
                                                        "jawForward",
                                                        "jawRight",
                                                        "jawLeft",
                                                        "jawOpen",
                                                        "mouthClose",
                                                        "mouthFunnel",
                                                        "mouthPucker",
                                                        "mouthRight",
                                                        "mouthLeft",
                                                        "mouthSmileLeft",
                                                        "mouthSmileRight",
                                                        "mouthFrownLeft",
                                                        "mouthFrownRight",
                                                        "mouthDimpleLeft",
                                                        "mouthDimpleRight",
                                                        "mouthStretchLeft",
                                                        "mouthStretchRight",
                                                        "mouthRollLower",
                                                        "mouthRollUpper",
                                                        "mouthShrugLower",
                                                        "mouthShrugUpper",
                                                        "mouthPressLeft",
                                                        "mouthPressRight",
                                                        "mouthLowerDownLeft",
                                                        "mouthLowerDownRight",
                                                        "mouthUpperUpLeft",
                                                        "mouthUpperUpRight",
                                                        "browDownLeft",
                                                        "browDownRight",
                                                        "browInnerUp",
                                                        "browOuterUpLeft",
                                                        "browOuterUpRight",
                                                        "cheekPuff",
                                                        "cheekSquintLeft",
                                                        "cheekSquintRight",
                                                        "noseSneerLeft",
                                                        "noseSneerRight",
                                                        "tongueOut"};

double Clamp01(double v) { return std::clamp(v, 0.0, 1.0); }

}  // namespace

std::span<const std::string_view> ArkitBlendshapeNames() { return kArkitAll; }

ChannelSet ParseChannelSet(std::string_view name) {
  if (name == "arkit") return ChannelSet::kArkit;
  if (name == "vrm") return ChannelSet::kVrm;
  throw Error("channels '" + std::string(name) + "': arkit or vrm");
}

std::span<const std::string_view> ChannelNames(ChannelSet set) {
  if (set == ChannelSet::kArkit) return kArkit;
  return kVrm;
}

MouthPoints MouthPointsOf(const PcaModel& pca, const Landmarks& l, std::span<const float> y) {
  for (int v : {l.upper_lip, l.lower_lip, l.mouth_left, l.mouth_right, l.chin}) {
    if (v < 0) throw Error("mouth weights: the model lacks one of its five lip landmarks");
  }
  return {pca.Vertex(y, l.upper_lip), pca.Vertex(y, l.lower_lip), pca.Vertex(y, l.mouth_left),
          pca.Vertex(y, l.mouth_right), pca.Vertex(y, l.chin)};
}

MouthShape MouthShapeOf(const MouthPoints& f, const MouthPoints& n, const MouthScale& k) {
  const double w0 = std::max(1e-9, static_cast<double>((n.mouth_left - n.mouth_right).norm()));
  const auto rel = [&](const Eigen::Vector3f& a, const Eigen::Vector3f& b, const Eigen::Vector3f& na,
                       const Eigen::Vector3f& nb) {
    return (static_cast<double>((a - b).norm()) - static_cast<double>((na - nb).norm())) / w0;
  };
  const double lips = rel(f.upper_lip, f.lower_lip, n.upper_lip, n.lower_lip);
  const double jaw = rel(f.chin, f.upper_lip, n.chin, n.upper_lip);
  const double spread = rel(f.mouth_left, f.mouth_right, n.mouth_left, n.mouth_right);
  return {Clamp01(lips / k.lips_full), Clamp01(jaw / k.jaw_full), Clamp01(-spread / k.round_full),
          Clamp01(spread / k.stretch_full)};
}

MouthShape MouthShapeOfArkit(std::span<const std::string> names, std::span<const float> weights) {
  const auto w = [&](std::string_view name) {
    for (std::size_t i = 0; i < names.size() && i < weights.size(); ++i)
      if (names[i] == name) return static_cast<double>(weights[i]);
    return 0.0;
  };
  const double jaw = Clamp01(w("jawOpen"));
  const double lower = 0.5 * (w("mouthLowerDownLeft") + w("mouthLowerDownRight"));
  return {Clamp01(jaw - w("mouthClose") + lower), jaw, Clamp01(w("mouthFunnel") + w("mouthPucker")),
          Clamp01(0.5 * (w("mouthStretchLeft") + w("mouthStretchRight")))};
}

void ShapeWeights(ChannelSet set, const MouthShape& m, std::span<float> out) {
  const double o = m.open, j = m.jaw, r = m.round, s = m.stretch;
  const auto names = ChannelNames(set);
  if (out.size() != names.size()) throw Error("mouth weights: " + std::to_string(names.size()) + " channels");
  if (set == ChannelSet::kArkit) {
    const double values[] = {j, Clamp01(j - o), r * o, r * (1.0 - o), s, s, Clamp01(o - j), Clamp01(o - j)};
    static_assert(std::size(values) == kArkit.size());
    for (std::size_t i = 0; i < out.size(); ++i) out[i] = static_cast<float>(values[i]);
    return;
  }
  const double values[] = {o * (1.0 - r) * (1.0 - s), (1.0 - o) * s, (1.0 - o) * r, o * s, o * r};
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = static_cast<float>(Clamp01(values[i]));
}

void MouthWeights(ChannelSet set, const MouthPoints& f, const MouthPoints& n, std::span<float> out,
                  const MouthScale& k) {
  ShapeWeights(set, MouthShapeOf(f, n, k), out);
}

std::vector<std::string> AvatarChannels(std::span<const std::string> model_channels, ChannelSet set) {
  std::vector<std::string> out;
  if (model_channels.empty() || set != ChannelSet::kArkit) {
    for (std::string_view n : ChannelNames(set)) out.emplace_back(n);
    return out;
  }
  for (const std::string& n : model_channels)
    if (std::find(kArkitAll.begin(), kArkitAll.end(), n) != kArkitAll.end()) out.push_back(n);
  return out;
}

void BlendshapeAvatarWeights(ChannelSet set, std::span<const std::string> model_channels,
                             std::span<const float> weights, std::span<float> out) {
  if (set != ChannelSet::kArkit) {
    ShapeWeights(set, MouthShapeOfArkit(model_channels, weights), out);
    return;
  }
  std::size_t k = 0;
  for (std::size_t i = 0; i < model_channels.size() && i < weights.size(); ++i) {
    if (std::find(kArkitAll.begin(), kArkitAll.end(), model_channels[i]) == kArkitAll.end()) continue;
    if (k >= out.size()) throw Error("avatar weights: more ARKit channels than the output holds");
    out[k++] = static_cast<float>(Clamp01(weights[i]));
  }
  if (k != out.size())
    throw Error("avatar weights: " + std::to_string(k) + " ARKit channels, not " +
                std::to_string(out.size()));
}

FeatureMatrix MouthWeightTracks(ChannelSet set, const PcaModel& pca, const Landmarks& landmarks,
                                std::span<const float> neutral, const Eigen::MatrixXf& y,
                                const MouthScale& scale) {
  const MouthPoints rest = MouthPointsOf(pca, landmarks, neutral);
  const auto names = ChannelNames(set);
  FeatureMatrix w(y.rows(), static_cast<Eigen::Index>(names.size()));
  std::vector<float> row(names.size()), frame(static_cast<std::size_t>(y.cols()));
  for (Eigen::Index k = 0; k < y.rows(); ++k) {
    for (Eigen::Index d = 0; d < y.cols(); ++d) frame[static_cast<std::size_t>(d)] = y(k, d);
    MouthWeights(set, MouthPointsOf(pca, landmarks, frame), rest, row, scale);
    for (std::size_t i = 0; i < row.size(); ++i) w(k, static_cast<Eigen::Index>(i)) = row[i];
  }
  return w;
}

}  // namespace speechmesh
