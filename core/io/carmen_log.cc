#include "gpmap/io/carmen_log.h"

#include <zlib.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <numbers>
#include <string_view>
#include <utility>

namespace gpmap {
namespace {

class Tokens {
 public:
  explicit Tokens(std::string_view text) : text_(text) {}

  bool Next(std::string_view* token) {
    while (position_ < text_.size() && (text_[position_] == ' ' || text_[position_] == '\t' ||
                                        text_[position_] == '\r' || text_[position_] == '\n')) {
      ++position_;
    }
    if (position_ >= text_.size()) return false;
    const size_t start = position_;
    while (position_ < text_.size() && text_[position_] != ' ' && text_[position_] != '\t' &&
           text_[position_] != '\r' && text_[position_] != '\n') {
      ++position_;
    }
    *token = text_.substr(start, position_ - start);
    ++count_;
    return true;
  }

  // Reads a finite number; on failure returns an error naming the field.
  absl::Status Number(double* value, const char* what) {
    std::string_view token;
    if (!Next(&token)) return absl::InvalidArgumentError(std::string("record ends before ") + what);
    const auto [end, error] = std::from_chars(token.data(), token.data() + token.size(), *value);
    if (error != std::errc() || end != token.data() + token.size()) {
      return absl::InvalidArgumentError(std::string(what) + " '" + std::string(token) +
                                        "' is not a number");
    }
    return absl::OkStatus();
  }

 private:
  std::string_view text_;
  size_t position_ = 0;
  int count_ = 0;
};

absl::Status ReadRanges(Tokens& tokens, LaserScan* scan) {
  double count = 0;
  if (absl::Status status = tokens.Number(&count, "the number of readings"); !status.ok())
    return status;
  if (count < 1 || count > 100000 || count != std::floor(count)) {
    return absl::InvalidArgumentError("bad number of readings " + std::to_string(count));
  }
  scan->ranges.resize(static_cast<size_t>(count));
  for (double& range : scan->ranges) {
    if (absl::Status status = tokens.Number(&range, "a range reading"); !status.ok()) return status;
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status ParseCarmenLine(const std::string& line, const CarmenReadOptions& options,
                             LaserScan* scan, bool* is_scan) {
  Tokens tokens(line);
  std::string_view kind;
  *is_scan = false;
  if (!tokens.Next(&kind) || kind.front() == '#') return absl::OkStatus();
  constexpr double kDegree = std::numbers::pi / 180.0;
  double max_range = options.no_return_range;
  if (kind == "FLASER") {
    if (absl::Status status = ReadRanges(tokens, scan); !status.ok()) return status;
    const int n = static_cast<int>(scan->ranges.size());
    scan->angle_min = -90.0 * kDegree;
    scan->angle_increment = 180.0 * kDegree / (n % 2 == 0 ? n : std::max(n - 1, 1));
    for (double* value : {&scan->pose.x, &scan->pose.y, &scan->pose.theta}) {
      if (absl::Status status = tokens.Number(value, "the laser pose"); !status.ok()) return status;
    }
    double odometry;
    for (int i = 0; i < 3; ++i) {
      if (absl::Status status = tokens.Number(&odometry, "the odometry pose"); !status.ok())
        return status;
    }
    if (absl::Status status = tokens.Number(&scan->timestamp, "the timestamp"); !status.ok())
      return status;
  } else if (kind == "ROBOTLASER1") {
    double type, fov, resolution, accuracy, remission_mode;
    if (absl::Status status = tokens.Number(&type, "the laser type"); !status.ok()) return status;
    if (absl::Status status = tokens.Number(&scan->angle_min, "start_angle"); !status.ok())
      return status;
    if (absl::Status status = tokens.Number(&fov, "field_of_view"); !status.ok()) return status;
    if (absl::Status status = tokens.Number(&resolution, "angular_resolution"); !status.ok())
      return status;
    if (absl::Status status = tokens.Number(&max_range, "maximum_range"); !status.ok())
      return status;
    if (!(max_range > 0)) return absl::InvalidArgumentError("maximum_range must be positive");
    if (absl::Status status = tokens.Number(&accuracy, "accuracy"); !status.ok()) return status;
    if (absl::Status status = tokens.Number(&remission_mode, "remission_mode"); !status.ok())
      return status;
    scan->angle_increment = resolution;
    if (absl::Status status = ReadRanges(tokens, scan); !status.ok()) return status;
    double remissions = 0, ignored = 0;
    if (absl::Status status = tokens.Number(&remissions, "the number of remissions"); !status.ok())
      return status;
    if (remissions < 0 || remissions > 100000)
      return absl::InvalidArgumentError("bad number of remissions");
    for (int i = 0; i < static_cast<int>(remissions); ++i) {
      if (absl::Status status = tokens.Number(&ignored, "a remission"); !status.ok()) return status;
    }
    for (double* value : {&scan->pose.x, &scan->pose.y, &scan->pose.theta}) {
      if (absl::Status status = tokens.Number(value, "the laser pose"); !status.ok()) return status;
    }
    for (int i = 0; i < 8; ++i) {
      if (absl::Status status = tokens.Number(&ignored, "the robot pose and velocities");
          !status.ok())
        return status;
    }
    if (absl::Status status = tokens.Number(&scan->timestamp, "the timestamp"); !status.ok())
      return status;
  } else {
    return absl::OkStatus();
  }
  scan->range_min = options.range_min;
  scan->range_max = std::min(max_range, options.no_return_range);
  if (absl::Status status = scan->Validate(); !status.ok()) return status;
  *is_scan = true;
  return absl::OkStatus();
}

namespace {

gzFile OpenGzip(const std::string& path) {
  return gzopen(path.c_str(), "rb");  // reads plain text transparently too
}

// kDataLoss naming `path` if zlib met a damaged stream, OK at a clean end.
absl::Status GzipStatus(gzFile file, const std::string& path) {
  int error = Z_OK;
  const char* message = gzerror(file, &error);
  if (error != Z_OK && error != Z_STREAM_END) return absl::DataLossError(path + ": " + message);
  return absl::OkStatus();
}

}  // namespace

void CarmenLogReader::FileCloser::operator()(gzFile_s* file) const { gzclose(file); }

CarmenLogReader::CarmenLogReader(std::string path, CarmenReadOptions options, gzFile_s* file)
    : path_(std::move(path)), options_(std::move(options)), file_(file) {}

absl::StatusOr<CarmenLogReader> CarmenLogReader::Open(const std::string& path,
                                                      const CarmenReadOptions& options) {
  gzFile file = OpenGzip(path);
  if (file == nullptr) return absl::NotFoundError(path + ": cannot open file");
  return CarmenLogReader(path, options, file);
}

// The next line into line_ (with its newline, if it has one); *at_end when there is none.
absl::Status CarmenLogReader::ReadLine(bool* at_end) {
  line_.clear();
  *at_end = false;
  char buffer[1 << 16];
  while (true) {
    if (gzgets(file_.get(), buffer, sizeof buffer) == nullptr) {
      if (absl::Status status = GzipStatus(file_.get(), path_); !status.ok()) return status;
      break;
    }
    line_ += buffer;
    if (!line_.empty() && line_.back() == '\n') break;
    if (static_cast<std::int64_t>(line_.size()) > kMaxCarmenLineBytes) {
      return absl::InvalidArgumentError(path_ + ":" + std::to_string(line_number_ + 1) +
                                        ": line longer than " +
                                        std::to_string(kMaxCarmenLineBytes) + " bytes");
    }
  }
  if (line_.empty()) {
    *at_end = true;
    return absl::OkStatus();
  }
  ++line_number_;
  return absl::OkStatus();
}

absl::StatusOr<bool> CarmenLogReader::Next(LaserScan* scan) {
  while (error_.ok()) {
    bool at_end = false;
    error_ = ReadLine(&at_end);
    if (!error_.ok()) break;
    if (at_end) return false;
    LaserScan parsed;
    bool is_scan = false;
    if (absl::Status status = ParseCarmenLine(line_, options_, &parsed, &is_scan); !status.ok()) {
      error_ = absl::InvalidArgumentError(path_ + ":" + std::to_string(line_number_) + ": " +
                                          std::string(status.message()));
      break;
    }
    if (is_scan) {
      parsed.source_id = options_.source_id;
      parsed.seq = scans_++;
      *scan = std::move(parsed);
      return true;
    }
  }
  return error_;
}

absl::StatusOr<std::int64_t> CountCarmenScans(const std::string& path) {
  const std::unique_ptr<gzFile_s, int (*)(gzFile)> file(OpenGzip(path), gzclose);
  if (file == nullptr) return absl::NotFoundError(path + ": cannot open file");
  std::int64_t scans = 0;
  bool line_start = true;
  char buffer[1 << 16];
  while (gzgets(file.get(), buffer, sizeof buffer) != nullptr) {
    // A line's first piece holds its first token, read as ParseCarmenLine reads it.
    std::string_view kind;
    if (line_start && Tokens(buffer).Next(&kind) && (kind == "FLASER" || kind == "ROBOTLASER1")) {
      ++scans;
    }
    const size_t length = std::strlen(buffer);
    line_start = length > 0 && buffer[length - 1] == '\n';
  }
  if (absl::Status status = GzipStatus(file.get(), path); !status.ok()) return status;
  return scans;
}

absl::StatusOr<std::vector<LaserScan>> ReadCarmenLog(const std::string& path,
                                                     const CarmenReadOptions& options) {
  absl::StatusOr<CarmenLogReader> reader = CarmenLogReader::Open(path, options);
  if (!reader.ok()) return reader.status();
  std::vector<LaserScan> scans;
  while (true) {
    LaserScan scan;
    absl::StatusOr<bool> more = reader->Next(&scan);
    if (!more.ok()) return more.status();
    if (!*more) return scans;
    scans.push_back(std::move(scan));
  }
}

}  // namespace gpmap
