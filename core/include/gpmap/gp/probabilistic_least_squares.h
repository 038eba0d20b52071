// Probabilistic least-squares classification (thesis eqs 2.36-2.45).
//
// The labels y in {-1, +1} are regressed by an ordinary GP (GaussianProcess); the latent mean mu
// and variance s2 are squashed through a probit with a scale alpha and shift beta:
//   p(y = +1 | x) = Phi((alpha mu + beta) / sqrt(1 + alpha^2 s2))                     (eq 2.37)
// alpha and beta (and, if asked, the GP's hyperparameters) are fitted by maximising the
// leave-one-out log predictive probability (eqs 2.39-2.45), computed in closed form from the
// inverse covariance (eq 2.40). Free functions; thread-safe for distinct arguments.
#ifndef GPMAP_GP_PROBABILISTIC_LEAST_SQUARES_H_
#define GPMAP_GP_PROBABILISTIC_LEAST_SQUARES_H_

#include <Eigen/Core>

#include "gpmap/gp/gaussian_process.h"

namespace gpmap {

struct ProbitCalibration {
  double alpha = 1.0;
  double beta = 0.0;
};

// Eq 2.37 (eq 4.4 in the map): probability of label +1.
double ProbitProbability(double mean, double variance, const ProbitCalibration& calibration);
Eigen::VectorXd ProbitProbability(const Prediction& prediction,
                                  const ProbitCalibration& calibration);
// The change of ProbitProbability(mean, variance) along a direction in which the mean changes
// by d_mean and the variance by d_variance (the chain rule through eq 2.37).
double ProbitProbabilityDerivative(double mean, double variance, double d_mean, double d_variance,
                                   const ProbitCalibration& calibration);

// sum_i w_i log p(y_i) of predictions (mean_i, variance_i) of labels y_i in {-1, +1} under the
// probit of eq 2.37 with `calibration`, and, if `gradient` is not null, its derivatives with
// respect to [alpha, beta]. `weights` empty means 1 for every prediction. The objective of a
// calibration fitted on held-out predictions (and of the LOO one, with the LOO predictions).
double ProbitLogProbability(const Eigen::VectorXd& mean, const Eigen::VectorXd& variance,
                            const Eigen::VectorXd& labels, const Eigen::VectorXd& weights,
                            const ProbitCalibration& calibration, Eigen::Vector2d* gradient);

// The LOO objective sum_i log p(y_i | X, y_-i) (eq 2.39 with eq 2.42) of a fitted GP whose
// targets are the labels. If `gradient` is not null it receives the derivatives with respect
// to [gp.GetHyperparameters()..., alpha, beta] (eqs 2.41, 2.43-2.45); this costs
// O(n^3) per GP hyperparameter. With `probit_only`, only d/dalpha and d/dbeta are computed
// (the gradient then has 2 entries), which costs O(n^2) after one inverse.
double LeaveOneOutLogProbability(const GaussianProcess& gp, const ProbitCalibration& calibration,
                                 Eigen::VectorXd* gradient, bool probit_only = false);

// The Gaussian LOO log predictive probability of a regression GP, sum_i of eq 2.38, and (if
// `gradient` is not null) its gradient with respect to gp.GetHyperparameters().
double GaussianLeaveOneOutLogProbability(const GaussianProcess& gp, Eigen::VectorXd* gradient);

// The leave-one-out means and variances of eq 2.40.
void LeaveOneOutPredictions(const GaussianProcess& gp, Eigen::VectorXd* mean,
                            Eigen::VectorXd* variance);

}  // namespace gpmap

#endif  // GPMAP_GP_PROBABILISTIC_LEAST_SQUARES_H_
