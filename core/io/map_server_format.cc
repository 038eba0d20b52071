#include "gpmap/io/map_server_format.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <vector>

namespace gpmap {
namespace {

absl::Status WriteAtomically(const std::string& path, const std::string& bytes) {
  const std::string temporary = path + ".tmp";
  {
    std::ofstream out(temporary, std::ios::binary | std::ios::trunc);
    if (!out) return absl::InternalError("cannot open " + temporary + " for writing");
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    out.close();
    if (!out) return absl::InternalError("cannot write " + temporary);
  }
  std::error_code error;
  std::filesystem::rename(temporary, path, error);
  if (error) return absl::InternalError("cannot rename " + temporary + ": " + error.message());
  return absl::OkStatus();
}

}  // namespace

absl::Status WriteMapServerFiles(const Eigen::MatrixXd& probability,
                                 const MapServerMetadata& metadata, const std::string& pgm_path,
                                 const std::string& yaml_path) {
  const int width = static_cast<int>(probability.rows());
  const int height = static_cast<int>(probability.cols());
  if (width == 0 || height == 0) return absl::InvalidArgumentError("empty grid");
  if (!(metadata.resolution > 0) || !std::isfinite(metadata.origin_x) ||
      !std::isfinite(metadata.origin_y)) {
    return absl::InvalidArgumentError("resolution must be > 0 and the origin finite");
  }
  if (!(metadata.free_threshold >= 0 && metadata.free_threshold < metadata.occupied_threshold &&
        metadata.occupied_threshold <= 1)) {
    return absl::InvalidArgumentError("need 0 <= free_threshold < occupied_threshold <= 1");
  }
  std::string pgm = "P5\n" + std::to_string(width) + " " + std::to_string(height) + "\n255\n";
  const size_t header = pgm.size();
  pgm.resize(header + static_cast<size_t>(width) * height);
  for (int row = 0; row < height; ++row) {
    const int y = height - 1 - row;
    for (int x = 0; x < width; ++x) {
      const double p = probability(x, y);
      const int value =
          std::isnan(p) ? 205
                        : static_cast<int>(std::lround(255.0 * (1.0 - std::clamp(p, 0.0, 1.0))));
      pgm[header + static_cast<size_t>(row) * width + x] = static_cast<char>(value);
    }
  }
  if (absl::Status status = WriteAtomically(pgm_path, pgm); !status.ok()) return status;
  char yaml[512];
  std::snprintf(yaml, sizeof yaml,
                "image: %s\nresolution: %.9g\norigin: [%.9g, %.9g, 0.0]\nnegate: 0\n"
                "occupied_thresh: %.9g\nfree_thresh: %.9g\n",
                std::filesystem::path(pgm_path).filename().c_str(), metadata.resolution,
                metadata.origin_x, metadata.origin_y, metadata.occupied_threshold,
                metadata.free_threshold);
  return WriteAtomically(yaml_path, yaml);
}

}  // namespace gpmap
