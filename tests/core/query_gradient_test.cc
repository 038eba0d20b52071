// Gradients of the map's answers (QueryOptions::gradients, issue 16 item 3): each layer's
// analytic gradient against central finite differences of the layer's own values — the
// kernels' input gradients, a GP's mean and variance, the committee's fusion, and the whole
// map's mean, variance and p across tile borders and committee margins.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "gpmap/gp/committee.h"
#include "gpmap/gp/kernel_spec.h"
#include "gpmap/map/occupancy_map.h"
#include "gpmap/sim/simulator.h"

namespace gpmap {
namespace {

constexpr double kStep = 1e-6;
// The map's answers are ratios of sums of precisions (up to ~1e3 where data pin the function
// down), rounded at ~1e-13: a wider step keeps that rounding below the bound.
constexpr double kMapStep = 1e-5;

// |analytic - numeric| within `relative` of the larger of their sizes and `scale`, the size of
// the quantity's gradients (so that a gradient that is zero to rounding is not held to a
// relative bound on rounding noise).
void ExpectClose(double analytic, double numeric, double relative, double scale, const char* what) {
  EXPECT_LE(std::abs(analytic - numeric),
            relative * std::max({std::abs(analytic), std::abs(numeric), scale}))
      << what << ": analytic " << analytic << ", finite differences " << numeric;
}

TEST(KernelInputGradientTest, MatchesFiniteDifferencesForEveryKernelThatHasOne) {
  const char* specs[] = {
      "matern1(ell=0.8,sf2=1.3)",
      "matern3(ell=0.5,sf2=2)",
      "matern5(ell=[0.4,1.1],sf2=1)",
      "se(ell=0.7,sf2=0.9)",
      "matern3(L=[1.2,0.3,0.8],sf2=1.1)",
      "rq(ell=0.6,sf2=1.2,alpha=2)",
      "sparse(ell=2.5,sf2=1)",
      "matern3(ell=1.15,sf2=2.3)+matern3(ell=1.7,sf2=1.4)",
      "se(ell=0.9,sf2=1)*matern3(ell=1.5,sf2=2)",
      "linear(ell=0.8,sf2=0.5)",
      "poly(ell=1.2,sf2=0.3,degree=3)",
  };
  std::mt19937 random(3);
  std::uniform_real_distribution<double> coordinate(-1.0, 1.0);
  for (const char* spec : specs) {
    auto kernel = ParseKernelSpec(spec, 2);
    ASSERT_TRUE(kernel.ok()) << spec << ": " << kernel.status();
    ASSERT_TRUE((*kernel)->HasInputGradient()) << spec;
    for (int trial = 0; trial < 20; ++trial) {
      double a[2] = {coordinate(random), coordinate(random)};
      const double b[2] = {coordinate(random), coordinate(random)};
      double gradient[2];
      (*kernel)->InputGradient(a, b, gradient);
      for (int k = 0; k < 2; ++k) {
        const double keep = a[k];
        a[k] = keep + kStep;
        const double up = (*kernel)->Evaluate(a, b);
        a[k] = keep - kStep;
        const double down = (*kernel)->Evaluate(a, b);
        a[k] = keep;
        ExpectClose(gradient[k], (up - down) / (2 * kStep), 1e-6, 1e-3, spec);
      }
    }
  }
}

// The weighted sums a GP's gradients take (one pass, the metric applied once) equal the sums of
// the per-pair gradients, a point coinciding with x included.
TEST(KernelInputGradientTest, WeightedSumsEqualTheSumsOfThePairGradients) {
  const char* specs[] = {
      "matern1(ell=0.8,sf2=1.3)",
      "matern5(ell=[0.4,1.1],sf2=1)",
      "matern3(L=[1.2,0.3,0.8],sf2=1.1)",
      "rq(ell=0.6,sf2=1.2,alpha=2)",
      "sparse(ell=2.5,sf2=1)",
      "matern3(ell=1.15,sf2=2.3)+se(ell=1.7,sf2=1.4)",
      "se(ell=0.9,sf2=1)*matern3(ell=1.5,sf2=2)",
      "linear(ell=0.8,sf2=0.5)",
  };
  std::mt19937 random(5);
  std::uniform_real_distribution<double> coordinate(-1.0, 1.0);
  for (const char* spec : specs) {
    auto kernel = ParseKernelSpec(spec, 2);
    ASSERT_TRUE(kernel.ok()) << spec;
    const int n = 40;
    Eigen::MatrixXd points(2, n);
    Eigen::VectorXd w1(n), w2(n);
    for (int i = 0; i < n; ++i) {
      points.col(i) << coordinate(random), coordinate(random);
      w1[i] = coordinate(random);
      w2[i] = coordinate(random);
    }
    const double x[2] = {points(0, 7), points(1, 7)};  // x is one of the points
    double expected1[2] = {0.0, 0.0}, expected2[2] = {0.0, 0.0}, row[2];
    for (int i = 0; i < n; ++i) {
      (*kernel)->InputGradient(x, points.col(i).data(), row);
      for (int k = 0; k < 2; ++k) {
        expected1[k] += w1[i] * row[k];
        expected2[k] += w2[i] * row[k];
      }
    }
    double sum1[2] = {0.5, -0.25}, sum2[2] = {1.0, 2.0};  // added to, not overwritten
    (*kernel)->AddWeightedInputGradients(x, points, w1.data(), w2.data(), sum1, sum2);
    for (int k = 0; k < 2; ++k) {
      EXPECT_NEAR(sum1[k] - (k == 0 ? 0.5 : -0.25), expected1[k],
                  1e-12 * (1 + std::abs(expected1[k])))
          << spec;
      EXPECT_NEAR(sum2[k] - (k == 0 ? 1.0 : 2.0), expected2[k],
                  1e-12 * (1 + std::abs(expected2[k])))
          << spec;
    }
  }
}

TEST(KernelInputGradientTest, TheNeuralNetworkKernelSaysItHasNone) {
  auto kernel = ParseKernelSpec("nn(ell=1,sf2=1)", 2);
  ASSERT_TRUE(kernel.ok()) << kernel.status();
  EXPECT_FALSE((*kernel)->HasInputGradient());
  auto sum = ParseKernelSpec("nn(ell=1,sf2=1)+matern3(ell=1,sf2=1)", 2);
  ASSERT_TRUE(sum.ok());
  EXPECT_FALSE((*sum)->HasInputGradient());
}

Observations Scatter(int n, std::mt19937& random) {
  std::uniform_real_distribution<double> coordinate(-2.0, 2.0);
  Observations o(2);
  for (int i = 0; i < n; ++i) {
    const double p[2] = {coordinate(random), coordinate(random)};
    o.AddPoint(p, std::sin(2 * p[0]) * std::cos(p[1]) > 0.2 ? 1.0 : -1.0);
  }
  return o;
}

TEST(GaussianProcessGradientTest, MeanAndVarianceMatchFiniteDifferences) {
  auto kernel = ParseKernelSpec("matern3(ell=0.7,sf2=1.5)+se(ell=2,sf2=0.5)", 2);
  ASSERT_TRUE(kernel.ok());
  GaussianProcessOptions options;
  options.noise_variance = 0.05;
  GaussianProcess gp(std::move(*kernel), options);
  std::mt19937 random(5);
  ASSERT_TRUE(gp.Fit(Scatter(80, random)).ok());
  const Observations queries = Scatter(40, random);
  Eigen::MatrixXd mean_gradient, variance_gradient;
  absl::StatusOr<Prediction> predicted =
      gp.PredictWithGradients(queries, &mean_gradient, &variance_gradient);
  ASSERT_TRUE(predicted.ok()) << predicted.status();
  const Prediction plain = gp.Predict(queries);
  EXPECT_LT((predicted->mean - plain.mean).cwiseAbs().maxCoeff(), 1e-10);
  EXPECT_LT((predicted->variance - plain.variance).cwiseAbs().maxCoeff(), 1e-10);
  for (int j = 0; j < queries.size(); ++j) {
    for (int k = 0; k < 2; ++k) {
      double up[2] = {queries.start(j)[0], queries.start(j)[1]};
      double down[2] = {up[0], up[1]};
      up[k] += kStep;
      down[k] -= kStep;
      Observations pair(2);
      pair.AddPoint(up, 0.0);
      pair.AddPoint(down, 0.0);
      const Prediction p = gp.Predict(pair);
      ExpectClose(mean_gradient(k, j), (p.mean[0] - p.mean[1]) / (2 * kStep), 1e-5, 1e-2, "mean");
      ExpectClose(variance_gradient(k, j), (p.variance[0] - p.variance[1]) / (2 * kStep), 1e-5,
                  1e-2, "variance");
    }
  }
}

TEST(GaussianProcessGradientTest, SegmentObservationsAreRefused) {
  auto kernel = ParseKernelSpec("matern3(ell=0.7,sf2=1.5)", 2);
  ASSERT_TRUE(kernel.ok());
  GaussianProcess gp(std::move(*kernel), {});
  Observations o(2);
  const double a[2] = {0, 0}, b[2] = {1, 0};
  o.AddSegment(a, b, -1.0);
  ASSERT_TRUE(gp.Fit(o).ok());
  Observations query(2);
  query.AddPoint(a, 0.0);
  Eigen::MatrixXd mean_gradient, variance_gradient;
  EXPECT_EQ(gp.PredictWithGradients(query, &mean_gradient, &variance_gradient).status().code(),
            absl::StatusCode::kFailedPrecondition);
}

// Three experts whose means, variances and weights move with x (one coordinate).
struct Expert {
  double mean, variance, weight;
};
Expert ExpertAt(int i, double x) {
  return {std::sin(x + i) * (i + 1), 0.3 + 0.2 * i + 0.1 * std::cos(2 * x + i),
          0.5 + 0.4 * std::sin(3 * x + i)};
}

TEST(CommitteeGradientTest, SlimAndRobustFusionMatchFiniteDifferences) {
  for (FusionKind kind : {FusionKind::kSlim, FusionKind::kRobust}) {
    for (double x : {-0.7, 0.1, 0.9}) {
      auto fuse = [&](double at, double* d_mean, double* d_variance) {
        double means[3], variances[3], weights[3], d_means[3], d_variances[3], d_weights[3];
        for (int i = 0; i < 3; ++i) {
          const Expert e = ExpertAt(i, at);
          const Expert up = ExpertAt(i, at + kStep), down = ExpertAt(i, at - kStep);
          means[i] = e.mean;
          variances[i] = e.variance;
          weights[i] = e.weight;
          d_means[i] = (up.mean - down.mean) / (2 * kStep);
          d_variances[i] = (up.variance - down.variance) / (2 * kStep);
          d_weights[i] = (up.weight - down.weight) / (2 * kStep);
        }
        const FusedEstimate plain = FusePoint(means, variances, 3, 2.0, kind, 0.0, weights);
        const FusedEstimate fused =
            FusePointWithGradient(means, variances, d_means, d_variances, 3, 1, 2.0, kind, weights,
                                  d_weights, d_mean, d_variance);
        EXPECT_NEAR(fused.mean, plain.mean, 1e-14);
        EXPECT_NEAR(fused.variance, plain.variance, 1e-14);
        return fused;
      };
      double d_mean, d_variance, unused[2];
      fuse(x, &d_mean, &d_variance);
      const FusedEstimate up = fuse(x + kStep, &unused[0], &unused[1]);
      const FusedEstimate down = fuse(x - kStep, &unused[0], &unused[1]);
      ExpectClose(d_mean, (up.mean - down.mean) / (2 * kStep), 1e-5, 1e-3, "fused mean");
      ExpectClose(d_variance, (up.variance - down.variance) / (2 * kStep), 1e-5, 1e-3,
                  "fused variance");
    }
  }
}

std::unique_ptr<OccupancyMap> RoomMap(OccupancyMapOptions options) {
  auto map = OccupancyMap::Create(options);
  EXPECT_TRUE(map.ok()) << map.status();
  SimulatedLaser laser;
  laser.beams = 120;
  for (const LaserScan& scan :
       SimulateScans(SimulatedWorld::ThesisRoom(), ThesisTrajectory(30), laser, 7)) {
    EXPECT_TRUE((*map)->Insert(scan).ok());
  }
  return std::move(*map);
}

// Points spread over the room, and points just across tile borders and inside the committee's
// fading band (0.125-0.1875 m from a square), where the weights move.
Eigen::Matrix2Xd ProbePoints() {
  std::mt19937 random(11);
  std::uniform_real_distribution<double> coordinate(0.3, 9.7), band(0.13, 0.18);
  Eigen::Matrix2Xd points(2, 120);
  for (int q = 0; q < 80; ++q) points.col(q) << coordinate(random), coordinate(random);
  for (int q = 80; q < 120; ++q) {
    const double border = 2.0 * (1 + q % 4);
    points.col(q) << border + (q % 2 ? band(random) : -band(random)), coordinate(random);
  }
  return points;
}

void ExpectMapGradientsMatchFiniteDifferences(const OccupancyMap& map) {
  const Eigen::Matrix2Xd points = ProbePoints();
  absl::StatusOr<OccupancyQueryResult> result = map.Query(points, {.gradients = true});
  ASSERT_TRUE(result.ok()) << result.status();
  absl::StatusOr<OccupancyQueryResult> plain = map.Query(points);
  ASSERT_TRUE(plain.ok());
  EXPECT_LT((result->mean - plain->mean).cwiseAbs().maxCoeff(), 1e-10);
  EXPECT_LT((result->probability - plain->probability).cwiseAbs().maxCoeff(), 1e-10);
  EXPECT_EQ(plain->mean_gradient.cols(), 0);  // only when asked
  int mean_moving = 0, p_moving = 0;
  for (int k = 0; k < 2; ++k) {
    Eigen::Matrix2Xd up = points, down = points;
    up.row(k).array() += kMapStep;
    down.row(k).array() -= kMapStep;
    auto a = map.Query(up), b = map.Query(down);
    ASSERT_TRUE(a.ok() && b.ok());
    for (Eigen::Index q = 0; q < points.cols(); ++q) {
      const double d_mean = (a->mean[q] - b->mean[q]) / (2 * kMapStep);
      const double d_variance = (a->variance[q] - b->variance[q]) / (2 * kMapStep);
      const double d_p = (a->probability[q] - b->probability[q]) / (2 * kMapStep);
      ExpectClose(result->mean_gradient(k, q), d_mean, 1e-5, 1e-2, "mean");
      ExpectClose(result->variance_gradient(k, q), d_variance, 1e-5, 1e-2, "variance");
      ExpectClose(result->probability_gradient(k, q), d_p, 1e-5, 1e-2, "p");
      if (std::abs(d_mean) > 0.1) ++mean_moving;
      if (std::abs(d_p) > 0.01) ++p_moving;
    }
  }
  // The probes see the map change, not only a flat prior (p moves where the latent mean crosses
  // the probit's threshold, near walls).
  EXPECT_GT(mean_moving, 40);
  EXPECT_GE(p_moving, 5);
}

TEST(MapGradientTest, SlimCommitteeMatchesFiniteDifferencesOfQuery) {
  ExpectMapGradientsMatchFiniteDifferences(*RoomMap({}));
}

TEST(MapGradientTest, RobustCommitteeMatchesFiniteDifferencesOfQuery) {
  OccupancyMapOptions options;
  options.fusion = FusionKind::kRobust;
  ExpectMapGradientsMatchFiniteDifferences(*RoomMap(options));
}

TEST(MapGradientTest, MapsWhereGradientsAreNotAvailableSaySo) {
  const Eigen::Matrix2Xd points = Eigen::Matrix2Xd::Constant(2, 3, 1.0);
  OccupancyMapOptions full;
  full.fusion = FusionKind::kFull;
  auto a = RoomMap(full)->Query(points, {.gradients = true});
  EXPECT_EQ(a.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(a.status().message().find("fusion"), std::string::npos);
  OccupancyMapOptions segments;
  segments.free_space = FreeSpaceModel::kSegments;
  auto b = RoomMap(segments)->Query(Eigen::Matrix2Xd::Constant(2, 3, 5.0), {.gradients = true});
  EXPECT_EQ(b.status().code(), absl::StatusCode::kFailedPrecondition);
  OccupancyMapOptions network;
  network.kernel = "nn(ell=1,sf2=1)";
  auto c = RoomMap(network)->Query(Eigen::Matrix2Xd::Constant(2, 3, 5.0), {.gradients = true});
  EXPECT_EQ(c.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(c.status().message().find("gradient"), std::string::npos);
  // Also where no submap answers (the prior's gradient would be zero, but the map says so).
  auto d = RoomMap(network)->Query(Eigen::Matrix2Xd::Constant(2, 3, 500.0), {.gradients = true});
  EXPECT_EQ(d.status().code(), absl::StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace gpmap
