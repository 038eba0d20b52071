#include "gpmap/io/observation_csv.h"

#include <charconv>
#include <cmath>
#include <fstream>
#include <string_view>
#include <vector>

namespace gpmap {
namespace {

std::string_view Trim(std::string_view text) {
  while (!text.empty() && (text.front() == ' ' || text.front() == '\t')) text.remove_prefix(1);
  while (!text.empty() && (text.back() == ' ' || text.back() == '\t' || text.back() == '\r')) {
    text.remove_suffix(1);
  }
  return text;
}

std::vector<std::string_view> Split(std::string_view line) {
  std::vector<std::string_view> fields;
  size_t start = 0;
  while (true) {
    const size_t comma = line.find(',', start);
    fields.push_back(
        Trim(line.substr(start, comma == std::string_view::npos ? comma : comma - start)));
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return fields;
}

}  // namespace

absl::StatusOr<Observations> ReadObservationsCsv(std::istream& input, const std::string& name,
                                                 bool with_targets, int dimension) {
  std::string line;
  int line_number = 0;
  Observations observations(dimension > 0 ? dimension : 1);
  bool dimension_known = dimension > 0;
  const int extra = with_targets ? 1 : 0;
  auto error = [&](const std::string& message) {
    return absl::InvalidArgumentError(name + ":" + std::to_string(line_number) + ": " + message);
  };
  while (std::getline(input, line)) {
    ++line_number;
    const std::string_view text = Trim(line);
    if (text.empty() || text.front() == '#') continue;
    const std::vector<std::string_view> fields = Split(text);
    const std::string_view kind = fields[0];
    const bool segment = kind == "segment";
    if (!segment && kind != "point") {
      return error("expected 'point' or 'segment' as the first field, got '" + std::string(kind) +
                   "'");
    }
    const int numbers = static_cast<int>(fields.size()) - 1;
    if (!dimension_known) {
      const int coordinates = numbers - extra;
      const int inferred = segment ? coordinates / 2 : coordinates;
      if (inferred < 1 || inferred > Observations::kMaxDimension || (segment && coordinates % 2)) {
        return error("cannot infer the dimension from " + std::to_string(numbers) +
                     " numbers after '" + std::string(kind) + "'" +
                     (with_targets ? " (the last one is the target)" : ""));
      }
      observations = Observations(inferred);
      dimension_known = true;
    }
    const int d = observations.dimension();
    const int expected = (segment ? 2 * d : d) + extra;
    if (numbers != expected) {
      return error("expected " + std::to_string(expected) + " number(s) after '" +
                   std::string(kind) + "' in dimension " + std::to_string(d) +
                   (with_targets ? " (coordinates, then the target)" : "") + ", got " +
                   std::to_string(numbers));
    }
    std::vector<double> values(numbers);
    for (int i = 0; i < numbers; ++i) {
      const std::string_view field = fields[i + 1];
      const auto [end, status] =
          std::from_chars(field.data(), field.data() + field.size(), values[i]);
      if (status != std::errc() || end != field.data() + field.size() ||
          !std::isfinite(values[i])) {
        return error("field " + std::to_string(i + 2) + " ('" + std::string(field) +
                     "') is not a finite number");
      }
    }
    const double target = with_targets ? values.back() : 0.0;
    if (segment) {
      observations.AddSegment(values.data(), values.data() + d, target);
    } else {
      observations.AddPoint(values.data(), target);
    }
  }
  if (input.bad()) return absl::DataLossError(name + ": read error");
  return observations;
}

absl::StatusOr<Observations> ReadObservationsCsvFile(const std::string& path, bool with_targets,
                                                     int dimension) {
  std::ifstream input(path);
  if (!input) return absl::NotFoundError(path + ": cannot open file");
  return ReadObservationsCsv(input, path, with_targets, dimension);
}

}  // namespace gpmap
