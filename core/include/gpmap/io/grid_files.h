// The one writer of occupancy grids to files, for every tool that writes them (gpmap-replay
// from its own map, gpmapctl from the daemon's): by the path's extension a classified PNG
// (occupied red, free blue, unknown green; image.h) or a ROS map_server PGM with its YAML beside
// it (map_server_format.h), and a PNG of the latent variance.
//
// Thread-safety: stateless functions; files are written to a temporary name and renamed.
#ifndef GPMAP_IO_GRID_FILES_H_
#define GPMAP_IO_GRID_FILES_H_

#include <Eigen/Core>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace gpmap {

// A grid's values: cell (i, j) has its lower-left corner at (min_x + i resolution,
// min_y + j resolution); values are row-major with row j = 0 at min_y.
struct GridValues {
  int width = 0;
  int height = 0;
  double min_x = 0.0;
  double min_y = 0.0;
  double resolution = 0.1;
  Eigen::VectorXd probability;  // width * height
  Eigen::VectorXd variance;     // width * height, or empty when no variance is written
  // Classes of the picture and map_server's thresholds.
  double occupied_threshold = 0.7;
  double free_threshold = 0.3;
};

enum class GridFileFormat { kClassifiedPng, kMapServerPgm };

// ".png" or ".pgm". Errors: kInvalidArgument naming both for any other ending.
absl::StatusOr<GridFileFormat> GridFileFormatOf(const std::string& path);

// The probabilities as GridFileFormatOf(path) says; a PGM gets its YAML beside it (the same
// name ending in .yaml). Errors: kInvalidArgument for a bad path or grid, kInternal on I/O.
absl::Status WriteGridFile(const std::string& path, const GridValues& grid);

// The latent variance as a PNG, scaled to its maximum. Errors: kInvalidArgument if the grid
// has no variance; kInternal on I/O.
absl::Status WriteVariancePng(const std::string& path, const GridValues& grid);

}  // namespace gpmap

#endif  // GPMAP_IO_GRID_FILES_H_
