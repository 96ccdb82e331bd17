#include "core/face/pca.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <random>

#include "core/base/error.h"

namespace speechmesh {
namespace {

// Frames with a known low-rank structure plus noise: M x P.
FeatureMatrix LowRank(int m, int p, int rank, unsigned seed, float noise = 0.01f) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> n(0.0f, 1.0f);
  Eigen::MatrixXf a(m, rank), b(rank, p);
  for (int i = 0; i < a.size(); ++i) a.data()[i] = n(rng) * static_cast<float>(rank - i % rank);
  for (int i = 0; i < b.size(); ++i) b.data()[i] = n(rng);
  FeatureMatrix x = a * b;
  for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] += noise * n(rng) + 3.0f;
  return x;
}

// Reference: eigen-decomposition of the covariance matrix computed with loops.
void NaivePca(const FeatureMatrix& x, Eigen::VectorXd* values, Eigen::MatrixXd* vectors) {
  const Eigen::Index m = x.rows(), p = x.cols();
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(p);
  for (Eigen::Index i = 0; i < m; ++i)
    for (Eigen::Index j = 0; j < p; ++j) mean(j) += x(i, j) / static_cast<double>(m);
  Eigen::MatrixXd c = Eigen::MatrixXd::Zero(p, p);
  for (Eigen::Index i = 0; i < m; ++i)
    for (Eigen::Index j = 0; j < p; ++j)
      for (Eigen::Index k = 0; k < p; ++k)
        c(j, k) += (x(i, j) - mean(j)) * (x(i, k) - mean(k)) / static_cast<double>(m - 1);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(c);
  *values = es.eigenvalues().reverse();
  *vectors = es.eigenvectors().rowwise().reverse();
}

void ExpectMatchesNaive(const PcaModel& pca, const FeatureMatrix& x, int d, double tol) {
  Eigen::VectorXd values;
  Eigen::MatrixXd vectors;
  NaivePca(x, &values, &vectors);
  ASSERT_EQ(pca.dim(), d);
  for (int k = 0; k < d; ++k) {
    EXPECT_NEAR(pca.variances()(k), values(k), tol * values(0)) << "component " << k;
    // Same direction up to sign.
    const double dot = std::abs(pca.basis().col(k).cast<double>().dot(vectors.col(k)));
    EXPECT_NEAR(dot, 1.0, 1e-3) << "component " << k;
  }
  EXPECT_NEAR(pca.total_variance(), values.sum(), 1e-4 * values.sum());
}

TEST(Pca, GramPathMatchesCovarianceEigenvectors) {
  const FeatureMatrix x = LowRank(30, 90, 5, 1);  // 3N > M: the Gram path
  const PcaModel pca = PcaModel::Fit(x, {.components = 5});
  ExpectMatchesNaive(pca, x, 5, 1e-4);
  // Orthonormal basis.
  EXPECT_TRUE((pca.basis().transpose() * pca.basis()).isApprox(Eigen::MatrixXf::Identity(5, 5), 1e-4f));
}

TEST(Pca, CovariancePathWhenFramesOutnumberValues) {
  const FeatureMatrix x = LowRank(200, 12, 4, 2);
  ExpectMatchesNaive(PcaModel::Fit(x, {.components = 4}), x, 4, 1e-4);
}

TEST(Pca, RandomisedPathAgreesWithTheExactOne) {
  const FeatureMatrix x = LowRank(80, 150, 6, 3);
  PcaOptions exact{.components = 6};
  PcaOptions randomised{.components = 6, .exact_limit = 10};
  const PcaModel a = PcaModel::Fit(x, exact), b = PcaModel::Fit(x, randomised);
  for (int k = 0; k < 6; ++k) {
    EXPECT_NEAR(a.variances()(k), b.variances()(k), 1e-3 * a.variances()(0)) << k;
    EXPECT_NEAR(std::abs(a.basis().col(k).dot(b.basis().col(k))), 1.0f, 1e-3f) << k;
  }
}

TEST(Pca, ProjectReconstructAndExplainedVariance) {
  const FeatureMatrix x = LowRank(40, 60, 3, 4, 0.0f);  // exactly rank 3
  const PcaModel pca = PcaModel::Fit(x, {.components = 3});
  const Eigen::MatrixXf y = pca.Project(x);
  const FeatureMatrix back = pca.Reconstruct(y);
  EXPECT_LT((back - x).cwiseAbs().maxCoeff(), 1e-3f * x.cwiseAbs().maxCoeff());
  double sum = 0.0;
  for (double r : pca.ExplainedRatio()) sum += r;
  EXPECT_NEAR(sum, 1.0, 1e-4);
  // Single-frame forms agree with the batch ones.
  std::vector<float> p(3), f(60);
  pca.ProjectFrame({x.row(7).data(), 60}, p);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(p[static_cast<std::size_t>(k)], y(7, k), 1e-3f);
  pca.ReconstructFrame(p, f);
  for (int j = 0; j < 60; ++j) EXPECT_NEAR(f[static_cast<std::size_t>(j)], back(7, j), 1e-3f);
  const Eigen::Vector3f v = pca.Vertex(p, 5);
  EXPECT_NEAR(v.y(), back(7, 16), 1e-3f);
}

TEST(Pca, ComponentsByExplainedFraction) {
  const FeatureMatrix x = LowRank(50, 80, 4, 5, 0.001f);
  const PcaModel pca = PcaModel::Fit(x, {.explained_fraction = 0.999});
  EXPECT_LE(pca.dim(), 5);
  EXPECT_GE(pca.dim(), 3);
  double sum = 0.0;
  for (double r : pca.ExplainedRatio()) sum += r;
  EXPECT_GE(sum, 0.999);
  EXPECT_THROW(PcaModel::Fit(x, {.components = 60}), Error);
  EXPECT_THROW(PcaModel::Fit(x.topRows(1), {.components = 1}), Error);
}

}  // namespace
}  // namespace speechmesh
