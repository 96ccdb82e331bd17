#include "exporters/livelink.h"

#include <cctype>
#include <cmath>
#include <cstdio>

#include "core/base/atomic_file.h"
#include "core/base/error.h"
#include "core/face/mouth_channels.h"

namespace speechmesh {

void WriteLiveLinkCsv(const std::string& path, const std::vector<std::string>& names,
                      const FeatureMatrix& weights, double fps, double out_fps) {
  const auto all = ArkitBlendshapeNames();
  if (weights.cols() != static_cast<Eigen::Index>(names.size()))
    throw Error("live link csv '" + path + "': " + std::to_string(names.size()) + " names for " +
                std::to_string(weights.cols()) + " columns");
  if (!(fps > 0.0) || !(out_fps > 0.0)) throw Error("live link csv '" + path + "': frame rates must be > 0");
  // Which input column feeds each of the 52 (or none).
  std::vector<int> source(all.size(), -1);
  for (std::size_t c = 0; c < names.size(); ++c) {
    std::size_t k = 0;
    while (k < all.size() && all[k] != names[c]) ++k;
    if (k == all.size())
      throw Error("live link csv '" + path + "': '" + names[c] + "' is not an ARKit blendshape");
    source[k] = static_cast<int>(c);
  }
  std::string text = "Timecode,BlendShapeCount";
  for (std::string_view n : all) {
    text += ',';
    text += static_cast<char>(std::toupper(static_cast<unsigned char>(n[0])));
    text.append(n.substr(1));
  }
  text +=
      ",HeadYaw,HeadPitch,HeadRoll,LeftEyeYaw,LeftEyePitch,LeftEyeRoll,RightEyeYaw,RightEyePitch,"
      "RightEyeRoll\n";
  const Eigen::Index in_frames = weights.rows();
  const double duration = in_frames > 0 ? static_cast<double>(in_frames - 1) / fps : 0.0;
  const auto out_frames =
      in_frames > 0 ? static_cast<std::int64_t>(std::floor(duration * out_fps + 1e-9)) + 1 : 0;
  const auto per_second = static_cast<std::int64_t>(std::llround(out_fps));
  char buf[64];
  for (std::int64_t i = 0; i < out_frames; ++i) {
    const std::int64_t s = i / per_second, ff = i % per_second;
    std::snprintf(buf, sizeof buf, "%02lld:%02lld:%02lld:%02lld.000,61", static_cast<long long>(s / 3600),
                  static_cast<long long>(s / 60 % 60), static_cast<long long>(s % 60),
                  static_cast<long long>(ff));
    text += buf;
    // The input frame position of this output frame, and linear interpolation between its neighbours.
    const double pos = static_cast<double>(i) / out_fps * fps;
    const auto a = std::min<Eigen::Index>(static_cast<Eigen::Index>(std::floor(pos)), in_frames - 1);
    const Eigen::Index b = std::min<Eigen::Index>(a + 1, in_frames - 1);
    const double f = pos - static_cast<double>(a);
    for (std::size_t k = 0; k < all.size(); ++k) {
      double v = 0.0;
      if (source[k] >= 0) v = (1.0 - f) * weights(a, source[k]) + f * weights(b, source[k]);
      std::snprintf(buf, sizeof buf, ",%.6f", v);
      text += buf;
    }
    text += ",0,0,0,0,0,0,0,0,0\n";
  }
  WriteFileAtomically(path, text);
}

}  // namespace speechmesh
