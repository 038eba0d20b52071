// LaserScan: one planar laser scan with the pose of the sensor that took it. The fields mirror
// ROS sensor_msgs/LaserScan (angle_min, angle_increment, range_min, range_max, ranges) plus the
// sensor pose in the map frame, a timestamp and the (source_id, seq) pair that makes re-sends
// idempotent in the service. Beam i points at pose.theta + angle_min + i * angle_increment.
// A plain value type.
#ifndef GPMAP_IO_LASER_SCAN_H_
#define GPMAP_IO_LASER_SCAN_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"

namespace gpmap {

struct Pose2 {
  double x = 0.0;
  double y = 0.0;
  double theta = 0.0;  // radians
};

struct LaserScan {
  Pose2 pose;                    // of the sensor, in the map frame
  double timestamp = 0.0;        // seconds
  double angle_min = 0.0;        // radians, relative to pose.theta
  double angle_increment = 0.0;  // radians
  double range_min = 0.0;        // metres; shorter readings are invalid
  double range_max = 0.0;        // metres; readings at or beyond it are "no return"
  std::vector<double> ranges;    // metres
  // Empty, or one class per beam: 0 = no label, 1..C what the beam hit (wall, person, ...).
  std::vector<int> beam_classes;
  std::string source_id;
  std::uint64_t seq = 0;

  // kInvalidArgument for a non-finite pose or angles, an empty scan, range_min < 0,
  // range_max <= range_min, a zero angle increment, a negative reading, or beam_classes
  // neither empty nor one per beam, or negative. NaN, infinite and
  // out-of-range readings are valid: the sensor model skips and counts them.
  absl::Status Validate() const;
};

// Rounds the scan's angles, range limits and readings to 32-bit floats, the precision of
// gpmap.v1.LaserScan, ROS and most laser drivers: a scan inserted after this is the scan gpmapd
// inserts after the wire. Each value goes through a volatile float, because GCC 12.2 at -O2
// (its SLP vectoriser) drops adjacent `x = static_cast<float>(x)` round trips altogether.
void RoundToWirePrecision(LaserScan* scan);

}  // namespace gpmap

#endif  // GPMAP_IO_LASER_SCAN_H_
