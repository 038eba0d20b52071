// Simulator: ray casting against hand-computed distances, scans through a CARMEN log round
// trip, and the ground-truth raster.
#include "gpmap/sim/simulator.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <numbers>

#include "gpmap/io/carmen_log.h"

namespace gpmap {
namespace {

TEST(SimulatorTest, RaysHitWallsAndDiscsWhereGeometrySays) {
  SimulatedWorld world;
  world.AddBox(0, 0, 10, 10);
  world.AddDisc({5, 5}, 1.0);
  EXPECT_NEAR(world.Cast({2, 5}, {1, 0}), 2.0, 1e-12);   // to the disc's left edge at x = 4
  EXPECT_NEAR(world.Cast({2, 5}, {-1, 0}), 2.0, 1e-12);  // to the wall at x = 0
  const Eigen::Vector2d diagonal = Eigen::Vector2d(1, 1).normalized();
  EXPECT_NEAR(world.Cast({1, 1}, diagonal), std::sqrt(2.0) * (5 - 1) - 1.0, 1e-12);
  EXPECT_NEAR(world.Cast({5, 5}, {0, 1}), 1.0, 1e-12);  // from inside the disc
  EXPECT_TRUE(std::isinf(SimulatedWorld().Cast({0, 0}, {1, 0})));
  EXPECT_TRUE(world.IsOccupied({0.01, 3}, 0.02));
  EXPECT_FALSE(world.IsOccupied({2, 3}, 0.02));
  EXPECT_TRUE(world.Bounds().isApprox(Eigen::Vector4d(0, 0, 10, 10)));
}

TEST(SimulatorTest, ScansRoundTripThroughACarmenLog) {
  const SimulatedWorld world = SimulatedWorld::ThesisRoom();
  SimulatedLaser laser;
  laser.range_noise = 0.0;
  const auto poses = ThesisTrajectory(50);
  const auto scans = SimulateScans(world, poses, laser, 3);
  ASSERT_EQ(scans.size(), 50u);
  // Noise-free ranges are the cast distances; beams spread over [-90, 90] degrees.
  const LaserScan& first = scans.front();
  ASSERT_EQ(first.ranges.size(), 6u);
  EXPECT_NEAR(first.angle_increment, std::numbers::pi / 5, 1e-15);
  for (int b = 0; b < 6; ++b) {
    const double angle = first.pose.theta + first.angle_min + b * first.angle_increment;
    const double cast =
        world.Cast({first.pose.x, first.pose.y}, {std::cos(angle), std::sin(angle)});
    EXPECT_NEAR(first.ranges[b], std::min(cast, laser.range_max), 1e-12);
  }
  const std::filesystem::path path = std::filesystem::temp_directory_path() /
                                     ("simulator_test_" + std::to_string(::getpid()) + ".log");
  ASSERT_TRUE(WriteCarmenLog(path.string(), scans).ok());
  const auto read = ReadCarmenLog(path.string());
  ASSERT_TRUE(read.ok()) << read.status();
  ASSERT_EQ(read->size(), scans.size());
  for (size_t k = 0; k < scans.size(); ++k) {
    EXPECT_NEAR((*read)[k].pose.x, scans[k].pose.x, 1e-12);
    EXPECT_NEAR((*read)[k].pose.theta, scans[k].pose.theta, 1e-12);
    EXPECT_NEAR((*read)[k].angle_min, scans[k].angle_min, 1e-12);
    EXPECT_NEAR((*read)[k].angle_increment, scans[k].angle_increment, 1e-12);
    EXPECT_DOUBLE_EQ((*read)[k].range_max, laser.range_max);  // from the record
    for (size_t b = 0; b < scans[k].ranges.size(); ++b) {
      EXPECT_NEAR((*read)[k].ranges[b], scans[k].ranges[b], 1e-7);
    }
  }
  std::filesystem::remove(path);
}

TEST(SimulatorTest, RangeNoiseHasTheRequestedSpread) {
  SimulatedWorld world;
  world.AddBox(-5, -5, 5, 5);
  SimulatedLaser laser;
  laser.beams = 1;
  laser.angle_min = laser.angle_max = 0.0;
  laser.range_noise = 0.05;
  const std::vector<Pose2> poses(4000, Pose2{0, 0, 0});
  const auto scans = SimulateScans(world, poses, laser, 11);
  double sum = 0, sum2 = 0;
  for (const auto& scan : scans) {
    sum += scan.ranges[0] - 5.0;
    sum2 += (scan.ranges[0] - 5.0) * (scan.ranges[0] - 5.0);
  }
  const double mean = sum / scans.size();
  EXPECT_NEAR(mean, 0.0, 0.005);
  EXPECT_NEAR(std::sqrt(sum2 / scans.size() - mean * mean), 0.05, 0.003);
}

TEST(SimulatorTest, TruthRasterMarksTheSurfaces) {
  const SimulatedWorld world = SimulatedWorld::ThesisRoom();
  // Cells of 0.1 m centred on multiples of 0.1 m, so that the walls run through cell centres.
  const Eigen::MatrixXd truth = TruthRaster(world, -0.05, -0.05, 0.1, 101, 101);
  EXPECT_EQ(truth(0, 50), 1.0);   // the wall x = 0
  EXPECT_EQ(truth(50, 50), 0.0);  // open floor
  EXPECT_EQ(truth(60, 25), 1.0);  // the left side of the box at x = 6, y in [2, 3.2]
  EXPECT_EQ(truth(66, 25), 0.0);  // inside that box, away from its walls
  EXPECT_EQ(truth(24, 30), 1.0);  // the disc of radius 0.6 around (3, 3) at x = 2.4
  const double share = truth.sum() / truth.size();
  EXPECT_GT(share, 0.05);
  EXPECT_LT(share, 0.2);
}

}  // namespace
}  // namespace gpmap
