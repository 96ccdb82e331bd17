// Live Link Face's CSV (what the iPhone app exports with a take, and what Unreal's Live Link Face importer
// and Blender add-ons read): a header
//   Timecode,BlendShapeCount,EyeBlinkLeft,...,TongueOut,HeadYaw,HeadPitch,HeadRoll,LeftEyeYaw,LeftEyePitch,
//   LeftEyeRoll,RightEyeYaw,RightEyePitch,RightEyeRoll
// (ARKit's 52 names with the first letter capitalised, in ARKit's order, then nine rotations), then one row
// per frame: the timecode HH:MM:SS:FF.mmm (FF the frame within the second at the take's rate, .mmm the
// sub-frame in thousandths), the count 61, and the 61 values.
#pragma once

#include <string>
#include <vector>

#include "core/base/matrix.h"

namespace speechmesh {

// `weights` (frames x names.size(), at `fps`) as a Live Link Face CSV at `out_fps` (the app records at 60):
// each column named in `names` (ARKit's spelling, e.g. "jawOpen") is resampled linearly to the output
// frames; every other blendshape and the rotations are 0. The timecode starts at 00:00:00:00.000.
// Written atomically; throws speechmesh::Error naming the path or an unknown name.
void WriteLiveLinkCsv(const std::string& path, const std::vector<std::string>& names,
                      const FeatureMatrix& weights, double fps, double out_fps = 60.0);

}  // namespace speechmesh
