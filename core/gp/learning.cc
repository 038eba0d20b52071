#include "gpmap/gp/learning.h"

#include <limits>

namespace gpmap {

double MarginalLikelihoodObjective::Evaluate(const Eigen::VectorXd& x, Eigen::VectorXd* gradient) {
  if (!gp_->SetHyperparameters(x).ok()) return std::numeric_limits<double>::quiet_NaN();
  if (gradient == nullptr) return -gp_->LogMarginalLikelihood();
  const double value = gp_->LogMarginalLikelihood(gradient);
  *gradient = -*gradient;
  return -value;
}

double LeaveOneOutObjective::Evaluate(const Eigen::VectorXd& x, Eigen::VectorXd* gradient) {
  const int p = probit_only_ ? 0 : gp_->num_hyperparameters();
  if (!probit_only_ && !gp_->SetHyperparameters(x.head(p)).ok()) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  const ProbitCalibration calibration{x[p], x[p + 1]};
  const double value = LeaveOneOutLogProbability(*gp_, calibration, gradient, probit_only_);
  if (gradient) *gradient = -*gradient;
  return -value;
}

double GaussianLeaveOneOutObjective::Evaluate(const Eigen::VectorXd& x, Eigen::VectorXd* gradient) {
  if (!gp_->SetHyperparameters(x).ok()) return std::numeric_limits<double>::quiet_NaN();
  const double value = GaussianLeaveOneOutLogProbability(*gp_, gradient);
  if (gradient) *gradient = -*gradient;
  return -value;
}

OptimizerSummary LearnByMarginalLikelihood(GaussianProcess* gp, const OptimizerOptions& options) {
  MarginalLikelihoodObjective objective(gp);
  return Minimize(objective, gp->GetHyperparameters(), options);
}

OptimizerSummary LearnByLeaveOneOut(GaussianProcess* gp, ProbitCalibration* calibration,
                                    const OptimizerOptions& options, bool probit_only) {
  LeaveOneOutObjective objective(gp, probit_only);
  Eigen::VectorXd start(objective.dimension());
  const int p = probit_only ? 0 : gp->num_hyperparameters();
  if (!probit_only) start.head(p) = gp->GetHyperparameters();
  start[p] = calibration->alpha;
  start[p + 1] = calibration->beta;
  OptimizerSummary summary = Minimize(objective, start, options);
  calibration->alpha = summary.x[p];
  calibration->beta = summary.x[p + 1];
  return summary;
}

}  // namespace gpmap
