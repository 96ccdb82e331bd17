// The PCA face model (paper §3.2): mean and D principal components of the training meshes, projection to
// parameter vectors Y and reconstruction.
//
// Fitting works on the M x M Gram matrix of the centred frames when 3N > M (Biwi: 3N = 70,110) and on the
// 3N x 3N covariance otherwise, with an exact eigensolver up to `exact_limit` rows; beyond it, a randomised
// subspace iteration (Halko, Martinsson & Tropp 2011) on the centred frames finds the leading components
// without forming either matrix, so a large corpus builds in seconds.
//
// Fit allocates; Project/Reconstruct of one frame into caller buffers do not. Immutable after fitting.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <vector>

#include "core/base/matrix.h"

namespace speechmesh {

struct PcaOptions {
  int components = 17;              // D; ignored when explained_fraction > 0
  double explained_fraction = 0.0;  // > 0: the smallest D explaining this share of the variance
  int exact_limit = 1500;           // min(M, 3N) up to which the eigensolver is exact
  int power_iterations = 8;         // randomised path
  std::uint64_t seed = 1;
};

class PcaModel {
 public:
  PcaModel() = default;
  // `frames` is M x 3N. Throws speechmesh::Error if M < 2 or D is not in [1, min(M - 1, 3N)].
  static PcaModel Fit(const FeatureMatrix& frames, const PcaOptions& options = {});
  PcaModel(Eigen::VectorXf mean, Eigen::MatrixXf basis, Eigen::VectorXd variances, double total_variance);

  int dim() const { return static_cast<int>(basis_.cols()); }
  int size() const { return static_cast<int>(mean_.size()); }  // 3N
  const Eigen::VectorXf& mean() const { return mean_; }
  const Eigen::MatrixXf& basis() const { return basis_; }  // 3N x D, orthonormal columns
  const Eigen::VectorXd& variances() const { return variances_; }
  double total_variance() const { return total_variance_; }
  // Share of the total variance each component explains.
  std::vector<double> ExplainedRatio() const;

  Eigen::MatrixXf Project(const FeatureMatrix& frames) const;      // M x D
  FeatureMatrix Reconstruct(const Eigen::MatrixXf& params) const;  // M x 3N
  void ProjectFrame(std::span<const float> frame, std::span<float> params) const;
  void ReconstructFrame(std::span<const float> params, std::span<float> frame) const;
  // One vertex of the reconstruction (cheap: 3 rows of the basis).
  Eigen::Vector3f Vertex(std::span<const float> params, int vertex) const;

 private:
  Eigen::VectorXf mean_;
  Eigen::MatrixXf basis_;
  Eigen::VectorXd variances_;
  double total_variance_ = 0.0;
};

}  // namespace speechmesh
