// Blendshape weights for avatars from a face's mouth: the ARKit, VRM 0.x and Meta (Oculus LipSync) channels
// an avatar needs, measured on the five lip landmarks of any speechmesh face (a mesh model's output,
// back-projected) or read back from a blendshape model's own ARKit weights. Every weight is in [0, 1]; a
// neutral face gives 0 on every channel.
//
// Pure functions: thread-safe, no allocation but ChannelNames' static table.
#pragma once

#include <Eigen/Core>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/base/matrix.h"
#include "core/face/corpus.h"
#include "core/face/pca.h"

namespace speechmesh {

// ARKit's 52 blendshape names (ARFaceAnchor.BlendShapeLocation), in the order Live Link Face writes them,
// spelled as ARKit does (jawOpen); Live Link Face's CSV capitalises the first letter (JawOpen).
std::span<const std::string_view> ArkitBlendshapeNames();

enum class ChannelSet { kArkit, kVrm, kMeta };
// "arkit", "vrm" or "meta"; throws speechmesh::Error naming the text otherwise.
ChannelSet ParseChannelSet(std::string_view name);
std::span<const std::string_view> ChannelNames(ChannelSet set);

// The five lip landmarks' positions.
struct MouthPoints {
  Eigen::Vector3f upper_lip, lower_lip, mouth_left, mouth_right, chin;
};

// The five landmarks of the face with parameters `y`. Throws speechmesh::Error when one is missing.
MouthPoints MouthPointsOf(const PcaModel& pca, const Landmarks& landmarks, std::span<const float> y);

// The measurements' full-scale values (MouthShape); the defaults are the largest values the demo face
// reaches in speech (95th percentile, rounded).
struct MouthScale {
  double lips_full = 0.15;
  double jaw_full = 0.17;
  double round_full = 0.10;
  double stretch_full = 0.03;
  double smile_full = 0.05;
};

// A face's own full scales: the 95th percentile of each measurement's positive values (lips, jaw, -spread,
// spread) over `frames` (rows of parameters), floored at 0.01. A landmark model (one trained on a video's
// tracked lips) learns its scale thus; the defaults above are the demo face's.
MouthScale LearnMouthScale(const PcaModel& pca, const Landmarks& landmarks, std::span<const float> neutral,
                           const Eigen::MatrixXf& frames);

// The measurements, each divided by the neutral face's mouth width w0 (so that they do not depend on the
// face's size or units), taken against the neutral face, and brought to [0, 1] by MouthScale:
//   o = clamp((|upper_lip - lower_lip| - neutral's) / w0 / lips_full)          lips apart
//   j = clamp((|chin - upper_lip| - neutral's) / w0 / jaw_full)               jaw dropped
//   r = clamp(-spread / round_full), s = clamp(spread / stretch_full)         rounded, stretched
//     with spread = (|mouth_left - mouth_right| - neutral's) / w0
//   m = clamp(((mouth_left.y + mouth_right.y) / 2 - upper_lip.y - neutral's) / w0 / smile_full)   (+y up)
struct MouthShape {
  double open = 0.0, jaw = 0.0, round = 0.0, stretch = 0.0, smile = 0.0;
};
MouthShape MouthShapeOf(const MouthPoints& face, const MouthPoints& neutral, const MouthScale& scale = {});
// A blendshape model's shape, read back from its ARKit-named weights (the inverse of ShapeWeights):
// j = jawOpen, o = clamp(jawOpen - mouthClose + mouthLowerDown), r = clamp(mouthFunnel + mouthPucker),
// s = clamp(mouthStretch), left and right averaged; an absent channel reads 0.
MouthShape MouthShapeOfArkit(std::span<const std::string> names, std::span<const float> weights);
// `set`'s channels (out.size() == ChannelNames(set).size()) of a shape:
//   ARKit: jawOpen = j; mouthClose = clamp(j - o) (lips held together while the jaw is open: p, b, m);
//     mouthFunnel = r o; mouthPucker = r (1 - o); mouthStretchLeft = mouthStretchRight = s;
//     mouthLowerDownLeft = mouthLowerDownRight = clamp(o - j); mouthSmileLeft = mouthSmileRight = m.
//   VRM 0.x (BlendShapePreset, as VMC receivers name them): A = o (1 - r)(1 - s); E = o s; I = (1 - o) s;
//     O = o r; U = (1 - o) r.
//   Meta: MetaWeights; `phone` and `closure` serve it, the others ignore them.
void ShapeWeights(ChannelSet set, const MouthShape& shape, std::span<float> out, std::string_view phone = {},
                  float closure = 0.0f);

// The index in ChannelNames(kMeta) of an ARPAbet phoneme's viseme, 0 for silence, -1 for a name it does not
// know (then it adds no viseme). Consonants 1..9: p b m -> PP; f v -> FF; th dh -> TH; t d -> DD;
// k g ng -> kk; ch jh sh zh -> CH; s z -> SS; n l -> nn; r er -> RR. Vowels 10..14: aa ae ah aw ay hh -> aa;
// eh ey -> E; ih iy y -> ih; ao ow oy -> oh; uh uw w -> ou.
int MetaVisemeOf(std::string_view phone);
// Meta's 15 weights (sil PP FF TH DD kk CH SS nn RR aa E ih oh ou) of a shape, the phoneme labelled at the
// frame (empty: none known) and the frame's closure weight: aa, E, ih, oh, ou are VRM's A, E, I, O, U; the
// phoneme's consonant viseme is 1 - o (so it never fights an open mouth; a vowel or silence adds none);
// without a phoneme, PP = closure; sil = clamp(1 - the sum of the others).
void MetaWeights(const MouthShape& shape, std::string_view phone, float closure, std::span<float> out);

// The weights of `set`'s channels (out.size() == ChannelNames(set).size()) for `face` against `neutral`.
void MouthWeights(ChannelSet set, const MouthPoints& face, const MouthPoints& neutral, std::span<float> out,
                  const MouthScale& scale = {}, std::string_view phone = {}, float closure = 0.0f);

// The set an avatar gets by default from a model with these channels (empty: a mesh or landmark model):
// a blendshape model's own kind, ARKit; a mesh model's VRM visemes.
ChannelSet DefaultAvatarChannels(std::span<const std::string> model_channels);

// What an avatar is sent for `set` by a model with these channels (empty: a mesh model): a mesh model's
// ChannelNames(set); a blendshape model's own ARKit-named channels for kArkit, VRM's five for kVrm.
std::vector<std::string> AvatarChannels(std::span<const std::string> model_channels, ChannelSet set);
// A blendshape model's frame (its weights, in model_channels' order) as AvatarChannels(model_channels,
// set), each clamped to [0, 1]. out.size() == that list's size. `phone` and `closure` serve kMeta.
void BlendshapeAvatarWeights(ChannelSet set, std::span<const std::string> model_channels,
                             std::span<const float> weights, std::span<float> out,
                             std::string_view phone = {}, float closure = 0.0f);

// Every frame of `y` (frames x D) as `set`'s weights (frames x channels), against the neutral face `neutral`.
// `phones` (kMeta): the phoneme labelled at each frame (empty: none known).
FeatureMatrix MouthWeightTracks(ChannelSet set, const PcaModel& pca, const Landmarks& landmarks,
                                std::span<const float> neutral, const Eigen::MatrixXf& y,
                                const MouthScale& scale = {}, std::span<const std::string> phones = {});

}  // namespace speechmesh
