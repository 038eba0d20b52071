// The self-training schedule: the first training exactly when the data first hold
// first_observations usable observations (counted as Train() samples them), the next ones
// exactly when the scans have grown by `growth`, nothing when disabled, and the same decisions
// for the same scans.
#include "gpmap/map/self_training.h"

#include <gtest/gtest.h>

#include <cmath>

#include "gpmap/sim/simulator.h"

namespace gpmap {
namespace {

std::vector<LaserScan> RoomScans(int poses) {
  SimulatedLaser laser;
  laser.beams = 90;
  return SimulateScans(SimulatedWorld::ThesisRoom(), ThesisTrajectory(poses), laser, 3);
}

TEST(SelfTrainingTest, FirstWhenTheDataAllowThenAsTheScansGrow) {
  const std::vector<LaserScan> scans = RoomScans(120);
  auto map = OccupancyMap::Create({});
  ASSERT_TRUE(map.ok());
  SelfTrainingOptions options;
  options.first_observations = 800;
  options.growth = 3.0;
  options.check_every_scans = 1;
  SelfTrainingSchedule schedule(options);
  const TrainingOptions training;
  std::vector<std::int64_t> due;
  int previous_usable = 0;
  for (size_t s = 0; s < scans.size(); ++s) {
    ASSERT_TRUE((*map)->Insert(scans[s]).ok());
    const std::int64_t count = static_cast<std::int64_t>(s + 1);
    const int usable = (*map)->TrainableObservations(training);
    if (schedule.Due(**map, training, count)) {
      if (due.empty()) {
        // The first scan at which the data reach the threshold.
        EXPECT_GE(usable, options.first_observations);
        EXPECT_LT(previous_usable, options.first_observations);
      } else {
        EXPECT_EQ(count, static_cast<std::int64_t>(std::ceil(options.growth * due.back())));
      }
      schedule.Started(count);
      due.push_back(count);
    }
    previous_usable = usable;
  }
  ASSERT_GE(due.size(), 2u) << "the room should train at least twice in 120 scans";

  SelfTrainingOptions off = options;
  off.enabled = false;
  SelfTrainingSchedule disabled(off);
  EXPECT_FALSE(disabled.Due(**map, training, 1000));
  // Restored after a restart: the next training waits for the growth.
  SelfTrainingSchedule restored(options, 100);
  EXPECT_FALSE(restored.Due(**map, training, 299));
  EXPECT_TRUE(restored.Due(**map, training, 300));
}

TEST(SelfTrainingTest, TrainableObservationsCountWhatTrainSamples) {
  const std::vector<LaserScan> scans = RoomScans(30);
  auto map = OccupancyMap::Create({});
  ASSERT_TRUE(map.ok());
  TrainingOptions training;
  EXPECT_EQ((*map)->TrainableObservations(training), 0);
  for (const LaserScan& scan : scans) ASSERT_TRUE((*map)->Insert(scan).ok());
  const int usable = (*map)->TrainableObservations(training);
  ASSERT_GT(usable, 0);
  EXPECT_LE(usable, training.sample_size);
  absl::StatusOr<TrainingSummary> summary = (*map)->Train(training);
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_EQ(summary->sampled_observations, usable);
  // At most max_per_submap from each tile: the count follows Train()'s sample again.
  training.max_per_submap = 10;
  const int capped = (*map)->TrainableObservations(training);
  EXPECT_LT(capped, usable);
  absl::StatusOr<TrainingSummary> capped_summary = (*map)->Train(training);
  ASSERT_TRUE(capped_summary.ok()) << capped_summary.status();
  EXPECT_EQ(capped_summary->sampled_observations, capped);
}

TEST(SelfTrainingTest, OptionsAreValidated) {
  EXPECT_TRUE(SelfTrainingOptions{}.Validate().ok());
  SelfTrainingOptions options;
  options.growth = 1.0;
  EXPECT_NE(options.Validate().message().find("growth"), std::string::npos);
  options = {};
  options.first_observations = 1;
  EXPECT_NE(options.Validate().message().find("first_observations"), std::string::npos);
}

}  // namespace
}  // namespace gpmap
