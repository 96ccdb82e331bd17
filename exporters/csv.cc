#include "exporters/csv.h"

#include <cstdio>

#include "core/base/atomic_file.h"

namespace speechmesh {

void WriteFeatureCsv(const std::string& path, const std::vector<std::string>& names, const FeatureMatrix& m,
                     double period_s) {
  std::string out = "t";
  for (const auto& n : names) out += "," + n;
  out += '\n';
  char buf[64];
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    std::snprintf(buf, sizeof(buf), "%.3f", static_cast<double>(r) * period_s);
    out += buf;
    for (Eigen::Index c = 0; c < m.cols(); ++c) {
      std::snprintf(buf, sizeof(buf), ",%.7g", static_cast<double>(m(r, c)));
      out += buf;
    }
    out += '\n';
  }
  WriteFileAtomically(path, out);
}

}  // namespace speechmesh
