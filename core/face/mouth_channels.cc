#include "core/face/mouth_channels.h"

#include <algorithm>
#include <array>
#include <string>
#include <vector>

#include "core/base/error.h"

namespace speechmesh {
namespace {

constexpr std::array<std::string_view, 10> kArkit = {
    "jawOpen",           "mouthClose",         "mouthFunnel",         "mouthPucker",    "mouthStretchLeft",
    "mouthStretchRight", "mouthLowerDownLeft", "mouthLowerDownRight", "mouthSmileLeft", "mouthSmileRight"};
constexpr std::array<std::string_view, 5> kVrm = {"A", "I", "U", "E", "O"};
constexpr std::array<std::string_view, 15> kMeta = {"sil", "PP", "FF", "TH", "DD", "kk", "CH", "SS",
                                                    "nn",  "RR", "aa", "E",  "ih", "oh", "ou"};
// ARPAbet (arpabet39) -> Meta viseme index.
constexpr std::pair<std::string_view, int> kMetaOf[] = {
    {"sil", 0}, {"p", 1},   {"b", 1},   {"m", 1},   {"f", 2},   {"v", 2},   {"th", 3},  {"dh", 3},
    {"t", 4},   {"d", 4},   {"k", 5},   {"g", 5},   {"ng", 5},  {"ch", 6},  {"jh", 6},  {"sh", 6},
    {"zh", 6},  {"s", 7},   {"z", 7},   {"n", 8},   {"l", 8},   {"r", 9},   {"er", 9},  {"aa", 10},
    {"ae", 10}, {"ah", 10}, {"aw", 10}, {"ay", 10}, {"hh", 10}, {"eh", 11}, {"ey", 11}, {"ih", 12},
    {"iy", 12}, {"y", 12},  {"ao", 13}, {"ow", 13}, {"oy", 13}, {"uh", 14}, {"uw", 14}, {"w", 14}};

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
  if (name == "meta") return ChannelSet::kMeta;
  throw Error("channels '" + std::string(name) + "': arkit, vrm or meta");
}

std::span<const std::string_view> ChannelNames(ChannelSet set) {
  if (set == ChannelSet::kArkit) return kArkit;
  if (set == ChannelSet::kMeta) return kMeta;
  return kVrm;
}

MouthPoints MouthPointsOf(const PcaModel& pca, const Landmarks& l, std::span<const float> y) {
  for (int v : {l.upper_lip, l.lower_lip, l.mouth_left, l.mouth_right, l.chin}) {
    if (v < 0) throw Error("mouth weights: the model lacks one of its five lip landmarks");
  }
  return {pca.Vertex(y, l.upper_lip), pca.Vertex(y, l.lower_lip), pca.Vertex(y, l.mouth_left),
          pca.Vertex(y, l.mouth_right), pca.Vertex(y, l.chin)};
}

namespace {
// How far the corners rose against the upper lip's centre since the neutral face, over w0 (+y up).
double CornerLift(const MouthPoints& f, const MouthPoints& n, double w0) {
  const auto lift = [](const MouthPoints& p) {
    return 0.5 * static_cast<double>(p.mouth_left.y() + p.mouth_right.y()) -
           static_cast<double>(p.upper_lip.y());
  };
  return (lift(f) - lift(n)) / w0;
}
}  // namespace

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
          Clamp01(spread / k.stretch_full), Clamp01(CornerLift(f, n, w0) / k.smile_full)};
}

ChannelSet DefaultAvatarChannels(std::span<const std::string> model_channels) {
  return model_channels.empty() ? ChannelSet::kVrm : ChannelSet::kArkit;
}

MouthScale LearnMouthScale(const PcaModel& pca, const Landmarks& landmarks, std::span<const float> neutral,
                           const Eigen::MatrixXf& frames) {
  const MouthPoints n = MouthPointsOf(pca, landmarks, neutral);
  // The raw measurements: a scale of 1 and no clamp.
  const double w0 = std::max(1e-9, static_cast<double>((n.mouth_left - n.mouth_right).norm()));
  const auto rel = [&](const Eigen::Vector3f& a, const Eigen::Vector3f& b, const Eigen::Vector3f& na,
                       const Eigen::Vector3f& nb) {
    return (static_cast<double>((a - b).norm()) - static_cast<double>((na - nb).norm())) / w0;
  };
  std::vector<double> lips, jaw, round, stretch, smile;
  std::vector<float> y(static_cast<std::size_t>(frames.cols()));
  for (Eigen::Index k = 0; k < frames.rows(); ++k) {
    for (Eigen::Index d = 0; d < frames.cols(); ++d) y[static_cast<std::size_t>(d)] = frames(k, d);
    const MouthPoints f = MouthPointsOf(pca, landmarks, y);
    const double l = rel(f.upper_lip, f.lower_lip, n.upper_lip, n.lower_lip);
    const double j = rel(f.chin, f.upper_lip, n.chin, n.upper_lip);
    const double s = rel(f.mouth_left, f.mouth_right, n.mouth_left, n.mouth_right);
    if (l > 0) lips.push_back(l);
    if (j > 0) jaw.push_back(j);
    if (s < 0) round.push_back(-s);
    if (s > 0) stretch.push_back(s);
    if (const double c = CornerLift(f, n, w0); c > 0) smile.push_back(c);
  }
  const auto p95 = [](std::vector<double> v) {
    if (v.empty()) return 0.01;
    std::sort(v.begin(), v.end());
    return std::max(0.01, v[static_cast<std::size_t>(0.95 * static_cast<double>(v.size() - 1))]);
  };
  return {p95(lips), p95(jaw), p95(round), p95(stretch), p95(smile)};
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
          Clamp01(0.5 * (w("mouthStretchLeft") + w("mouthStretchRight"))),
          Clamp01(0.5 * (w("mouthSmileLeft") + w("mouthSmileRight")))};
}

int MetaVisemeOf(std::string_view phone) {
  for (const auto& [name, v] : kMetaOf)
    if (name == phone) return v;
  return -1;
}

void MetaWeights(const MouthShape& m, std::string_view phone, float closure, std::span<float> out) {
  if (out.size() != kMeta.size()) throw Error("meta visemes: 15 channels");
  float vrm[5];
  ShapeWeights(ChannelSet::kVrm, m, vrm);  // A I U E O
  std::fill(out.begin(), out.end(), 0.0f);
  out[10] = vrm[0];
  out[11] = vrm[3];
  out[12] = vrm[1];
  out[13] = vrm[4];
  out[14] = vrm[2];
  const int v = phone.empty() ? -1 : MetaVisemeOf(phone);
  if (v >= 1 && v <= 9) out[static_cast<std::size_t>(v)] = static_cast<float>(Clamp01(1.0 - m.open));
  if (phone.empty()) out[1] = static_cast<float>(Clamp01(closure));
  double rest = 1.0;
  for (std::size_t i = 1; i < out.size(); ++i) rest -= out[i];
  out[0] = static_cast<float>(Clamp01(rest));
}

void ShapeWeights(ChannelSet set, const MouthShape& m, std::span<float> out, std::string_view phone,
                  float closure) {
  if (set == ChannelSet::kMeta) {
    MetaWeights(m, phone, closure, out);
    return;
  }
  const double o = m.open, j = m.jaw, r = m.round, s = m.stretch, sm = m.smile;
  const auto names = ChannelNames(set);
  if (out.size() != names.size()) throw Error("mouth weights: " + std::to_string(names.size()) + " channels");
  if (set == ChannelSet::kArkit) {
    const double values[] = {
        j, Clamp01(j - o), r * o, r * (1.0 - o), s, s, Clamp01(o - j), Clamp01(o - j), sm, sm};
    static_assert(std::size(values) == kArkit.size());
    for (std::size_t i = 0; i < out.size(); ++i) out[i] = static_cast<float>(values[i]);
    return;
  }
  const double values[] = {o * (1.0 - r) * (1.0 - s), (1.0 - o) * s, (1.0 - o) * r, o * s, o * r};
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = static_cast<float>(Clamp01(values[i]));
}

void MouthWeights(ChannelSet set, const MouthPoints& f, const MouthPoints& n, std::span<float> out,
                  const MouthScale& k, std::string_view phone, float closure) {
  ShapeWeights(set, MouthShapeOf(f, n, k), out, phone, closure);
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
                             std::span<const float> weights, std::span<float> out, std::string_view phone,
                             float closure) {
  if (set != ChannelSet::kArkit) {
    ShapeWeights(set, MouthShapeOfArkit(model_channels, weights), out, phone, closure);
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
                                const MouthScale& scale, std::span<const std::string> phones) {
  const MouthPoints rest = MouthPointsOf(pca, landmarks, neutral);
  const auto names = ChannelNames(set);
  FeatureMatrix w(y.rows(), static_cast<Eigen::Index>(names.size()));
  std::vector<float> row(names.size()), frame(static_cast<std::size_t>(y.cols()));
  for (Eigen::Index k = 0; k < y.rows(); ++k) {
    for (Eigen::Index d = 0; d < y.cols(); ++d) frame[static_cast<std::size_t>(d)] = y(k, d);
    const auto at = static_cast<std::size_t>(k);
    MouthWeights(set, MouthPointsOf(pca, landmarks, frame), rest, row, scale,
                 at < phones.size() ? std::string_view(phones[at]) : std::string_view());
    for (std::size_t i = 0; i < row.size(); ++i) w(k, static_cast<Eigen::Index>(i)) = row[i];
  }
  return w;
}

}  // namespace speechmesh
