// OccupancyMap::QueryPaths() (issue 16, item 2) against independent computations: the
// segment averages against a fine quadrature of point answers along each segment (exact where
// one submap answers), the variance of an average against the average of point variances, and
// the sampled maximum and first occupied point against a brute-force scan of Query().
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "gpmap/map/occupancy_map.h"
#include "gpmap/sim/simulator.h"

namespace gpmap {
namespace {

// The simulated 10 m room, shifted by `offset` on both axes.
std::unique_ptr<OccupancyMap> RoomMap(OccupancyMapOptions options, int scans, double offset = 0.0) {
  auto map = OccupancyMap::Create(options);
  EXPECT_TRUE(map.ok()) << map.status();
  SimulatedLaser laser;
  laser.beams = 90;
  for (LaserScan scan :
       SimulateScans(SimulatedWorld::ThesisRoom(), ThesisTrajectory(scans), laser, 7)) {
    scan.pose.x += offset;
    scan.pose.y += offset;
    EXPECT_TRUE((*map)->Insert(scan).ok());
  }
  return std::move(*map);
}

// One submap holds the whole room: every query has a committee of one.
OccupancyMapOptions OneSubmap(const char* kernel) {
  OccupancyMapOptions options;
  options.kernel = kernel;
  options.tile_size = 16.0;
  options.max_split_depth = 0;
  options.submap.max_observations = 4000;
  options.held_out_calibration.enabled = false;
  return options;
}

Eigen::Matrix2Xd Path(std::initializer_list<std::pair<double, double>> vertices) {
  Eigen::Matrix2Xd path(2, static_cast<Eigen::Index>(vertices.size()));
  int k = 0;
  for (const auto& [x, y] : vertices) path.col(k++) << x, y;
  return path;
}

// The mean and variance of the point answers along a -> b, by composite Simpson on `n` (even)
// intervals.
std::pair<double, double> AverageOfPoints(const OccupancyMap& map, const Eigen::Vector2d& a,
                                          const Eigen::Vector2d& b, int n) {
  Eigen::Matrix2Xd points(2, n + 1);
  for (int i = 0; i <= n; ++i) points.col(i) = a + (b - a) * (static_cast<double>(i) / n);
  auto answers = map.Query(points);
  EXPECT_TRUE(answers.ok());
  double mean = 0.0, variance = 0.0;
  for (int i = 0; i <= n; ++i) {
    const double w = (i == 0 || i == n) ? 1.0 : (i % 2 ? 4.0 : 2.0);
    mean += w * answers->mean[i];
    variance += w * answers->variance[i];
  }
  return {mean / (3.0 * n), variance / (3.0 * n)};
}

void ExpectAveragesMatchQuadrature(const char* kernel) {
  // The room at [3, 13] inside the level-0 tile [0, 16).
  auto map = RoomMap(OneSubmap(kernel), 8, 3.0);
  ASSERT_EQ(map->Submaps().size(), 1u);
  const std::vector<Eigen::Matrix2Xd> paths = {
      Path({{4.0, 4.0}, {11.5, 5.0}, {11.0, 11.7}}),  // across the room
      Path({{3.5, 8.0}, {12.6, 8.2}}),                // wall to wall
      Path({{6.0, 6.0}, {6.0, 6.0}, {6.4, 6.1}}),     // a repeated vertex
  };
  absl::StatusOr<std::vector<PathQueryResult>> results = map->QueryPaths(paths, 0.05);
  ASSERT_TRUE(results.ok()) << results.status();
  for (size_t p = 0; p < paths.size(); ++p) {
    ASSERT_EQ((*results)[p].segment_mean.size(), static_cast<size_t>(paths[p].cols() - 1));
    for (Eigen::Index k = 0; k + 1 < paths[p].cols(); ++k) {
      const auto [mean, variance] =
          AverageOfPoints(*map, paths[p].col(k), paths[p].col(k + 1), 6000);
      SCOPED_TRACE(std::string(kernel) + ", path " + std::to_string(p) + ", segment " +
                   std::to_string(k));
      EXPECT_NEAR((*results)[p].segment_mean[k], mean, 1e-6);
      // Var(average) <= average variance (Cauchy-Schwarz on the covariance).
      EXPECT_LE((*results)[p].segment_variance[k], variance + 1e-12);
      EXPECT_GT((*results)[p].segment_variance[k], 0.0);
      // The GP's probit of the segment average (the evidence layer answers points only).
      EXPECT_NEAR(
          (*results)[p].segment_free_probability[k],
          1.0 - ProbitProbability((*results)[p].segment_mean[k], (*results)[p].segment_variance[k],
                                  map->hyperparameters().calibration),
          1e-15);
    }
  }
}

TEST(PathQueryTest, SegmentAveragesEqualQuadratureOfPointMeansInOneSubmap) {
  ExpectAveragesMatchQuadrature("matern3(ell=1.1524,sf2=2.3134)+matern3(ell=1.7172,sf2=1.4413)");
}

TEST(PathQueryTest, SegmentAveragesEqualQuadratureWithShortLengthScales) {
  ExpectAveragesMatchQuadrature("matern3(ell=0.15,sf2=1)+se(ell=0.4,sf2=0.5)");
}

TEST(PathQueryTest, SamplesAgreeWithABruteForceScanOfQuery) {
  auto map = RoomMap({}, 30);
  ASSERT_GT(map->Submaps().size(), 10u);
  const double spacing = 0.04;
  const std::vector<Eigen::Matrix2Xd> paths = {
      Path({{1.0, 5.0}, {5.0, 5.0}, {5.0, 6.5}}),  // in the room, clear of its obstacles
      Path({{5.0, 5.0}, {12.0, 5.3}}),             // through the right wall
      Path({{5.0, 5.0}}),                          // one vertex, no segment
  };
  absl::StatusOr<std::vector<PathQueryResult>> results = map->QueryPaths(paths, spacing);
  ASSERT_TRUE(results.ok()) << results.status();
  for (size_t p = 0; p < paths.size(); ++p) {
    // Brute force: the same samples, one Query each, in order.
    double max_p = 0.0, first_x = NAN, first_y = NAN;
    double variance_sum = 0.0;
    for (Eigen::Index k = 0; k < paths[p].cols(); ++k) {
      const Eigen::Vector2d a = paths[p].col(k);
      const bool last = k + 1 == paths[p].cols();
      const Eigen::Vector2d b = last ? a : Eigen::Vector2d(paths[p].col(k + 1));
      const int steps = last ? 0 : static_cast<int>(std::ceil((b - a).norm() / spacing));
      for (int i = (k == 0 ? 0 : 1); i <= steps; ++i) {
        if (last && k > 0) break;
        const Eigen::Vector2d x =
            steps == 0 ? a : Eigen::Vector2d(a + (b - a) * (double(i) / steps));
        auto answer = map->Query(x);
        ASSERT_TRUE(answer.ok());
        max_p = std::max(max_p, answer->probability[0]);
        if (std::isnan(first_x) && answer->probability[0] >= map->options().occupied_threshold) {
          first_x = x.x();
          first_y = x.y();
        }
      }
      if (!last) variance_sum += AverageOfPoints(*map, a, b, 2000).second;
    }
    SCOPED_TRACE("path " + std::to_string(p));
    EXPECT_NEAR((*results)[p].max_probability, max_p, 1e-12);
    if (std::isnan(first_x)) {
      EXPECT_TRUE(std::isnan((*results)[p].first_occupied_x));
      EXPECT_TRUE(std::isnan((*results)[p].first_occupied_y));
    } else {
      EXPECT_NEAR((*results)[p].first_occupied_x, first_x, 1e-12);
      EXPECT_NEAR((*results)[p].first_occupied_y, first_y, 1e-12);
    }
    double segment_variance_sum = 0.0;
    for (double v : (*results)[p].segment_variance) segment_variance_sum += v;
    EXPECT_LE(segment_variance_sum, variance_sum + 1e-9);  // committees of several submaps too
  }
  // Through the wall: p reaches the threshold near x = 10, the segment is not free on average;
  // the path inside the room is.
  EXPECT_NEAR((*results)[1].first_occupied_x, 10.0, 0.3);
  EXPECT_GT((*results)[1].max_probability, 0.9);
  EXPECT_TRUE(std::isnan((*results)[0].first_occupied_x));
  EXPECT_GT((*results)[0].segment_free_probability[0], 0.9);
  EXPECT_TRUE((*results)[2].segment_mean.empty());
}

TEST(PathQueryTest, BadRequestsAreRefusedByName) {
  auto map = RoomMap({}, 5);
  const std::vector<Eigen::Matrix2Xd> one = {Path({{0, 0}, {1, 1}})};
  EXPECT_EQ(map->QueryPaths(one, 0.0).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(map->QueryPaths(one, NAN).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(map->QueryPaths({Eigen::Matrix2Xd(2, 0)}, 0.1).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(map->QueryPaths({Path({{0, 0}, {NAN, 1}})}, 0.1).status().code(),
            absl::StatusCode::kInvalidArgument);
  // 1e6 m at 1 cm: 1e8 samples, beyond the limit (refused before any work).
  auto far = map->QueryPaths({Path({{0, 0}, {1e6, 0}})}, 0.01);
  EXPECT_EQ(far.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(far.status().message().find("at most 1000000"), std::string::npos);
  // 100 km at 1 km: 101 samples, but 400,000 cells of 0.25 m crossed, beyond a hundredth.
  auto coarse = map->QueryPaths({Path({{0, 0}, {1e5, 0}})}, 1000.0);
  EXPECT_EQ(coarse.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(coarse.status().message().find("at most 10000 "), std::string::npos) << coarse.status();
  OccupancyMapOptions full;
  full.fusion = FusionKind::kFull;
  EXPECT_EQ(RoomMap(full, 3)->QueryPaths(one, 0.1).status().code(),
            absl::StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace gpmap
