// Reading query points and paths for the command-line tools: one point per line, "x y"
// (anything after the two numbers is ignored, e.g. a label), or one path per line,
// "x0 y0 x1 y1 ..."; empty lines and lines starting with '#' are skipped. Stateless;
// thread-safe.
#ifndef GPMAP_TOOLS_POINTS_FILE_H_
#define GPMAP_TOOLS_POINTS_FILE_H_

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace gpmap::tools {

// x0, y0, x1, y1, ... Errors: kNotFound if the file cannot be opened, kInvalidArgument
// "FILE:LINE: expected 'x y'" for a malformed line.
inline absl::StatusOr<std::vector<double>> ReadPointsFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError("cannot open " + path);
  std::vector<double> xy;
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    double x, y;
    if (!(fields >> x >> y)) {
      return absl::InvalidArgumentError(path + ":" + std::to_string(number) + ": expected 'x y'");
    }
    xy.push_back(x);
    xy.push_back(y);
  }
  return xy;
}

// One polyline per line: its vertices' coordinates, x0 y0 x1 y1 ... Errors: kNotFound if the
// file cannot be opened, kInvalidArgument "FILE:LINE: ..." for a line that is not an even
// number (at least two) of finite numbers.
inline absl::StatusOr<std::vector<std::vector<double>>> ReadPathsFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError("cannot open " + path);
  std::vector<std::vector<double>> paths;
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    std::vector<double> xy;
    double value;
    while (fields >> value) xy.push_back(value);
    const bool finite =
        std::all_of(xy.begin(), xy.end(), [](double v) { return std::isfinite(v); });
    if (!fields.eof() || xy.size() < 2 || xy.size() % 2 != 0 || !finite) {
      return absl::InvalidArgumentError(path + ":" + std::to_string(number) +
                                        ": expected 'x0 y0 [x1 y1 ...]' (finite numbers)");
    }
    paths.push_back(std::move(xy));
  }
  return paths;
}

}  // namespace gpmap::tools

#endif  // GPMAP_TOOLS_POINTS_FILE_H_
