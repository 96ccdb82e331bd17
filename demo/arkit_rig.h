// The demo rig's articulators as ARKit blendshape weights: what a face-capture app (Live Link Face) would
// record of the demo's synthetic speaker, for `corpus synth --channels arkit`.
//
// The mapping, articulator by articulator (demo/face_rig.h names them; every weight clamped to [0, 1]):
//   jaw    -> jawOpen = jaw
//   close  -> mouthClose = jaw * close (the lips held together against the open jaw: at closure 1
//             jawOpen - mouthClose, ARKit's lip opening, is 0 whatever the jaw does)
//   round  -> mouthFunnel = round * jaw (rounded and open: o, aw), mouthPucker = round * (1 - jaw)
//             (rounded and nearly closed: u, w)
//   tuck   -> mouthRollLower = tuck (the lower lip drawn in under the upper teeth: f, v)
//   press  -> mouthPressLeft = mouthPressRight = press, mouthRollUpper = press / 2 (a pressed closure
//             rolls the upper lip in a little)
//   spread -> mouthStretchLeft = mouthStretchRight = spread, mouthSmileLeft = mouthSmileRight =
//             0.4 * spread (the rig has no smile: spread lips raise the corners a little)
//   raise  -> mouthUpperUpLeft = mouthUpperUpRight = raise
//   jaw, close -> mouthLowerDownLeft = mouthLowerDownRight = 0.3 * jaw * (1 - close) (the lower lip drops
//             a little beyond what the jaw carries while the lips are apart)
//   blink  -> eyeBlinkLeft = eyeBlinkRight = blink
//   brow   -> browInnerUp = browOuterUpLeft = browOuterUpRight = brow
//
// Pure functions; thread-safe.
#pragma once

#include <span>
#include <string>
#include <vector>

#include "demo/face_rig.h"

namespace speechmesh {

// The 21 channels, in the corpus's column order (ARKit's spelling).
const std::vector<std::string>& DemoArkitChannels();
// The weights of one articulation; out.size() == DemoArkitChannels().size().
void DemoArkitWeights(const Articulation& a, std::span<float> out);

}  // namespace speechmesh
