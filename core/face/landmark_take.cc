#include "core/face/landmark_take.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>

#include "core/base/error.h"

namespace speechmesh {

namespace face68 {
namespace {
constexpr std::array<int, 13> kStable = {27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 39, 42, 45};
constexpr std::array<int, 20> kMouth = {48, 49, 50, 51, 52, 53, 54, 55, 56, 57,
                                        58, 59, 60, 61, 62, 63, 64, 65, 66, 67};
}  // namespace
std::span<const int> StablePoints() { return kStable; }
std::span<const int> MouthPoints() { return kMouth; }
}  // namespace face68

namespace {

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(std::clamp(q, 0.0, 1.0) * static_cast<double>(v.size() - 1));
  return v[i];
}

Eigen::Vector2d Centre(const Points2& p, int first, int count) {
  return p.middleCols(first, count).rowwise().mean();
}

// Places a y-up shape so that its eyes' midpoint is at the origin, the line from its right eye's centre to
// its left eye's along +x, and their distance 1.
Points2 EyeFrame(const Points2& p) {
  const Eigen::Vector2d r = Centre(p, face68::kRightEyeFirst, 6), l = Centre(p, face68::kLeftEyeFirst, 6);
  const Eigen::Vector2d d = l - r;
  const double iod = d.norm();
  if (!(iod > 0.0)) throw Error("landmarks: the eyes' centres coincide");
  Similarity s;
  s.scale = 1.0 / iod;
  s.angle = -std::atan2(d.y(), d.x());
  const Eigen::Vector2d mid = 0.5 * (r + l);
  const Eigen::Rotation2Dd rot(s.angle);
  s.translation = -s.scale * (rot * mid);
  return s.Apply(p);
}

double AngleDiff(double a, double b) {
  double d = a - b;
  while (d > std::numbers::pi) d -= 2.0 * std::numbers::pi;
  while (d < -std::numbers::pi) d += 2.0 * std::numbers::pi;
  return d;
}

}  // namespace

Points2 Similarity::Apply(const Points2& p) const {
  const Eigen::Matrix2d r = scale * Eigen::Rotation2Dd(angle).toRotationMatrix();
  return (r * p).colwise() + translation;
}

Similarity Similarity::Inverse() const {
  Similarity inv;
  inv.scale = 1.0 / scale;
  inv.angle = -angle;
  inv.translation = -inv.scale * (Eigen::Rotation2Dd(inv.angle) * translation);
  return inv;
}

Similarity FitSimilarity(const Points2& from, const Points2& to, std::span<const int> points) {
  if (points.size() < 2) throw Error("similarity fit: needs at least two points");
  Eigen::Vector2d mf = Eigen::Vector2d::Zero(), mt = Eigen::Vector2d::Zero();
  for (int i : points) {
    mf += from.col(i);
    mt += to.col(i);
  }
  const double n = static_cast<double>(points.size());
  mf /= n;
  mt /= n;
  double a = 0.0, b = 0.0, var = 0.0;
  for (int i : points) {
    const Eigen::Vector2d x = from.col(i) - mf, y = to.col(i) - mt;
    a += x.dot(y);
    b += x.x() * y.y() - x.y() * y.x();
    var += x.squaredNorm();
  }
  if (!(var > 0.0)) throw Error("similarity fit: the points coincide");
  Similarity s;
  s.angle = std::atan2(b, a);
  s.scale = std::hypot(a, b) / var;
  s.translation = mt - s.scale * (Eigen::Rotation2Dd(s.angle) * mf);
  return s;
}

double InnerLipGap(const Points2& p) {
  return ((p.col(61) - p.col(67)).norm() + (p.col(62) - p.col(66)).norm() + (p.col(63) - p.col(65)).norm()) /
         3.0;
}

double MouthWidth(const Points2& p) {
  return (p.col(face68::kMouthRight) - p.col(face68::kMouthLeft)).norm();
}

Points2 RowAsPoints(const Eigen::Ref<const Eigen::RowVectorXd>& row) {
  Points2 p(2, row.size() / 2);
  for (Eigen::Index i = 0; i < p.cols(); ++i) p.col(i) << row(2 * i), row(2 * i + 1);
  return p;
}

Eigen::RowVectorXd PointsAsRow(const Points2& p) {
  Eigen::RowVectorXd row(2 * p.cols());
  for (Eigen::Index i = 0; i < p.cols(); ++i) {
    row(2 * i) = p(0, i);
    row(2 * i + 1) = p(1, i);
  }
  return row;
}

Points2 RestShape(const Eigen::MatrixXd& frames, double quantile) {
  if (frames.rows() == 0) throw Error("rest shape: no frames");
  std::vector<double> gaps(static_cast<std::size_t>(frames.rows()));
  for (Eigen::Index r = 0; r < frames.rows(); ++r)
    gaps[static_cast<std::size_t>(r)] = InnerLipGap(RowAsPoints(frames.row(r)));
  const double limit = Quantile(gaps, quantile);
  Eigen::RowVectorXd sum = Eigen::RowVectorXd::Zero(frames.cols());
  int n = 0;
  for (Eigen::Index r = 0; r < frames.rows(); ++r) {
    if (gaps[static_cast<std::size_t>(r)] <= limit) {
      sum += frames.row(r);
      ++n;
    }
  }
  return RowAsPoints(sum / n);
}

Eigen::MatrixXd Retarget(const Eigen::MatrixXd& frames, const Points2& rest, const Points2& target) {
  const double wr = MouthWidth(rest);
  if (!(wr > 0.0)) throw Error("retarget: the rest shape's mouth has no width");
  const double k = MouthWidth(target) / wr;
  const Eigen::RowVectorXd r = PointsAsRow(rest), t = PointsAsRow(target);
  Eigen::MatrixXd out(frames.rows(), frames.cols());
  for (Eigen::Index i = 0; i < frames.rows(); ++i) out.row(i) = t + k * (frames.row(i) - r);
  return out;
}

double SilenceJitter(
    const Eigen::Ref<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>& frames,
    const std::vector<bool>& silent) {
  double sum = 0.0;
  long n = 0;
  for (Eigen::Index f = 1; f < frames.rows() && static_cast<std::size_t>(f) < silent.size(); ++f) {
    if (!silent[static_cast<std::size_t>(f)] || !silent[static_cast<std::size_t>(f - 1)]) continue;
    for (int p : face68::MouthPoints()) {
      for (int c = 0; c < 3; ++c) {
        const double d = frames(f, 3 * p + c) - frames(f - 1, 3 * p + c);
        sum += d * d;
      }
      ++n;
    }
  }
  return n > 0 ? std::sqrt(sum / static_cast<double>(n)) : std::numeric_limits<double>::quiet_NaN();
}

LandmarkTake NormalizeLandmarkTake(const std::vector<TrackedFrame>& in, const LandmarkTakeOptions& o,
                                   const std::string& source) {
  LandmarkTake take;
  take.frames = static_cast<int>(in.size());
  std::vector<std::size_t> found;
  for (std::size_t i = 0; i < in.size(); ++i) {
    if (!in[i].found) continue;
    if (in[i].points.cols() != face68::kPoints)
      throw Error(source + ": frame " + std::to_string(i) + " has " + std::to_string(in[i].points.cols()) +
                  " landmarks, not " + std::to_string(face68::kPoints));
    found.push_back(i);
  }
  take.tracked = static_cast<int>(found.size());
  if (found.empty())
    throw Error(source + ": no face was found in any of its " + std::to_string(in.size()) + " frames");
  // y up.
  std::vector<Points2> up(in.size());
  std::vector<double> iods;
  for (std::size_t i : found) {
    up[i] = in[i].points;
    up[i].row(1) *= -1.0;
    iods.push_back(
        (Centre(up[i], face68::kLeftEyeFirst, 6) - Centre(up[i], face68::kRightEyeFirst, 6)).norm());
  }
  take.iod_pixels = Median(iods);
  // The canonical face: generalised Procrustes on the stable points, from the first tracked frame.
  Points2 canonical = EyeFrame(up[found.front()]);
  std::vector<Similarity> pose(in.size());
  for (int it = 0; it < std::max(1, o.canonical_iterations); ++it) {
    Points2 sum = Points2::Zero(2, face68::kPoints);
    for (std::size_t i : found) {
      pose[i] = FitSimilarity(up[i], canonical, face68::StablePoints());
      sum += pose[i].Apply(up[i]);
    }
    canonical = EyeFrame(sum / static_cast<double>(found.size()));
  }
  for (std::size_t i : found) pose[i] = FitSimilarity(up[i], canonical, face68::StablePoints());
  take.canonical = canonical;
  // The head motion removed: the inverse transforms' spread about their medians.
  {
    std::vector<double> ang, sc, tx, ty;
    for (std::size_t i : found) {
      const Similarity h = pose[i].Inverse();
      ang.push_back(h.angle);
      sc.push_back(std::log(h.scale));
      tx.push_back(h.translation.x());
      ty.push_back(h.translation.y());
    }
    const double ma = Median(ang), ms = Median(sc), mx = Median(tx), my = Median(ty);
    std::vector<double> da, ds, dt;
    for (std::size_t k = 0; k < ang.size(); ++k) {
      da.push_back(std::abs(AngleDiff(ang[k], ma)) * 180.0 / std::numbers::pi);
      ds.push_back(std::exp(std::abs(sc[k] - ms)));
      dt.push_back(std::hypot(tx[k] - mx, ty[k] - my) / std::max(take.iod_pixels, 1e-9));
    }
    take.head.rotation_deg_p95 = Quantile(da, 0.95);
    take.head.scale_ratio_p95 = Quantile(ds, 0.95);
    take.head.translation_iod_p95 = Quantile(dt, 0.95);
  }
  // The frame period, for gap lengths and segment durations.
  std::vector<double> steps;
  for (std::size_t i = 1; i < in.size(); ++i) steps.push_back(in[i].time_s - in[i - 1].time_s);
  const double period = steps.empty() ? 0.04 : std::max(Median(steps), 1e-6);
  // Segments: runs of tracked frames whose gaps are at most max_gap_s.
  std::vector<std::pair<std::size_t, std::size_t>> runs;  // [first, last] found frames, input indices
  std::size_t first = found.front(), prev = found.front();
  for (std::size_t k = 1; k < found.size(); ++k) {
    const std::size_t i = found[k];
    const double gap = in[i].time_s - in[prev].time_s - period;
    if (gap > o.max_gap_s + 1e-9) {
      runs.emplace_back(first, prev);
      first = i;
    }
    prev = i;
  }
  runs.emplace_back(first, prev);
  int kept = 0;
  for (const auto& [a, b] : runs) {
    if (in[b].time_s - in[a].time_s + period < o.min_segment_s - 1e-9) continue;
    LandmarkSegment seg;
    const auto n = static_cast<Eigen::Index>(b - a + 1);
    seg.frames.resize(n, 2 * face68::kPoints);
    std::size_t last_found = a;
    for (std::size_t i = a; i <= b; ++i) {
      seg.times.push_back(in[i].time_s);
      seg.tracked.push_back(in[i].found);
      const auto r = static_cast<Eigen::Index>(i - a);
      if (in[i].found) {
        seg.frames.row(r) = PointsAsRow(pose[i].Apply(up[i]));
        last_found = i;
        continue;
      }
      std::size_t next = i + 1;
      while (!in[next].found) ++next;  // b is found
      const double w = (in[i].time_s - in[last_found].time_s) / (in[next].time_s - in[last_found].time_s);
      seg.frames.row(r) = (1.0 - w) * PointsAsRow(pose[last_found].Apply(up[last_found])) +
                          w * PointsAsRow(pose[next].Apply(up[next]));
      ++take.interpolated;
    }
    kept += static_cast<int>(n);
    take.segments.push_back(std::move(seg));
  }
  take.dropped = take.frames - kept;
  if (take.segments.empty()) {
    throw Error(source + ": no stretch of tracked face lasts " + std::to_string(o.min_segment_s) + " s (" +
                std::to_string(take.tracked) + " of " + std::to_string(take.frames) + " frames had a face)");
  }
  Eigen::Index rows = 0;
  for (const auto& s : take.segments) rows += s.frames.rows();
  Eigen::MatrixXd all(rows, 2 * face68::kPoints);
  rows = 0;
  for (const auto& s : take.segments) {
    all.middleRows(rows, s.frames.rows()) = s.frames;
    rows += s.frames.rows();
  }
  take.rest = RestShape(all, o.rest_quantile);
  return take;
}

}  // namespace speechmesh
