// Classification: PLSC's closed-form LOO against brute-force refits and finite differences;
// Laplace's mode; and the thesis's three-Gaussian comparison (section 5.1.1).
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "gpmap/gp/laplace_classifier.h"
#include "gpmap/gp/learning.h"
#include "gpmap/gp/normal.h"
#include "gpmap/gp/probabilistic_least_squares.h"

namespace gpmap {
namespace {

Observations LabelledPoints(int n, int seed) {
  std::mt19937 random(seed);
  std::uniform_real_distribution<double> coordinate(-3, 3);
  Observations observations(2);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d x(coordinate(random), coordinate(random));
    observations.AddPoint(x, x.norm() < 1.8 ? 1.0 : -1.0);
  }
  return observations;
}

// The prediction at observation i of a GP refitted on all the others (the brute-force LOO).
Prediction RefitWithout(const Observations& data, int i, std::unique_ptr<Kernel> kernel,
                        const GaussianProcessOptions& options, double mean) {
  std::vector<int> rest;
  for (int j = 0; j < data.size(); ++j) {
    if (j != i) rest.push_back(j);
  }
  GaussianProcess without(std::move(kernel), options, std::make_unique<ConstantMean>(mean));
  EXPECT_TRUE(without.Fit(data.Subset(rest)).ok());
  return without.Predict(data.Subset({i}));
}

TEST(ProbabilisticLeastSquaresTest, ClosedFormLeaveOneOutEqualsRefitting) {
  const Observations data = LabelledPoints(25, 1);
  GaussianProcessOptions options;
  options.noise_variance = 0.2;
  GaussianProcess gp(MakeMatern3(2, 1.0, 1.0), options, std::make_unique<ConstantMean>(-0.2));
  ASSERT_TRUE(gp.Fit(data).ok());
  Eigen::VectorXd mean, variance;
  LeaveOneOutPredictions(gp, &mean, &variance);
  for (int i = 0; i < data.size(); ++i) {
    const Prediction p = RefitWithout(data, i, MakeMatern3(2, 1.0, 1.0), options, -0.2);
    EXPECT_NEAR(mean[i], p.mean[0], 1e-9);
    // Eq 2.40's variance is the predictive variance of y_i, i.e. latent plus noise.
    EXPECT_NEAR(variance[i], p.variance[0] + 0.2, 1e-9);
  }
}

TEST(ProbabilisticLeastSquaresTest, LeaveOneOutGradientMatchesFiniteDifferences) {
  const Observations data = LabelledPoints(30, 2);
  GaussianProcessOptions options;
  options.noise_variance = 0.3;
  GaussianProcess gp(MakeSum(MakeMatern3(2, 0.9, 1.2), MakeSquaredExponential(2, 2.0, 0.3)),
                     options);
  ASSERT_TRUE(gp.Fit(data).ok());
  for (bool probit_only : {false, true}) {
    LeaveOneOutObjective objective(&gp, probit_only);
    Eigen::VectorXd x(objective.dimension());
    const int p = probit_only ? 0 : gp.num_hyperparameters();
    if (!probit_only) x.head(p) = gp.GetHyperparameters();
    x[p] = 2.5;
    x[p + 1] = -0.4;
    Eigen::VectorXd gradient;
    objective.Evaluate(x, &gradient);
    ASSERT_EQ(gradient.size(), x.size());
    for (int q = 0; q < x.size(); ++q) {
      const double h = 1e-5;
      Eigen::VectorXd plus = x, minus = x;
      plus[q] += h;
      minus[q] -= h;
      const double numeric =
          (objective.Evaluate(plus, nullptr) - objective.Evaluate(minus, nullptr)) / (2 * h);
      EXPECT_NEAR(gradient[q], numeric, 1e-5 * (1 + std::abs(numeric)))
          << "parameter " << q << (probit_only ? " (probit only)" : "");
    }
  }
}

TEST(ProbabilisticLeastSquaresTest, GaussianLeaveOneOutMatchesRefitsAndFiniteDifferences) {
  const Observations data = LabelledPoints(20, 9);
  GaussianProcessOptions options;
  options.noise_variance = 0.25;
  GaussianProcess gp(MakeMatern5(2, 1.2, 0.9), options);
  ASSERT_TRUE(gp.Fit(data).ok());
  // Brute force: sum of log N(y_i; mu_-i, var_-i + noise) over refits without i.
  double brute = 0.0;
  for (int i = 0; i < data.size(); ++i) {
    const Prediction p = RefitWithout(data, i, MakeMatern5(2, 1.2, 0.9), options, 0.0);
    const double s2 = p.variance[0] + 0.25;
    brute += -0.5 * std::log(2 * std::numbers::pi * s2) -
             std::pow(data.target(i) - p.mean[0], 2) / (2 * s2);
  }
  EXPECT_NEAR(GaussianLeaveOneOutLogProbability(gp, nullptr), brute, 1e-9);
  GaussianLeaveOneOutObjective objective(&gp);
  const Eigen::VectorXd x = gp.GetHyperparameters();
  Eigen::VectorXd gradient;
  objective.Evaluate(x, &gradient);
  for (int q = 0; q < x.size(); ++q) {
    const double h = 1e-5;
    Eigen::VectorXd plus = x, minus = x;
    plus[q] += h;
    minus[q] -= h;
    const double numeric =
        (objective.Evaluate(plus, nullptr) - objective.Evaluate(minus, nullptr)) / (2 * h);
    EXPECT_NEAR(gradient[q], numeric, 1e-5 * (1 + std::abs(numeric))) << q;
  }
}

TEST(ProbabilisticLeastSquaresTest, ProbitProbabilityMatchesEquation237) {
  const ProbitCalibration calibration{2.0, -0.5};
  EXPECT_NEAR(ProbitProbability(0.3, 0.2, calibration),
              NormalCdf((2.0 * 0.3 - 0.5) / std::sqrt(1 + 4 * 0.2)), 1e-15);
  // Far tails stay finite in log space.
  EXPECT_TRUE(std::isfinite(LogNormalCdf(-40.0)));
  EXPECT_NEAR(LogNormalCdf(-35.0), std::log(0.5 * std::erfc(35.0 / std::sqrt(2.0))), 1e-9);
  EXPECT_NEAR(NormalPdfOverCdf(-35.0), NormalPdf(-35.0) / NormalCdf(-35.0), 1e-8);
}

TEST(LaplaceClassifierTest, ModeSatisfiesStationarity) {
  const Observations data = LabelledPoints(40, 3);
  for (Likelihood likelihood : {Likelihood::kProbit, Likelihood::kLogistic}) {
    LaplaceOptions options;
    options.likelihood = likelihood;
    LaplaceClassifier classifier(MakeSquaredExponential(2, 1.0, 4.0), options);
    ASSERT_TRUE(classifier.Fit(data).ok());
    EXPECT_LT(classifier.iterations(), 30);
    // At the mode f = K grad log p(y | f) (eq 2.30 = 0).
    ObservationCovariance covariance(classifier.kernel());
    const Eigen::MatrixXd k = covariance.Matrix(data);
    const Prediction at_data = classifier.PredictLatent(data);
    EXPECT_LT((at_data.mean - classifier.mode()).cwiseAbs().maxCoeff(), 1e-6);
    EXPECT_TRUE(std::isfinite(classifier.ApproximateLogMarginalLikelihood()));
  }
}

// The learning objective is the classifier's own evidence at each point, for any kernel
// parameters; it refuses gradient-based optimisers by name.
TEST(LaplaceClassifierTest, EvidenceObjectiveIsTheNegativeApproximateEvidence) {
  const Observations data = LabelledPoints(40, 3);
  const std::unique_ptr<Kernel> prototype = MakeSquaredExponential(2, 1.0, 4.0);
  LaplaceEvidenceObjective objective(*prototype, LaplaceOptions{}, &data);
  ASSERT_EQ(objective.dimension(), prototype->num_parameters());
  for (const double shift : {0.0, -0.5, 0.7}) {
    const Eigen::VectorXd x = prototype->GetParameters().array() + shift;
    std::unique_ptr<Kernel> kernel = prototype->Clone();
    kernel->SetParameters(x);
    LaplaceClassifier classifier(std::move(kernel));
    ASSERT_TRUE(classifier.Fit(data).ok());
    EXPECT_NEAR(objective.Evaluate(x, nullptr), -classifier.ApproximateLogMarginalLikelihood(),
                1e-12);
  }
  EXPECT_TRUE(CheckDerivativeFree(OptimizerAlgorithm::kNelderMead, "the evidence").ok());
  const absl::Status refused = CheckDerivativeFree(OptimizerAlgorithm::kLbfgs, "the evidence");
  EXPECT_EQ(refused.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(refused.message().find("(neldermead, direct, crs), not lbfgs"), std::string::npos)
      << refused;
}

TEST(LaplaceClassifierTest, RejectsLabelsOtherThanPlusMinusOne) {
  Observations data(1);
  const double x = 0.0;
  data.AddPoint(&x, 0.5);
  LaplaceClassifier classifier(MakeSquaredExponential(1, 1.0, 1.0));
  EXPECT_EQ(classifier.Fit(data).code(), absl::StatusCode::kInvalidArgument);
}

// Thesis section 5.1.1: p(C1 | x) = (p1 + p3) / (p1 + p2 + p3), p1 = N(-3, 0.5), p2 = N(2, 0.6),
// p3 = N(4, 0.8) (standard deviations), the same number of samples from each.
TEST(ClassificationTest, ThreeGaussiansGiveCalibratedProbabilities) {
  auto density = [](double x, double mean, double sd) { return NormalPdf((x - mean) / sd) / sd; };
  auto truth = [&](double x) {
    const double p1 = density(x, -3, 0.5), p2 = density(x, 2, 0.6), p3 = density(x, 4, 0.8);
    return (p1 + p3) / (p1 + p2 + p3);
  };
  std::mt19937 random(5);
  Observations data(1);
  const double means[] = {-3, 2, 4}, sds[] = {0.5, 0.6, 0.8}, labels[] = {1, -1, 1};
  for (int g = 0; g < 3; ++g) {
    std::normal_distribution<double> sample(means[g], sds[g]);
    for (int i = 0; i < 60; ++i) {
      const double x = sample(random);
      data.AddPoint(&x, labels[g]);
    }
  }
  // PLSC: kernel by marginal likelihood, then alpha, beta by LOO-CV (as in the map).
  GaussianProcessOptions gp_options;
  gp_options.noise_variance = 0.1;
  GaussianProcess gp(MakeSquaredExponential(1, 1.0, 1.0), gp_options);
  ASSERT_TRUE(gp.Fit(data).ok());
  OptimizerOptions optimizer;
  optimizer.lower_bounds = Eigen::VectorXd::Constant(3, -6.0);
  optimizer.upper_bounds = Eigen::VectorXd::Constant(3, 4.0);
  const OptimizerSummary ml = LearnByMarginalLikelihood(&gp, optimizer);
  ASSERT_TRUE(ml.IsSolutionUsable()) << ml.ToString();
  ProbitCalibration calibration;
  OptimizerOptions probit;
  const OptimizerSummary loo = LearnByLeaveOneOut(&gp, &calibration, probit, true);
  ASSERT_TRUE(loo.IsSolutionUsable()) << loo.ToString();
  EXPECT_LT(loo.final_cost, loo.initial_cost);

  // Laplace with the same kernel hyperparameters (thesis: "the same covariance
  // hyperparameters for both").
  LaplaceClassifier laplace(gp.kernel().Clone());
  ASSERT_TRUE(laplace.Fit(data).ok());

  Observations grid(1);
  for (double x = -4.5; x <= 5.5; x += 0.05) grid.AddPoint(&x, 0.0);
  const Eigen::VectorXd plsc = ProbitProbability(gp.Predict(grid), calibration);
  const Eigen::VectorXd lap = laplace.Probability(grid);
  double plsc_error = 0, laplace_error = 0;
  for (int i = 0; i < grid.size(); ++i) {
    const double t = truth(grid.start(i)[0]);
    plsc_error += std::abs(plsc[i] - t);
    laplace_error += std::abs(lap[i] - t);
  }
  plsc_error /= grid.size();
  laplace_error /= grid.size();
  EXPECT_LT(plsc_error, 0.08);
  EXPECT_LT(laplace_error, 0.15);
  // Both classify the centres of the three Gaussians correctly.
  for (int g = 0; g < 3; ++g) {
    Observations centre(1);
    centre.AddPoint(&means[g], 0.0);
    const double expected = labels[g] > 0 ? 1.0 : 0.0;
    EXPECT_NEAR(ProbitProbability(gp.Predict(centre), calibration)[0], expected, 0.15);
    EXPECT_NEAR(laplace.Probability(centre)[0], expected, 0.3);
  }
}

}  // namespace
}  // namespace gpmap
