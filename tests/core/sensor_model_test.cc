// SensorModel: free segments and hits from scans, no-return handling, invalid readings,
// stride and movement gating.
#include "gpmap/map/sensor_model.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>

namespace gpmap {
namespace {

LaserScan FourBeams() {
  LaserScan scan;
  scan.pose = {1.0, 2.0, std::numbers::pi / 2};  // facing +y
  scan.angle_min = -std::numbers::pi / 2;        // first beam along +x
  scan.angle_increment = std::numbers::pi / 2;
  scan.range_min = 0.1;
  scan.range_max = 30.0;
  scan.ranges = {2.0, std::numeric_limits<double>::quiet_NaN(), 30.0, 0.05, 4.0};
  return scan;
}

TEST(SensorModelTest, BeamsBecomeFreeSegmentsAndHitPoints) {
  SensorModel model;
  const auto result = model.Convert(FourBeams());
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->hits, 2);
  EXPECT_EQ(result->invalid, 2);    // NaN and below range_min
  EXPECT_EQ(result->no_return, 1);  // dropped by default
  EXPECT_EQ(result->beams_used, 2);
  const Observations& o = result->observations;
  ASSERT_EQ(o.size(), 4);
  // Beam 0 along +x: free from the sensor to 1.9 m, hit at 2 m.
  EXPECT_TRUE(o.is_segment(0));
  EXPECT_DOUBLE_EQ(o.target(0), -1.0);
  EXPECT_NEAR(o.start(0)[0], 1.0, 1e-12);
  EXPECT_NEAR(o.end(0)[0], 2.9, 1e-12);
  EXPECT_NEAR(o.end(0)[1], 2.0, 1e-12);
  EXPECT_FALSE(o.is_segment(1));
  EXPECT_DOUBLE_EQ(o.target(1), 1.0);
  EXPECT_NEAR(o.start(1)[0], 3.0, 1e-12);
  // Beam 4 is a full turn from the first, along +x again: hit at (5, 2).
  EXPECT_NEAR(o.start(3)[0], 5.0, 1e-12);
  EXPECT_NEAR(o.start(3)[1], 2.0, 1e-12);
}

TEST(SensorModelTest, NoReturnReadingsGiveFreeSpaceUpToTheUsableRange) {
  SensorModel model({.usable_range = 5.0});
  const auto result = model.Convert(FourBeams());
  ASSERT_TRUE(result.ok());
  EXPECT_EQ(result->no_return, 1);
  EXPECT_EQ(result->beams_used, 3);
  // The no-return beam (beam 2) is half a turn from the first, along -x from (1, 2): free
  // space to (-4, 2).
  const Observations& o = result->observations;
  ASSERT_EQ(o.size(), 5);
  EXPECT_TRUE(o.is_segment(2));
  EXPECT_NEAR(o.end(2)[0], 1.0 - 5.0, 1e-12);
  EXPECT_NEAR(o.end(2)[1], 2.0, 1e-12);
  EXPECT_DOUBLE_EQ(o.target(2), -1.0);
}

TEST(SensorModelTest, StrideAndGatingAreOptions) {
  SensorModel strided({.beam_stride = 2});
  const auto result = strided.Convert(FourBeams());
  ASSERT_TRUE(result.ok());
  EXPECT_EQ(result->skipped_by_stride, 2);
  EXPECT_EQ(result->hits, 2);  // beams 0 and 4

  SensorModel gated({.min_travel = 0.25});
  LaserScan scan = FourBeams();
  EXPECT_FALSE(gated.Convert(scan)->gated);
  scan.pose.x += 0.1;
  EXPECT_TRUE(gated.Convert(scan)->gated);
  EXPECT_EQ(gated.Convert(scan)->observations.size(), 0);
  scan.pose.x += 0.2;  // 0.3 m from the last used scan
  EXPECT_FALSE(gated.Convert(scan)->gated);
}

TEST(SensorModelTest, InvalidScansAreRejected) {
  SensorModel model;
  LaserScan scan = FourBeams();
  scan.pose.x = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(model.Convert(scan).status().code(), absl::StatusCode::kInvalidArgument);
  scan = FourBeams();
  scan.ranges.clear();
  EXPECT_EQ(model.Convert(scan).status().code(), absl::StatusCode::kInvalidArgument);
  scan = FourBeams();
  scan.range_max = 0.0;
  EXPECT_EQ(model.Convert(scan).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_FALSE(SensorModelOptions{.beam_stride = 0}.Validate().ok());
}

// Regression: gpmap-replay rounded to float with `x = static_cast<float>(x)` pairs, which GCC
// 12.2 -O2 removed (its SLP vectoriser), so its map differed from gpmapd's (issue 13).
TEST(SensorModelTest, RoundToWirePrecisionGivesTheFloatOfEveryValue) {
  LaserScan scan;
  scan.angle_min = -1.5707963267948966;
  scan.angle_increment = 0.017453292519943295;
  scan.range_min = 0.1;
  scan.range_max = 81.83;
  scan.ranges = {1.2345678901234567, 3.3, 0.1};
  const LaserScan original = scan;
  RoundToWirePrecision(&scan);
  EXPECT_EQ(scan.angle_min, -1.5707963705062866);  // the float nearest -pi/2
  EXPECT_EQ(scan.angle_increment, 0.01745329238474369);
  EXPECT_EQ(scan.range_min, static_cast<double>(0.1f));
  EXPECT_EQ(scan.range_max, static_cast<double>(81.83f));
  const float ranges[] = {1.2345678901234567f, 3.3f, 0.1f};
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(scan.ranges[i], static_cast<double>(ranges[i])) << i;
    EXPECT_NE(scan.ranges[i], original.ranges[i]) << i;
  }
}

}  // namespace
}  // namespace gpmap
