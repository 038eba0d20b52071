// SensorModel: turns laser scans into GP observations (thesis section 4.2).
//
// Every valid beam with a return at range r gives a free-space segment from the sensor to
// r - free_end_margin with target -1 (its mean occupancy along the segment; see observation.h)
// and a hit point at r with target +1. A reading at or beyond RangeLimit() — the smaller of the
// scan's range_max and the sensor's physical max_range, so that a scan claiming a range_max of
// 3e38 cannot make a 1e9 m free ray — is "no return": with usable_range > 0 it gives a free
// segment up to min(usable_range, RangeLimit()) and no hit, otherwise it is dropped. NaN, infinite
// and below-range_min readings are skipped and counted. Beam stride and the thesis's movement
// gating (use a scan only after the sensor moved min_travel metres since the last used scan) are
// options, off by default: every beam is used. Hits of beams with a class label are also
// returned as labelled points (for the map's class layer), under the same stride and gating.
//
// Not thread-safe: the gating state changes with each scan. One SensorModel per stream.
#ifndef GPMAP_MAP_SENSOR_MODEL_H_
#define GPMAP_MAP_SENSOR_MODEL_H_

#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "gpmap/gp/observation.h"
#include "gpmap/io/laser_scan.h"

namespace gpmap {

struct SensorModelOptions {
  double free_end_margin = 0.1;  // metres short of the return where free space ends
  double usable_range = 0.0;     // 0: drop no-return readings; > 0: free space up to it
  // Metres: the longest reading a laser scanner of the map can return (indoor scanners reach
  // 10-30 m, outdoor ones such as the SICK LMS5xx or a Velodyne 80-100 m). Longer readings, and
  // readings at or above a scan's own range_max, are no-return readings. At least usable_range.
  double max_range = 100.0;
  int beam_stride = 1;      // use every beam_stride-th beam
  double min_travel = 0.0;  // 0: use every scan

  absl::Status Validate() const;
  // Readings at or above this are "no return": min(scan.range_max, max_range).
  double RangeLimit(const LaserScan& scan) const;
};

struct ScanObservations {
  Observations observations{2};
  int beams_used = 0;  // beams that produced observations
  int hits = 0;        // beams with a return
  int no_return = 0;   // beams at or beyond range_max (turned into free space or dropped)
  int invalid = 0;     // NaN, infinite or below range_min
  int skipped_by_stride = 0;
  bool gated = false;  // the whole scan was skipped by movement gating
  // Hits of beams with a class label (LaserScan::beam_classes), where the beam ended: x, y of
  // each (2 x n, column-major) and its class, 0-based (the scan's class - 1).
  std::vector<double> labelled_hit_xy;
  std::vector<int> labelled_hit_classes;
};

class SensorModel {
 public:
  // Options must validate (checked).
  explicit SensorModel(SensorModelOptions options = {});

  // Errors: kInvalidArgument from LaserScan::Validate(); nothing is counted then.
  absl::StatusOr<ScanObservations> Convert(const LaserScan& scan);
  // Convert() of a scan the caller has validated (OccupancyMap checks every scan once, where
  // it comes in); an invalid one is a programmer error. Always OK; a StatusOr for symmetry.
  absl::StatusOr<ScanObservations> ConvertValid(const LaserScan& scan);

  const SensorModelOptions& options() const { return options_; }

 private:
  SensorModelOptions options_;
  std::optional<Pose2> last_used_pose_;
};

}  // namespace gpmap

#endif  // GPMAP_MAP_SENSOR_MODEL_H_
