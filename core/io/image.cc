#include "gpmap/io/image.h"

#include <png.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>

namespace gpmap {

void RgbImage::Set(int x, int y, std::uint8_t r, std::uint8_t g, std::uint8_t b) {
  const size_t at = (static_cast<size_t>(y) * width + x) * 3;
  pixels[at] = r;
  pixels[at + 1] = g;
  pixels[at + 2] = b;
}

absl::Status WritePng(const std::string& path, const RgbImage& image) {
  if (image.width <= 0 || image.height <= 0) return absl::InvalidArgumentError("empty image");
  const std::string temporary = path + ".tmp";
  FILE* file = std::fopen(temporary.c_str(), "wb");
  if (!file) return absl::InternalError("cannot open " + temporary + " for writing");
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png ? png_create_info_struct(png) : nullptr;
  if (!png || !info) {
    png_destroy_write_struct(&png, &info);
    std::fclose(file);
    return absl::InternalError("libpng initialisation failed");
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    std::fclose(file);
    std::remove(temporary.c_str());
    return absl::InternalError("libpng failed writing " + path);
  }
  png_init_io(png, file);
  png_set_IHDR(png, info, image.width, image.height, 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  for (int y = 0; y < image.height; ++y) {
    png_write_row(png,
                  const_cast<png_bytep>(&image.pixels[static_cast<size_t>(y) * image.width * 3]));
  }
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  if (std::fclose(file) != 0) return absl::InternalError("cannot close " + temporary);
  std::error_code error;
  std::filesystem::rename(temporary, path, error);
  if (error)
    return absl::InternalError("cannot rename " + temporary + " to " + path + ": " +
                               error.message());
  return absl::OkStatus();
}

RgbImage ClassifiedImage(const Eigen::MatrixXd& probability, double occupied_threshold,
                         double free_threshold) {
  const int columns = static_cast<int>(probability.rows());
  const int rows = static_cast<int>(probability.cols());
  RgbImage image(columns, rows);
  for (int x = 0; x < columns; ++x) {
    for (int y = 0; y < rows; ++y) {
      const double p = probability(x, y);
      const int top = rows - 1 - y;
      if (p >= occupied_threshold) {
        image.Set(x, top, 220, 30, 30);
      } else if (p <= 1.0 - free_threshold) {
        image.Set(x, top, 40, 80, 220);
      } else {
        image.Set(x, top, 60, 180, 60);
      }
    }
  }
  return image;
}

RgbImage VarianceImage(const Eigen::MatrixXd& variance, double maximum) {
  const int columns = static_cast<int>(variance.rows());
  const int rows = static_cast<int>(variance.cols());
  RgbImage image(columns, rows);
  for (int x = 0; x < columns; ++x) {
    for (int y = 0; y < rows; ++y) {
      const double t = std::clamp(variance(x, y) / std::max(maximum, 1e-300), 0.0, 1.0);
      // Blue -> cyan -> yellow -> red.
      const double r = std::clamp(2.0 * t - 0.5, 0.0, 1.0);
      const double g = std::clamp(1.5 - std::abs(4.0 * t - 2.0), 0.0, 1.0);
      const double b = std::clamp(1.5 - 2.0 * t, 0.0, 1.0);
      image.Set(x, rows - 1 - y, static_cast<std::uint8_t>(255 * r),
                static_cast<std::uint8_t>(255 * g), static_cast<std::uint8_t>(255 * b));
    }
  }
  return image;
}

}  // namespace gpmap
