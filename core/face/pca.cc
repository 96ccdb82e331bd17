#include "core/face/pca.h"

#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <algorithm>
#include <cmath>

#include "core/base/error.h"
#include "core/base/random.h"

namespace speechmesh {
namespace {

// Eigenpairs sorted by decreasing eigenvalue.
void SortedEigen(const Eigen::MatrixXd& s, Eigen::VectorXd* values, Eigen::MatrixXd* vectors) {
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(s);
  if (es.info() != Eigen::Success) throw Error("PCA: the eigensolver did not converge");
  const Eigen::Index n = s.rows();
  *values = es.eigenvalues().reverse();
  *vectors = es.eigenvectors().rowwise().reverse();
  for (Eigen::Index i = 0; i < n; ++i) (*values)(i) = std::max(0.0, (*values)(i));
}

int ChooseD(const Eigen::VectorXd& values, double total, const PcaOptions& o, int max_d) {
  if (o.explained_fraction > 0.0) {
    double acc = 0.0;
    for (int d = 0; d < values.size() && d < max_d; ++d) {
      acc += values(d);
      if (acc >= o.explained_fraction * total) return d + 1;
    }
    return std::min<int>(max_d, static_cast<int>(values.size()));
  }
  return o.components;
}

}  // namespace

PcaModel::PcaModel(Eigen::VectorXf mean, Eigen::MatrixXf basis, Eigen::VectorXd variances,
                   double total_variance)
    : mean_(std::move(mean)),
      basis_(std::move(basis)),
      variances_(std::move(variances)),
      total_variance_(total_variance) {
  if (basis_.rows() != mean_.size() || variances_.size() != basis_.cols()) {
    throw Error("PCA: inconsistent sizes (mean " + std::to_string(mean_.size()) + ", basis " +
                std::to_string(basis_.rows()) + " x " + std::to_string(basis_.cols()) + ", variances " +
                std::to_string(variances_.size()) + ")");
  }
}

PcaModel PcaModel::Fit(const FeatureMatrix& frames, const PcaOptions& o) {
  const Eigen::Index m = frames.rows(), p = frames.cols();
  if (m < 2) throw Error("PCA: needs at least 2 frames, got " + std::to_string(m));
  const int max_d = static_cast<int>(std::min<Eigen::Index>(m - 1, p));
  if (o.explained_fraction <= 0.0 && (o.components < 1 || o.components > max_d)) {
    throw Error("PCA: " + std::to_string(o.components) + " components requested, " + std::to_string(m) +
                " frames of " + std::to_string(p) + " values allow 1 .. " + std::to_string(max_d));
  }
  if (o.explained_fraction > 1.0) throw Error("PCA: the explained fraction must be in (0, 1]");
  const Eigen::VectorXd mean_d = frames.cast<double>().colwise().mean().transpose();
  const Eigen::VectorXf mean = mean_d.cast<float>();
  const Eigen::MatrixXf xc = frames.rowwise() - mean.transpose();
  const double total = static_cast<double>(xc.cast<double>().squaredNorm()) / static_cast<double>(m - 1);

  Eigen::VectorXd values;
  Eigen::MatrixXd basis;  // p x k
  if (std::min(m, p) <= o.exact_limit) {
    Eigen::MatrixXd vec;
    if (p > m) {
      // Gram matrix: xc xc^T = U S U^T; the principal directions are xc^T U / sqrt(S).
      Eigen::MatrixXd g = Eigen::MatrixXd::Zero(m, m);
      g.selfadjointView<Eigen::Lower>().rankUpdate(xc.cast<double>());
      g = g.selfadjointView<Eigen::Lower>();
      SortedEigen(g, &values, &vec);
      const int d = ChooseD(values / static_cast<double>(m - 1), total, o, max_d);
      basis.resize(p, d);
      for (int j = 0; j < d; ++j) {
        const double s = std::sqrt(std::max(values(j), 1e-300));
        basis.col(j) = (xc.transpose().cast<double>() * vec.col(j)) / s;
      }
      values = (values.head(d) / static_cast<double>(m - 1)).eval();
    } else {
      Eigen::MatrixXd c = Eigen::MatrixXd::Zero(p, p);
      c.selfadjointView<Eigen::Lower>().rankUpdate(xc.transpose().cast<double>());
      c = c.selfadjointView<Eigen::Lower>();
      SortedEigen(c, &values, &vec);
      values /= static_cast<double>(m - 1);
      const int d = ChooseD(values, total, o, max_d);
      basis = vec.leftCols(d);
      values = values.head(d).eval();
    }
  } else {
    // Randomised subspace iteration on xc: the leading right singular vectors without forming xc^T xc.
    int k = o.explained_fraction > 0.0 ? std::min(max_d, 64) : std::min(max_d, o.components + 12);
    for (;;) {
      Rng rng(o.seed);
      Eigen::MatrixXf omega(p, k);
      for (Eigen::Index i = 0; i < omega.size(); ++i) omega.data()[i] = static_cast<float>(rng.Normal());
      Eigen::MatrixXd q = Eigen::HouseholderQR<Eigen::MatrixXd>((xc * omega).cast<double>()).householderQ() *
                          Eigen::MatrixXd::Identity(m, k);
      for (int it = 0; it < o.power_iterations; ++it) {
        const Eigen::MatrixXf z = xc.transpose() * q.cast<float>();  // p x k
        const Eigen::MatrixXd zq = Eigen::HouseholderQR<Eigen::MatrixXd>(z.cast<double>()).householderQ() *
                                   Eigen::MatrixXd::Identity(p, k);
        q = Eigen::HouseholderQR<Eigen::MatrixXd>((xc * zq.cast<float>()).cast<double>()).householderQ() *
            Eigen::MatrixXd::Identity(m, k);
      }
      // Rayleigh-Ritz: B = q^T xc (k x p); B B^T = W S W^T; directions B^T W / sqrt(S).
      const Eigen::MatrixXd b = (q.cast<float>().transpose() * xc).cast<double>();
      Eigen::MatrixXd w;
      SortedEigen(b * b.transpose(), &values, &w);
      values /= static_cast<double>(m - 1);
      const int d = ChooseD(values, total, o, k);
      const bool enough = o.explained_fraction <= 0.0 || d < k || k >= max_d;
      if (enough) {
        basis.resize(p, d);
        for (int j = 0; j < d; ++j) {
          const double s = std::sqrt(std::max(values(j) * static_cast<double>(m - 1), 1e-300));
          basis.col(j) = b.transpose() * w.col(j) / s;
        }
        values = values.head(d).eval();
        break;
      }
      k = std::min(max_d, 2 * k);
    }
  }
  // A consistent sign: the largest-magnitude entry of each component is positive.
  for (Eigen::Index j = 0; j < basis.cols(); ++j) {
    Eigen::Index at = 0;
    basis.col(j).cwiseAbs().maxCoeff(&at);
    if (basis(at, j) < 0) basis.col(j) *= -1.0;
  }
  return PcaModel(mean, basis.cast<float>(), values, total);
}

std::vector<double> PcaModel::ExplainedRatio() const {
  std::vector<double> r(static_cast<std::size_t>(variances_.size()));
  for (Eigen::Index i = 0; i < variances_.size(); ++i) {
    r[static_cast<std::size_t>(i)] = total_variance_ > 0 ? variances_(i) / total_variance_ : 0.0;
  }
  return r;
}

Eigen::MatrixXf PcaModel::Project(const FeatureMatrix& frames) const {
  return (frames.rowwise() - mean_.transpose()) * basis_;
}

FeatureMatrix PcaModel::Reconstruct(const Eigen::MatrixXf& params) const {
  FeatureMatrix out = params * basis_.transpose();
  out.rowwise() += mean_.transpose();
  return out;
}

void PcaModel::ProjectFrame(std::span<const float> frame, std::span<float> params) const {
  const Eigen::Map<const Eigen::VectorXf> f(frame.data(), size());
  Eigen::Map<Eigen::VectorXf> y(params.data(), dim());
  y.noalias() = basis_.transpose() * (f - mean_);
}

void PcaModel::ReconstructFrame(std::span<const float> params, std::span<float> frame) const {
  const Eigen::Map<const Eigen::VectorXf> y(params.data(), dim());
  Eigen::Map<Eigen::VectorXf> f(frame.data(), size());
  f.noalias() = basis_ * y;
  f += mean_;
}

Eigen::Vector3f PcaModel::Vertex(std::span<const float> params, int vertex) const {
  const Eigen::Map<const Eigen::VectorXf> y(params.data(), dim());
  return mean_.segment<3>(3 * vertex) + basis_.middleRows<3>(3 * vertex) * y;
}

}  // namespace speechmesh
