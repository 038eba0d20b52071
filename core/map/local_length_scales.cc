#include "gpmap/map/local_length_scales.h"

#include <Eigen/Cholesky>
#include <cassert>
#include <cmath>
#include <limits>

namespace gpmap {

absl::Status NonStationaryMapOptions::Validate() const {
  if (support_per_side < 1 || support_per_side > 8) {
    return absl::InvalidArgumentError("non_stationary.support_per_side must be in [1, 8]");
  }
  if (!(prior_variance > 0.0) || !std::isfinite(prior_variance)) {
    return absl::InvalidArgumentError("non_stationary.prior_variance must be positive and finite");
  }
  if (!(correlation_length > 0.0) || !std::isfinite(correlation_length)) {
    return absl::InvalidArgumentError(
        "non_stationary.correlation_length must be positive and finite");
  }
  if (!(process_noise > 0.0) || !std::isfinite(process_noise)) {
    return absl::InvalidArgumentError("non_stationary.process_noise must be positive and finite");
  }
  if (!(max_log_offset > 0.0) || !(max_log_offset <= 5.0)) {
    return absl::InvalidArgumentError("non_stationary.max_log_offset must be in (0, 5]");
  }
  if (min_observations < 2)
    return absl::InvalidArgumentError("non_stationary.min_observations must be >= 2");
  if (max_observations < min_observations) {
    return absl::InvalidArgumentError(
        "non_stationary.max_observations must be >= min_observations");
  }
  if (max_evaluations < 1)
    return absl::InvalidArgumentError("non_stationary.max_evaluations must be >= 1");
  return absl::OkStatus();
}

LengthScaleProcess TileLengthScaleProcess(const NonStationaryMapOptions& options, double min_x,
                                          double min_y, double side, double base_log_length,
                                          const Eigen::VectorXd& offsets) {
  const int per_side = options.support_per_side;
  const int m = per_side * per_side;
  LengthScaleProcess process;
  process.support.resize(2, m);
  for (int j = 0; j < per_side; ++j) {
    for (int i = 0; i < per_side; ++i) {
      process.support(0, j * per_side + i) = min_x + (i + 0.5) * side / per_side;
      process.support(1, j * per_side + i) = min_y + (j + 0.5) * side / per_side;
    }
  }
  process.log_lengths = Eigen::VectorXd::Constant(m, base_log_length);
  if (offsets.size() == m) process.log_lengths += offsets;
  process.kernel = std::make_unique<StationaryKernel>(
      StationaryKernel::Profile::kSquaredExponential, options.prior_variance,
      LengthScale::Isotropic(2, options.correlation_length));
  process.noise_variance = options.process_noise;
  process.mean_log_length = base_log_length;
  return process;
}

absl::StatusOr<std::unique_ptr<NonStationaryKernel>> MakeTileKernel(
    const StationaryKernel& base, const NonStationaryMapOptions& options, double min_x,
    double min_y, double side, const Eigen::VectorXd& offsets) {
  if (base.length_scale().kind() != LengthScale::Kind::kIsotropic || base.dimension() != 2) {
    return absl::InvalidArgumentError(
        "a non-stationary map needs an isotropic 2D stationary kernel, not " + base.Describe());
  }
  return NonStationaryKernel::Create(
      base, TileLengthScaleProcess(options, min_x, min_y, side,
                                   std::log(base.length_scale().ShortestLength()), offsets));
}

TileLengthScaleObjective::TileLengthScaleObjective(const StationaryKernel& base,
                                                   const LengthScaleProcess& process,
                                                   const Observations& observations,
                                                   double default_noise)
    : base_(static_cast<StationaryKernel*>(base.Clone().release())),
      base_log_length_(process.mean_log_length) {
  assert(observations.dimension() == 2 && process.support.rows() == 2);
  const int n = observations.size();
  const int m = static_cast<int>(process.support.cols());
  points_.resize(2, n);
  targets_.resize(n);
  noise_.resize(n);
  for (int i = 0; i < n; ++i) {
    assert(!observations.is_segment(i));
    points_(0, i) = observations.start(i)[0];
    points_(1, i) = observations.start(i)[1];
    targets_[i] = observations.target(i);
    noise_[i] =
        observations.noise_variance(i) >= 0.0 ? observations.noise_variance(i) : default_noise;
  }
  Eigen::MatrixXd prior(m, m);
  for (int a = 0; a < m; ++a) {
    for (int b = 0; b < m; ++b) {
      prior(a, b) =
          process.kernel->Evaluate(process.support.col(a).data(), process.support.col(b).data());
    }
  }
  prior.diagonal().array() += process.noise_variance;
  Eigen::LLT<Eigen::MatrixXd> factor(prior);
  prior_factor_ = factor.matrixL();
  prior_log_determinant_ = 2.0 * prior_factor_.diagonal().array().log().sum();
  // W = k_l(X, Xbar) (K_l + s_l^2 I)^-1, one row per observation.
  Eigen::MatrixXd cross(m, n);
  for (int i = 0; i < n; ++i) {
    for (int a = 0; a < m; ++a)
      cross(a, i) = process.kernel->Evaluate(points_.col(i).data(), process.support.col(a).data());
  }
  weights_ = factor.solve(cross).transpose();
}

double TileLengthScaleObjective::Evaluate(const Eigen::VectorXd& offsets,
                                          Eigen::VectorXd* gradient) {
  const int n = static_cast<int>(points_.cols());
  const double sf2 = base_->sf2();
  // ell_i^2 at every observation.
  const Eigen::ArrayXd squared_lengths =
      (2.0 * (base_log_length_ + (weights_ * offsets).array())).exp();
  Eigen::MatrixXd covariance(n, n);
  Eigen::MatrixXd derivative;  // D_ij = dK_ij / d log ell_i
  if (gradient != nullptr) derivative.setZero(n, n);
  for (int j = 0; j < n; ++j) {
    covariance(j, j) = sf2 + noise_[j];
    for (int i = j + 1; i < n; ++i) {
      const double la = squared_lengths[i], lb = squared_lengths[j], s = la + lb;
      const double r2 = (points_.col(i) - points_.col(j)).squaredNorm();
      const double prefactor = 2.0 * std::sqrt(la * lb) / s;  // (.)^(d/2) with d = 2
      const double q = 2.0 * r2 / s;
      double dg_dq = 0.0;
      const double g = base_->EvaluateProfile(q, &dg_dq);
      covariance(i, j) = covariance(j, i) = sf2 * prefactor * g;
      if (gradient != nullptr) {
        derivative(i, j) = sf2 * prefactor * (g * (1.0 - 2.0 * la / s) - dg_dq * q * 2.0 * la / s);
        derivative(j, i) = sf2 * prefactor * (g * (1.0 - 2.0 * lb / s) - dg_dq * q * 2.0 * lb / s);
      }
    }
  }
  Eigen::LLT<Eigen::MatrixXd> factor(covariance);
  if (factor.info() != Eigen::Success) return std::numeric_limits<double>::quiet_NaN();
  const Eigen::VectorXd alpha = factor.solve(targets_);
  const double log_determinant =
      2.0 * Eigen::MatrixXd(factor.matrixL()).diagonal().array().log().sum();
  const double log_likelihood =
      -0.5 * targets_.dot(alpha) - 0.5 * log_determinant - 0.5 * n * std::log(2.0 * M_PI);
  // Prior of the latent values: N(offsets; 0, K_l + s_l^2 I).
  const int m = dimension();
  const Eigen::VectorXd whitened = prior_factor_.triangularView<Eigen::Lower>().solve(offsets);
  const double log_prior =
      -0.5 * whitened.squaredNorm() - 0.5 * prior_log_determinant_ - 0.5 * m * std::log(2.0 * M_PI);
  if (gradient != nullptr) {
    Eigen::MatrixXd a = factor.solve(Eigen::MatrixXd::Identity(n, n));
    a = alpha * alpha.transpose() - a;
    // d log p / d log ell_i = sum_j A_ij D_ij (A is symmetric; the diagonal of D is zero).
    const Eigen::VectorXd by_length = a.cwiseProduct(derivative).rowwise().sum();
    const Eigen::VectorXd prior_gradient =
        prior_factor_.transpose().triangularView<Eigen::Upper>().solve(whitened);
    *gradient = -(weights_.transpose() * by_length - prior_gradient);
  }
  return -(log_likelihood + log_prior);
}

}  // namespace gpmap
