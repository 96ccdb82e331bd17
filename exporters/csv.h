// CSV output of feature matrices.
#pragma once

#include <string>
#include <vector>

#include "core/base/matrix.h"

namespace speechmesh {

// Header "t,<names...>", then one row per frame: t = first_time_s + row * period_s, values with 7
// significant digits. Written atomically to `path`.
void WriteFeatureCsv(const std::string& path, const std::vector<std::string>& names, const FeatureMatrix& m,
                     double period_s);

}  // namespace speechmesh
