// Dense matrices shared by the feature, model and evaluation code.
#pragma once

#include <Eigen/Core>

namespace speechmesh {

// One row per frame, one column per value, row-major so that a frame is contiguous.
using FeatureMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

}  // namespace speechmesh
