#include "gpmap/io/grid_files.h"

#include "gpmap/io/image.h"
#include "gpmap/io/map_server_format.h"

namespace gpmap {
namespace {

bool EndsWith(const std::string& text, const std::string& ending) {
  return text.size() > ending.size() &&
         text.compare(text.size() - ending.size(), ending.size(), ending) == 0;
}

// Column x, row y of the picture functions' (width x height) matrices.
Eigen::MatrixXd AsImageMatrix(const Eigen::VectorXd& row_major, int width, int height) {
  return Eigen::Map<const Eigen::MatrixXd>(row_major.data(), width, height);
}

absl::Status CheckSize(const GridValues& grid, const Eigen::VectorXd& values, const char* what) {
  if (grid.width < 1 || grid.height < 1 ||
      values.size() != static_cast<Eigen::Index>(grid.width) * grid.height) {
    return absl::InvalidArgumentError(std::string("the grid's ") + what + " has " +
                                      std::to_string(values.size()) + " values for " +
                                      std::to_string(grid.width) + " x " +
                                      std::to_string(grid.height) + " cells");
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<GridFileFormat> GridFileFormatOf(const std::string& path) {
  if (EndsWith(path, ".png")) return GridFileFormat::kClassifiedPng;
  if (EndsWith(path, ".pgm")) return GridFileFormat::kMapServerPgm;
  return absl::InvalidArgumentError("a grid file must end in .png or .pgm: " + path);
}

absl::Status WriteGridFile(const std::string& path, const GridValues& grid) {
  absl::StatusOr<GridFileFormat> format = GridFileFormatOf(path);
  if (!format.ok()) return format.status();
  if (absl::Status status = CheckSize(grid, grid.probability, "probability"); !status.ok())
    return status;
  const Eigen::MatrixXd probability = AsImageMatrix(grid.probability, grid.width, grid.height);
  if (*format == GridFileFormat::kClassifiedPng) {
    return WritePng(
        path, ClassifiedImage(probability, grid.occupied_threshold, 1.0 - grid.free_threshold));
  }
  MapServerMetadata metadata;
  metadata.resolution = grid.resolution;
  metadata.origin_x = grid.min_x;
  metadata.origin_y = grid.min_y;
  metadata.occupied_threshold = grid.occupied_threshold;
  metadata.free_threshold = grid.free_threshold;
  const std::string yaml = path.substr(0, path.size() - 4) + ".yaml";
  return WriteMapServerFiles(probability, metadata, path, yaml);
}

absl::Status WriteVariancePng(const std::string& path, const GridValues& grid) {
  if (absl::Status status = CheckSize(grid, grid.variance, "variance"); !status.ok()) return status;
  const Eigen::MatrixXd variance = AsImageMatrix(grid.variance, grid.width, grid.height);
  return WritePng(path, VarianceImage(variance, variance.maxCoeff()));
}

}  // namespace gpmap
