// LaplaceClassifier: binary GP classification with the Laplace approximation (thesis eqs
// 2.26-2.35; the numerically stable form of Rasmussen & Williams, algorithms 3.1 and 3.2).
//
// Newton's method finds the mode f^ of p(f | y) with B = I + W^1/2 K W^1/2 factorised each step
// (step halving guards the objective); predictions are Gaussian with mean k*^T grad log p(y|f^)
// and variance k** - v^T v, v = L \ (W^1/2 k*), and class probabilities integrate the
// likelihood's sigmoid against that Gaussian: exactly for the probit, by 32-point Gauss-Hermite
// quadrature for the logistic.
//
// Labels must be -1 or +1. Owns its kernel and a copy of the observations. Not thread-safe for
// Fit(); const methods may run concurrently.
#ifndef GPMAP_GP_LAPLACE_CLASSIFIER_H_
#define GPMAP_GP_LAPLACE_CLASSIFIER_H_

#include <Eigen/Core>
#include <memory>

#include "absl/status/status.h"
#include "gpmap/gp/gaussian_process.h"
#include "gpmap/gp/kernel.h"
#include "gpmap/gp/observation.h"
#include "gpmap/gp/observation_covariance.h"
#include "gpmap/gp/optimizer.h"

namespace gpmap {

enum class Likelihood { kLogistic, kProbit };

struct LaplaceOptions {
  Likelihood likelihood = Likelihood::kProbit;
  int max_iterations = 100;
  // Stop when the objective improves by less than this.
  double tolerance = 1e-10;
  QuadratureOptions quadrature;
};

class LaplaceClassifier {
 public:
  LaplaceClassifier(std::unique_ptr<Kernel> kernel, LaplaceOptions options = {});

  // Finds the posterior mode. Errors: kInvalidArgument for labels other than +-1 or a
  // dimension mismatch; kFailedPrecondition if Newton's method produced non-finite values.
  absl::Status Fit(const Observations& observations);

  // Latent mean and variance (eqs 2.33-2.34) and p(y = +1) (eq 2.35).
  Prediction PredictLatent(const Observations& queries) const;
  Eigen::VectorXd Probability(const Observations& queries) const;

  // The Laplace approximation of log p(y | X).
  double ApproximateLogMarginalLikelihood() const { return log_marginal_likelihood_; }
  int iterations() const { return iterations_; }
  const Eigen::VectorXd& mode() const { return mode_; }
  const Kernel& kernel() const { return *kernel_; }

 private:
  std::unique_ptr<Kernel> kernel_;
  LaplaceOptions options_;
  ObservationCovariance covariance_;
  Observations observations_;
  Eigen::VectorXd mode_;
  Eigen::VectorXd likelihood_gradient_;  // grad log p(y | f^)
  Eigen::VectorXd sqrt_w_;
  Eigen::MatrixXd factor_;  // chol(B), lower
  double log_marginal_likelihood_ = 0.0;
  int iterations_ = 0;
};

// The negative Laplace approximation of the log evidence as a function of the kernel's
// parameters (log space), for learning them: each evaluation fits a classifier with
// `prototype`'s kernel at x. It has no gradient: use a derivative-free optimiser
// (!UsesGradients(), optimizer.h). A fit that fails gives NaN, which minimisers treat as a
// failure cost. Borrows `data` for its lifetime; not thread-safe.
class LaplaceEvidenceObjective : public Objective {
 public:
  LaplaceEvidenceObjective(const Kernel& prototype, LaplaceOptions options,
                           const Observations* data)
      : prototype_(prototype.Clone()), options_(options), data_(data) {}
  int dimension() const override { return prototype_->num_parameters(); }
  double Evaluate(const Eigen::VectorXd& x, Eigen::VectorXd* gradient) override;

 private:
  std::unique_ptr<Kernel> prototype_;
  LaplaceOptions options_;
  const Observations* data_;
};

}  // namespace gpmap

#endif  // GPMAP_GP_LAPLACE_CLASSIFIER_H_
