// NonStationaryKernel: the Paciorek-Schervish construction (thesis eq 2.65-2.66) over a
// stationary base profile, with isotropic local length scales from a latent length-scale GP
// (Plagemann et al. 2008, thesis 2.6.2-2.6.3):
//
//   log ell(x) = mu + k_l(x, Xbar) (K_l + s_l^2 I)^-1 (lambda - mu)    mean prediction of GP_l
//   Q(a, b)    = |a - b|^2 / ((ell_a^2 + ell_b^2) / 2)                  eq 2.65 with Sigma = ell^2
//   I k(a, b)    = sf2 (2 ell_a ell_b / (ell_a^2 + ell_b^2))^(d/2) g(Q)   eq 2.66
//
// where g is the base kernel's profile at unit length scale (StationaryKernel::EvaluateProfile)
// and lambda the latent log length scales at the support points Xbar. Predictions use the most
// probable length scales (the GP_l mean), as Plagemann et al. propose. Parameters, in the
// optimiser's space: [log sf2, lambda_1, ..., lambda_m]; the GP_l kernel, its noise and its
// prior mean mu are fixed at construction. LogLengthScalePrior() is the second factor of
// eq 2.67, log N(lambda; mu, K_l + s_l^2 I), so that learning maximises
// log p(y | X, ell) + log p(lambda | Xbar) (NonStationaryObjective).
//
// Describe() names the construction but is not a kernel_spec expression (the support points
// are data). Ownership: owns its kernels. Thread-safety: as Kernel.
#ifndef GPMAP_GP_NON_STATIONARY_KERNEL_H_
#define GPMAP_GP_NON_STATIONARY_KERNEL_H_

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "gpmap/gp/gaussian_process.h"
#include "gpmap/gp/kernel.h"
#include "gpmap/gp/optimizer.h"

namespace gpmap {

struct LengthScaleProcess {
  Eigen::MatrixXd support;         // d x m support points Xbar
  Eigen::VectorXd log_lengths;     // m initial latent values lambda
  std::unique_ptr<Kernel> kernel;  // of GP_l, over the same inputs
  double noise_variance = 0.01;    // s_l^2
  double mean_log_length = 0.0;    // mu, the prior mean of log ell
};

class NonStationaryKernel : public Kernel {
 public:
  // `base` gives the profile g and sf2 (its own length scale is replaced by ell(x)).
  // Errors: kInvalidArgument for a base that is not isotropic-stationary-compatible
  // (rational quadratic is fine, its alpha stays fixed), mismatched sizes or dimensions, or a
  // GP_l covariance that cannot be factorised.
  static absl::StatusOr<std::unique_ptr<NonStationaryKernel>> Create(const StationaryKernel& base,
                                                                     LengthScaleProcess process);

  // ell(x) (mean of GP_l, exponentiated) and the weights w(x) with d log ell / d lambda = w.
  double LocalLength(const double* x) const;

  // log N(lambda; mu, K_l + s_l^2 I) and, if asked, its gradient with respect to lambda.
  double LogLengthScalePrior(Eigen::VectorXd* gradient) const;
  int num_support_points() const { return static_cast<int>(lambda_.size()); }
  const Eigen::MatrixXd& support() const { return support_; }
  Eigen::VectorXd log_lengths() const { return lambda_; }

  int num_parameters() const override { return 1 + num_support_points(); }
  Eigen::VectorXd GetParameters() const override;
  void SetParameters(const Eigen::VectorXd& parameters) override;
  std::vector<std::string> ParameterNames() const override;
  double Evaluate(const double* a, const double* b) const override;
  double EvaluateWithGradient(const double* a, const double* b, double* gradient) const override;
  // Local length scales once per column, not once per entry: O(n m) GP_l work for n columns.
  void AddBlock(const Eigen::Ref<const Eigen::MatrixXd>& a,
                const Eigen::Ref<const Eigen::MatrixXd>& b,
                Eigen::Ref<Eigen::MatrixXd> out) const override;
  double CharacteristicLength() const override;
  double NegligibleDistance() const override;
  std::unique_ptr<Kernel> Clone() const override;
  std::string Describe() const override;

 private:
  NonStationaryKernel(const NonStationaryKernel& other);
  NonStationaryKernel(std::unique_ptr<StationaryKernel> base, LengthScaleProcess process);
  // log ell(x); fills w(x) when asked.
  double LogLength(const double* x, Eigen::VectorXd* weights) const;

  std::unique_ptr<StationaryKernel> base_;
  double sf2_;
  Eigen::MatrixXd support_;
  Eigen::VectorXd lambda_;
  std::unique_ptr<Kernel> length_kernel_;
  double length_noise_;
  double mean_log_length_;
  Eigen::LLT<Eigen::MatrixXd> length_factor_;  // K_l + s_l^2 I
  Eigen::VectorXd length_alpha_;               // (K_l + s_l^2 I)^-1 (lambda - mu)
};

// Cost = -(log p(y | X, ell, theta_y) + log p(lambda | Xbar, theta_l)) (eq 2.67) over the GP's
// hyperparameters (its NonStationaryKernel's [log sf2, lambda] and the log noise variance).
// The GP must hold a NonStationaryKernel (checked).
class NonStationaryObjective : public Objective {
 public:
  explicit NonStationaryObjective(GaussianProcess* gp);
  int dimension() const override { return static_cast<int>(gp_->GetHyperparameters().size()); }
  double Evaluate(const Eigen::VectorXd& x, Eigen::VectorXd* gradient) override;

 private:
  GaussianProcess* gp_;
};

}  // namespace gpmap

#endif  // GPMAP_GP_NON_STATIONARY_KERNEL_H_
