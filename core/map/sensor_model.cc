#include "gpmap/map/sensor_model.h"

#include <algorithm>
#include <cassert>
#include <cmath>

namespace gpmap {

absl::Status SensorModelOptions::Validate() const {
  if (!(free_end_margin >= 0.0) || !std::isfinite(free_end_margin)) {
    return absl::InvalidArgumentError("free_end_margin must be finite and >= 0");
  }
  if (!(usable_range >= 0.0) || !std::isfinite(usable_range)) {
    return absl::InvalidArgumentError("usable_range must be finite and >= 0");
  }
  if (!(max_range > 0.0) || !std::isfinite(max_range)) {
    return absl::InvalidArgumentError("max_range must be positive and finite");
  }
  if (usable_range > max_range) {
    return absl::InvalidArgumentError("usable_range must not exceed max_range");
  }
  if (beam_stride < 1) return absl::InvalidArgumentError("beam_stride must be >= 1");
  if (!(min_travel >= 0.0) || !std::isfinite(min_travel)) {
    return absl::InvalidArgumentError("min_travel must be finite and >= 0");
  }
  return absl::OkStatus();
}

double SensorModelOptions::RangeLimit(const LaserScan& scan) const {
  return std::min(scan.range_max, max_range);
}

SensorModel::SensorModel(SensorModelOptions options) : options_(options) {
  assert(options_.Validate().ok());
}

absl::StatusOr<ScanObservations> SensorModel::Convert(const LaserScan& scan) {
  if (absl::Status status = scan.Validate(); !status.ok()) return status;
  return ConvertValid(scan);
}

absl::StatusOr<ScanObservations> SensorModel::ConvertValid(const LaserScan& scan) {
  ScanObservations result;
  if (options_.min_travel > 0.0 && last_used_pose_) {
    const double travel =
        std::hypot(scan.pose.x - last_used_pose_->x, scan.pose.y - last_used_pose_->y);
    if (travel < options_.min_travel) {
      result.gated = true;
      return result;
    }
  }
  last_used_pose_ = scan.pose;
  const double origin[2] = {scan.pose.x, scan.pose.y};
  const int n = static_cast<int>(scan.ranges.size());
  const double range_limit = options_.RangeLimit(scan);
  for (int i = 0; i < n; ++i) {
    if (i % options_.beam_stride != 0) {
      ++result.skipped_by_stride;
      continue;
    }
    const double range = scan.ranges[i];
    if (!std::isfinite(range) || range < scan.range_min) {
      ++result.invalid;
      continue;
    }
    const double angle = scan.pose.theta + scan.angle_min + i * scan.angle_increment;
    const double c = std::cos(angle), s = std::sin(angle);
    if (range >= range_limit) {
      ++result.no_return;
      if (options_.usable_range > 0.0) {
        const double reach = std::min(options_.usable_range, range_limit);
        const double end[2] = {origin[0] + reach * c, origin[1] + reach * s};
        result.observations.AddSegment(origin, end, -1.0);
        ++result.beams_used;
      }
      continue;
    }
    const double free_length = range - options_.free_end_margin;
    if (free_length > 0.0) {
      const double end[2] = {origin[0] + free_length * c, origin[1] + free_length * s};
      result.observations.AddSegment(origin, end, -1.0);
    }
    const double hit[2] = {origin[0] + range * c, origin[1] + range * s};
    result.observations.AddPoint(hit, 1.0);
    if (!scan.beam_classes.empty() && scan.beam_classes[i] > 0) {
      result.labelled_hit_xy.insert(result.labelled_hit_xy.end(), {hit[0], hit[1]});
      result.labelled_hit_classes.push_back(scan.beam_classes[i] - 1);
    }
    ++result.hits;
    ++result.beams_used;
  }
  return result;
}

}  // namespace gpmap
