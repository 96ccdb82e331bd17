// Face landmarks in a grey image (dlib): its HOG frontal face detector finds the face, and its 68-point
// shape predictor (libdlib-data's shape_predictor_68_face_landmarks.dat) its landmarks. The predictor's
// points come out in whole pixels, so it runs on the face's region upscaled until the face is
// `face_pixels` wide and the points are scaled back: sub-pixel landmarks for small mouths. The only
// translation unit that includes dlib's headers.
//
// Allocates; not thread-safe (one tracker, one thread). The model loads in about a second; Track() takes
// milliseconds.
#pragma once

#include <memory>
#include <optional>
#include <string>

#include "core/face/landmark_take.h"
#include "importers/video_decoder.h"

namespace speechmesh {

inline constexpr const char* kDlibShapeModel = "/usr/share/dlib/shape_predictor_68_face_landmarks.dat";

struct FaceTrackerOptions {
  std::string model = kDlibShapeModel;
  double face_pixels = 320.0;    // the predictor runs on the face region scaled to this width
  double detect_pixels = 360.0;  // the detector runs on the image scaled so that its shorter side is this
  double region_margin = 0.3;    // of the face box, on each side of the upscaled region
};

class FaceTracker {
 public:
  // Throws speechmesh::Error naming the model file when it is missing or not a shape predictor.
  explicit FaceTracker(const FaceTrackerOptions& options = {});
  ~FaceTracker();
  FaceTracker(const FaceTracker&) = delete;
  FaceTracker& operator=(const FaceTracker&) = delete;

  // The largest face's 68 points in image pixels (y down), or nothing when no face is found.
  std::optional<Points2> Track(const GreyFrame& frame);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace speechmesh
