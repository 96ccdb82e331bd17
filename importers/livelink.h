// A Live Link Face take's CSV (exporters/livelink.h describes the layout) read back: the blendshape
// weights per frame, the head and eye rotations, and each frame's time from its timecode.
#pragma once

#include <string>
#include <vector>

#include "core/base/matrix.h"

namespace speechmesh {

struct LiveLinkTake {
  double fps = 0.0;                    // the take's frame rate (given, or inferred from its timecodes)
  std::vector<std::string> names;      // the blendshape columns, in ARKit's spelling ("jawOpen")
  FeatureMatrix weights;               // frames x names.size()
  std::vector<std::string> rotations;  // "HeadYaw", ... (the columns after the blendshapes)
  FeatureMatrix rotation_values;       // frames x rotations.size()
  std::vector<double> times;           // s, from the first frame's timecode
};

// `fps` 0: inferred from the frame numbers (the smallest of 24, 25, 30, 48, 50, 60, 120 above the largest
// FF seen; 60, the app's rate, for a take too short to tell). Throws speechmesh::Error naming the file,
// the line and what is wrong: a header without Timecode and BlendShapeCount first, a column that is not an
// ARKit blendshape or a known rotation, a row of the wrong width, a timecode that is not HH:MM:SS:FF[.mmm]
// or goes backwards, a weight that is not a finite number.
LiveLinkTake ReadLiveLinkCsv(const std::string& path, double fps = 0.0);

}  // namespace speechmesh
