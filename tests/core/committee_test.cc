// Bayesian committee machines: thesis example 4.1 (full BCM equals a single GP on all data,
// slim BCM close) and the prior correction for any signal variance.
#include "gpmap/gp/committee.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <cmath>
#include <random>

namespace gpmap {
namespace {

struct Example41 {
  Observations all{1}, first{1}, second{1}, queries{1};
};

// Data drawn from a GP prior, split in two by position, as in figs 4.2-4.4. The queries include
// every training input: then the two halves are conditionally independent given the query
// values and the full BCM is exact (Tresp 2000).
Example41 MakeExample41(double sf2) {
  Example41 e;
  std::mt19937 random(41);
  std::uniform_real_distribution<double> position(-5, 5);
  std::normal_distribution<double> normal(0, 1);
  std::vector<double> xs;
  for (int i = 0; i < 16; ++i) xs.push_back(position(random));
  Observations inputs(1);
  for (double x : xs) inputs.AddPoint(&x, 0.0);
  auto kernel = MakeSquaredExponential(1, 0.7, sf2);
  ObservationCovariance covariance(*kernel);
  Eigen::MatrixXd k = covariance.Matrix(inputs);
  k.diagonal().array() += 1e-8;
  Eigen::VectorXd z(xs.size());
  for (int i = 0; i < z.size(); ++i) z[i] = normal(random);
  const Eigen::VectorXd f = k.llt().matrixL() * z;
  for (size_t i = 0; i < xs.size(); ++i) {
    const double y = f[i] + 0.1 * normal(random);
    e.all.AddPoint(&xs[i], y);
    (xs[i] < 0.5 ? e.first : e.second).AddPoint(&xs[i], y);
    e.queries.AddPoint(&xs[i], 0.0);
  }
  for (double x = -5.5; x <= 5.5; x += 1.1) e.queries.AddPoint(&x, 0.0);
  return e;
}

GaussianProcess Fitted(const Observations& data, double sf2) {
  GaussianProcessOptions options;
  options.noise_variance = 0.01;
  GaussianProcess gp(MakeSquaredExponential(1, 0.7, sf2), options);
  EXPECT_TRUE(gp.Fit(data).ok());
  return gp;
}

TEST(CommitteeTest, Example41FullBcmMatchesOneGpAndSlimIsClose) {
  const double sf2 = 1.0;
  const Example41 e = MakeExample41(sf2);
  const GaussianProcess single = Fitted(e.all, sf2);
  const GaussianProcess first = Fitted(e.first, sf2);
  const GaussianProcess second = Fitted(e.second, sf2);
  ASSERT_GT(e.first.size(), 5);
  ASSERT_GT(e.second.size(), 5);
  const Prediction reference = single.Predict(e.queries, true);
  const std::vector<Prediction> experts = {first.Predict(e.queries, true),
                                           second.Predict(e.queries, true)};
  ObservationCovariance prior(single.kernel());
  const Eigen::MatrixXd prior_covariance = prior.Matrix(e.queries);
  const absl::StatusOr<Prediction> full = FuseFull(experts, prior_covariance);
  ASSERT_TRUE(full.ok()) << full.status();
  const double full_error = (full->mean - reference.mean).squaredNorm() / reference.mean.size();
  EXPECT_LT(full_error, 1e-9);

  const Prediction slim = FuseDiagonal(experts, prior_covariance.diagonal(), FusionKind::kSlim);
  const double slim_error = (slim.mean - reference.mean).squaredNorm() / reference.mean.size();
  EXPECT_GT(slim_error, 1e-7);  // not exact ...
  EXPECT_LT(slim_error, 5e-2);  // ... but close
  const Prediction robust = FuseDiagonal(experts, prior_covariance.diagonal(), FusionKind::kRobust);
  const double robust_error = (robust.mean - reference.mean).squaredNorm() / reference.mean.size();
  EXPECT_LT(robust_error, 5e-2);
  EXPECT_TRUE((robust.variance.array() > 0).all());
}

TEST(CommitteeTest, ExpertsThatKnowNothingFuseToThePriorForAnySignalVariance) {
  for (double sf2 : {0.3, 1.0, 5.0}) {
    const Eigen::VectorXd prior_variance = Eigen::VectorXd::Constant(4, sf2);
    const Eigen::VectorXd prior_mean = Eigen::VectorXd::Constant(4, 0.7);
    Prediction ignorant;
    ignorant.mean = prior_mean;
    ignorant.variance = prior_variance;
    ignorant.covariance = Eigen::MatrixXd(prior_variance.asDiagonal());
    const std::vector<Prediction> experts(3, ignorant);
    for (FusionKind kind : {FusionKind::kSlim, FusionKind::kRobust}) {
      const Prediction fused = FuseDiagonal(experts, prior_variance, kind, prior_mean);
      EXPECT_LT((fused.variance - prior_variance).cwiseAbs().maxCoeff(), 1e-12 * sf2);
      EXPECT_LT((fused.mean - prior_mean).cwiseAbs().maxCoeff(), 1e-12);
    }
    const absl::StatusOr<Prediction> full = FuseFull(experts, ignorant.covariance, prior_mean);
    ASSERT_TRUE(full.ok());
    EXPECT_LT((full->variance - prior_variance).cwiseAbs().maxCoeff(), 1e-12 * sf2);
    EXPECT_LT((full->mean - prior_mean).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(CommitteeTest, OneInformedExpertAmongIgnorantOnesIsReturnedUnchanged) {
  const double sf2 = 4.0;
  Prediction informed;
  informed.mean = Eigen::Vector2d(1.5, -0.5);
  informed.variance = Eigen::Vector2d(0.2, 0.9);
  Prediction ignorant;
  ignorant.mean = Eigen::Vector2d::Zero();
  ignorant.variance = Eigen::Vector2d::Constant(sf2);
  const Eigen::VectorXd prior_variance = Eigen::Vector2d::Constant(sf2);
  // Slim BCM: the ignorant experts' precision cancels against the prior correction.
  const Prediction slim =
      FuseDiagonal({informed, ignorant, ignorant}, prior_variance, FusionKind::kSlim);
  EXPECT_LT((slim.mean - informed.mean).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((slim.variance - informed.variance).cwiseAbs().maxCoeff(), 1e-12);
  // Robust BCM: ignorant experts get weight log(sf2 / sf2) / 2 = 0.
  const Prediction robust =
      FuseDiagonal({informed, ignorant, ignorant}, prior_variance, FusionKind::kRobust);
  const Eigen::Array2d beta =
      0.5 * (prior_variance.array().log() - informed.variance.array().log());
  const Eigen::Array2d precision = beta / informed.variance.array() + (1 - beta) / sf2;
  EXPECT_LT((robust.variance.array() - precision.inverse()).abs().maxCoeff(), 1e-12);
  EXPECT_LT(
      (robust.mean.array() - beta * informed.mean.array() / informed.variance.array() / precision)
          .abs()
          .maxCoeff(),
      1e-12);
}

TEST(CommitteeTest, FullBcmRejectsMissingCovariances) {
  Prediction expert;
  expert.mean = Eigen::Vector2d::Zero();
  expert.variance = Eigen::Vector2d::Ones();
  const absl::StatusOr<Prediction> fused = FuseFull({expert}, Eigen::Matrix2d::Identity());
  EXPECT_EQ(fused.status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace gpmap
