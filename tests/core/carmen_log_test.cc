// CARMEN logs: record parsing, errors that name the line, and the three shared datasets.
#include "gpmap/io/carmen_log.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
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

TEST(CarmenLogTest, ReaderStreamsScansCountsThemAndStopsAtItsFirstError) {
  const std::filesystem::path path = std::filesystem::temp_directory_path() /
                                     ("carmen_reader_test_" + std::to_string(::getpid()) + ".log");
  {
    std::ofstream log(path);
    log << "FLASER 2 1.0 2.0 0 0 0 0 0 0 1.0 h 1.0\n"
        << "  FLASER 2 3.0 4.0 1 0 0 0 0 0 2.0 h 2.0\n"  // leading blanks: still a record
        << "FLASERX 2 1.0 2.0 0 0 0 0 0 0 1.0 h 1.0\n"   // another kind: ignored
        << "ODOM 0 0 0 0 0 0 0.1 h 0.1\n"
        << "FLASER 2 5.0 6.0 2 0 0 0 0 0 3.0 h 3.0";  // no final newline
  }
  absl::StatusOr<std::int64_t> count = CountCarmenScans(path.string());
  ASSERT_TRUE(count.ok()) << count.status();
  EXPECT_EQ(*count, 3);
  CarmenReadOptions options;
  options.source_id = "robot_7";
  absl::StatusOr<CarmenLogReader> reader = CarmenLogReader::Open(path.string(), options);
  ASSERT_TRUE(reader.ok()) << reader.status();
  for (int s = 0; s < 3; ++s) {
    LaserScan scan;
    absl::StatusOr<bool> more = reader->Next(&scan);
    ASSERT_TRUE(more.ok()) << more.status();
    ASSERT_TRUE(*more) << s;
    EXPECT_EQ(scan.seq, static_cast<std::uint64_t>(s));
    EXPECT_EQ(scan.source_id, "robot_7");
    EXPECT_DOUBLE_EQ(scan.pose.x, s);
    EXPECT_DOUBLE_EQ(scan.ranges[1], 2.0 * s + 2.0);
  }
  LaserScan scan;
  for (int again = 0; again < 2; ++again) {
    absl::StatusOr<bool> more = reader->Next(&scan);
    ASSERT_TRUE(more.ok()) << more.status();
    EXPECT_FALSE(*more);
  }

  // A bad record: the scans before it, then its error, on every later call too.
  {
    std::ofstream log(path);
    log << "FLASER 2 1.0 2.0 0 0 0 0 0 0 1.0 h 1.0\nFLASER 2 1.0 nan? 0 0 0 0 0 0 1 h 1\n"
        << "FLASER 2 1.0 2.0 0 0 0 0 0 0 1.0 h 1.0\n";
  }
  reader = CarmenLogReader::Open(path.string());
  ASSERT_TRUE(reader.ok()) << reader.status();
  ASSERT_TRUE(reader->Next(&scan).value_or(false));
  for (int again = 0; again < 2; ++again) {
    absl::StatusOr<bool> more = reader->Next(&scan);
    ASSERT_FALSE(more.ok());
    EXPECT_EQ(more.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(more.status().message().find(path.string() + ":2:"), std::string::npos)
        << more.status();
  }

  // A line without end is refused at the limit instead of filling memory.
  {
    std::ofstream log(path);
    log << "FLASER 2 1.0 2.0 0 0 0 0 0 0 1.0 h 1.0\nFLASER 1000000";
    const std::string digits(1 << 20, '7');
    for (std::int64_t written = 0; written <= kMaxCarmenLineBytes; written += digits.size()) {
      log << digits;
    }
  }
  reader = CarmenLogReader::Open(path.string());
  ASSERT_TRUE(reader.ok()) << reader.status();
  ASSERT_TRUE(reader->Next(&scan).value_or(false));
  absl::StatusOr<bool> more = reader->Next(&scan);
  ASSERT_FALSE(more.ok());
  EXPECT_EQ(more.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(more.status().message().find(":2: line longer than"), std::string::npos)
      << more.status();
  EXPECT_EQ(CountCarmenScans(path.string()).value_or(-1), 2);
  std::filesystem::remove(path);
  EXPECT_EQ(CarmenLogReader::Open("/nonexistent/log").status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(CountCarmenScans("/nonexistent/log").status().code(), absl::StatusCode::kNotFound);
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
    EXPECT_EQ(CountCarmenScans(DataFile(e.file)).value_or(-1), static_cast<std::int64_t>(e.scans));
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
