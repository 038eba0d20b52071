#include "gpmap/gp/probabilistic_least_squares.h"

#include <cassert>
#include <cmath>
#include <numbers>

#include "gpmap/gp/normal.h"

namespace gpmap {
namespace {

// Given dL/dmu_i and dL/ds2_i for the LOO means and variances of eq 2.40, the gradient of L
// with respect to the GP's hyperparameters through eq 2.41 (O(n^3) per hyperparameter).
Eigen::VectorXd ChainThroughLeaveOneOut(const GaussianProcess& gp, const Eigen::MatrixXd& inverse,
                                        const Eigen::VectorXd& alpha, const Eigen::VectorXd& dl_dmu,
                                        const Eigen::VectorXd& dl_ds2) {
  const int n = gp.size();
  const Eigen::VectorXd diagonal = inverse.diagonal();
  const std::vector<Eigen::MatrixXd> dk = gp.CovarianceGradients();
  const int p = static_cast<int>(dk.size());
  Eigen::VectorXd gradient(p);
  for (int j = 0; j < p; ++j) {
    // Z_j = K^-1 dK_j (eq 2.41).
    const Eigen::MatrixXd z = inverse * dk[j];
    const Eigen::VectorXd z_alpha = z * alpha;
    double sum = 0.0;
    for (int i = 0; i < n; ++i) {
      const double zk_ii = z.row(i).dot(inverse.col(i));  // [Z_j K^-1]_ii
      const double d2 = diagonal[i] * diagonal[i];
      const double dmu = z_alpha[i] / diagonal[i] - alpha[i] * zk_ii / d2;
      const double ds2 = zk_ii / d2;
      sum += dl_dmu[i] * dmu + dl_ds2[i] * ds2;
    }
    gradient[j] = sum;
  }
  return gradient;
}

}  // namespace

double ProbitLogProbability(const Eigen::VectorXd& mean, const Eigen::VectorXd& variance,
                            const Eigen::VectorXd& labels, const Eigen::VectorXd& weights,
                            const ProbitCalibration& calibration, Eigen::Vector2d* gradient) {
  assert(variance.size() == mean.size() && labels.size() == mean.size());
  assert(weights.size() == 0 || weights.size() == mean.size());
  const double a = calibration.alpha;
  const double b = calibration.beta;
  double value = 0.0, dalpha = 0.0, dbeta = 0.0;
  for (Eigen::Index i = 0; i < mean.size(); ++i) {
    const double w = weights.size() == 0 ? 1.0 : weights[i];
    const double denominator = std::sqrt(1.0 + a * a * variance[i]);
    const double r = (a * mean[i] + b) / denominator;
    const double label = labels[i] >= 0.0 ? 1.0 : -1.0;
    value += w * LogNormalCdf(label * r);
    if (gradient == nullptr) continue;
    const double ratio = w * label * NormalPdfOverCdf(label * r);  // d log p_i / d r_i
    const double d2 = denominator * denominator;
    dalpha +=
        ratio * (mean[i] / denominator - (a * mean[i] + b) * a * variance[i] / (d2 * denominator));
    dbeta += ratio / denominator;
  }
  if (gradient != nullptr) *gradient << dalpha, dbeta;
  return value;
}

double GaussianLeaveOneOutLogProbability(const GaussianProcess& gp, Eigen::VectorXd* gradient) {
  const int n = gp.size();
  const Eigen::MatrixXd inverse = gp.Inverse();
  const Eigen::VectorXd alpha = gp.Alpha();
  const Eigen::VectorXd diagonal = inverse.diagonal();
  const Eigen::VectorXd y = gp.observations().Targets();
  double value = 0.0;
  Eigen::VectorXd dl_dmu(n), dl_ds2(n);
  for (int i = 0; i < n; ++i) {
    const double s2 = 1.0 / diagonal[i];
    const double residual = alpha[i] / diagonal[i];  // y_i - mu_i
    value += -0.5 * std::log(s2) - residual * residual / (2.0 * s2) -
             0.5 * std::log(2.0 * std::numbers::pi);
    dl_dmu[i] = residual / s2;
    dl_ds2[i] = -0.5 / s2 + residual * residual / (2.0 * s2 * s2);
  }
  if (gradient) *gradient = ChainThroughLeaveOneOut(gp, inverse, alpha, dl_dmu, dl_ds2);
  return value;
}

double ProbitProbability(double mean, double variance, const ProbitCalibration& calibration) {
  const double a = calibration.alpha;
  return NormalCdf((a * mean + calibration.beta) / std::sqrt(1.0 + a * a * variance));
}

double ProbitProbabilityDerivative(double mean, double variance, double d_mean, double d_variance,
                                   const ProbitCalibration& calibration) {
  // p = Phi(z), z = (a mu + b) / s, s = sqrt(1 + a^2 var).
  const double a = calibration.alpha;
  const double s = std::sqrt(1.0 + a * a * variance);
  const double numerator = a * mean + calibration.beta;
  const double d_z = a * d_mean / s - numerator * a * a * d_variance / (2.0 * s * s * s);
  return NormalPdf(numerator / s) * d_z;
}

Eigen::VectorXd ProbitProbability(const Prediction& prediction,
                                  const ProbitCalibration& calibration) {
  Eigen::VectorXd p(prediction.mean.size());
  for (int i = 0; i < p.size(); ++i) {
    p[i] = ProbitProbability(prediction.mean[i], prediction.variance[i], calibration);
  }
  return p;
}

void LeaveOneOutPredictions(const GaussianProcess& gp, Eigen::VectorXd* mean,
                            Eigen::VectorXd* variance) {
  const Eigen::MatrixXd inverse = gp.Inverse();
  const Eigen::VectorXd alpha = gp.Alpha();
  const Eigen::VectorXd y = gp.observations().Targets();
  const Eigen::VectorXd diagonal = inverse.diagonal();
  *mean = y.array() - alpha.array() / diagonal.array();
  *variance = diagonal.cwiseInverse();
}

double LeaveOneOutLogProbability(const GaussianProcess& gp, const ProbitCalibration& calibration,
                                 Eigen::VectorXd* gradient, bool probit_only) {
  if (gradient == nullptr || probit_only) {
    Eigen::VectorXd mu, s2;
    LeaveOneOutPredictions(gp, &mu, &s2);
    Eigen::Vector2d probit_gradient;
    const double value =
        ProbitLogProbability(mu, s2, gp.observations().Targets(), Eigen::VectorXd(), calibration,
                             gradient != nullptr ? &probit_gradient : nullptr);
    if (gradient != nullptr) *gradient = probit_gradient;
    return value;
  }
  const int n = gp.size();
  const double a = calibration.alpha;
  const double b = calibration.beta;
  const Eigen::MatrixXd inverse = gp.Inverse();
  // alpha = K^-1 (y - m); the LOO mean of eq 2.40 is then y_i - alpha_i / [K^-1]_ii, which is
  // the correct LOO mean including the prior mean m.
  const Eigen::VectorXd alpha = gp.Alpha();
  const Eigen::VectorXd y = gp.observations().Targets();
  const Eigen::VectorXd diagonal = inverse.diagonal();
  Eigen::VectorXd mu(n), s2(n), r(n), ratio(n), denominator(n);
  double value = 0.0;
  for (int i = 0; i < n; ++i) {
    mu[i] = y[i] - alpha[i] / diagonal[i];
    s2[i] = 1.0 / diagonal[i];
    denominator[i] = std::sqrt(1.0 + a * a * s2[i]);
    r[i] = (a * mu[i] + b) / denominator[i];
    // Labels are +-1; the sign picks the class.
    const double label = y[i] >= 0.0 ? 1.0 : -1.0;
    value += LogNormalCdf(label * r[i]);
    ratio[i] = label * NormalPdfOverCdf(label * r[i]);  // d log p_i / d r_i
  }
  // Partial derivatives of r_i.
  Eigen::VectorXd dr_dmu(n), dr_ds2(n);
  double dalpha = 0.0, dbeta = 0.0;
  for (int i = 0; i < n; ++i) {
    const double d2 = denominator[i] * denominator[i];
    dr_dmu[i] = a / denominator[i];
    dr_ds2[i] = -(a * mu[i] + b) * a * a / (2.0 * d2 * denominator[i]);
    dalpha +=
        ratio[i] * (mu[i] / denominator[i] - (a * mu[i] + b) * a * s2[i] / (d2 * denominator[i]));
    dbeta += ratio[i] / denominator[i];
  }
  Eigen::VectorXd dl_dmu(n), dl_ds2(n);
  for (int i = 0; i < n; ++i) {
    dl_dmu[i] = ratio[i] * dr_dmu[i];
    dl_ds2[i] = ratio[i] * dr_ds2[i];
  }
  const Eigen::VectorXd chained = ChainThroughLeaveOneOut(gp, inverse, alpha, dl_dmu, dl_ds2);
  const int p = static_cast<int>(chained.size());
  gradient->resize(p + 2);
  gradient->head(p) = chained;
  (*gradient)[p] = dalpha;
  (*gradient)[p + 1] = dbeta;
  return value;
}

}  // namespace gpmap
