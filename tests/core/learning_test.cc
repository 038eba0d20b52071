// Hyperparameter learning: the thesis's 1D regression experiment (fig 2.5, table 2.1), NLopt
// local and global minimisers, bounds reporting, and simulated annealing escaping the local
// optimum a local method falls into (figs 3.3-3.4).
#include "gpmap/gp/learning.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace gpmap {
namespace {

// Noisy samples of a function on [-10, 10], as in fig 2.5.
struct Dataset {
  Observations train{1};
  Observations test{1};
  Eigen::VectorXd truth;
};

Dataset Figure25Data() {
  auto f = [](double x) {
    return std::sin(1.3 * x) * std::exp(-0.01 * x * x) + 0.2 * std::cos(3.0 * x);
  };
  Dataset data;
  std::mt19937 random(25);
  std::uniform_real_distribution<double> position(-10, 10);
  std::normal_distribution<double> noise(0.0, 0.1);
  for (int i = 0; i < 80; ++i) {
    const double x = position(random);
    data.train.AddPoint(&x, f(x) + noise(random));
  }
  std::vector<double> truth;
  for (double x = -10; x <= 10; x += 0.02) {
    data.test.AddPoint(&x, 0.0);
    truth.push_back(f(x));
  }
  data.truth = Eigen::Map<Eigen::VectorXd>(truth.data(), truth.size());
  return data;
}

double MeanSquaredError(const GaussianProcess& gp, const Dataset& data) {
  return (gp.Predict(data.test).mean - data.truth).squaredNorm() / data.truth.size();
}

TEST(LearningTest, Figure25MiddleLengthScaleFitsBestAndLearningRaisesTheLikelihood) {
  const Dataset data = Figure25Data();
  GaussianProcessOptions options;
  options.noise_variance = 0.01;
  double errors[3], likelihoods[3];
  const double ells[3] = {0.1, 0.5, 2.0};
  for (int i = 0; i < 3; ++i) {
    GaussianProcess gp(MakeSquaredExponential(1, ells[i], 1.0), options);
    ASSERT_TRUE(gp.Fit(data.train).ok());
    errors[i] = MeanSquaredError(gp, data);
    likelihoods[i] = gp.LogMarginalLikelihood();
  }
  // Table 2.1: too short and too long length scales fit worse than the middle one.
  EXPECT_LT(errors[1], errors[0]);
  EXPECT_LT(errors[1], errors[2]);

  GaussianProcess learned(MakeSquaredExponential(1, 0.5, 1.0), options);
  ASSERT_TRUE(learned.Fit(data.train).ok());
  OptimizerOptions optimizer;
  optimizer.lower_bounds = Eigen::Vector3d(-5, -5, -10);  // log sf2, log ell, log noise
  optimizer.upper_bounds = Eigen::Vector3d(3, 3, 1);
  const OptimizerSummary summary = LearnByMarginalLikelihood(&learned, optimizer);
  ASSERT_TRUE(summary.IsSolutionUsable()) << summary.ToString();
  EXPECT_LT(summary.final_cost, summary.initial_cost);
  EXPECT_GT(summary.evaluations, 1);
  EXPECT_FALSE(summary.termination.empty());
  // The GP holds the optimum, its likelihood beats all three fixed settings, and it fits well.
  EXPECT_NEAR(-learned.LogMarginalLikelihood(), summary.final_cost, 1e-9);
  for (double likelihood : likelihoods) EXPECT_GT(learned.LogMarginalLikelihood(), likelihood);
  EXPECT_LT(MeanSquaredError(learned, data), errors[1] * 1.5);
  // The learned noise is near the true 0.1^2.
  const double noise = std::exp(learned.GetHyperparameters()[2]);
  EXPECT_GT(noise, 0.003);
  EXPECT_LT(noise, 0.03);
}

TEST(OptimizerTest, LocalAndGlobalMethodsFindTheMinimumOfRosenbrock) {
  FunctionObjective rosenbrock(2, [](const Eigen::VectorXd& x, Eigen::VectorXd* g) {
    const double a = 1 - x[0], b = x[1] - x[0] * x[0];
    if (g) {
      g->resize(2);
      (*g)[0] = -2 * a - 400 * x[0] * b;
      (*g)[1] = 200 * b;
    }
    return a * a + 100 * b * b;
  });
  for (OptimizerAlgorithm algorithm :
       {OptimizerAlgorithm::kLbfgs, OptimizerAlgorithm::kSlsqp, OptimizerAlgorithm::kDirect,
        OptimizerAlgorithm::kCrs, OptimizerAlgorithm::kMlsl}) {
    OptimizerOptions options;
    options.algorithm = algorithm;
    options.lower_bounds = Eigen::Vector2d(-2, -1);
    options.upper_bounds = Eigen::Vector2d(2, 3);
    options.max_evaluations = 3000;
    const OptimizerSummary summary = Minimize(rosenbrock, Eigen::Vector2d(-1.2, 1.0), options);
    EXPECT_TRUE(summary.IsSolutionUsable()) << summary.ToString();
    EXPECT_NEAR(summary.x[0], 1.0, 1e-3) << summary.ToString();
    EXPECT_NEAR(summary.x[1], 1.0, 2e-3) << summary.ToString();
    EXPECT_LE(summary.evaluations, 3000 + 3000 / 4 + 20);
    EXPECT_TRUE(summary.at_bounds.empty());
  }
}

TEST(OptimizerTest, RestartsFindTheDeeperOfTwoWells) {
  // f = (x^2 - 1)^2 + 0.3 x: the deeper well is near x = -1.04, a shallower one near 0.96.
  FunctionObjective wells(1, [](const Eigen::VectorXd& x, Eigen::VectorXd* g) {
    const double v = x[0];
    if (g) *g = Eigen::VectorXd::Constant(1, 4 * v * (v * v - 1) + 0.3);
    return (v * v - 1) * (v * v - 1) + 0.3 * v;
  });
  OptimizerOptions options;
  options.lower_bounds = Eigen::VectorXd::Constant(1, -2.0);
  options.upper_bounds = Eigen::VectorXd::Constant(1, 2.0);
  const OptimizerSummary single = Minimize(wells, Eigen::VectorXd::Constant(1, 1.1), options);
  EXPECT_GT(single.x[0], 0.5) << single.ToString();  // stuck in the shallow well
  options.restarts = 6;
  const OptimizerSummary restarted = Minimize(wells, Eigen::VectorXd::Constant(1, 1.1), options);
  EXPECT_NEAR(restarted.x[0], -1.0363, 1e-3) << restarted.ToString();
  EXPECT_LT(restarted.final_cost, single.final_cost - 0.5);
  EXPECT_NE(restarted.termination.find("best of 7 runs"), std::string::npos);
}

TEST(OptimizerTest, ReportsParametersPinnedAtTheirBounds) {
  FunctionObjective bowl(2, [](const Eigen::VectorXd& x, Eigen::VectorXd* g) {
    if (g) *g = 2 * (x - Eigen::Vector2d(5, 0));
    return (x - Eigen::Vector2d(5, 0)).squaredNorm();
  });
  OptimizerOptions options;
  options.lower_bounds = Eigen::Vector2d(-1, -1);
  options.upper_bounds = Eigen::Vector2d(1, 1);
  const OptimizerSummary summary = Minimize(bowl, Eigen::Vector2d(0, 0.5), options);
  EXPECT_NEAR(summary.x[0], 1.0, 1e-9);
  ASSERT_EQ(summary.at_bounds.size(), 1u);
  EXPECT_EQ(summary.at_bounds[0], 0);
  EXPECT_NE(summary.ToString().find("at bounds"), std::string::npos);
}

TEST(OptimizerTest, InvalidOptionsAreReportedNotThrown) {
  FunctionObjective flat(1, [](const Eigen::VectorXd&, Eigen::VectorXd* g) {
    if (g) g->setZero(1);
    return 0.0;
  });
  OptimizerOptions options;
  options.algorithm = OptimizerAlgorithm::kDirect;  // global: needs bounds
  const OptimizerSummary summary = Minimize(flat, Eigen::VectorXd::Zero(1), options);
  EXPECT_FALSE(summary.IsSolutionUsable());
  EXPECT_NE(summary.termination.find("bounds"), std::string::npos);
  EXPECT_EQ(summary.termination_type, OptimizerTermination::kInvalidOptions);
  absl::StatusOr<OptimizerAlgorithm> parsed = ParseOptimizerAlgorithm("sa");
  ASSERT_TRUE(parsed.ok());
  EXPECT_EQ(*parsed, OptimizerAlgorithm::kSimulatedAnnealing);
  const absl::StatusOr<OptimizerAlgorithm> unknown = ParseOptimizerAlgorithm("newton");
  EXPECT_EQ(unknown.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(unknown.status().message().find("'newton' (choices: lbfgs, slsqp, neldermead"),
            std::string::npos)
      << unknown.status();
  for (const EnumName<OptimizerAlgorithm>& entry : kOptimizerAlgorithmNames) {
    EXPECT_EQ(OptimizerAlgorithmName(*ParseOptimizerAlgorithm(entry.name)),
              std::string(entry.name));
  }
}

// Figs 3.3-3.4 in the form every GP practitioner meets: the marginal likelihood over
// (log ell, log sf2, log noise) has a local optimum that explains the data as noise (long length
// scale, large noise) besides the global one that explains it as signal. L-BFGS started in the
// noise basin stays there; simulated annealing followed by L-BFGS finds the signal optimum.
TEST(OptimizerTest, SimulatedAnnealingEscapesTheLocalOptimumLbfgsFallsInto) {
  std::mt19937 random(2);
  std::uniform_real_distribution<double> position(-10, 10);
  std::normal_distribution<double> noise(0.0, 0.2);
  Observations data(1);
  for (int i = 0; i < 30; ++i) {
    const double x = position(random);
    data.AddPoint(&x, std::sin(x) + noise(random));
  }
  GaussianProcessOptions options;
  // Hyperparameters are [log sf2, log ell, log noise].
  const Eigen::Vector3d start(std::log(0.05), std::log(20.0), std::log(0.5));
  OptimizerOptions bounds;
  bounds.lower_bounds = Eigen::Vector3d(-6, -3, -8);
  bounds.upper_bounds = Eigen::Vector3d(3, 4, 2);
  bounds.max_evaluations = 600;

  GaussianProcess local_gp(MakeSquaredExponential(1, 1.0, 1.0), options);
  ASSERT_TRUE(local_gp.Fit(data).ok());
  ASSERT_TRUE(local_gp.SetHyperparameters(start).ok());
  const OptimizerSummary local = LearnByMarginalLikelihood(&local_gp, bounds);

  GaussianProcess annealed_gp(MakeSquaredExponential(1, 1.0, 1.0), options);
  ASSERT_TRUE(annealed_gp.Fit(data).ok());
  ASSERT_TRUE(annealed_gp.SetHyperparameters(start).ok());
  OptimizerOptions annealing = bounds;
  annealing.algorithm = OptimizerAlgorithm::kSimulatedAnnealing;
  annealing.max_evaluations = 1500;
  annealing.annealing.step = 1.5;
  const OptimizerSummary annealed = LearnByMarginalLikelihood(&annealed_gp, annealing);

  // The local method converged to the noise explanation: a long length scale, large noise.
  EXPECT_GT(std::exp(local.x[1]), 3.0) << local.ToString();
  EXPECT_GT(std::exp(local.x[2]), 0.2) << local.ToString();
  // Annealing found the signal: a length scale near 1, noise near the true 0.04.
  EXPECT_LT(std::exp(annealed.x[1]), 2.0) << annealed.ToString();
  EXPECT_LT(std::exp(annealed.x[2]), 0.1) << annealed.ToString();
  EXPECT_LT(annealed.final_cost, local.final_cost - 10.0)
      << local.ToString() << " vs " << annealed.ToString();
}

}  // namespace
}  // namespace gpmap
