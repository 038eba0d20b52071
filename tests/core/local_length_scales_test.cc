// Per-tile length-scale fields of a non-stationary map: a zero field is the stationary kernel,
// and the tile objective's value and fast gradient agree with the general eq 2.67 objective
// (NonStationaryObjective over a GaussianProcess) and with finite differences.
#include "gpmap/map/local_length_scales.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "gpmap/gp/gaussian_process.h"
#include "gpmap/gp/kernel.h"
#include "gpmap/gp/observation.h"

namespace gpmap {
namespace {

const StationaryKernel& AsStationary(const Kernel& kernel) {
  return static_cast<const StationaryKernel&>(kernel);
}

// Occupancy-like points in the tile [2, 4] x [-2, 0]: a wall along x = 3 (+1), free elsewhere.
Observations TileObservations(int n, std::uint32_t seed) {
  std::mt19937 random(seed);
  std::uniform_real_distribution<double> uniform(0.0, 2.0);
  Observations observations(2);
  for (int i = 0; i < n; ++i) {
    const double p[2] = {2.0 + uniform(random), -2.0 + uniform(random)};
    const bool wall = std::abs(p[0] - 3.0) < 0.08;
    observations.AddPoint(p, wall ? 1.0 : -1.0, i % 3 == 0 ? 0.02 : -1.0);
  }
  for (int i = 0; i < n / 5; ++i) {
    const double p[2] = {3.0 + 0.02 * (uniform(random) - 1.0), -2.0 + uniform(random)};
    observations.AddPoint(p, 1.0);
  }
  return observations;
}

TEST(LocalLengthScalesTest, ZeroOffsetsGiveTheStationaryKernel) {
  auto base = MakeMatern3(2, 0.9, 2.1);
  NonStationaryMapOptions options;
  auto kernel = MakeTileKernel(AsStationary(*base), options, 2.0, -2.0, 2.0, Eigen::VectorXd());
  ASSERT_TRUE(kernel.ok()) << kernel.status();
  EXPECT_EQ((*kernel)->num_support_points(), 9);
  std::mt19937 random(3);
  std::uniform_real_distribution<double> uniform(-1.0, 5.0);
  for (int t = 0; t < 100; ++t) {
    const double a[2] = {uniform(random), uniform(random) - 3.0},
                 b[2] = {uniform(random), uniform(random) - 3.0};
    EXPECT_NEAR((*kernel)->Evaluate(a, b), base->Evaluate(a, b), 1e-12);
    EXPECT_NEAR((*kernel)->LocalLength(a), 0.9, 1e-12);
  }
  // Support points are the centres of a 3 x 3 grid of the tile.
  EXPECT_NEAR((*kernel)->support()(0, 0), 2.0 + 1.0 / 3.0, 1e-12);
  EXPECT_NEAR((*kernel)->support()(1, 8), -2.0 + 5.0 / 3.0, 1e-12);
}

TEST(LocalLengthScalesTest, RefusesAnisotropicBases) {
  StationaryKernel ard(StationaryKernel::Profile::kMatern3, 1.0,
                       LengthScale::Ard(Eigen::Vector2d(0.5, 1.0)));
  EXPECT_EQ(
      MakeTileKernel(ard, NonStationaryMapOptions(), 0, 0, 2, Eigen::VectorXd()).status().code(),
      absl::StatusCode::kInvalidArgument);
  NonStationaryMapOptions bad;
  bad.max_observations = 10;
  EXPECT_FALSE(bad.Validate().ok());
  EXPECT_TRUE(NonStationaryMapOptions().Validate().ok());
}

TEST(LocalLengthScalesTest, ObjectiveMatchesTheGeneralEquation267AndFiniteDifferences) {
  for (const auto& base : {MakeMatern3(2, 0.8, 2.0), MakeSquaredExponential(2, 0.6, 1.5)}) {
    const StationaryKernel& stationary = AsStationary(*base);
    NonStationaryMapOptions options;
    const double noise = 0.05;
    const Observations observations = TileObservations(60, 7);
    const double mu = std::log(stationary.length_scale().ShortestLength());
    TileLengthScaleObjective objective(
        stationary, TileLengthScaleProcess(options, 2.0, -2.0, 2.0, mu, {}), observations, noise);
    ASSERT_EQ(objective.dimension(), 9);
    const Eigen::VectorXd offsets = Eigen::VectorXd::Random(9) * 0.7;

    // Reference: a GaussianProcess with the tile's NonStationaryKernel and the general objective.
    auto kernel = MakeTileKernel(stationary, options, 2.0, -2.0, 2.0, offsets);
    ASSERT_TRUE(kernel.ok());
    GaussianProcessOptions gp_options;
    gp_options.noise_variance = noise;
    GaussianProcess gp(std::move(*kernel), gp_options);
    ASSERT_TRUE(gp.Fit(observations).ok());
    NonStationaryObjective general(&gp);
    Eigen::VectorXd x = gp.GetHyperparameters();  // [log sf2, lambda, log noise]
    Eigen::VectorXd general_gradient;
    const double general_cost = general.Evaluate(x, &general_gradient);

    Eigen::VectorXd gradient;
    const double cost = objective.Evaluate(offsets, &gradient);
    EXPECT_NEAR(cost, general_cost, 1e-8 * std::abs(general_cost));
    for (int k = 0; k < 9; ++k) EXPECT_NEAR(gradient[k], general_gradient[1 + k], 1e-7) << k;
    EXPECT_NEAR(objective.Evaluate(offsets, nullptr), cost, 1e-12);

    const double h = 1e-6;
    for (int k = 0; k < 9; ++k) {
      Eigen::VectorXd plus = offsets, minus = offsets;
      plus[k] += h;
      minus[k] -= h;
      const double numeric =
          (objective.Evaluate(plus, nullptr) - objective.Evaluate(minus, nullptr)) / (2 * h);
      EXPECT_NEAR(gradient[k], numeric, 1e-5 * std::max(1.0, std::abs(numeric))) << k;
    }
  }
}

}  // namespace
}  // namespace gpmap
