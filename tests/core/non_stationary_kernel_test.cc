// The Paciorek-Schervish kernel with a latent length-scale GP (thesis 2.6): a closed form when
// the length scale is constant, positive semi-definite matrices, kernel and eq 2.67 gradients
// against finite differences, and a 1D function whose smoothness changes (flat, a step, then
// wiggles) where it beats the best stationary GP in held-out error and marginal likelihood.
#include "gpmap/gp/non_stationary_kernel.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <random>

#include "gpmap/gp/kernel.h"
#include "gpmap/gp/learning.h"
#include "gpmap/gp/observation.h"
#include "gpmap/gp/optimizer.h"

namespace gpmap {
namespace {

std::unique_ptr<NonStationaryKernel> MakeKernel(const StationaryKernel& base,
                                                const Eigen::MatrixXd& support,
                                                const Eigen::VectorXd& lambda, double mean,
                                                double process_length = 1.5) {
  LengthScaleProcess process;
  process.support = support;
  process.log_lengths = lambda;
  process.kernel = MakeSquaredExponential(support.rows(), process_length, 1.0);
  process.noise_variance = 0.05;
  process.mean_log_length = mean;
  auto kernel = NonStationaryKernel::Create(base, std::move(process));
  EXPECT_TRUE(kernel.ok()) << kernel.status();
  return std::move(*kernel);
}

const StationaryKernel& AsStationary(const Kernel& kernel) {
  return static_cast<const StationaryKernel&>(kernel);
}

TEST(NonStationaryKernelTest, ConstantLengthScaleIsTheStationaryKernel) {
  auto base = MakeMatern3(2, 1.0, 1.7);
  Eigen::MatrixXd support = Eigen::MatrixXd::Random(2, 5) * 3.0;
  const double ell = 0.8;
  auto kernel = MakeKernel(AsStationary(*base), support,
                           Eigen::VectorXd::Constant(5, std::log(ell)), std::log(ell));
  auto reference = MakeMatern3(2, ell, 1.7);
  std::mt19937 random(1);
  std::uniform_real_distribution<double> uniform(-4, 4);
  for (int t = 0; t < 50; ++t) {
    const double a[2] = {uniform(random), uniform(random)},
                 b[2] = {uniform(random), uniform(random)};
    EXPECT_NEAR(kernel->Evaluate(a, b), reference->Evaluate(a, b), 1e-12);
    EXPECT_NEAR(kernel->LocalLength(a), ell, 1e-12);
  }
}

TEST(NonStationaryKernelTest, MatricesArePositiveSemiDefiniteAndGradientsMatchFiniteDifferences) {
  std::vector<std::unique_ptr<Kernel>> bases;
  bases.push_back(MakeSquaredExponential(2, 1.0, 1.3));
  bases.push_back(MakeMatern3(2, 1.0, 0.7));
  bases.push_back(MakeMatern5(2, 1.0, 1.0));
  for (const auto& base : bases) {
    Eigen::MatrixXd support = Eigen::MatrixXd::Random(2, 6) * 2.0;
    const Eigen::VectorXd lambda = Eigen::VectorXd::Random(6) * 0.8;
    auto kernel = MakeKernel(AsStationary(*base), support, lambda, -0.2);
    const Eigen::MatrixXd points = Eigen::MatrixXd::Random(2, 40) * 3.0;
    Eigen::MatrixXd k(40, 40);
    for (int i = 0; i < 40; ++i) {
      for (int j = 0; j < 40; ++j)
        k(i, j) = kernel->Evaluate(points.col(i).data(), points.col(j).data());
    }
    EXPECT_LT((k - k.transpose()).cwiseAbs().maxCoeff(), 1e-14);
    Eigen::MatrixXd block = Eigen::MatrixXd::Zero(40, 40);
    kernel->AddBlock(points, points, block);
    EXPECT_LT((block - k).cwiseAbs().maxCoeff(), 1e-13);  // the vectorised path, same values
    {
      // A rectangular block, with sf2 moved away from the base kernel's.
      auto moved = kernel->Clone();
      Eigen::VectorXd parameters = moved->GetParameters();
      parameters[0] += 0.4;
      moved->SetParameters(parameters);
      const Eigen::MatrixXd other = Eigen::MatrixXd::Random(2, 13) * 3.0;
      Eigen::MatrixXd rectangle = Eigen::MatrixXd::Constant(40, 13, 1.0);
      moved->AddBlock(points, other, rectangle);
      for (int i = 0; i < 40; ++i) {
        for (int j = 0; j < 13; ++j) {
          EXPECT_NEAR(rectangle(i, j),
                      1.0 + moved->Evaluate(points.col(i).data(), other.col(j).data()), 1e-13);
        }
      }
    }
    EXPECT_GT(Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(k).eigenvalues().minCoeff(), -1e-10);
    const Eigen::VectorXd x0 = kernel->GetParameters();
    std::vector<double> gradient(kernel->num_parameters());
    for (int t = 0; t < 5; ++t) {
      const double* a = points.col(t).data();
      const double* b = points.col(t + 7).data();
      kernel->EvaluateWithGradient(a, b, gradient.data());
      for (int p = 0; p < kernel->num_parameters(); ++p) {
        Eigen::VectorXd up = x0, down = x0;
        up[p] += 1e-6;
        down[p] -= 1e-6;
        kernel->SetParameters(up);
        const double f_up = kernel->Evaluate(a, b);
        kernel->SetParameters(down);
        const double f_down = kernel->Evaluate(a, b);
        kernel->SetParameters(x0);
        EXPECT_NEAR(gradient[p], (f_up - f_down) / 2e-6, 1e-7)
            << base->Describe() << " parameter " << p;
      }
    }
  }
}

// f: flat until 4, a unit step at 4, flat until 6, then wiggles of period 0.8.
double Function(double x) {
  return x < 4 ? 0.0 : (x < 6 ? 1.0 : 1.0 + 0.5 * std::sin(7.85 * (x - 6)));
}

struct Data {
  Observations train{1}, test{1};
  std::vector<double> truth;
};

Data MakeData() {
  Data data;
  std::mt19937 random(2);
  std::uniform_real_distribution<double> uniform(0.0, 10.0);
  std::normal_distribution<double> noise(0.0, 0.05);
  for (int i = 0; i < 150; ++i) {
    const double x = uniform(random);
    data.train.AddPoint(&x, Function(x) + noise(random));
  }
  for (int i = 0; i < 500; ++i) {
    const double x = 0.01 + 0.02 * i;
    data.test.AddPoint(&x, 0.0);
    data.truth.push_back(Function(x));
  }
  return data;
}

double HeldOutRmse(const GaussianProcess& gp, const Data& data) {
  const Prediction prediction = gp.Predict(data.test);
  double sum = 0.0;
  for (size_t i = 0; i < data.truth.size(); ++i)
    sum += std::pow(prediction.mean[i] - data.truth[i], 2);
  return std::sqrt(sum / data.truth.size());
}

TEST(NonStationaryKernelTest, Eq267GradientMatchesFiniteDifferences) {
  const Data data = MakeData();
  auto base = MakeMatern3(1, 1.0, 1.0);
  Eigen::MatrixXd support(1, 8);
  for (int k = 0; k < 8; ++k) support(0, k) = 10.0 * k / 7.0;
  GaussianProcessOptions options;
  options.noise_variance = 0.01;
  GaussianProcess gp(
      MakeKernel(AsStationary(*base), support,
                 Eigen::VectorXd::Random(8) * 0.5 - Eigen::VectorXd::Constant(8, 1.0), -1.0),
      options);
  ASSERT_TRUE(gp.Fit(data.train).ok());
  NonStationaryObjective objective(&gp);
  const Eigen::VectorXd x0 = gp.GetHyperparameters();
  Eigen::VectorXd gradient;
  objective.Evaluate(x0, &gradient);
  for (int p = 0; p < x0.size(); ++p) {
    Eigen::VectorXd up = x0, down = x0;
    up[p] += 1e-5;
    down[p] -= 1e-5;
    const double numeric =
        (objective.Evaluate(up, nullptr) - objective.Evaluate(down, nullptr)) / 2e-5;
    EXPECT_NEAR(gradient[p], numeric, 1e-4 * std::max(1.0, std::abs(numeric))) << p;
  }
}

TEST(NonStationaryKernelTest, BeatsTheBestStationaryGpWhereSmoothnessChanges) {
  const double kProcessLength = 0.7;  // of GP_l; 0.5 and 1.0 give the same error (measured)
  const int kEvaluations = 300;       // 800 changes nothing
  const Data data = MakeData();
  // The best stationary Matern 3: marginal likelihood with restarts.
  GaussianProcessOptions options;
  options.noise_variance = 0.01;
  GaussianProcess stationary(MakeMatern3(1, 1.0, 1.0), options);
  ASSERT_TRUE(stationary.Fit(data.train).ok());
  OptimizerOptions optimizer;
  optimizer.lower_bounds = Eigen::VectorXd::Constant(3, std::log(1e-4));
  optimizer.upper_bounds = Eigen::VectorXd::Constant(3, std::log(100.0));
  optimizer.restarts = 4;
  const OptimizerSummary fitted = LearnByMarginalLikelihood(&stationary, optimizer);
  ASSERT_TRUE(stationary.SetHyperparameters(fitted.x).ok());
  const double stationary_rmse = HeldOutRmse(stationary, data);
  const double stationary_lml = stationary.LogMarginalLikelihood();
  const double stationary_ell = std::exp(fitted.x[1]);

  // Non-stationary over the same profile: 21 support points, the latent log lengths start at
  // the stationary optimum and are learned by eq 2.67 with the signal and noise variances.
  Eigen::MatrixXd support(1, 21);
  for (int k = 0; k < 21; ++k) support(0, k) = 0.5 * k;
  auto base = MakeMatern3(1, 1.0, std::exp(fitted.x[0]));
  options.noise_variance = std::exp(fitted.x[2]);
  GaussianProcess adaptive(MakeKernel(AsStationary(*base), support,
                                      Eigen::VectorXd::Constant(21, std::log(stationary_ell)),
                                      std::log(stationary_ell), kProcessLength),
                           options);
  ASSERT_TRUE(adaptive.Fit(data.train).ok());
  NonStationaryObjective objective(&adaptive);
  OptimizerOptions learning;
  const int p = static_cast<int>(adaptive.GetHyperparameters().size());
  learning.lower_bounds = Eigen::VectorXd::Constant(p, std::log(1e-3));
  learning.upper_bounds = Eigen::VectorXd::Constant(p, std::log(30.0));
  learning.max_evaluations = kEvaluations;
  const OptimizerSummary learned = Minimize(objective, adaptive.GetHyperparameters(), learning);
  ASSERT_TRUE(adaptive.SetHyperparameters(learned.x).ok());
  const double adaptive_rmse = HeldOutRmse(adaptive, data);
  const double adaptive_lml = adaptive.LogMarginalLikelihood();
  const auto& kernel = static_cast<const NonStationaryKernel&>(adaptive.kernel());
  const double flat_x = 2.0, wiggle_x = 8.0;
  std::printf(
      "stationary ell %.3f: RMSE %.4f, log p(y) %.1f; non-stationary: RMSE %.4f, log p(y) %.1f, "
      "ell(2) %.3f, ell(8) %.3f\n",
      stationary_ell, stationary_rmse, stationary_lml, adaptive_rmse, adaptive_lml,
      kernel.LocalLength(&flat_x), kernel.LocalLength(&wiggle_x));
  // Measured: RMSE 0.0520 against 0.0564 (most of what is left is the step itself, which no
  // smooth GP follows), log p(y) 132.0 against 98.2, ell 3.3 on the flat part and 0.49 in the
  // wiggles against 0.53 everywhere.
  EXPECT_LT(adaptive_rmse, 0.95 * stationary_rmse);
  EXPECT_GT(adaptive_lml, stationary_lml + 20.0);
  // Long length scales on the flat part, short ones in the wiggles.
  EXPECT_GT(kernel.LocalLength(&flat_x), 2.0 * kernel.LocalLength(&wiggle_x));
}

}  // namespace
}  // namespace gpmap
