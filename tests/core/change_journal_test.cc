// The map's change journal (OccupancyMap::version, ChangesSince, WaitForChange): after an
// insertion, every cell whose answer changed lies in a reported region (checked against a
// brute-force before/after grid), the regions stay local, a calibration changes p and not
// mean or variance, new hyperparameters and a reset change everything, and a journal that no
// longer reaches a version says so.
#include "change_journal.h"

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <thread>

#include "gpmap/map/occupancy_map.h"
#include "gpmap/sim/simulator.h"

namespace gpmap {
namespace {

std::vector<LaserScan> RoomScans(int poses) {
  SimulatedLaser laser;
  laser.beams = 60;
  return SimulateScans(SimulatedWorld::ThesisRoom(), ThesisTrajectory(poses), laser, 5);
}

// A short scan from another robot looking at a wall 1.5 m ahead of (2, 2): it touches few leaves.
LaserScan LocalScan() {
  LaserScan scan;
  scan.pose = {2.0, 2.0, 0.0};
  scan.angle_min = -0.2;
  scan.angle_increment = 0.02;
  scan.range_min = 0.05;
  scan.range_max = 3.0;
  scan.ranges.assign(21, 1.5);
  scan.source_id = "other";
  return scan;
}

bool Inside(const MapChanges& changes, double x, double y) {
  for (const MapRegion& r : changes.regions) {
    if (x >= r.min_x && x <= r.max_x && y >= r.min_y && y <= r.max_y) return true;
  }
  return false;
}

std::unique_ptr<OccupancyMap> MakeMap(bool held_out_calibration) {
  OccupancyMapOptions options;
  options.held_out_calibration.enabled = held_out_calibration;
  options.submap.max_observations = 60;  // leaves split as the scans arrive
  auto map = OccupancyMap::Create(options);
  EXPECT_TRUE(map.ok());
  return std::move(*map);
}

TEST(ChangeJournalTest, AnswersChangeOnlyInsideTheReportedRegions) {
  std::unique_ptr<OccupancyMap> map = MakeMap(/*held_out_calibration=*/false);
  EXPECT_EQ(map->version(), 0u);
  for (const LaserScan& scan : RoomScans(30)) ASSERT_TRUE(map->Insert(scan).ok());
  const std::uint64_t before_version = map->version();
  EXPECT_GT(before_version, 0u);
  const GridSpec grid = GridSpec::Covering(-1.0, -1.0, 11.0, 11.0, 0.1);
  absl::StatusOr<OccupancyQueryResult> before = map->QueryGrid(grid);
  ASSERT_TRUE(before.ok());

  absl::StatusOr<InsertSummary> inserted = map->Insert(LocalScan());
  ASSERT_TRUE(inserted.ok());
  ASSERT_GT(inserted->offers.kept, 0);
  const MapChanges changes = map->ChangesSince(before_version);
  EXPECT_EQ(changes.version, map->version());
  EXPECT_GT(changes.version, before_version);
  EXPECT_FALSE(changes.everything);
  EXPECT_FALSE(changes.calibration);
  ASSERT_FALSE(changes.regions.empty());

  absl::StatusOr<OccupancyQueryResult> after = map->QueryGrid(grid);
  ASSERT_TRUE(after.ok());
  int changed = 0, changed_outside = 0, cells_inside = 0;
  for (int j = 0; j < grid.height; ++j) {
    for (int i = 0; i < grid.width; ++i) {
      const int c = i + j * grid.width;
      const double x = grid.min_x + (i + 0.5) * grid.resolution;
      const double y = grid.min_y + (j + 0.5) * grid.resolution;
      const bool inside = Inside(changes, x, y);
      cells_inside += inside;
      const bool differs = after->mean[c] != before->mean[c] ||
                           after->variance[c] != before->variance[c] ||
                           after->probability[c] != before->probability[c];
      changed += differs;
      if (differs && !inside) ++changed_outside;
    }
  }
  EXPECT_GT(changed, 100);
  EXPECT_EQ(changed_outside, 0);
  // Local: the scan looked 1.5 m ahead, so far less than the room is reported.
  EXPECT_LT(cells_inside, grid.cells() / 4);
  EXPECT_GE(cells_inside, changed);

  // Nothing after the newest version.
  const MapChanges none = map->ChangesSince(changes.version);
  EXPECT_FALSE(none.everything || none.calibration);
  EXPECT_TRUE(none.regions.empty());
  EXPECT_EQ(none.version, changes.version);
}

TEST(ChangeJournalTest, CalibrationHyperparametersAndResetAreReportedAsSuch) {
  std::unique_ptr<OccupancyMap> map = MakeMap(/*held_out_calibration=*/false);
  for (const LaserScan& scan : RoomScans(10)) ASSERT_TRUE(map->Insert(scan).ok());
  const GridSpec grid = GridSpec::Covering(0.0, 0.0, 10.0, 10.0, 0.25);
  absl::StatusOr<OccupancyQueryResult> before = map->QueryGrid(grid);
  ASSERT_TRUE(before.ok());

  // alpha and beta only: p moves everywhere, the latent field nowhere.
  std::uint64_t version = map->version();
  MapHyperparameters hyperparameters = map->hyperparameters();
  hyperparameters.calibration.alpha *= 2.0;
  ASSERT_TRUE(map->SetHyperparameters(hyperparameters).ok());
  MapChanges changes = map->ChangesSince(version);
  EXPECT_EQ(changes.version, version + 1);
  EXPECT_TRUE(changes.calibration);
  EXPECT_FALSE(changes.everything);
  EXPECT_TRUE(changes.regions.empty());
  absl::StatusOr<OccupancyQueryResult> after = map->QueryGrid(grid);
  ASSERT_TRUE(after.ok());
  EXPECT_EQ(after->mean, before->mean);
  EXPECT_EQ(after->variance, before->variance);
  EXPECT_NE(after->probability, before->probability);

  // A new kernel: everything.
  version = map->version();
  hyperparameters.gp[0] += 0.1;
  ASSERT_TRUE(map->SetHyperparameters(hyperparameters).ok());
  changes = map->ChangesSince(version);
  EXPECT_TRUE(changes.everything);
  EXPECT_TRUE(changes.regions.empty());
  // ... and so for any version before it.
  EXPECT_TRUE(map->ChangesSince(0).everything);

  version = map->version();
  map->Reset();
  EXPECT_TRUE(map->ChangesSince(version).everything);
  EXPECT_GT(map->version(), version);
  // A version this map never had (a client of an earlier process, say).
  EXPECT_TRUE(map->ChangesSince(map->version() + 5).everything);
}

TEST(ChangeJournalTest, TheHeldOutCalibrationsRefitsAreJournalled) {
  std::unique_ptr<OccupancyMap> map = MakeMap(/*held_out_calibration=*/true);
  const std::vector<LaserScan> scans = RoomScans(60);
  const int refit = OccupancyMapOptions().held_out_calibration.refit_every_scans;
  ASSERT_LT(refit, static_cast<int>(scans.size()));
  std::uint64_t version = 0;
  for (int s = 0; s < refit - 1; ++s) ASSERT_TRUE(map->Insert(scans[s]).ok());
  version = map->version();
  const ProbitCalibration calibration = map->hyperparameters().calibration;
  ASSERT_TRUE(map->Insert(scans[refit - 1]).ok());  // the refit's scan
  ASSERT_NE(map->hyperparameters().calibration.alpha, calibration.alpha);
  const MapChanges changes = map->ChangesSince(version);
  EXPECT_TRUE(changes.calibration);
  EXPECT_FALSE(changes.everything);
}

TEST(ChangeJournalTest, WaitForChangeWakesOnAnInsertion) {
  std::unique_ptr<OccupancyMap> map = MakeMap(/*held_out_calibration=*/false);
  const std::uint64_t start = map->version();
  // Nothing changes: it returns the same version once the timeout passed.
  EXPECT_EQ(map->WaitForChange(start, 0.01), start);
  std::atomic<std::uint64_t> seen{0};
  std::thread waiter([&] { seen = map->WaitForChange(start, 60.0); });
  ASSERT_TRUE(map->Insert(LocalScan()).ok());
  waiter.join();
  EXPECT_GT(seen.load(), start);
}

TEST(ChangeJournalTest, AJournalThatNoLongerReachesAVersionAnswersEverything) {
  map_internal::ChangeJournal journal(3);
  for (int i = 0; i < 5; ++i) journal.RecordLeaves({{0, i, 0}});
  journal.RecordLeaves({});  // not a change
  EXPECT_EQ(journal.version(), 5u);
  EXPECT_TRUE(journal.ChangesSince(1).everything);  // versions 3..5 are kept; 2 is not
  const map_internal::ChangeJournal::Since kept = journal.ChangesSince(2);
  EXPECT_FALSE(kept.everything);
  EXPECT_EQ(kept.leaves.size(), 3u);
  EXPECT_EQ(kept.leaves.begin()->x, 2);
  EXPECT_EQ(journal.ChangesSince(4).leaves.size(), 1u);
}

}  // namespace
}  // namespace gpmap
