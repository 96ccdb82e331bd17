#include "exporters/tracks.h"

#include <cstdio>
#include <filesystem>
#include <vector>

#include "core/base/error.h"
#include "core/face/mesh.h"
#include "exporters/csv.h"
#include "exporters/gltf.h"

namespace speechmesh {

void WriteTracks(const std::string& path, const FaceModel& m, const Tracks& y) {
  namespace fs = std::filesystem;
  const std::string ext = fs::path(path).extension().string();
  if (m.is_channels()) {
    // A blendshape model: its weights, named.
    const FeatureMatrix w = ChannelWeights(m, y);
    if (ext == ".csv") {
      WriteFeatureCsv(path, m.channels, w, 1.0 / m.visual_fps);
    } else if (ext == ".npy") {
      const std::int64_t shape[] = {w.rows(), w.cols()};
      WriteNpy(path, shape, {w.data(), static_cast<std::size_t>(w.size())});
    } else {
      throw Error("output '" + path +
                  "': a blendshape model's output is its weights: .csv or .npy (or --livelink, --avatar)");
    }
    return;
  }
  if (ext == ".csv") {
    std::vector<std::string> names;
    for (int k = 0; k < m.pca.dim(); ++k) {
      std::string name = "y";  // (not "y" + ...: GCC 12 warns falsely of an overlapping copy, -Wrestrict)
      name += std::to_string(k + 1);
      names.push_back(name);
    }
    const FeatureMatrix fm = y;
    WriteFeatureCsv(path, names, fm, 1.0 / m.visual_fps);
  } else if (ext == ".npy") {
    const FeatureMatrix fm = y;
    const std::int64_t shape[] = {fm.rows(), fm.cols()};
    WriteNpy(path, shape, {fm.data(), static_cast<std::size_t>(fm.size())});
  } else if (ext == ".glb") {
    WriteGlb(path, m, y, m.visual_fps);
  } else if (ext.empty()) {
    std::error_code ec;
    fs::create_directories(path, ec);
    if (ec) throw Error("cannot create '" + path + "': " + ec.message());
    const FeatureMatrix verts = m.pca.Reconstruct(y);
    Mesh mesh;
    mesh.faces = m.faces;
    for (Eigen::Index f = 0; f < verts.rows(); ++f) {
      mesh.vertices = Eigen::Map<const Vertices>(verts.row(f).data(), verts.cols() / 3, 3);
      char name[32];
      std::snprintf(name, sizeof(name), "frame_%05d.obj", static_cast<int>(f));
      WriteObj((fs::path(path) / name).string(), mesh);
    }
  } else {
    throw Error("output '" + path + "': use .csv, .npy, .glb or a directory (no extension)");
  }
}

}  // namespace speechmesh
