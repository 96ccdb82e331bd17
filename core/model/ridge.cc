// Ridge regression (RidgeRegression in regressor.h): standardised inputs, a closed-form solve.
#include <Eigen/Cholesky>

#include "core/base/error.h"
#include "core/model/regressor.h"

namespace speechmesh {

RidgeRegression::RidgeRegression(Eigen::VectorXf x_mean, Eigen::VectorXf x_scale, Eigen::MatrixXf weights,
                                 Eigen::VectorXf bias)
    : x_mean_(std::move(x_mean)),
      x_scale_(std::move(x_scale)),
      weights_(std::move(weights)),
      bias_(std::move(bias)) {
  if (x_scale_.size() != x_mean_.size() || weights_.rows() != x_mean_.size() ||
      weights_.cols() != bias_.size()) {
    throw Error("ridge: inconsistent sizes");
  }
}

RidgeRegression RidgeRegression::Train(const FeatureMatrix& x, const FeatureMatrix& y,
                                       const RidgeOptions& o) {
  if (x.rows() != y.rows() || x.rows() < 2)
    throw Error("ridge: needs matching feature and target rows (>= 2)");
  if (!(o.alpha >= 0.0)) throw Error("ridge.alpha: must be >= 0");
  const Eigen::MatrixXd xd = x.cast<double>();
  const Eigen::VectorXd mean = xd.colwise().mean().transpose();
  Eigen::VectorXd scale =
      ((xd.rowwise() - mean.transpose()).colwise().squaredNorm() / static_cast<double>(x.rows()))
          .cwiseSqrt()
          .transpose();
  for (Eigen::Index i = 0; i < scale.size(); ++i) {
    if (!(scale(i) > 1e-12)) scale(i) = 1.0;  // constant feature
  }
  const Eigen::MatrixXd xs = (xd.rowwise() - mean.transpose()).array().rowwise() / scale.transpose().array();
  const Eigen::VectorXd ymean = y.cast<double>().colwise().mean().transpose();
  const Eigen::MatrixXd yc = y.cast<double>().rowwise() - ymean.transpose();
  Eigen::MatrixXd a = xs.transpose() * xs;
  a.diagonal().array() += o.alpha;
  const Eigen::MatrixXd w = a.ldlt().solve(xs.transpose() * yc);
  return RidgeRegression(mean.cast<float>(), scale.cast<float>(), w.cast<float>(), ymean.cast<float>());
}

void RidgeRegression::Predict(std::span<const float> x, std::span<float> y) const {
  const Eigen::Index nf = x_mean_.size();
  const Eigen::Index d = bias_.size();
  for (Eigen::Index k = 0; k < d; ++k) {
    float acc = bias_(k);
    for (Eigen::Index i = 0; i < nf; ++i)
      acc += (x[static_cast<std::size_t>(i)] - x_mean_(i)) / x_scale_(i) * weights_(i, k);
    y[static_cast<std::size_t>(k)] = acc;
  }
}
}  // namespace speechmesh
