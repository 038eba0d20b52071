// Reading CARMEN laser logs (plain text or gzip): FLASER and ROBOTLASER1 records.
//
//   FLASER n r_1 .. r_n  x y theta  odom_x odom_y odom_theta  timestamp host logger_timestamp
//     180 degrees in front of the robot: beam i at theta - 90 deg + i * 180 / n deg when n is
//     even (180 or 360 beams), + i * 180 / (n - 1) deg when n is odd (181, 361: both ends).
//   ROBOTLASER1 type start_angle fov resolution max_range accuracy remission_mode
//     n r_1 .. r_n  m rem_1 .. rem_m  laser_x laser_y laser_theta  robot_x robot_y robot_theta
//     tv rv forward_safety side_safety turn_axis  timestamp host logger_timestamp
//
// The pose taken is the (corrected) laser pose. Other records (ODOM, NEFF, PARAM, ...) and
// comment lines starting with '#' are ignored. Readings at or above `no_return_range` (or a
// ROBOTLASER1 record's own maximum_range, if smaller) mean "no return": it becomes the scan's
// range_max. Errors: kNotFound for a missing file, kInvalidArgument "FILE:LINE: what" for a
// malformed record or a line longer than kMaxCarmenLineBytes, kDataLoss for a damaged gzip.
//
// CarmenLogReader reads one scan at a time, holding one line: what the tools that replay or
// push a log use, so that their memory does not grow with the log. ReadCarmenLog reads all of
// it into memory (tests and benchmarks, which split a log). ReadCarmenLog, CountCarmenScans and
// ParseCarmenLine are stateless and thread-safe; a CarmenLogReader is one thread's at a time.
#ifndef GPMAP_IO_CARMEN_LOG_H_
#define GPMAP_IO_CARMEN_LOG_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "gpmap/io/laser_scan.h"

struct gzFile_s;  // zlib's

namespace gpmap {

struct CarmenReadOptions {
  // The shared datasets use 81.83 (Intel) and 81.91 (FR079, CSAIL) for "no return"; their real
  // returns stay below 40 m.
  double no_return_range = 80.0;
  // FLASER records carry no minimum range.
  double range_min = 0.0;
  // Written into each scan's source_id; seq counts scans from 0.
  std::string source_id = "carmen";
};

// A line longer than this is no record (100,000 readings of 20 characters are 2 MB).
inline constexpr std::int64_t kMaxCarmenLineBytes = 8 << 20;

class CarmenLogReader {
 public:
  // Opens `path` (plain text or gzip). Errors: kNotFound if it cannot be opened.
  static absl::StatusOr<CarmenLogReader> Open(const std::string& path,
                                              const CarmenReadOptions& options = {});

  // The log's next laser scan into *scan (its seq the count of scans before it); false at the
  // end of the log. After an error the reader stays at it: every later call returns it again.
  absl::StatusOr<bool> Next(LaserScan* scan);

 private:
  struct FileCloser {
    void operator()(gzFile_s* file) const;  // gzclose
  };

  CarmenLogReader(std::string path, CarmenReadOptions options, gzFile_s* file);
  absl::Status ReadLine(bool* at_end);

  std::string path_;
  CarmenReadOptions options_;
  std::unique_ptr<gzFile_s, FileCloser> file_;  // zlib's gzFile
  std::string line_;
  std::int64_t line_number_ = 0;
  std::uint64_t scans_ = 0;
  absl::Status error_;
};

// The number of laser scan records in `path` (lines starting FLASER or ROBOTLASER1), without
// parsing them: the total a progress bar needs before a CarmenLogReader reads the log.
absl::StatusOr<std::int64_t> CountCarmenScans(const std::string& path);

absl::StatusOr<std::vector<LaserScan>> ReadCarmenLog(const std::string& path,
                                                     const CarmenReadOptions& options = {});

// Parses one record line; returns false in *is_scan for records that are not laser scans.
absl::Status ParseCarmenLine(const std::string& line, const CarmenReadOptions& options,
                             LaserScan* scan, bool* is_scan);

}  // namespace gpmap

#endif  // GPMAP_IO_CARMEN_LOG_H_
