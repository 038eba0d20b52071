// Active sampling (thesis algorithm 2, fig 4.1): far fewer observations kept, nearly the same
// inferred function; and the KL divergence of eq 4.10 against its closed form.
#include "gpmap/gp/active_sampling.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace gpmap {
namespace {

TEST(ActiveSamplingTest, KlDivergenceMatchesClosedForm) {
  EXPECT_NEAR(KlDivergence(0.3, 0.5, 0.3, 0.5), 0.0, 1e-15);
  // KL(N(1, 1) || N(0, 4)) = log 2 + (1 + 1) / 8 - 1/2.
  EXPECT_NEAR(KlDivergence(1.0, 1.0, 0.0, 4.0), std::log(2.0) + 2.0 / 8.0 - 0.5, 1e-15);
  EXPECT_GT(KlDivergence(0.0, 0.01, 0.0, 1.0), 1.0);
}

TEST(ActiveSamplingTest, Figure41KeepsFarFewerPointsForNearlyTheSameFunction) {
  auto f = [](double x) { return 2.5 + 2.0 * std::sin(0.6 * x) * std::exp(-0.02 * x * x); };
  std::mt19937 random(4);
  std::uniform_real_distribution<double> position(-10, 10);
  std::normal_distribution<double> noise(0.0, 0.1);
  Observations samples(1);
  for (int i = 0; i < 200; ++i) {
    const double x = position(random);
    samples.AddPoint(&x, f(x) + noise(random));
  }
  GaussianProcessOptions options;
  options.noise_variance = 0.01;
  auto make = [&] {
    return GaussianProcess(MakeSquaredExponential(1, 1.5, 4.0), options,
                           std::make_unique<ConstantMean>(2.5));
  };
  GaussianProcess all = make();
  ASSERT_TRUE(all.Fit(samples).ok());
  GaussianProcess sampled = make();
  ActiveSamplingSummary summary;
  ASSERT_TRUE(AddWithActiveSampling(&sampled, samples, {.threshold = 0.5}, &summary).ok());
  EXPECT_EQ(summary.offered, 200);
  EXPECT_EQ(summary.kept, sampled.size());
  EXPECT_LT(summary.kept, 200 / 4);  // far fewer points
  EXPECT_GT(summary.kept, 5);

  Observations grid(1);
  for (double x = -9.5; x <= 9.5; x += 0.05) grid.AddPoint(&x, 0.0);
  const Prediction a = all.Predict(grid);
  const Prediction b = sampled.Predict(grid);
  const double rms = std::sqrt((a.mean - b.mean).squaredNorm() / grid.size());
  EXPECT_LT(rms, 0.1);
  // A higher threshold keeps fewer observations.
  GaussianProcess stricter = make();
  ActiveSamplingSummary strict_summary;
  ASSERT_TRUE(AddWithActiveSampling(&stricter, samples, {.threshold = 2.0}, &strict_summary).ok());
  EXPECT_LT(strict_summary.kept, summary.kept);
}

}  // namespace
}  // namespace gpmap
