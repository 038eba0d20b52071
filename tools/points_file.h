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

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace gpmap::tools {

// Calls parse(fields) for each line that is not empty or a comment; a false return is the
// error "FILE:LINE: `expected`". Errors: kNotFound if the file cannot be opened.
template <class Parse>
absl::Status ForEachDataLine(const std::string& path, const char* expected, Parse&& parse) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError("cannot open " + path);
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    if (!parse(fields)) {
      return absl::InvalidArgumentError(path + ":" + std::to_string(number) + ": " + expected);
    }
  }
  return absl::OkStatus();
}

// x0, y0, x1, y1, ... Errors: kNotFound if the file cannot be opened, kInvalidArgument
// "FILE:LINE: expected 'x y'" for a malformed line.
inline absl::StatusOr<std::vector<double>> ReadPointsFile(const std::string& path) {
  std::vector<double> xy;
  absl::Status status = ForEachDataLine(path, "expected 'x y'", [&](std::istringstream& fields) {
    double x, y;
    if (!(fields >> x >> y)) return false;
    xy.push_back(x);
    xy.push_back(y);
    return true;
  });
  if (!status.ok()) return status;
  return xy;
}

// One polyline per line: its vertices' coordinates, x0 y0 x1 y1 ... Errors: kNotFound if the
// file cannot be opened, kInvalidArgument "FILE:LINE: ..." for a line that is not an even
// number (at least two) of finite numbers.
inline absl::StatusOr<std::vector<std::vector<double>>> ReadPathsFile(const std::string& path) {
  std::vector<std::vector<double>> paths;
  absl::Status status = ForEachDataLine(
      path, "expected 'x0 y0 [x1 y1 ...]' (finite numbers)", [&](std::istringstream& fields) {
        std::vector<double> xy;
        double value;
        while (fields >> value) xy.push_back(value);
        const bool finite =
            std::all_of(xy.begin(), xy.end(), [](double v) { return std::isfinite(v); });
        if (!fields.eof() || xy.size() < 2 || xy.size() % 2 != 0 || !finite) return false;
        paths.push_back(std::move(xy));
        return true;
      });
  if (!status.ok()) return status;
  return paths;
}

}  // namespace gpmap::tools

#endif  // GPMAP_TOOLS_POINTS_FILE_H_
