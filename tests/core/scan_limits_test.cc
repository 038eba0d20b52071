// What one scan may be: the hostile scans of issue 12 are refused by CheckScan with the field
// and the limit named, or absorbed (a beam past the sensor's physical range is a no-return
// reading); CandidateBound is never below what Insert makes; points anywhere answer the prior.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "gpmap/map/occupancy_map.h"
#include "gpmap/map/sensor_model.h"

namespace gpmap {
namespace {

LaserScan OneBeam(double range, double range_max) {
  LaserScan scan;
  scan.source_id = "hostile";
  scan.range_min = 0.0;
  scan.range_max = range_max;
  scan.angle_increment = 0.01;
  scan.ranges = {range};
  return scan;
}

std::unique_ptr<OccupancyMap> DefaultMap() {
  auto map = OccupancyMap::Create({});
  EXPECT_TRUE(map.ok()) << map.status();
  return std::move(*map);
}

void ExpectRefused(const OccupancyMap& map, const LaserScan& scan, const std::string& words) {
  const absl::Status status = map.CheckScan(scan);
  ASSERT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << status;
  EXPECT_NE(status.message().find(words), std::string::npos) << status.message();
}

TEST(ScanLimitsTest, ABeamBeyondTheSensorsRangeIsANoReturnReadingNotAHugeFreeRay) {
  // The 28-byte scan that took gpmapd down: one beam of 1.07e9 m with range_max 3e38.
  for (double range : {1.07e9, 1e5, 1000.0}) {
    auto map = DefaultMap();
    const LaserScan scan = OneBeam(range, 3e38);
    ASSERT_TRUE(map->CheckScan(scan).ok());
    absl::StatusOr<InsertSummary> summary = map->Insert(scan);
    ASSERT_TRUE(summary.ok()) << summary.status();
    EXPECT_EQ(summary->no_return, 1) << range;
    EXPECT_EQ(summary->beams_used, 0) << range;  // no usable_range: dropped
    EXPECT_EQ(summary->offers.offered, 0) << range;
    EXPECT_EQ(map->Statistics().submaps, 0) << range;
  }
  // A reading just below the physical limit is a hit with its free beam.
  auto map = DefaultMap();
  absl::StatusOr<InsertSummary> summary = map->Insert(OneBeam(99.0, 3e38));
  ASSERT_TRUE(summary.ok());
  EXPECT_EQ(summary->hits, 1);
  // 98.9 m of free beam at 0.5 m spacing: 198 points, and the hit.
  EXPECT_EQ(summary->offers.offered, 199);
}

TEST(ScanLimitsTest, TheSensorModelUsesTheSmallerOfTheScansAndThePhysicalRange) {
  SensorModelOptions options;
  options.max_range = 30.0;
  options.usable_range = 20.0;
  SensorModel model(options);
  LaserScan scan = OneBeam(35.0, 80.0);
  scan.ranges = {35.0, 29.0, 80.0};
  absl::StatusOr<ScanObservations> converted = model.Convert(scan);
  ASSERT_TRUE(converted.ok());
  EXPECT_EQ(converted->no_return, 2);  // 35 >= 30 and 80 >= 30
  EXPECT_EQ(converted->hits, 1);
  // Two free segments of usable_range for the no-returns, one segment + hit for 29 m.
  EXPECT_EQ(converted->observations.size(), 4);
  EXPECT_DOUBLE_EQ(options.RangeLimit(scan), 30.0);
  scan.range_max = 12.0;
  EXPECT_DOUBLE_EQ(options.RangeLimit(scan), 12.0);

  SensorModelOptions bad;
  bad.usable_range = 150.0;  // beyond max_range 100
  EXPECT_FALSE(bad.Validate().ok());
  bad = {};
  bad.max_range = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(bad.Validate().ok());
}

TEST(ScanLimitsTest, APoseOutsideTheMapsExtentIsRefusedNamingTheField) {
  auto map = DefaultMap();
  LaserScan scan = OneBeam(3.0, 30.0);
  for (double x : {1e12, 1e300, -2e6}) {
    scan.pose.x = x;
    ExpectRefused(*map, scan, "pose.x = ");
    ExpectRefused(*map, scan, "map.max_extent");
    EXPECT_FALSE(map->Insert(scan).ok());
  }
  scan.pose.x = 0.0;
  scan.pose.y = -5e6;
  ExpectRefused(*map, scan, "pose.y = ");
  scan.pose.y = 999'999.0;  // inside
  EXPECT_TRUE(map->Insert(scan).ok());
  EXPECT_EQ(map->Statistics().scans, 1);
  // Observations handed in directly obey the same extent.
  Observations far(2);
  const double point[2] = {5e6, 0.0};
  far.AddPoint(point, 1.0);
  EXPECT_EQ(map->InsertObservations(far).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(ScanLimitsTest, TooManyBeamsOrCandidatesAreRefusedBeforeAnythingIsInserted) {
  auto map = DefaultMap();
  LaserScan many = OneBeam(1.0, 30.0);
  many.ranges.assign(100'000, 1.0);  // the 100,000-beam scan
  ExpectRefused(*map, many, "ranges has 100000 readings; at most 16384 (map.max_beams_per_scan)");
  // 16,384 beams of 99 m: 16,384 x 199 candidates, above 100,000.
  LaserScan long_beams = OneBeam(99.0, 3e38);
  long_beams.ranges.assign(16'384, 99.0);
  ExpectRefused(*map, long_beams, "map.max_candidates_per_scan");
  // 180 beams of 1000 m with range_max 3e38: no-return readings, absorbed without a candidate.
  LaserScan wide = OneBeam(1000.0, 3e38);
  wide.ranges.assign(180, 1000.0);
  wide.angle_increment = 2.0 * M_PI / 180.0;
  absl::StatusOr<InsertSummary> summary = map->Insert(wide);
  ASSERT_TRUE(summary.ok());
  EXPECT_EQ(summary->offers.offered, 0);
  EXPECT_EQ(map->Statistics().scans, 1);
  EXPECT_EQ(map->Statistics().submaps, 0);
}

TEST(ScanLimitsTest, TheCandidateBoundIsNeverBelowWhatInsertMakes) {
  std::mt19937 random(5);
  std::uniform_real_distribution<double> range(0.0, 120.0), angle(-M_PI, M_PI),
      position(-30.0, 30.0);
  for (FreeSpaceModel free_space : {FreeSpaceModel::kPoints, FreeSpaceModel::kSegments}) {
    for (double usable_range : {0.0, 40.0}) {
      OccupancyMapOptions options;
      options.free_space = free_space;
      options.sensor.usable_range = usable_range;
      options.sensor.beam_stride = usable_range > 0.0 ? 3 : 1;
      options.max_candidates_per_scan = 1'000'000;
      options.submap.kl_threshold = 1e9;  // keep nothing: the test counts offers only
      auto map = std::move(*OccupancyMap::Create(options));
      for (int trial = 0; trial < 20; ++trial) {
        LaserScan scan = OneBeam(1.0, 80.0);
        scan.pose = {position(random), position(random), angle(random)};
        scan.angle_min = -1.5;
        scan.angle_increment = 3.0 / 60;
        scan.ranges.resize(60);
        for (double& r : scan.ranges) r = range(random);
        scan.ranges[0] = std::numeric_limits<double>::quiet_NaN();
        // What CheckScan compares with the limit, against what Insert offers.
        OccupancyMapOptions tight = options;
        absl::StatusOr<InsertSummary> summary = map->Insert(scan);
        ASSERT_TRUE(summary.ok()) << summary.status();
        tight.max_candidates_per_scan = std::max(1, summary->offers.offered - 1);
        auto strict = std::move(*OccupancyMap::Create(tight));
        if (summary->offers.offered > 1) {
          EXPECT_FALSE(strict->CheckScan(scan).ok()) << "bound below " << summary->offers.offered;
        }
        tight.max_candidates_per_scan =
            6 * summary->offers.offered + 200;  // and not absurdly above
        EXPECT_TRUE(std::move(*OccupancyMap::Create(tight))->CheckScan(scan).ok());
      }
    }
  }
}

TEST(ScanLimitsTest, QueriesAnywhereAnswerThePriorWithoutOverflowingTheTileIndex) {
  auto map = DefaultMap();
  ASSERT_TRUE(map->Insert(OneBeam(3.0, 30.0)).ok());
  Eigen::Matrix2Xd points(2, 5);
  points << 1e300, -1e300, 1e12, 2e9, 3.0, 1e300, 0.0, -1e12, -2e9, 0.0;
  absl::StatusOr<OccupancyQueryResult> result = map->Query(points);
  ASSERT_TRUE(result.ok());
  const double prior = result->variance[0];
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(result->mean[i], 0.0) << i;
    EXPECT_EQ(result->variance[i], prior) << i;
  }
  EXPECT_GT(result->mean[4], 0.0);  // the hit at (3, 0)
}

TEST(ScanLimitsTest, LimitsAreValidatedAndKeptInSnapshots) {
  OccupancyMapOptions options;
  options.max_extent = 5000.0;
  options.max_beams_per_scan = 2048;
  options.max_candidates_per_scan = 4096;
  options.sensor.max_range = 40.0;
  auto map = std::move(*OccupancyMap::Create(options));
  ASSERT_TRUE(map->Insert(OneBeam(3.0, 30.0)).ok());
  auto loaded = OccupancyMap::DeserializeSnapshot(map->SerializeSnapshot());
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ((*loaded)->options().max_extent, 5000.0);
  EXPECT_EQ((*loaded)->options().max_beams_per_scan, 2048);
  EXPECT_EQ((*loaded)->options().max_candidates_per_scan, 4096);
  EXPECT_EQ((*loaded)->options().sensor.max_range, 40.0);

  for (auto broken :
       {+[](OccupancyMapOptions* o) { o->max_extent = 0.0; },
        +[](OccupancyMapOptions* o) { o->max_extent = 1e15; },  // tile indices overflow
        +[](OccupancyMapOptions* o) { o->max_beams_per_scan = 0; },
        +[](OccupancyMapOptions* o) { o->max_candidates_per_scan = 0; }}) {
    OccupancyMapOptions bad;
    broken(&bad);
    EXPECT_FALSE(bad.Validate().ok());
  }
}

TEST(ScanLimitsTest, ExtremeLogHyperparametersAreRefused) {
  // Found by the snapshot fuzzer: e^(+-50) lengths overflowed the tabulated line integrals.
  auto map = DefaultMap();
  ASSERT_TRUE(map->Insert(OneBeam(3.0, 30.0)).ok());
  MapHyperparameters h = map->hyperparameters();
  const MapHyperparameters before = h;
  for (double extreme : {50.0, -50.0}) {
    h.gp[0] = extreme;
    EXPECT_EQ(map->SetHyperparameters(h).code(), absl::StatusCode::kInvalidArgument);
    EXPECT_EQ(map->hyperparameters().gp, before.gp);
  }
  h.gp[0] = before.gp[0] + 0.1;
  EXPECT_TRUE(map->SetHyperparameters(h).ok());
}

}  // namespace
}  // namespace gpmap
