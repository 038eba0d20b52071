// GaussianProcess: the incremental path against a brute-force dense solve, LML gradients against
// finite differences, jitter on singular input, and integral observations (thesis fig 2.7).
#include "gpmap/gp/gaussian_process.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <cmath>
#include <numbers>
#include <random>

namespace gpmap {
namespace {

Observations RandomObservations(int n, int seed, bool with_segments) {
  std::mt19937 random(seed);
  std::uniform_real_distribution<double> coordinate(-4, 4);
  Observations observations(2);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d s(coordinate(random), coordinate(random));
    const double target = std::sin(s[0]) * std::cos(0.5 * s[1]);
    if (with_segments && i % 3 == 0) {
      const Eigen::Vector2d e = s + Eigen::Vector2d(coordinate(random), coordinate(random)) * 0.3;
      observations.AddSegment(s, e, target);
    } else {
      observations.AddPoint(s, target);
    }
  }
  return observations;
}

// Brute force: dense K, LDLT-free explicit solve.
struct Dense {
  Eigen::VectorXd mean, variance;
  double lml;
};

Dense DenseReference(const Kernel& kernel, double noise, const Observations& train,
                     const Observations& test, double prior_mean) {
  ObservationCovariance covariance(kernel);
  Eigen::MatrixXd k = covariance.Matrix(train);
  k.diagonal().array() += noise;
  const Eigen::MatrixXd inverse = k.inverse();
  const Eigen::VectorXd y = train.Targets().array() - prior_mean;
  const Eigen::MatrixXd ks = covariance.Cross(train, test);
  Dense dense;
  dense.mean = (ks.transpose() * inverse * y).array() + prior_mean;
  dense.variance = covariance.PriorVariances(test) - (ks.transpose() * inverse * ks).diagonal();
  dense.lml = -0.5 * y.dot(inverse * y) - 0.5 * std::log(k.determinant()) -
              0.5 * train.size() * std::log(2 * std::numbers::pi);
  return dense;
}

TEST(GaussianProcessTest, IncrementalAppendEqualsDenseSolve) {
  const Observations train = RandomObservations(90, 1, true);
  const Observations test = RandomObservations(40, 2, true);
  GaussianProcessOptions options;
  options.noise_variance = 0.05;
  GaussianProcess gp(MakeThesisMappingKernel(2), options, std::make_unique<ConstantMean>(0.3));
  // Append in uneven chunks: 1, then 7, then the rest one at a time and in blocks.
  int next = 0;
  for (int chunk : {1, 7, 1, 1, 30, 2, 48}) {
    std::vector<int> indices;
    for (int i = 0; i < chunk; ++i) indices.push_back(next++);
    ASSERT_TRUE(gp.Append(train.Subset(indices)).ok());
  }
  ASSERT_EQ(gp.size(), 90);
  const Dense dense = DenseReference(gp.kernel(), 0.05, train, test, 0.3);
  const Prediction prediction = gp.Predict(test);
  EXPECT_LT((prediction.mean - dense.mean).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((prediction.variance - dense.variance).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_NEAR(gp.LogMarginalLikelihood(), dense.lml, 1e-8 * std::abs(dense.lml));

  // Fitting from scratch gives the same factor.
  GaussianProcess scratch(MakeThesisMappingKernel(2), options, std::make_unique<ConstantMean>(0.3));
  ASSERT_TRUE(scratch.Fit(train).ok());
  EXPECT_LT((scratch.factor() - gp.factor()).cwiseAbs().maxCoeff(), 1e-10);
  // Full covariance agrees with the diagonal path.
  const Prediction full = gp.Predict(test, true);
  EXPECT_LT((full.covariance.diagonal() - prediction.variance).cwiseAbs().maxCoeff(), 1e-10);
}

TEST(GaussianProcessTest, CopiesAreIndependentAndMovesKeepTheModel) {
  const Observations train = RandomObservations(20, 12, true);
  const Observations test = RandomObservations(5, 13, false);
  GaussianProcess original(MakeMatern3(2, 1.0, 1.0));
  ASSERT_TRUE(original.Fit(train).ok());
  const Prediction expected = original.Predict(test);
  GaussianProcess copy = original;
  GaussianProcess assigned(MakeSquaredExponential(2, 3.0, 1.0));
  assigned = original;
  Eigen::VectorXd theta = copy.GetHyperparameters();
  theta[1] += 0.5;
  ASSERT_TRUE(copy.SetHyperparameters(theta).ok());
  EXPECT_LT((original.Predict(test).mean - expected.mean).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_LT((assigned.Predict(test).mean - expected.mean).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_GT((copy.Predict(test).mean - expected.mean).cwiseAbs().maxCoeff(), 1e-6);
  GaussianProcess moved = std::move(assigned);
  EXPECT_LT((moved.Predict(test).mean - expected.mean).cwiseAbs().maxCoeff(), 1e-15);
  ASSERT_TRUE(moved.Append(RandomObservations(3, 14, true)).ok());
  EXPECT_EQ(moved.size(), 23);
}

TEST(GaussianProcessTest, RemoveLastRestoresThePreviousModel) {
  const Observations train = RandomObservations(30, 3, true);
  GaussianProcess gp(MakeMatern3(2, 1.0, 1.0));
  ASSERT_TRUE(gp.Fit(train).ok());
  const Observations test = RandomObservations(10, 4, false);
  const Prediction before = gp.Predict(test);
  ASSERT_TRUE(gp.Append(RandomObservations(5, 5, true)).ok());
  gp.RemoveLast(5);
  const Prediction after = gp.Predict(test);
  EXPECT_LT((before.mean - after.mean).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((before.variance - after.variance).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(GaussianProcessTest, InverseEqualsTheDenseInverse) {
  // Sizes below, at and above the recursion's base case, odd and even.
  for (int n : {1, 7, 48, 49, 131, 300}) {
    const Observations train = RandomObservations(n, 20 + n, false);
    GaussianProcessOptions options;
    options.noise_variance = 0.05;
    GaussianProcess gp(MakeThesisMappingKernel(2), options);
    ASSERT_TRUE(gp.Fit(train).ok());
    ObservationCovariance covariance(gp.kernel());
    Eigen::MatrixXd k = covariance.Matrix(train);
    k.diagonal().array() += gp.last_factorization().jitter + options.noise_variance;
    const Eigen::MatrixXd dense = k.inverse();
    const Eigen::MatrixXd inverse = gp.Inverse();
    EXPECT_LT((inverse - dense).cwiseAbs().maxCoeff(), 1e-9 * dense.cwiseAbs().maxCoeff())
        << "n = " << n;
    EXPECT_EQ(inverse, inverse.transpose()) << "n = " << n;
  }
}

// The gradient of the log marginal likelihood against central differences and against the
// trace 1/2 tr((alpha alpha^T - K^-1) dK/dtheta) formed from the dense dK matrices.
void ExpectLogMarginalLikelihoodGradient(std::unique_ptr<Kernel> kernel,
                                         const Observations& train) {
  GaussianProcessOptions options;
  options.noise_variance = 0.1;
  GaussianProcess gp(std::move(kernel), options);
  ASSERT_TRUE(gp.Fit(train).ok());
  Eigen::VectorXd gradient;
  gp.LogMarginalLikelihood(&gradient);
  const Eigen::VectorXd theta = gp.GetHyperparameters();
  ASSERT_EQ(gradient.size(), theta.size());
  const std::vector<Eigen::MatrixXd> dk = gp.CovarianceGradients();
  const Eigen::VectorXd alpha = gp.Alpha();
  const Eigen::MatrixXd w = alpha * alpha.transpose() - gp.Inverse();
  for (int q = 0; q < theta.size(); ++q) {
    const double h = 1e-5;
    Eigen::VectorXd plus = theta, minus = theta;
    plus[q] += h;
    minus[q] -= h;
    ASSERT_TRUE(gp.SetHyperparameters(plus).ok());
    const double up = gp.LogMarginalLikelihood();
    ASSERT_TRUE(gp.SetHyperparameters(minus).ok());
    const double down = gp.LogMarginalLikelihood();
    ASSERT_TRUE(gp.SetHyperparameters(theta).ok());
    const double numeric = (up - down) / (2 * h);
    EXPECT_NEAR(gradient[q], numeric, 1e-5 * (1 + std::abs(numeric))) << "hyperparameter " << q;
    const double trace = 0.5 * (w.array() * dk[q].array()).sum();
    EXPECT_NEAR(gradient[q], trace, 1e-9 * (1 + std::abs(trace))) << "hyperparameter " << q;
  }
}

TEST(GaussianProcessTest, LogMarginalLikelihoodGradientMatchesFiniteDifferences) {
  // With segments: pair by pair.
  ExpectLogMarginalLikelihoodGradient(
      MakeSum(MakeMatern3(2, 1.3, 0.8), MakeSquaredExponential(2, 0.6, 0.3)),
      RandomObservations(40, 6, true));
}

TEST(GaussianProcessTest, LogMarginalLikelihoodGradientOfPointsMatchesFiniteDifferences) {
  // Points only, more than one block of columns: the vectorised blocks, for a sum with an ARD
  // term and for a kernel without blocks (a product).
  auto ard = std::make_unique<StationaryKernel>(StationaryKernel::Profile::kMatern5, 0.7,
                                                LengthScale::Ard(Eigen::Vector2d(0.9, 1.6)));
  ExpectLogMarginalLikelihoodGradient(MakeSum(MakeMatern3(2, 1.3, 0.8), std::move(ard)),
                                      RandomObservations(300, 6, false));
  ExpectLogMarginalLikelihoodGradient(
      MakeProduct(MakeMatern3(2, 1.3, 0.8), MakeSquaredExponential(2, 2.6, 1.3)),
      RandomObservations(150, 7, false));
}

TEST(GaussianProcessTest, DuplicateNoiseFreeObservationsGetDocumentedJitter) {
  GaussianProcessOptions options;
  options.noise_variance = 0.0;
  GaussianProcess gp(MakeSquaredExponential(2, 1.0, 1.0), options);
  Observations observations(2);
  observations.AddPoint(Eigen::Vector2d(0.5, 0.5), 1.0);
  observations.AddPoint(Eigen::Vector2d(0.5, 0.5), 1.0);
  observations.AddPoint(Eigen::Vector2d(1.0, 0.5), -1.0);
  ASSERT_TRUE(gp.Fit(observations).ok());
  EXPECT_GT(gp.last_factorization().attempts, 1);
  EXPECT_GT(gp.last_factorization().jitter, 0.0);
  EXPECT_LE(gp.last_factorization().jitter, 1e-3);
  Observations query(2);
  query.AddPoint(Eigen::Vector2d(0.5, 0.5), 0.0);
  const Prediction prediction = gp.Predict(query);
  EXPECT_TRUE(prediction.mean.allFinite());
  EXPECT_NEAR(prediction.mean[0], 1.0, 1e-3);
  // Appending a duplicate of an existing point keeps the model finite.
  Observations again(2);
  again.AddPoint(Eigen::Vector2d(1.0, 0.5), -1.0);
  again.AddPoint(Eigen::Vector2d(1.0, 0.5), -1.0);
  ASSERT_TRUE(gp.Append(again).ok());
  EXPECT_TRUE(gp.Predict(query).mean.allFinite());
  EXPECT_TRUE(gp.effective_noise().allFinite());
  EXPECT_TRUE(std::isfinite(gp.LogMarginalLikelihood()));
}

TEST(GaussianProcessTest, InvalidHyperparametersAreRejectedAndTheModelIsKept) {
  GaussianProcess gp(MakeMatern3(2, 1.0, 1.0));
  ASSERT_TRUE(gp.Fit(RandomObservations(10, 8, false)).ok());
  const Eigen::VectorXd theta = gp.GetHyperparameters();
  Eigen::VectorXd bad = theta;
  bad[0] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(gp.SetHyperparameters(bad).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(gp.SetHyperparameters(Eigen::VectorXd(1)).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(gp.GetHyperparameters().isApprox(theta));
  Observations wrong(3);
  EXPECT_EQ(gp.Fit(wrong).code(), absl::StatusCode::kInvalidArgument);
}

// Thesis fig 2.7: point and line observations combined. A line observation carries the mean of
// the function over its interval; adding them improves the fit where there are no points, and
// the model reproduces the observed interval means.
TEST(GaussianProcessTest, IntegralObservationsCombineWithPointObservations) {
  auto truth = [](double x) { return std::sin(2.0 * x) + 0.3 * x; };
  auto truth_mean = [](double a, double b) {
    // mean of sin(2x) + 0.3x over [a, b]
    return ((-std::cos(2 * b) + std::cos(2 * a)) / 2 + 0.15 * (b * b - a * a)) / (b - a);
  };
  Observations points(1), lines(1);
  for (double x : {-2.8, -2.2, -1.5, 0.0, 0.4}) {
    points.AddPoint(&x, truth(x));
  }
  const double intervals[][2] = {{0.8, 1.6}, {1.6, 2.4}, {2.4, 3.0}, {-1.2, -0.4}};
  for (const auto& interval : intervals) {
    lines.AddSegment(&interval[0], &interval[1], truth_mean(interval[0], interval[1]));
  }
  GaussianProcessOptions options;
  options.noise_variance = 1e-4;
  GaussianProcess points_only(MakeSquaredExponential(1, 0.7, 1.0), options);
  ASSERT_TRUE(points_only.Fit(points).ok());
  GaussianProcess combined(MakeSquaredExponential(1, 0.7, 1.0), options);
  Observations all = points;
  all.Append(lines);
  ASSERT_TRUE(combined.Fit(all).ok());

  Observations grid(1);
  for (double x = 0.8; x <= 3.0; x += 0.05) grid.AddPoint(&x, 0.0);
  const Prediction a = points_only.Predict(grid);
  const Prediction b = combined.Predict(grid);
  double error_points = 0, error_combined = 0;
  for (int i = 0; i < grid.size(); ++i) {
    const double t = truth(grid.start(i)[0]);
    error_points += std::pow(a.mean[i] - t, 2);
    error_combined += std::pow(b.mean[i] - t, 2);
  }
  error_points /= grid.size();
  error_combined /= grid.size();
  EXPECT_LT(error_combined, 0.05);
  EXPECT_LT(error_combined, 0.2 * error_points);
  // The fitted interval means match the observations.
  const Prediction interval_means = combined.Predict(lines);
  for (int i = 0; i < lines.size(); ++i) {
    EXPECT_NEAR(interval_means.mean[i], lines.target(i), 0.02);
    EXPECT_LT(interval_means.variance[i], 1e-3);
  }
  // Variance shrinks where the lines are, compared with points only.
  EXPECT_LT(b.variance.mean(), 0.2 * a.variance.mean());
}

}  // namespace
}  // namespace gpmap
