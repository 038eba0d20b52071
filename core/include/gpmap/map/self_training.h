// SelfTrainingSchedule: when a map learns its hyperparameters without being asked. The table
// 5.1 defaults of the thesis fit one building; a map in another building needs its own, so
// gpmapd and gpmap-replay train by default:
//
//   first      once the training data (the reservoir's scans, OccupancyMap::
//              TrainableObservations()) hold first_observations observations in tiles with both
//              labels — decided by the data, so that a short log trains too
//   then       whenever the scans inserted have grown by `growth` since the previous training,
//              as the map grows into new kinds of space
//
// The decision depends only on the scans inserted, so a replay of the same log trains at the
// same scans and builds the same map.
//
// Thread-safety: none; one owner asks Due() and records Started() (gpmap-replay's loop,
// gpmapd's housekeeping thread).
#ifndef GPMAP_MAP_SELF_TRAINING_H_
#define GPMAP_MAP_SELF_TRAINING_H_

#include <cstdint>

#include "absl/status/status.h"
#include "gpmap/map/occupancy_map.h"

namespace gpmap {

struct SelfTrainingOptions {
  bool enabled = true;
  int first_observations = 1500;
  double growth = 4.0;  // > 1
  // Before the first training, the data are counted every this many scans (a pass over the
  // training reservoir); afterwards only the scan count is compared.
  int check_every_scans = 10;

  absl::Status Validate() const;
};

class SelfTrainingSchedule {
 public:
  // `trained_at_scans`: the scan count of the last training (0: never trained), e.g. restored
  // after a restart.
  explicit SelfTrainingSchedule(SelfTrainingOptions options, std::int64_t trained_at_scans = 0)
      : options_(options), trained_at_scans_(trained_at_scans) {}

  // Whether `map`, with `scans` inserted, is due a training with `training`'s sampling.
  bool Due(const OccupancyMap& map, const TrainingOptions& training, std::int64_t scans);
  // Records a training started after `scans` scans.
  void Started(std::int64_t scans) { trained_at_scans_ = scans; }

  std::int64_t trained_at_scans() const { return trained_at_scans_; }
  const SelfTrainingOptions& options() const { return options_; }

 private:
  SelfTrainingOptions options_;
  std::int64_t trained_at_scans_;
  std::int64_t last_check_ = -1;  // scan count of the last count of the data
};

}  // namespace gpmap

#endif  // GPMAP_MAP_SELF_TRAINING_H_
