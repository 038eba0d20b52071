// CARMEN logs: record parsing, errors that name the line, and the three shared datasets.
#include "gpmap/io/carmen_log.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>

namespace gpmap {
namespace {

constexpr double kDegree = std::numbers::pi / 180.0;

TEST(CarmenLogTest, ParsesFlaserRecords) {
  LaserScan scan;
  bool is_scan = false;
  ASSERT_TRUE(ParseCarmenLine("FLASER 4 1.5 2.0 81.83 3.25 0.5 -1.0 0.3 9 9 9 12.5 host 12.5", {},
                              &scan, &is_scan)
                  .ok());
  ASSERT_TRUE(is_scan);
  ASSERT_EQ(scan.ranges.size(), 4u);
  EXPECT_DOUBLE_EQ(scan.ranges[2], 81.83);
  EXPECT_DOUBLE_EQ(scan.pose.x, 0.5);
  EXPECT_DOUBLE_EQ(scan.pose.y, -1.0);
  EXPECT_DOUBLE_EQ(scan.pose.theta, 0.3);
  EXPECT_DOUBLE_EQ(scan.timestamp, 12.5);
  EXPECT_NEAR(scan.angle_min, -90 * kDegree, 1e-15);
  EXPECT_NEAR(scan.angle_increment, 45 * kDegree, 1e-15);  // even count: 180 / n
  EXPECT_DOUBLE_EQ(scan.range_max, 80.0);
  // Odd counts cover both ends of the half circle.
  ASSERT_TRUE(ParseCarmenLine("FLASER 5 1 1 1 1 1 0 0 0 0 0 0 1 h 1", {}, &scan, &is_scan).ok());
  EXPECT_NEAR(scan.angle_increment, 45 * kDegree, 1e-15);
  EXPECT_NEAR(scan.angle_min + 4 * scan.angle_increment, 90 * kDegree, 1e-15);
}

TEST(CarmenLogTest, ParsesRobotLaserRecords) {
  LaserScan scan;
  bool is_scan = false;
  const std::string line =
      "ROBOTLASER1 0 -1.5708 3.1416 0.0174533 81.9 0.01 0 3 1.0 2.0 3.0 0 "
      "1.0 2.0 0.5 1.1 2.1 0.5 0 0 0 0 0 100.25 host 100.25";
  ASSERT_TRUE(ParseCarmenLine(line, {}, &scan, &is_scan).ok());
  ASSERT_TRUE(is_scan);
  EXPECT_DOUBLE_EQ(scan.angle_min, -1.5708);
  EXPECT_DOUBLE_EQ(scan.angle_increment, 0.0174533);
  ASSERT_EQ(scan.ranges.size(), 3u);
  EXPECT_DOUBLE_EQ(scan.pose.x, 1.0);  // the laser pose, not the robot pose
  EXPECT_DOUBLE_EQ(scan.pose.theta, 0.5);
  EXPECT_DOUBLE_EQ(scan.timestamp, 100.25);
}

TEST(CarmenLogTest, IgnoresOtherRecordsAndNamesTheLineOfABadOne) {
  const std::filesystem::path path = std::filesystem::temp_directory_path() /
                                     ("carmen_test_" + std::to_string(::getpid()) + ".log");
  {
    std::ofstream log(path);
    log << "# comment\nODOM 0 0 0 0 0 0 0.1 h 0.1\n"
        << "FLASER 2 1.0 2.0 0 0 0 0 0 0 1.0 h 1.0\nNEFF 12\n"
        << "FLASER 3 1.0 x 2.0 0 0 0 0 0 0 2.0 h 2.0\n";
  }
  const auto scans = ReadCarmenLog(path.string());
  ASSERT_FALSE(scans.ok());
  EXPECT_EQ(scans.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(scans.status().message().find(path.string() + ":5:"), std::string::npos)
      << scans.status();
  EXPECT_NE(scans.status().message().find("'x'"), std::string::npos) << scans.status();
  {
    std::ofstream log(path);
    log << "FLASER 2 1.0 2.0 0 0 0 0 0 0 1.0 h 1.0\nFLASER 2 1.0\n";
  }
  const auto truncated = ReadCarmenLog(path.string());
  ASSERT_FALSE(truncated.ok());
  EXPECT_NE(truncated.status().message().find(":2: record ends before"), std::string::npos);
  std::filesystem::remove(path);
  EXPECT_EQ(ReadCarmenLog("/nonexistent/log").status().code(), absl::StatusCode::kNotFound);
}

std::string DataFile(const std::string& name) {
  return std::string(GPMAP_SHARED_DATA_DIR) + "/" + name;
}

TEST(CarmenLogTest, ReadsTheSharedDatasets) {
  if (!std::filesystem::exists(DataFile("intel.gfs.log.gz"))) {
    GTEST_SKIP() << "shared datasets not found at " << GPMAP_SHARED_DATA_DIR;
  }
  struct Expected {
    const char* file;
    size_t scans;
    size_t beams;
  };
  for (const Expected& e :
       {Expected{"intel.gfs.log.gz", 910, 180}, Expected{"fr079-complete.gfs.log.gz", 4791, 360},
        Expected{"csail.corrected.log.gz", 406, 361}}) {
    const auto scans = ReadCarmenLog(DataFile(e.file));
    ASSERT_TRUE(scans.ok()) << scans.status();
    ASSERT_EQ(scans->size(), e.scans) << e.file;
    for (const LaserScan& scan : *scans) ASSERT_EQ(scan.ranges.size(), e.beams) << e.file;
    // Beam geometry of the README: Intel 1 degree, the others 0.5 degree.
    EXPECT_NEAR(scans->front().angle_increment, (e.beams == 180 ? 1.0 : 0.5) * kDegree, 1e-12);
    EXPECT_EQ(scans->back().seq, e.scans - 1);
  }
  const auto intel = ReadCarmenLog(DataFile("intel.gfs.log.gz"));
  EXPECT_DOUBLE_EQ(intel->front().pose.x, 0.600266);
  EXPECT_DOUBLE_EQ(intel->front().pose.y, -0.0320327);
  EXPECT_DOUBLE_EQ(intel->front().pose.theta, -0.354665);
  EXPECT_DOUBLE_EQ(intel->front().timestamp, 32.9068);
  EXPECT_NEAR(intel->back().timestamp, 2683.8, 0.1);
}

}  // namespace
}  // namespace gpmap
