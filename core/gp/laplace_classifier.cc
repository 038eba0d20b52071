#include "gpmap/gp/laplace_classifier.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>
#include <numbers>

#include "gpmap/gp/normal.h"

namespace gpmap {
namespace {

struct Derivatives {
  double log_likelihood;
  double first;   // d log p / df
  double second;  // d^2 log p / df^2 (< 0 for both likelihoods: they are log-concave)
};

Derivatives LikelihoodDerivatives(Likelihood likelihood, double label, double f) {
  if (likelihood == Likelihood::kLogistic) {
    const double z = label * f;
    // log sigma(z) = -log(1 + exp(-z)), stable for both signs.
    const double log_likelihood = z >= 0 ? -std::log1p(std::exp(-z)) : z - std::log1p(std::exp(z));
    const double pi = 1.0 / (1.0 + std::exp(-f));
    return {log_likelihood, 0.5 * (label + 1.0) - pi, -pi * (1.0 - pi)};
  }
  const double z = label * f;
  const double ratio = NormalPdfOverCdf(z);
  return {LogNormalCdf(z), label * ratio, -ratio * ratio - z * ratio};
}

// Gauss-Hermite rule for int exp(-x^2) g(x) dx by Golub-Welsch, computed once.
struct GaussHermite {
  Eigen::VectorXd nodes, weights;
  explicit GaussHermite(int n) {
    Eigen::MatrixXd jacobi = Eigen::MatrixXd::Zero(n, n);
    for (int i = 1; i < n; ++i) jacobi(i, i - 1) = jacobi(i - 1, i) = std::sqrt(i / 2.0);
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> solver(jacobi);
    nodes = solver.eigenvalues();
    weights = std::sqrt(std::numbers::pi) * solver.eigenvectors().row(0).array().square();
  }
};

double LogisticExpectation(double mean, double variance) {
  static const GaussHermite rule(32);
  const double scale = std::sqrt(2.0 * variance);
  double sum = 0.0;
  for (int i = 0; i < rule.nodes.size(); ++i) {
    sum += rule.weights[i] / (1.0 + std::exp(-(mean + scale * rule.nodes[i])));
  }
  return sum / std::sqrt(std::numbers::pi);
}

}  // namespace

LaplaceClassifier::LaplaceClassifier(std::unique_ptr<Kernel> kernel, LaplaceOptions options)
    : kernel_(std::move(kernel)),
      options_(options),
      covariance_(*kernel_, options_.quadrature),
      observations_(kernel_->dimension()) {}

absl::Status LaplaceClassifier::Fit(const Observations& observations) {
  if (observations.dimension() != kernel_->dimension()) {
    return absl::InvalidArgumentError("observation dimension does not match the kernel");
  }
  const int n = observations.size();
  const Eigen::VectorXd y = observations.Targets();
  for (int i = 0; i < n; ++i) {
    if (y[i] != 1.0 && y[i] != -1.0) {
      return absl::InvalidArgumentError("Laplace classification needs labels -1 or +1; row " +
                                        std::to_string(i) + " has " + std::to_string(y[i]));
    }
  }
  const Eigen::MatrixXd k = covariance_.Matrix(observations);
  Eigen::VectorXd f = Eigen::VectorXd::Zero(n);
  Eigen::VectorXd a = Eigen::VectorXd::Zero(n);
  auto objective = [&](const Eigen::VectorXd& a_vector, const Eigen::VectorXd& f_vector) {
    double sum = -0.5 * a_vector.dot(f_vector);
    for (int i = 0; i < n; ++i) {
      sum += LikelihoodDerivatives(options_.likelihood, y[i], f_vector[i]).log_likelihood;
    }
    return sum;
  };
  double psi = objective(a, f);
  Eigen::VectorXd gradient(n), sqrt_w(n), w(n);
  Eigen::LLT<Eigen::MatrixXd> llt;
  // At f: the likelihood's gradient, W = -Hessian, and the factor of B = I + W^1/2 K W^1/2.
  auto linearise = [&]() {
    for (int i = 0; i < n; ++i) {
      const Derivatives d = LikelihoodDerivatives(options_.likelihood, y[i], f[i]);
      gradient[i] = d.first;
      w[i] = -d.second;
    }
    sqrt_w = w.cwiseMax(0.0).cwiseSqrt();
    Eigen::MatrixXd b = sqrt_w.asDiagonal() * k * sqrt_w.asDiagonal();
    b.diagonal().array() += 1.0;
    llt.compute(b);
    return llt.info() == Eigen::Success;
  };
  int iteration = 0;
  for (; iteration < options_.max_iterations; ++iteration) {
    if (!linearise()) return absl::FailedPreconditionError("B is not positive definite");
    const Eigen::VectorXd rhs = w.cwiseProduct(f) + gradient;
    Eigen::VectorXd t = sqrt_w.cwiseProduct(k * rhs);
    t = llt.matrixL().solve(t);
    t = llt.matrixU().solve(t);
    Eigen::VectorXd a_new = rhs - sqrt_w.cwiseProduct(t);
    Eigen::VectorXd f_new = k * a_new;
    double psi_new = objective(a_new, f_new);
    // Step halving if the full Newton step did not improve the objective.
    for (int halving = 0; halving < 30 && psi_new < psi; ++halving) {
      a_new = 0.5 * (a + a_new);
      f_new = k * a_new;
      psi_new = objective(a_new, f_new);
    }
    const double improvement = psi_new - psi;
    a = a_new;
    f = f_new;
    psi = psi_new;
    if (!f.allFinite()) return absl::FailedPreconditionError("Newton iteration diverged");
    if (std::abs(improvement) < options_.tolerance) {
      ++iteration;
      break;
    }
  }
  // Gradient, W and factor at the mode.
  if (!linearise()) return absl::FailedPreconditionError("B is not positive definite");
  const Eigen::MatrixXd factor = llt.matrixL();
  observations_ = observations;
  mode_ = f;
  likelihood_gradient_ = gradient;
  sqrt_w_ = sqrt_w;
  factor_ = factor;
  iterations_ = iteration;
  log_marginal_likelihood_ = psi - factor_.diagonal().array().log().sum();
  return absl::OkStatus();
}

Prediction LaplaceClassifier::PredictLatent(const Observations& queries) const {
  Prediction prediction;
  prediction.variance = covariance_.PriorVariances(queries);
  if (observations_.empty()) {
    prediction.mean = Eigen::VectorXd::Zero(queries.size());
    return prediction;
  }
  const Eigen::MatrixXd cross = covariance_.Cross(observations_, queries);
  prediction.mean = cross.transpose() * likelihood_gradient_;
  Eigen::MatrixXd v = sqrt_w_.asDiagonal() * cross;
  factor_.triangularView<Eigen::Lower>().solveInPlace(v);
  prediction.variance -= v.colwise().squaredNorm().transpose();
  prediction.variance = prediction.variance.cwiseMax(0.0);
  return prediction;
}

Eigen::VectorXd LaplaceClassifier::Probability(const Observations& queries) const {
  const Prediction latent = PredictLatent(queries);
  Eigen::VectorXd p(queries.size());
  for (int i = 0; i < p.size(); ++i) {
    p[i] = options_.likelihood == Likelihood::kProbit
               ? NormalCdf(latent.mean[i] / std::sqrt(1.0 + latent.variance[i]))
               : LogisticExpectation(latent.mean[i], latent.variance[i]);
  }
  return p;
}

double LaplaceEvidenceObjective::Evaluate(const Eigen::VectorXd& x, Eigen::VectorXd* gradient) {
  std::unique_ptr<Kernel> trial = prototype_->Clone();
  trial->SetParameters(x);
  LaplaceClassifier classifier(std::move(trial), options_);
  if (!classifier.Fit(*data_).ok()) return std::numeric_limits<double>::quiet_NaN();
  return -classifier.ApproximateLogMarginalLikelihood();
}

}  // namespace gpmap
