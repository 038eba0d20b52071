#include "gpmap/map/self_training.h"

#include <cmath>

namespace gpmap {

absl::Status SelfTrainingOptions::Validate() const {
  if (first_observations < 2) {
    return absl::InvalidArgumentError("self_training.first_observations must be >= 2");
  }
  if (!(growth > 1.0) || !std::isfinite(growth)) {
    return absl::InvalidArgumentError("self_training.growth must be a finite number above 1");
  }
  if (check_every_scans < 1) {
    return absl::InvalidArgumentError("self_training.check_every_scans must be >= 1");
  }
  return absl::OkStatus();
}

bool SelfTrainingSchedule::Due(const OccupancyMap& map, const TrainingOptions& training,
                               std::int64_t scans) {
  if (!options_.enabled || scans <= 0) return false;
  if (trained_at_scans_ > 0) {
    return static_cast<double>(scans) >= options_.growth * static_cast<double>(trained_at_scans_);
  }
  if (last_check_ >= 0 && scans - last_check_ < options_.check_every_scans) return false;
  last_check_ = scans;
  return map.TrainableObservations(training) >= options_.first_observations;
}

}  // namespace gpmap
