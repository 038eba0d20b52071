// Hyperparameter learning objectives (thesis sections 2.4.1 and 2.3.1) and helpers that run an
// optimiser on them.
//
//   MarginalLikelihoodObjective  cost = -log p(y | X, theta)   (eq 2.52), x = GP hyperparameters
//   LeaveOneOutObjective         cost = -L_LOO                 (eq 2.39), x = [GP hyperparameters,
//                                alpha, beta], or only [alpha, beta] with probit_only
//
// The objectives borrow the GP and move its hyperparameters as they are evaluated; after
// Minimize() the GP holds the returned optimum. A hyperparameter value at which the covariance
// cannot be factorised is reported to the optimiser as a failure cost (see optimizer.h).
// Not thread-safe: one optimisation per GP at a time.
#ifndef GPMAP_GP_LEARNING_H_
#define GPMAP_GP_LEARNING_H_

#include "gpmap/gp/gaussian_process.h"
#include "gpmap/gp/optimizer.h"
#include "gpmap/gp/probabilistic_least_squares.h"

namespace gpmap {

class MarginalLikelihoodObjective : public Objective {
 public:
  explicit MarginalLikelihoodObjective(GaussianProcess* gp) : gp_(gp) {}
  int dimension() const override { return gp_->num_hyperparameters(); }
  double Evaluate(const Eigen::VectorXd& x, Eigen::VectorXd* gradient) override;

 private:
  GaussianProcess* gp_;
};

class LeaveOneOutObjective : public Objective {
 public:
  LeaveOneOutObjective(GaussianProcess* gp, bool probit_only)
      : gp_(gp), probit_only_(probit_only) {}
  int dimension() const override { return (probit_only_ ? 0 : gp_->num_hyperparameters()) + 2; }
  double Evaluate(const Eigen::VectorXd& x, Eigen::VectorXd* gradient) override;

 private:
  GaussianProcess* gp_;
  bool probit_only_;
};

// cost = -sum_i log p(y_i | X, y_-i) with Gaussian predictive densities (eq 2.38), for
// regression; x = GP hyperparameters.
class GaussianLeaveOneOutObjective : public Objective {
 public:
  explicit GaussianLeaveOneOutObjective(GaussianProcess* gp) : gp_(gp) {}
  int dimension() const override { return gp_->num_hyperparameters(); }
  double Evaluate(const Eigen::VectorXd& x, Eigen::VectorXd* gradient) override;

 private:
  GaussianProcess* gp_;
};

// Maximises the marginal likelihood from the GP's current hyperparameters.
OptimizerSummary LearnByMarginalLikelihood(GaussianProcess* gp, const OptimizerOptions& options);

// Fits alpha and beta (and the GP's hyperparameters unless probit_only) by LOO-CV, starting from
// *calibration and the GP's current hyperparameters; writes the result back to *calibration.
OptimizerSummary LearnByLeaveOneOut(GaussianProcess* gp, ProbitCalibration* calibration,
                                    const OptimizerOptions& options, bool probit_only);

}  // namespace gpmap

#endif  // GPMAP_GP_LEARNING_H_
