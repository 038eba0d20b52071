// Reading CARMEN laser logs (plain text or gzip): FLASER and ROBOTLASER1 records.
//
//   FLASER n r_1 .. r_n  x y theta  odom_x odom_y odom_theta  timestamp host logger_timestamp
//     180 degrees in front of the robot: beam i at theta - 90 deg + i * 180 / n deg when n is
//     even (180 or 360 beams), + i * 180 / (n - 1) deg when n is odd (181, 361: both ends).
//   ROBOTLASER1 type start_angle fov resolution max_range accuracy remission_mode
//     n r_1 .. r_n  m rem_1 .. rem_m  laser_x laser_y laser_theta  robot_x robot_y robot_theta
//     tv rv forward_safety side_safety turn_axis  timestamp host logger_timestamp
//
// The pose taken is the (corrected) laser pose. Other records (ODOM, NEFF, PARAM, ...) and
// comment lines starting with '#' are ignored. Readings at or above `no_return_range` (or a
// ROBOTLASER1 record's own maximum_range, if smaller) mean "no return": it becomes the scan's
// range_max. Errors: kNotFound for a missing file,
// kInvalidArgument "FILE:LINE: what" for a malformed record. Stateless; thread-safe.
#ifndef GPMAP_IO_CARMEN_LOG_H_
#define GPMAP_IO_CARMEN_LOG_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "gpmap/io/laser_scan.h"

namespace gpmap {

struct CarmenReadOptions {
  // The shared datasets use 81.83 (Intel) and 81.91 (FR079, CSAIL) for "no return"; their real
  // returns stay below 40 m.
  double no_return_range = 80.0;
  // FLASER records carry no minimum range.
  double range_min = 0.0;
  // Written into each scan's source_id; seq counts scans from 0.
  std::string source_id = "carmen";
};

absl::StatusOr<std::vector<LaserScan>> ReadCarmenLog(const std::string& path,
                                                     const CarmenReadOptions& options = {});

// Parses one record line; returns false in *is_scan for records that are not laser scans.
absl::Status ParseCarmenLine(const std::string& line, const CarmenReadOptions& options,
                             LaserScan* scan, bool* is_scan);

}  // namespace gpmap

#endif  // GPMAP_IO_CARMEN_LOG_H_
