// A take of 2-D facial landmarks tracked in a video (the 68-point iBUG layout dlib's model finds), made into
// frames a mesh corpus holds (docs/corpus-format.md, "Landmark corpora"):
//   1. pose: each frame is mapped by a similarity transform onto the take's canonical face, fitted on the
//      points speech does not move (the eye corners and the nose), so head motion is removed; coordinates
//      are in units of the inter-ocular distance (between the eyes' centres), y up, the eyes' midpoint at
//      the origin;
//   2. gaps: frames without a face are interpolated linearly between the tracked frames around them; a gap
//      longer than max_gap_s splits the take into segments;
//   3. motion, not identity: the take's closed-lip rest shape (the mean of its most closed frames) is
//      replaced by the corpus's rest shape, and the motion around it scaled by the ratio of the two mouth
//      widths, so that takes of different people share one face.
//
// Pure functions over what they are handed; they allocate. Thread-safe (no shared state).
#pragma once

#include <Eigen/Core>
#include <span>
#include <string>
#include <vector>

namespace speechmesh {

// A landmark corpus's manifest says `[info] layout = "dlib-68"` (corpus import-video writes it).
inline constexpr const char* kLandmarkLayout = "dlib-68";

// Indices into the 68-point layout (0-based).
namespace face68 {
inline constexpr int kPoints = 68;
inline constexpr int kChin = 8;
inline constexpr int kRightEyeFirst = 36;  // 36-41: the subject's right eye (smaller image x)
inline constexpr int kLeftEyeFirst = 42;   // 42-47
inline constexpr int kMouthLeft = 48;      // outer corners (smaller and larger x)
inline constexpr int kMouthRight = 54;
inline constexpr int kInnerLeft = 60;  // inner corners
inline constexpr int kInnerRight = 64;
inline constexpr int kInnerUpper = 62;  // inner lip centres
inline constexpr int kInnerLower = 66;
// The points a similarity transform is fitted on: the nose (27-35) and the four eye corners.
std::span<const int> StablePoints();
// The mouth's points (48-67), for the landmark error.
std::span<const int> MouthPoints();
}  // namespace face68

using Points2 = Eigen::Matrix<double, 2, Eigen::Dynamic>;  // one column per point

// x -> scale * R(angle) * x + translation.
struct Similarity {
  double scale = 1.0;
  double angle = 0.0;  // radians
  Eigen::Vector2d translation = Eigen::Vector2d::Zero();
  Points2 Apply(const Points2& p) const;
  Similarity Inverse() const;
};
// The least-squares similarity taking from's `points` onto to's (Umeyama 1991, no reflection). Throws Error
// when fewer than two points are given or they coincide.
Similarity FitSimilarity(const Points2& from, const Points2& to, std::span<const int> points);

// The inner-lip gap (the mean distance of the three inner-lip pairs 61-67, 62-66, 63-65) and the mouth
// width (48-54) of one shape, in its own units.
double InnerLipGap(const Points2& p);
double MouthWidth(const Points2& p);

struct TrackedFrame {
  double time_s = 0.0;  // the frame's presentation time on the audio's clock
  bool found = false;
  Points2 points;  // image pixels, y down (kPoints columns when found)
};

struct LandmarkTakeOptions {
  double max_gap_s = 0.5;        // a longer run of frames without a face splits the take
  double min_segment_s = 1.0;    // segments shorter than this are dropped
  double rest_quantile = 0.1;    // the rest shape: the frames whose inner-lip gap is in this lowest share
  int canonical_iterations = 3;  // generalised Procrustes passes for the take's canonical face
};

struct LandmarkSegment {
  std::vector<double> times;  // the frames' times (seconds, the source's clock)
  Eigen::MatrixXd frames;     // frames x 2*kPoints, pose-normalised (x0 y0 x1 y1 ...), IOD units, y up
  std::vector<bool> tracked;  // false: interpolated
};

struct HeadMotion {
  double rotation_deg_p95 = 0.0;     // |rotation| removed, 95th percentile over frames, from the median
  double translation_iod_p95 = 0.0;  // translation removed, in IOD, from the median position
  double scale_ratio_p95 = 1.0;      // max(s, 1/s) of the scale removed, against the median
};

struct LandmarkTake {
  std::vector<LandmarkSegment> segments;
  Points2 canonical;  // the take's canonical (mean, pose-normalised) face
  Points2 rest;       // its closed-lip rest shape, pose-normalised
  HeadMotion head;
  int frames = 0;           // input frames
  int tracked = 0;          // of which a face was found in
  int interpolated = 0;     // frames inside kept segments that were interpolated
  int dropped = 0;          // frames outside every kept segment
  double iod_pixels = 0.0;  // the median inter-ocular distance in the image
};

// Pose-normalises a tracked take, fills its short gaps, splits it at long ones. Throws Error (naming
// `source`) when no frame has a face, or no segment is at least min_segment_s long.
LandmarkTake NormalizeLandmarkTake(const std::vector<TrackedFrame>& frames,
                                   const LandmarkTakeOptions& options, const std::string& source);

// The rest shape of a set of pose-normalised frames (rows as in LandmarkSegment::frames): the mean of those
// whose inner-lip gap is within the lowest `quantile`.
Points2 RestShape(const Eigen::MatrixXd& frames, double quantile);

// Motion, not identity: each row r of `frames` becomes target + k (r - rest), k = MouthWidth(target) /
// MouthWidth(rest).
Eigen::MatrixXd Retarget(const Eigen::MatrixXd& frames, const Points2& rest, const Points2& target);

// The landmark jitter in silence: the RMS of the mouth's points' motion between consecutive frames that
// are both `silent`, over those pairs, in the frames' units. `frames` holds x y z per point (a mesh
// sequence's rows). NaN when no two consecutive frames are silent.
double SilenceJitter(
    const Eigen::Ref<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>& frames,
    const std::vector<bool>& silent);

// Rows <-> shapes, and a shape as mesh vertices (x, y, z = 0) in float.
Points2 RowAsPoints(const Eigen::Ref<const Eigen::RowVectorXd>& row);
Eigen::RowVectorXd PointsAsRow(const Points2& p);

}  // namespace speechmesh
