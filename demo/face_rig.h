// A face to animate and the rig that animates it, for the synthetic performance capture of the demo corpus.
//
// MakeProceduralFace() builds a head mesh in code: a face mask of fixed topology (about 3,000 vertices)
// with forehead, brow ridge, eye sockets, nose, cheeks, chin and a jaw line, and an upper and a lower lip
// that meet along a lip line between two corners (a slit in the topology, slightly parted at rest).
//
// FaceRig deforms any face mesh given its landmarks: jaw opening (rotation about a hinge behind and above the
// chin), lip closure and compression, rounding and protrusion, spread, upper-lip raise, lower-lip tuck
// (labiodentals), blinks and brow raise, as smooth fields weighted by distance from the landmarks. At
// closure 1 the two lip-centre landmarks meet exactly, whatever the jaw does.
//
// Pure functions of their inputs; FaceRig is immutable after construction and safe to share.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "core/face/corpus.h"
#include "core/face/mesh.h"

namespace speechmesh {

struct ProceduralFace {
  Mesh mesh;
  Landmarks landmarks;  // the five required plus nose_tip, forehead, left_eye, right_eye
};
ProceduralFace MakeProceduralFace();

// The articulator values that pose the face; 0 is the rest pose.
struct Articulation {
  double jaw = 0.0;    // 0 closed jaw .. 1 wide open
  double close = 0.0;  // lip closure: 1 brings the lip centres together
  double press = 0.0;  // lip compression of a held closure
  double round = 0.0;  // rounding and protrusion
  double spread = 0.0;
  double raise = 0.0;  // upper-lip raise
  double tuck = 0.0;   // lower lip to the upper teeth (f, v)
  double blink = 0.0;
  double brow = 0.0;

  static constexpr int kCount = 9;
  static const std::array<const char*, kCount>& Names();
  std::array<double, kCount> ToArray() const;
  static Articulation FromArray(const std::array<double, kCount>& a);
};

class FaceRig {
 public:
  // Throws speechmesh::Error if a landmark is missing or out of range.
  FaceRig(const Mesh& mesh, const Landmarks& landmarks);

  Vertices Pose(const Articulation& a) const;
  // Distance between the upper- and lower-lip centre landmarks of `v`.
  double LipDistance(const Vertices& v) const;
  double mouth_width() const { return width_; }
  // The vertices around the lips that the rig moves (for lip vertex error).
  std::vector<int> MouthRegion() const;
  const Mesh& mesh() const { return mesh_; }
  const Landmarks& landmarks() const { return landmarks_; }

 private:
  Mesh mesh_;
  Landmarks landmarks_;
  double width_ = 1.0;
  Eigen::Vector3f centre_;
  Eigen::Vector3f hinge_;
  std::vector<float> jaw_w_, lip_w_, close_up_w_, close_low_w_, eye_w_, brow_w_;
};

}  // namespace speechmesh
