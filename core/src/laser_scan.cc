#include "gpmap/laser_scan.h"

#include <cmath>

namespace gpmap {

absl::Status LaserScan::Validate() const {
  if (!std::isfinite(pose.x) || !std::isfinite(pose.y) || !std::isfinite(pose.theta)) {
    return absl::InvalidArgumentError("scan pose must be finite");
  }
  if (ranges.empty()) return absl::InvalidArgumentError("scan has no ranges");
  if (!std::isfinite(angle_min) || !std::isfinite(angle_increment) || angle_increment == 0.0) {
    return absl::InvalidArgumentError("angle_min must be finite and angle_increment finite and non-zero");
  }
  if (!std::isfinite(range_min) || range_min < 0.0) {
    return absl::InvalidArgumentError("range_min must be finite and >= 0");
  }
  if (!(range_max > range_min)) return absl::InvalidArgumentError("range_max must exceed range_min");
  return absl::OkStatus();
}

}  // namespace gpmap
