#include "gpmap/io/laser_scan.h"

#include <cmath>
#include <string>

namespace gpmap {

absl::Status LaserScan::Validate() const {
  if (!std::isfinite(pose.x) || !std::isfinite(pose.y) || !std::isfinite(pose.theta)) {
    return absl::InvalidArgumentError("scan pose must be finite");
  }
  if (ranges.empty()) return absl::InvalidArgumentError("scan has no ranges");
  if (!std::isfinite(angle_min) || !std::isfinite(angle_increment) || angle_increment == 0.0) {
    return absl::InvalidArgumentError(
        "angle_min must be finite and angle_increment finite and non-zero");
  }
  if (!std::isfinite(range_min) || range_min < 0.0) {
    return absl::InvalidArgumentError("range_min must be finite and >= 0");
  }
  if (!(range_max > range_min))
    return absl::InvalidArgumentError("range_max must exceed range_min");
  for (size_t i = 0; i < ranges.size(); ++i) {
    // NaN and infinities are "no reading" (ROS's convention) and are skipped; a negative
    // distance is a broken driver.
    if (ranges[i] < 0.0) {
      return absl::InvalidArgumentError("range " + std::to_string(i) + " is negative (" +
                                        std::to_string(ranges[i]) + ")");
    }
  }
  if (!beam_classes.empty() && beam_classes.size() != ranges.size()) {
    return absl::InvalidArgumentError("beam_classes has " + std::to_string(beam_classes.size()) +
                                      " entries for " + std::to_string(ranges.size()) + " ranges");
  }
  for (int c : beam_classes) {
    if (c < 0) return absl::InvalidArgumentError("beam classes must be >= 0 (0: no label)");
  }
  return absl::OkStatus();
}

namespace {

double ThroughFloat(double value) {
  volatile float rounded = static_cast<float>(value);
  return rounded;
}

}  // namespace

void RoundToWirePrecision(LaserScan* scan) {
  scan->angle_min = ThroughFloat(scan->angle_min);
  scan->angle_increment = ThroughFloat(scan->angle_increment);
  scan->range_min = ThroughFloat(scan->range_min);
  scan->range_max = ThroughFloat(scan->range_max);
  for (double& range : scan->ranges) range = ThroughFloat(range);
}

}  // namespace gpmap
