// Occupancy grids in the format of ROS map_server: an 8-bit PGM image plus a YAML file with
// the image name, resolution, origin and thresholds, loadable by map_server as it is.
//
// Pixel values follow map_server's convention (negate: 0): a cell with occupancy probability p
// is written as round(255 (1 - p)), so that map_server's p = (255 - value) / 255 recovers it;
// cells whose probability is NaN (never observed) are written as 205, map_server's "unknown".
// Files are written to a temporary name and renamed. Stateless; thread-safe.
#ifndef GPMAP_IO_MAP_SERVER_FORMAT_H_
#define GPMAP_IO_MAP_SERVER_FORMAT_H_

#include <Eigen/Core>
#include <string>

#include "absl/status/status.h"

namespace gpmap {

struct MapServerMetadata {
  double resolution = 0.05;  // metres per cell
  double origin_x = 0.0;     // map-frame position of the lower-left cell's corner
  double origin_y = 0.0;
  double occupied_threshold = 0.65;
  double free_threshold = 0.196;
};

// `probability(x, y)` with y growing upwards (map convention); the image's top row is the
// highest y. Writes `pgm_path` and `yaml_path` (the YAML names the PGM by its file name).
// Errors: kInvalidArgument for an empty grid or bad metadata, kInternal on I/O failure.
absl::Status WriteMapServerFiles(const Eigen::MatrixXd& probability,
                                 const MapServerMetadata& metadata, const std::string& pgm_path,
                                 const std::string& yaml_path);

}  // namespace gpmap

#endif  // GPMAP_IO_MAP_SERVER_FORMAT_H_
