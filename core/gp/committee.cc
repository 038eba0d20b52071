#include "gpmap/gp/committee.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cassert>
#include <cmath>

namespace gpmap {
const char* FusionKindName(FusionKind kind) {
  return EnumNameOf<FusionKind>(kFusionKindNames, kind);
}

absl::StatusOr<FusionKind> ParseFusionKind(std::string_view name) {
  return ParseEnumName<FusionKind>(kFusionKindNames, "fusion", name);
}

namespace {

// Cholesky with escalating relative diagonal jitter, as in GaussianProcess: posterior
// covariances over many nearby queries are numerically singular.
bool Factor(const Eigen::MatrixXd& matrix, Eigen::LLT<Eigen::MatrixXd>* llt) {
  llt->compute(matrix);
  if (llt->info() == Eigen::Success) return true;
  const double scale = std::max(matrix.diagonal().mean(), 1e-300);
  for (double jitter = 1e-12; jitter <= 1e-6; jitter *= 10) {
    Eigen::MatrixXd work = matrix;
    work.diagonal().array() += jitter * scale;
    llt->compute(work);
    if (llt->info() == Eigen::Success) return true;
  }
  return false;
}

}  // namespace

FusedEstimate FusePoint(const double* means, const double* variances, int count,
                        double prior_variance, FusionKind kind, double prior_mean,
                        const double* weights) {
  const double prior_precision = 1.0 / prior_variance;
  double precision = 0.0, weighted = 0.0, weight_sum = 0.0;
  for (int i = 0; i < count; ++i) {
    // Floor the expert variance so a (numerically) exact expert does not divide by zero.
    const double variance = std::max(variances[i], 1e-300);
    const double weight =
        (kind != FusionKind::kRobust ? 1.0
                                     : 0.5 * (std::log(prior_variance) - std::log(variance))) *
        (weights != nullptr ? weights[i] : 1.0);
    precision += weight / variance;
    weighted += weight * means[i] / variance;
    weight_sum += weight;
  }
  // Prior correction: subtract the prior counted (sum of weights - 1) times too often.
  const double correction = weight_sum - 1.0;
  precision -= correction * prior_precision;
  weighted -= correction * prior_precision * prior_mean;
  // With no experts, or experts that know nothing, precision equals the prior's.
  precision = std::max(precision, 1e-300);
  return {weighted / precision, 1.0 / precision};
}

Prediction FuseDiagonal(const std::vector<Prediction>& experts,
                        const Eigen::VectorXd& prior_variance, FusionKind kind,
                        const Eigen::VectorXd& prior_mean) {
  const int m = static_cast<int>(prior_variance.size());
  const int count = static_cast<int>(experts.size());
  Prediction fused;
  fused.mean.resize(m);
  fused.variance.resize(m);
  std::vector<double> means(count), variances(count);
  for (int q = 0; q < m; ++q) {
    for (int i = 0; i < count; ++i) {
      means[i] = experts[i].mean[q];
      variances[i] = experts[i].variance[q];
    }
    const FusedEstimate estimate =
        FusePoint(means.data(), variances.data(), count, prior_variance[q], kind,
                  prior_mean.size() ? prior_mean[q] : 0.0);
    fused.mean[q] = estimate.mean;
    fused.variance[q] = estimate.variance;
  }
  return fused;
}

absl::StatusOr<Prediction> FuseFull(const std::vector<Prediction>& experts,
                                    const Eigen::MatrixXd& prior_covariance,
                                    const Eigen::VectorXd& prior_mean) {
  const int m = static_cast<int>(prior_covariance.rows());
  if (prior_covariance.cols() != m)
    return absl::InvalidArgumentError("prior covariance not square");
  if (prior_mean.size() && prior_mean.size() != m) {
    return absl::InvalidArgumentError("prior mean has the wrong size");
  }
  const int count = static_cast<int>(experts.size());
  Eigen::LLT<Eigen::MatrixXd> prior;
  if (!Factor(prior_covariance, &prior)) {
    return absl::FailedPreconditionError(
        "prior covariance of the queries is not positive definite");
  }
  const Eigen::MatrixXd identity = Eigen::MatrixXd::Identity(m, m);
  Eigen::MatrixXd precision = -(count - 1.0) * prior.solve(identity);
  Eigen::VectorXd weighted = Eigen::VectorXd::Zero(m);
  if (prior_mean.size()) weighted = -(count - 1.0) * prior.solve(prior_mean);
  for (const Prediction& expert : experts) {
    if (expert.covariance.rows() != m || expert.covariance.cols() != m || expert.mean.size() != m) {
      return absl::InvalidArgumentError("every expert needs a full covariance over the queries");
    }
    Eigen::LLT<Eigen::MatrixXd> llt;
    if (!Factor(expert.covariance, &llt)) {
      return absl::FailedPreconditionError("an expert's covariance is not positive definite");
    }
    precision += llt.solve(identity);
    weighted += llt.solve(expert.mean);
  }
  precision = 0.5 * (precision + precision.transpose());
  Eigen::LLT<Eigen::MatrixXd> fused_llt;
  if (!Factor(precision, &fused_llt)) {
    return absl::FailedPreconditionError("fused precision is not positive definite");
  }
  Prediction fused;
  fused.covariance = fused_llt.solve(identity);
  fused.mean = fused.covariance * weighted;
  fused.variance = fused.covariance.diagonal();
  return fused;
}

}  // namespace gpmap
