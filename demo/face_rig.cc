#include "demo/face_rig.h"

#include <algorithm>
#include <cmath>

#include "core/base/error.h"

namespace speechmesh {
namespace {

double Smoothstep(double e0, double e1, double x) {
  const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
  return t * t * (3.0 - 2.0 * t);
}

double Gauss2(double dx, double sx, double dy, double sy) {
  return std::exp(-(dx * dx) / (sx * sx) - (dy * dy) / (sy * sy));
}

// The face mask's surface before the lips are cut: half width a(y), depth profile and feature bumps (cm).
constexpr double kMouthY = -4.5;
constexpr double kMouthHalfWidth = 2.5;

double HalfWidth(double y) {
  if (y >= -2.0) return 7.0 - 0.6 * Smoothstep(6.0, 10.5, y);
  const double u = std::min(1.0, (-2.0 - y) / 9.5);
  return 7.0 - 3.0 * std::pow(u, 1.5);
}

Eigen::Vector3f Surface(double phi, double y) {
  const double a = HalfWidth(y);
  const double b = 8.5 - 1.2 * Smoothstep(-2.0, -11.5, y);  // the jaw is shallower than the skull
  double x = a * std::sin(phi);
  double z = b * std::cos(phi) - 8.5;
  const double ax = std::abs(x);
  // Features, as displacements towards the viewer.
  z += 2.6 * std::exp(-(x * x) / (0.55 + 0.35 * Smoothstep(4.5, -0.5, y))) * Smoothstep(5.5, -0.3, y) *
       Smoothstep(-2.2, -0.6, y);                    // nose, widening to the tip
  z += 0.9 * Gauss2(ax - 1.0, 0.6, y + 1.1, 0.5);    // nostrils
  z -= 1.1 * Gauss2(ax - 3.1, 1.7, y - 3.3, 0.95);   // eye sockets
  z += 0.55 * Gauss2(ax - 3.0, 3.2, y - 5.1, 0.55);  // brow ridge
  z += 0.55 * Gauss2(ax - 3.9, 1.9, y + 1.2, 1.9);   // cheeks
  z += 0.75 * Gauss2(x, 2.6, y - kMouthY, 1.1);      // lips
  z -= 0.25 * Gauss2(x, 0.35, y + 2.9, 0.5);         // philtrum
  z += 0.8 * Gauss2(x, 2.1, y + 9.6, 1.3);           // chin
  z -= 0.35 * Gauss2(x, 2.0, y + 7.4, 0.6);          // chin groove
  return {static_cast<float>(x), static_cast<float>(y), static_cast<float>(z)};
}

}  // namespace

const std::array<const char*, Articulation::kCount>& Articulation::Names() {
  static const std::array<const char*, kCount> kNames = {"jaw",   "close", "press", "round", "spread",
                                                         "raise", "tuck",  "blink", "brow"};
  return kNames;
}

std::array<double, Articulation::kCount> Articulation::ToArray() const {
  return {jaw, close, press, round, spread, raise, tuck, blink, brow};
}

Articulation Articulation::FromArray(const std::array<double, kCount>& a) {
  return {a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8]};
}

ProceduralFace MakeProceduralFace() {
  // Rows: denser around the mouth; one row exactly on the lip line.
  std::vector<double> ys;
  for (double y = -11.8; y < kMouthY - 2.0; y += 0.55) ys.push_back(y);
  for (double y = kMouthY - 2.0; y < kMouthY - 1e-9; y += 0.25) ys.push_back(y);
  const int mouth_row = static_cast<int>(ys.size());
  ys.push_back(kMouthY);
  for (double y = kMouthY + 0.25; y < kMouthY + 2.0; y += 0.25) ys.push_back(y);
  for (double y = kMouthY + 2.0; y <= 10.2; y += 0.55) ys.push_back(y);
  // Columns: denser towards the middle.
  const int cols = 65;
  std::vector<double> phis(cols);
  for (int c = 0; c < cols; ++c) {
    const double u = 2.0 * c / (cols - 1) - 1.0;
    phis[static_cast<std::size_t>(c)] = 1.45 * (u < 0 ? -1.0 : 1.0) * std::pow(std::abs(u), 1.3);
  }
  const int centre_col = cols / 2;
  // The lip corners: the columns nearest to the mouth's half width on the lip line.
  int left = 0, right = cols - 1;
  for (int c = 0; c < cols; ++c) {
    const double x = Surface(phis[static_cast<std::size_t>(c)], kMouthY).x();
    if (x <= -kMouthHalfWidth) left = c;
    if (x >= kMouthHalfWidth && right == cols - 1 && c > centre_col) right = c;
  }

  ProceduralFace f;
  std::vector<Eigen::Vector3f> verts;
  const int rows = static_cast<int>(ys.size());
  std::vector<std::vector<int>> index(static_cast<std::size_t>(rows),
                                      std::vector<int>(static_cast<std::size_t>(cols)));
  std::vector<int> lower_copy(static_cast<std::size_t>(cols));
  const double half = Surface(phis[static_cast<std::size_t>(right)], kMouthY).x();
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      Eigen::Vector3f p = Surface(phis[static_cast<std::size_t>(c)], ys[static_cast<std::size_t>(r)]);
      if (r == mouth_row && c > left && c < right) {
        // The lips part slightly at rest: 3 mm at the centre, closing towards the corners.
        const double x = p.x() / half;
        const double gap = 0.3 * (1.0 - x * x);
        Eigen::Vector3f up = p, low = p;
        up.y() += static_cast<float>(gap / 2);
        low.y() -= static_cast<float>(gap / 2);
        low.z() -= static_cast<float>(0.05 * (1.0 - x * x));
        index[static_cast<std::size_t>(r)][static_cast<std::size_t>(c)] = static_cast<int>(verts.size());
        verts.push_back(up);
        lower_copy[static_cast<std::size_t>(c)] = static_cast<int>(verts.size());
        verts.push_back(low);
      } else {
        index[static_cast<std::size_t>(r)][static_cast<std::size_t>(c)] = static_cast<int>(verts.size());
        if (r == mouth_row)
          lower_copy[static_cast<std::size_t>(c)] =
              index[static_cast<std::size_t>(r)][static_cast<std::size_t>(c)];
        verts.push_back(p);
      }
    }
  }
  auto at = [&](int r, int c, bool below_mouth_row) {
    if (r == mouth_row && below_mouth_row) return lower_copy[static_cast<std::size_t>(c)];
    return index[static_cast<std::size_t>(r)][static_cast<std::size_t>(c)];
  };
  for (int r = 0; r + 1 < rows; ++r) {
    for (int c = 0; c + 1 < cols; ++c) {
      // Row r is below row r + 1 (y grows with r); the quad between mouth_row - 1 and mouth_row uses the
      // lower lip copy, the one between mouth_row and mouth_row + 1 the upper copy.
      const int a = at(r, c, true), b = at(r, c + 1, true);
      const int d = at(r + 1, c, false), e = at(r + 1, c + 1, false);
      const int a2 = r == mouth_row ? at(r, c, false) : a;
      const int b2 = r == mouth_row ? at(r, c + 1, false) : b;
      const int d2 = r + 1 == mouth_row ? at(r + 1, c, true) : d;
      const int e2 = r + 1 == mouth_row ? at(r + 1, c + 1, true) : e;
      f.mesh.faces.push_back({a2, b2, e2});
      f.mesh.faces.push_back({a2, e2, d2});
    }
  }
  f.mesh.vertices.resize(static_cast<Eigen::Index>(verts.size()), 3);
  for (std::size_t i = 0; i < verts.size(); ++i)
    f.mesh.vertices.row(static_cast<Eigen::Index>(i)) = verts[i].transpose();

  auto nearest = [&](const Eigen::Vector3f& p) {
    int best = 0;
    float bd = 1e30f;
    for (Eigen::Index i = 0; i < f.mesh.vertices.rows(); ++i) {
      const float d = (f.mesh.vertices.row(i).transpose() - p).squaredNorm();
      if (d < bd) {
        bd = d;
        best = static_cast<int>(i);
      }
    }
    return best;
  };
  f.landmarks.upper_lip = index[static_cast<std::size_t>(mouth_row)][static_cast<std::size_t>(centre_col)];
  f.landmarks.lower_lip = lower_copy[static_cast<std::size_t>(centre_col)];
  f.landmarks.mouth_left = index[static_cast<std::size_t>(mouth_row)][static_cast<std::size_t>(left)];
  f.landmarks.mouth_right = index[static_cast<std::size_t>(mouth_row)][static_cast<std::size_t>(right)];
  f.landmarks.chin = nearest(Surface(0.0, -9.8));
  f.landmarks.extra["nose_tip"] = nearest(Surface(0.0, -0.8));
  f.landmarks.extra["forehead"] = nearest(Surface(0.0, 8.5));
  f.landmarks.extra["left_eye"] = nearest(Surface(std::asin(-3.1 / 7.0), 3.6));
  f.landmarks.extra["right_eye"] = nearest(Surface(std::asin(3.1 / 7.0), 3.6));
  return f;
}

FaceRig::FaceRig(const Mesh& mesh, const Landmarks& landmarks) : mesh_(mesh), landmarks_(landmarks) {
  landmarks_.Validate(mesh_.num_vertices(), "face rig");
  const auto& V = mesh_.vertices;
  const Eigen::Vector3f L = V.row(landmarks_.mouth_left).transpose();
  const Eigen::Vector3f R = V.row(landmarks_.mouth_right).transpose();
  const Eigen::Vector3f U = V.row(landmarks_.upper_lip).transpose();
  const Eigen::Vector3f D = V.row(landmarks_.lower_lip).transpose();
  width_ = (R - L).norm();
  if (!(width_ > 0.0)) throw Error("face rig: the mouth corners coincide");
  const double W = width_;
  centre_ = 0.5f * (L + R);
  const float line_y = 0.5f * (U.y() + D.y());
  // The hinge: behind and above the chin, near where the jaw meets the skull.
  hinge_ = centre_ + Eigen::Vector3f(0.0f, static_cast<float>(0.7 * W), static_cast<float>(-1.7 * W));
  const Eigen::Index n = V.rows();
  jaw_w_.resize(static_cast<std::size_t>(n));
  lip_w_.resize(static_cast<std::size_t>(n));
  close_up_w_.resize(static_cast<std::size_t>(n));
  close_low_w_.resize(static_cast<std::size_t>(n));
  eye_w_.assign(static_cast<std::size_t>(n), 0.0f);
  brow_w_.assign(static_cast<std::size_t>(n), 0.0f);
  const double lip_band = std::max(0.02 * W, 0.45 * std::abs(U.y() - D.y()));
  auto closure_field = [&](const Eigen::Vector3f& p, const Eigen::Vector3f& lip, bool upper) {
    const double side = upper ? Smoothstep(-lip_band, lip_band, p.y() - line_y)
                              : Smoothstep(-lip_band, lip_band, line_y - p.y());
    const double dx = (p.x() - lip.x()) / (0.62 * W);
    const double lateral = std::exp(-dx * dx * dx * dx);
    const double vertical = std::exp(-std::pow((p.y() - lip.y()) / (0.32 * W), 2));
    const double depth =
        std::exp(-std::pow(std::max(0.0, static_cast<double>(lip.z() - p.z())) / (0.35 * W), 2));
    return side * lateral * vertical * depth;
  };
  const double up0 = closure_field(U, U, true), low0 = closure_field(D, D, false);
  if (!(up0 > 0.0 && low0 > 0.0)) {
    throw Error("face rig: the upper-lip landmark must lie above the lower-lip landmark (+y is up)");
  }
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector3f p = V.row(i).transpose();
    const double dx = p.x() - centre_.x();
    const double below = line_y - p.y();
    const double lateral = std::exp(-std::pow(std::max(0.0, std::abs(dx) - 0.8 * W) / (0.7 * W), 2));
    jaw_w_[static_cast<std::size_t>(i)] =
        static_cast<float>(Smoothstep(-0.5 * lip_band, lip_band, below) * lateral *
                           Smoothstep(-2.4 * W, -1.2 * W, p.z() - centre_.z()));
    const double depth =
        std::exp(-std::pow(std::max(0.0, static_cast<double>(centre_.z() - p.z())) / (0.4 * W), 2));
    lip_w_[static_cast<std::size_t>(i)] =
        static_cast<float>(Gauss2(dx, 0.68 * W, p.y() - line_y, 0.36 * W) * depth);
    close_up_w_[static_cast<std::size_t>(i)] =
        static_cast<float>(std::min(1.0, closure_field(p, U, true) / up0));
    close_low_w_[static_cast<std::size_t>(i)] =
        static_cast<float>(std::min(1.0, closure_field(p, D, false) / low0));
    for (const char* eye : {"left_eye", "right_eye"}) {
      if (const auto e = landmarks_.Find(eye)) {
        const Eigen::Vector3f q = V.row(*e).transpose();
        eye_w_[static_cast<std::size_t>(i)] =
            std::max(eye_w_[static_cast<std::size_t>(i)],
                     static_cast<float>(Gauss2(p.x() - q.x(), 0.32 * W, p.y() - q.y() - 0.05 * W, 0.14 * W)));
        brow_w_[static_cast<std::size_t>(i)] =
            std::max(brow_w_[static_cast<std::size_t>(i)],
                     static_cast<float>(Gauss2(p.x() - q.x(), 0.5 * W, p.y() - q.y() - 0.35 * W, 0.25 * W)));
      }
    }
  }
}

Vertices FaceRig::Pose(const Articulation& a) const {
  const double W = width_;
  Vertices P = mesh_.vertices;
  const Eigen::Index n = P.rows();
  // 1. Jaw: rotation about the hinge's x axis, opening the mouth downwards.
  const double theta = 0.26 * std::clamp(a.jaw, -0.2, 1.5);
  for (Eigen::Index i = 0; i < n; ++i) {
    const float w = jaw_w_[static_cast<std::size_t>(i)];
    if (w <= 0.0f) continue;
    const double th = theta * w;
    const double c = std::cos(th), s = std::sin(th);
    const double y = P(i, 1) - hinge_.y(), z = P(i, 2) - hinge_.z();
    // Opening moves the chin down and slightly back: rotate (y, z) by -th about the hinge.
    P(i, 1) = static_cast<float>(hinge_.y() + c * y - s * z);
    P(i, 2) = static_cast<float>(hinge_.z() + s * y + c * z);
  }
  // 2. Closure and lower-lip tuck act on the gap the jaw left: at close = 1 the lip centres meet halfway.
  const Eigen::Vector3f gap = (P.row(landmarks_.upper_lip) - P.row(landmarks_.lower_lip)).transpose();
  const double close = std::clamp(a.close, 0.0, 1.0);
  const double tuck = std::clamp(a.tuck, 0.0, 1.0) * (1.0 - close);
  for (Eigen::Index i = 0; i < n; ++i) {
    const float cu = close_up_w_[static_cast<std::size_t>(i)];
    const float cl = close_low_w_[static_cast<std::size_t>(i)];
    if (cu <= 0.0f && cl <= 0.0f) continue;
    const Eigen::Vector3f shift = static_cast<float>(0.5 * close) * gap;
    Eigen::Vector3f p = P.row(i).transpose();
    p -= cu * shift;
    p += cl * shift;
    // The lower lip rises to the upper teeth, a little behind the upper lip.
    p += cl * static_cast<float>(tuck) * Eigen::Vector3f(0.0f, 0.8f * gap.y(), static_cast<float>(-0.06 * W));
    // A held closure presses the lips back and together.
    p.z() -= (cu + cl) * static_cast<float>(0.03 * W * std::clamp(a.press, 0.0, 1.0) * close);
    // Upper-lip raise (not while closed).
    p.y() += cu * static_cast<float>(0.07 * W * std::clamp(a.raise, 0.0, 1.0) * (1.0 - close));
    P.row(i) = p.transpose();
  }
  // 3. Rounding (narrow and protrude) and spread (widen, flatten) of the lip region.
  const double round = std::clamp(a.round, 0.0, 1.2), spread = std::clamp(a.spread, 0.0, 1.2);
  for (Eigen::Index i = 0; i < n; ++i) {
    const float w = lip_w_[static_cast<std::size_t>(i)];
    if (w <= 1e-4f) continue;
    const double dx = P(i, 0) - centre_.x();
    P(i, 0) = static_cast<float>(P(i, 0) + w * (-0.32 * round + 0.16 * spread) * dx);
    P(i, 2) = static_cast<float>(P(i, 2) + w * (0.16 * round - 0.03 * spread) * W);
  }
  // 4. Blink and brow.
  const double blink = std::clamp(a.blink, 0.0, 1.0), brow = std::clamp(a.brow, -1.0, 1.0);
  if (blink != 0.0 || brow != 0.0) {
    for (Eigen::Index i = 0; i < n; ++i) {
      P(i, 1) = static_cast<float>(P(i, 1) - eye_w_[static_cast<std::size_t>(i)] * 0.09 * W * blink +
                                   brow_w_[static_cast<std::size_t>(i)] * 0.06 * W * brow);
    }
  }
  return P;
}

std::vector<int> FaceRig::MouthRegion() const {
  std::vector<int> out;
  for (std::size_t i = 0; i < lip_w_.size(); ++i) {
    if (lip_w_[i] > 0.2f || close_up_w_[i] > 0.2f || close_low_w_[i] > 0.2f)
      out.push_back(static_cast<int>(i));
  }
  return out;
}

double FaceRig::LipDistance(const Vertices& v) const {
  return (v.row(landmarks_.upper_lip) - v.row(landmarks_.lower_lip)).norm();
}

}  // namespace speechmesh
