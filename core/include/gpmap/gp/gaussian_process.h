// GaussianProcess: exact GP regression over point and segment observations (thesis eq 2.17),
// with the incremental Cholesky update of eqs 4.7-4.9 and the log marginal likelihood of
// eq 2.52 with its gradient.
//
// The model is y = f(o) + eps with f ~ GP(m, k), eps_i ~ N(0, s_i), s_i the observation's own
// noise variance or, if it has none, noise_variance(). It keeps the lower Cholesky factor L of
// K + diag(s) and z = L^-1 (y - m); predictions use V = L^-1 K(X, Q) (one BLAS-3 triangular
// solve per block of queries): mean = m(Q) + V^T z, variance = k(Q, Q) - colsum(V .* V).
//
// Numerical trouble: if K + diag(s) is not positive definite in floating point, jitter is added
// to the diagonal of the new block, starting at initial_relative_jitter times the mean prior
// variance and growing tenfold per attempt, at most max_jitter_attempts times. What was added is
// reported in last_factorization() and kept per observation, so the model stays consistent
// (predictions and likelihood use the jittered noise). If it still fails, the call returns
// kFailedPrecondition and the model is unchanged. No NaN is ever stored.
//
// Ownership: owns its kernel, mean function and a copy of its observations.
// Thread-safety: const methods may run concurrently; mutating methods need exclusive access.
#ifndef GPMAP_GP_GAUSSIAN_PROCESS_H_
#define GPMAP_GP_GAUSSIAN_PROCESS_H_

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gpmap/gp/kernel.h"
#include "gpmap/gp/mean_function.h"
#include "gpmap/gp/observation.h"
#include "gpmap/gp/observation_covariance.h"

namespace gpmap {

struct GaussianProcessOptions {
  // Default noise variance for observations that carry none.
  double noise_variance = 0.01;
  double initial_relative_jitter = 1e-10;
  int max_jitter_attempts = 10;
  // Queries per block in Predict(); blocks run in parallel.
  int prediction_block_size = 256;
  QuadratureOptions quadrature;

  absl::Status Validate() const;
};

// What the last factorisation needed.
struct FactorizationReport {
  int attempts = 1;     // 1 = no jitter needed
  double jitter = 0.0;  // added to each diagonal entry of the factored block
  int jittered_observations = 0;
};

struct Prediction {
  Eigen::VectorXd mean;
  Eigen::VectorXd variance;    // latent variance (no noise)
  Eigen::MatrixXd covariance;  // filled only when asked for
};

class GaussianProcess {
 public:
  GaussianProcess(std::unique_ptr<Kernel> kernel, GaussianProcessOptions options = {},
                  std::unique_ptr<MeanFunction> mean = nullptr);
  // Copies are deep (the kernel is cloned); moves keep the kernel object.
  GaussianProcess(const GaussianProcess& other);
  GaussianProcess& operator=(const GaussianProcess& other);
  GaussianProcess(GaussianProcess&&) = default;
  GaussianProcess& operator=(GaussianProcess&&) = default;

  // Replaces all observations and factorises from scratch (O(n^3)).
  absl::Status Fit(const Observations& observations);
  // Appends observations and extends the factor (eqs 4.7-4.9; O(n^2 k + k^3)).
  absl::Status Append(const Observations& observations);
  // Appends one observation whose whitened cross-covariance w = L^-1 K(X, o) (size() values)
  // the caller already has, e.g. from PredictWhitened(): the new factor row is [w^T, l22] with
  // l22^2 = k(o, o) + noise - |w|^2, so no covariance column and no solve is recomputed
  // (O(n) instead of O(n^2)). Jitter and errors as Append().
  absl::Status AppendWhitened(const Observations& one,
                              const Eigen::Ref<const Eigen::VectorXd>& whitened);
  // Drops the newest `count` observations; the factor shrinks with them (O(1) on the factor,
  // O(n) for z). This is how active sampling rejects a measurement it just added.
  void RemoveLast(int count = 1);
  // Makes room for `capacity` observations so that appends up to it never reallocate the
  // factor (which otherwise grows by half its size when full). Costs capacity^2 doubles.
  void Reserve(int capacity);
  // Refactorises the current observations, e.g. after new hyperparameters.
  absl::Status Refactor();
  // Frees the Cholesky factor and keeps everything it is rebuilt from: the observations and
  // their effective noise (jitter included). Until RestoreFactor(), only size(),
  // observations(), effective_noise(), the hyperparameters and factor_resident() may be used.
  // How a map under a memory budget drops the factor of a submap nobody uses.
  void ReleaseFactor();
  // Factorises K + diag(effective_noise()) from scratch (O(n^3)), at exactly size() capacity,
  // and recomputes z from it. The result equals the released factor up to rounding (the same
  // matrix, factored in one pass instead of row by row). If rounding makes it indefinite,
  // jitter is added as in Fit(). Errors: kFailedPrecondition as Fit() (the factor stays
  // released).
  absl::Status RestoreFactor();
  // False between ReleaseFactor() and RestoreFactor() (a GP without observations has nothing
  // to release and is always resident).
  bool factor_resident() const { return resident_; }
  // Bytes of the factor's storage (its capacity squared).
  std::int64_t factor_bytes() const {
    return static_cast<std::int64_t>(factor_storage_.size()) * sizeof(double);
  }

  // Hyperparameters: the kernel's log-space parameters followed by log noise variance.
  int num_hyperparameters() const { return kernel_->num_parameters() + 1; }
  Eigen::VectorXd GetHyperparameters() const;
  // Sets and refactorises.
  absl::Status SetHyperparameters(const Eigen::VectorXd& hyperparameters);

  // Latent mean and variance at the query observations (points or segments).
  Prediction Predict(const Observations& queries, bool full_covariance = false) const;
  // The same with the queries' covariances (to the observations and their own prior
  // variances) integrated by `quadrature` instead of the model's options: a query segment
  // that must be averaged more accurately than the observations were (path checks).
  Prediction Predict(const Observations& queries, const QuadratureOptions& quadrature) const;

  // Predict() at point queries, with the gradients of the mean and of the variance with
  // respect to each query's coordinates: column j of *mean_gradient and *variance_gradient
  // (dimension() x m) for query j. Errors: kFailedPrecondition if the kernel has no input
  // gradient (Kernel::HasInputGradient) or a query or an observation is a segment.
  absl::StatusOr<Prediction> PredictWithGradients(const Observations& queries,
                                                  Eigen::MatrixXd* mean_gradient,
                                                  Eigen::MatrixXd* variance_gradient) const;

  // The same prediction, also returning V = L^-1 K(X, Q) (size() x queries.size()) in
  // *whitened. Active sampling updates V row by row as it accepts observations (see Submap).
  Prediction PredictWhitened(const Observations& queries, Eigen::MatrixXd* whitened) const;

  // log p(y | X, theta) (eq 2.52) and its gradient with respect to GetHyperparameters().
  double LogMarginalLikelihood() const;
  double LogMarginalLikelihood(Eigen::VectorXd* gradient) const;

  // (K + diag(s))^-1 (y - m) and (K + diag(s))^-1, from the factor.
  Eigen::VectorXd Alpha() const;
  Eigen::MatrixXd Inverse() const;
  // Derivatives of K + diag(s) with respect to each hyperparameter.
  std::vector<Eigen::MatrixXd> CovarianceGradients() const;

  int size() const { return observations_.size(); }
  // Observations the factor's storage holds without reallocating.
  int capacity() const { return static_cast<int>(factor_storage_.rows()); }
  const Observations& observations() const { return observations_; }
  const Kernel& kernel() const { return *kernel_; }
  const MeanFunction& mean_function() const { return *mean_; }
  const ObservationCovariance& covariance() const { return covariance_; }
  double noise_variance() const { return options_.noise_variance; }
  const GaussianProcessOptions& options() const { return options_; }
  // The lower Cholesky factor of K + diag(s).
  Eigen::Ref<const Eigen::MatrixXd> factor() const;
  const FactorizationReport& last_factorization() const { return report_; }
  // z = L^-1 (y - m): predictions' means are m(Q) + V^T z.
  const Eigen::VectorXd& whitened_residuals() const { return z_; }
  // Noise variance of each observation, including any jitter the factorisation added.
  const Eigen::VectorXd& effective_noise() const { return noise_; }

 private:
  double NoiseOf(const Observations& observations, int i) const;
  // Predict() with `covariance` for the queries' rows and prior (the model's own, or another
  // quadrature of the same kernel).
  Prediction PredictUsing(const ObservationCovariance& covariance, const Observations& queries,
                          bool full_covariance) const;
  // Grows the factor's storage to hold n rows, keeping the leading `current` x `current` block.
  void ReserveFactor(int n, int current);
  // Factorises K(observations) + diag(noise) in one pass (escalating jitter if needed) and, on
  // success, makes it the factor, with that noise and z; false leaves the model unchanged.
  // Fit() and RestoreFactor() share it; the caller keeps observations_ in step.
  bool FactorFromScratch(const Observations& observations, Eigen::VectorXd noise);

  std::unique_ptr<Kernel> kernel_;
  GaussianProcessOptions options_;
  std::unique_ptr<MeanFunction> mean_;
  ObservationCovariance covariance_;
  Observations observations_;
  Eigen::MatrixXd factor_storage_;  // capacity x capacity; top-left size() block is L
  Eigen::VectorXd z_;               // L^-1 (y - m)
  Eigen::VectorXd noise_;           // effective noise per observation
  bool resident_ = true;            // false while the factor is released
  FactorizationReport report_;
};

}  // namespace gpmap

#endif  // GPMAP_GP_GAUSSIAN_PROCESS_H_
