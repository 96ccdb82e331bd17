#include "importers/face_tracker.h"

#include <dlib/image_processing.h>
#include <dlib/image_processing/frontal_face_detector.h>
#include <dlib/image_transforms.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "core/base/error.h"

namespace speechmesh {

struct FaceTracker::Impl {
  FaceTrackerOptions o;
  dlib::frontal_face_detector detector = dlib::get_frontal_face_detector();
  dlib::shape_predictor predictor;
  dlib::array2d<unsigned char> image, small, region, region_big;
};

FaceTracker::FaceTracker(const FaceTrackerOptions& options) : impl_(std::make_unique<Impl>()) {
  impl_->o = options;
  std::error_code ec;
  if (!std::filesystem::is_regular_file(options.model, ec)) {
    throw Error("face landmark model '" + options.model +
                "' is missing (Debian's libdlib-data installs it; scripts/install-deps.sh)");
  }
  try {
    dlib::deserialize(options.model) >> impl_->predictor;
  } catch (const std::exception& e) {
    throw Error("face landmark model '" + options.model + "': not a dlib shape predictor: " + e.what());
  }
  if (impl_->predictor.num_parts() != static_cast<unsigned long>(face68::kPoints)) {
    throw Error("face landmark model '" + options.model + "' finds " +
                std::to_string(impl_->predictor.num_parts()) + " points, not " +
                std::to_string(face68::kPoints));
  }
}

FaceTracker::~FaceTracker() = default;

std::optional<Points2> FaceTracker::Track(const GreyFrame& f) {
  Impl& m = *impl_;
  if (f.width <= 0 || f.height <= 0) return std::nullopt;
  m.image.set_size(f.height, f.width);
  for (int r = 0; r < f.height; ++r) {
    const std::uint8_t* src =
        f.pixels.data() + static_cast<std::size_t>(r) * static_cast<std::size_t>(f.width);
    std::copy(src, src + f.width, &m.image[r][0]);
  }
  // Detection on the image scaled to a fixed size (the detector's smallest face is 80 pixels).
  const double d = m.o.detect_pixels / std::min(f.width, f.height);
  m.small.set_size(std::max(1L, std::lround(f.height * d)), std::max(1L, std::lround(f.width * d)));
  dlib::resize_image(m.image, m.small);
  const double dx = static_cast<double>(m.small.nc()) / f.width,
               dy = static_cast<double>(m.small.nr()) / f.height;
  const std::vector<dlib::rectangle> faces = m.detector(m.small);
  if (faces.empty()) return std::nullopt;
  const dlib::rectangle best = *std::max_element(
      faces.begin(), faces.end(), [](const auto& a, const auto& b) { return a.area() < b.area(); });
  const double left = best.left() / dx, top = best.top() / dy, right = (best.right() + 1) / dx,
               bottom = (best.bottom() + 1) / dy;
  const double fw = right - left, fh = bottom - top;
  // The region around the face, upscaled so that the face is face_pixels wide.
  const long x0 = std::clamp(std::lround(left - m.o.region_margin * fw), 0L, static_cast<long>(f.width - 1));
  const long y0 = std::clamp(std::lround(top - m.o.region_margin * fh), 0L, static_cast<long>(f.height - 1));
  const long x1 = std::clamp(std::lround(right + m.o.region_margin * fw), x0 + 1, static_cast<long>(f.width));
  const long y1 =
      std::clamp(std::lround(bottom + m.o.region_margin * fh), y0 + 1, static_cast<long>(f.height));
  m.region.set_size(y1 - y0, x1 - x0);
  for (long r = y0; r < y1; ++r)
    std::copy(&m.image[r][x0], &m.image[r][x0] + (x1 - x0), &m.region[r - y0][0]);
  const double u = std::max(1.0, m.o.face_pixels / fw);
  m.region_big.set_size(std::lround(m.region.nr() * u), std::lround(m.region.nc() * u));
  dlib::resize_image(m.region, m.region_big);
  const double ux = static_cast<double>(m.region_big.nc()) / m.region.nc(),
               uy = static_cast<double>(m.region_big.nr()) / m.region.nr();
  const dlib::rectangle box(std::lround((left - x0) * ux), std::lround((top - y0) * uy),
                            std::lround((right - x0) * ux) - 1, std::lround((bottom - y0) * uy) - 1);
  const dlib::full_object_detection shape = m.predictor(m.region_big, box);
  Points2 p(2, face68::kPoints);
  for (int i = 0; i < face68::kPoints; ++i) {
    // A pixel's integer coordinate is its centre; so is the upscaled one's: map centre to centre.
    const auto& q = shape.part(static_cast<unsigned long>(i));
    p(0, i) = x0 + (q.x() + 0.5) / ux - 0.5;
    p(1, i) = y0 + (q.y() + 0.5) / uy - 0.5;
  }
  return p;
}

}  // namespace speechmesh
