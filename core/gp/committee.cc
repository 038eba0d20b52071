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

FusedEstimate FusePointWithGradient(const double* means, const double* variances,
                                    const double* mean_gradients, const double* variance_gradients,
                                    int count, int dimension, double prior_variance,
                                    FusionKind kind, const double* weights,
                                    const double* weight_gradients, double* fused_mean_gradient,
                                    double* fused_variance_gradient) {
  // With b_i the expert's effective weight (its committee weight, times the robust BCM's
  // entropy difference), P = sum b_i / s_i - (sum b_i - 1) / s0 and W = sum b_i m_i / s_i
  // (prior mean 0): mean = W / P, variance = 1 / P; differentiate each sum term by term.
  const double prior_precision = 1.0 / prior_variance;
  double precision = 0.0, weighted = 0.0, weight_sum = 0.0;
  double d_precision[16] = {}, d_weighted[16] = {};
  assert(dimension <= 16);
  for (int i = 0; i < count; ++i) {
    const double variance = std::max(variances[i], 1e-300);
    const bool floored = variances[i] < 1e-300;
    const double committee = weights != nullptr ? weights[i] : 1.0;
    const double entropy =
        kind != FusionKind::kRobust ? 1.0 : 0.5 * (std::log(prior_variance) - std::log(variance));
    const double weight = entropy * committee;
    precision += weight / variance;
    weighted += weight * means[i] / variance;
    weight_sum += weight;
    for (int k = 0; k < dimension; ++k) {
      const double d_variance = floored ? 0.0 : variance_gradients[i * dimension + k];
      const double d_committee =
          weight_gradients != nullptr ? weight_gradients[i * dimension + k] : 0.0;
      const double d_entropy = kind != FusionKind::kRobust ? 0.0 : -0.5 * d_variance / variance;
      const double d_weight = d_entropy * committee + entropy * d_committee;
      d_precision[k] += d_weight / variance - weight * d_variance / (variance * variance) -
                        d_weight * prior_precision;
      d_weighted[k] += d_weight * means[i] / variance +
                       weight * mean_gradients[i * dimension + k] / variance -
                       weight * means[i] * d_variance / (variance * variance);
    }
  }
  precision -= (weight_sum - 1.0) * prior_precision;
  const bool floored = precision < 1e-300;
  precision = std::max(precision, 1e-300);
  const FusedEstimate fused{weighted / precision, 1.0 / precision};
  for (int k = 0; k < dimension; ++k) {
    fused_mean_gradient[k] =
        floored ? 0.0 : (d_weighted[k] - fused.mean * d_precision[k]) / precision;
    fused_variance_gradient[k] = floored ? 0.0 : -d_precision[k] / (precision * precision);
  }
  return fused;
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
