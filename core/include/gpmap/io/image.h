// Writing pictures of maps: 8-bit RGB PNG files (libpng), with the thesis's colours for the
// classified map (occupied red, free blue, unknown green) and a blue-to-red ramp for variance.
// Stateless; thread-safe.
#ifndef GPMAP_IO_IMAGE_H_
#define GPMAP_IO_IMAGE_H_

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"

namespace gpmap {

struct RgbImage {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> pixels;  // row-major from the top row, 3 bytes per pixel

  RgbImage(int w, int h) : width(w), height(h), pixels(static_cast<size_t>(w) * h * 3, 0) {}
  void Set(int x, int y, std::uint8_t r, std::uint8_t g, std::uint8_t b);
};

// Writes `image` as PNG. The file is written to `path`.tmp and renamed, so a reader never sees
// a half-written picture. Errors: kInvalidArgument for an empty image, kInternal on I/O.
absl::Status WritePng(const std::string& path, const RgbImage& image);

// Grid values are indexed (column x, row y) with y growing upwards (map convention); the
// images put y = rows - 1 at the top.
// Occupied (p >= occupied_threshold) red, free (p <= 1 - free_threshold) blue, else green.
RgbImage ClassifiedImage(const Eigen::MatrixXd& probability, double occupied_threshold,
                         double free_threshold);
// Variance on a blue (low) to red (high) ramp between 0 and `maximum`.
RgbImage VarianceImage(const Eigen::MatrixXd& variance, double maximum);

}  // namespace gpmap

#endif  // GPMAP_IO_IMAGE_H_
