// Map snapshots: save -> load -> save is the same bytes, the loaded map answers as the original
// and goes on as it would have; corrupt, truncated or future snapshots are refused by name.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <fstream>

#include "gpmap/map/occupancy_map.h"
#include "gpmap/sim/simulator.h"

namespace gpmap {
namespace {

std::vector<LaserScan> Scans(int poses, std::uint64_t seed) {
  SimulatedLaser laser;
  laser.beams = 45;
  return SimulateScans(SimulatedWorld::ThesisRoom(), ThesisTrajectory(poses), laser, seed);
}

std::unique_ptr<OccupancyMap> BuiltMap() {
  OccupancyMapOptions options;
  options.submap.max_observations = 60;   // force quadtree splits
  options.training_reservoir_scans = 10;  // and reservoir replacements
  auto map = OccupancyMap::Create(options);
  EXPECT_TRUE(map.ok());
  for (const LaserScan& scan : Scans(40, 3)) EXPECT_TRUE((*map)->Insert(scan).ok());
  MapHyperparameters h = (*map)->hyperparameters();
  h.gp[1] = std::log(0.4);
  h.calibration = {3.0, -0.3};
  EXPECT_TRUE((*map)->SetHyperparameters(h).ok());
  return std::move(*map);
}

TEST(MapSnapshotTest, RoundTripsBitForBitAndAnswersTheSame) {
  auto map = BuiltMap();
  bool has_split = false;
  for (const SubmapInfo& info : map->Submaps()) has_split |= info.level > 0;
  ASSERT_TRUE(has_split);
  const std::string bytes = map->SerializeSnapshot();
  auto loaded = OccupancyMap::DeserializeSnapshot(bytes);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ((*loaded)->SerializeSnapshot(), bytes);
  EXPECT_EQ((*loaded)->hyperparameters().gp, map->hyperparameters().gp);
  EXPECT_EQ((*loaded)->hyperparameters().calibration.beta, -0.3);
  const MapStatistics a = map->Statistics(), b = (*loaded)->Statistics();
  EXPECT_EQ(a.scans, b.scans);
  EXPECT_EQ(a.observations, b.observations);
  EXPECT_EQ(a.submaps, b.submaps);
  EXPECT_EQ(a.candidates, b.candidates);
  const GridSpec grid = GridSpec::Covering(-0.5, -0.5, 10.5, 10.5, 0.2);
  auto before = map->QueryGrid(grid);
  auto after = (*loaded)->QueryGrid(grid);
  ASSERT_TRUE(before.ok() && after.ok());
  // The factors are recomputed from scratch instead of grown one row at a time.
  EXPECT_LT((before->mean - after->mean).cwiseAbs().maxCoeff(), 1e-8);
  EXPECT_LT((before->variance - after->variance).cwiseAbs().maxCoeff(), 1e-8);
  // Both go on the same way.
  for (const LaserScan& scan : Scans(12, 4)) {
    auto x = map->Insert(scan);
    auto y = (*loaded)->Insert(scan);
    ASSERT_TRUE(x.ok() && y.ok());
    EXPECT_EQ(x->offers.kept, y->offers.kept);
  }
}

TEST(MapSnapshotTest, RefusesDamagedSnapshotsByName) {
  const std::string bytes = BuiltMap()->SerializeSnapshot();
  std::string flipped = bytes;
  flipped[bytes.size() / 2] ^= 0x20;
  EXPECT_EQ(OccupancyMap::DeserializeSnapshot(flipped).status().code(),
            absl::StatusCode::kDataLoss);
  EXPECT_EQ(OccupancyMap::DeserializeSnapshot(bytes.substr(0, bytes.size() - 9)).status().code(),
            absl::StatusCode::kDataLoss);
  EXPECT_EQ(OccupancyMap::DeserializeSnapshot("not a snapshot").status().code(),
            absl::StatusCode::kDataLoss);
  std::string future = bytes;
  future[8] = 99;  // version
  const absl::Status status = OccupancyMap::DeserializeSnapshot(future).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kUnimplemented);
  EXPECT_NE(status.message().find("version 99"), std::string::npos) << status;
}

// The held-out calibration's records are in the snapshot: a map restored mid-stream (as gpmapd
// after a crash) refits alpha and beta to the last bit as the map that never stopped.
TEST(MapSnapshotTest, AMapRestoredMidStreamCalibratesAsTheOneThatNeverStopped) {
  OccupancyMapOptions options;
  options.held_out_calibration.beam_stride = 1;
  options.held_out_calibration.capacity = 2000;  // the ring wraps
  options.held_out_calibration.refit_every_scans = 4;
  const std::vector<LaserScan> scans = Scans(60, 5);
  auto whole = OccupancyMap::Create(options);
  auto first = OccupancyMap::Create(options);
  ASSERT_TRUE(whole.ok() && first.ok());
  for (const LaserScan& scan : scans) ASSERT_TRUE((*whole)->Insert(scan).ok());
  for (int i = 0; i < 23; ++i) ASSERT_TRUE((*first)->Insert(scans[i]).ok());
  auto restored = OccupancyMap::DeserializeSnapshot((*first)->SerializeSnapshot());
  ASSERT_TRUE(restored.ok()) << restored.status();
  EXPECT_EQ((*restored)->Statistics().held_out_records, (*first)->Statistics().held_out_records);
  for (size_t i = 23; i < scans.size(); ++i) ASSERT_TRUE((*restored)->Insert(scans[i]).ok());
  const ProbitCalibration a = (*whole)->hyperparameters().calibration;
  const ProbitCalibration b = (*restored)->hyperparameters().calibration;
  EXPECT_NE(a.alpha, options.calibration.alpha);  // it was refitted
  // The restored submaps are factorised from scratch, so their predictions, and the records
  // made after the restore, differ by rounding; the fit is polished to its optimum, so alpha
  // and beta differ by about 1e-9 (without the polish by 1e-5).
  EXPECT_NEAR(a.alpha, b.alpha, 1e-8);
  EXPECT_NEAR(a.beta, b.beta, 1e-8);
  EXPECT_EQ((*whole)->Statistics().held_out_records, 2000);
  EXPECT_NEAR((*whole)->Statistics().held_out_log_loss, (*restored)->Statistics().held_out_log_loss,
              1e-12);
}

TEST(MapSnapshotTest, SavesAtomicallyAndLoadsFromFiles) {
  const std::filesystem::path directory = std::filesystem::temp_directory_path() /
                                          ("gpmap_snapshot_test_" + std::to_string(::getpid()));
  std::filesystem::create_directories(directory);
  auto map = BuiltMap();
  const std::string path = (directory / "map.gpmap").string();
  ASSERT_TRUE(map->SaveSnapshot(path).ok());
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
  auto loaded = OccupancyMap::LoadSnapshot(path);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ((*loaded)->SerializeSnapshot(), map->SerializeSnapshot());
  const absl::Status missing = OccupancyMap::LoadSnapshot((directory / "nope").string()).status();
  EXPECT_EQ(missing.code(), absl::StatusCode::kNotFound);
  EXPECT_NE(missing.message().find("nope"), std::string::npos);
  const absl::Status unwritable = map->SaveSnapshot((directory / "no/such/dir/map").string());
  EXPECT_EQ(unwritable.code(), absl::StatusCode::kInternal);
  EXPECT_NE(unwritable.message().find("no/such/dir"), std::string::npos) << unwritable;
  // A damaged file names itself.
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out << "GPMAPSNP garbage";
  }
  const absl::Status damaged = OccupancyMap::LoadSnapshot(path).status();
  EXPECT_EQ(damaged.code(), absl::StatusCode::kDataLoss);
  EXPECT_NE(damaged.message().find(path), std::string::npos);
  std::filesystem::remove_all(directory);
}

}  // namespace
}  // namespace gpmap
