// gpmap-carmen-to-bag: a CARMEN log (the shared datasets) as a rosbag, so that it can be
// replayed the ROS way (rosbag play, then gpmap_ros_bridge; or gpmapctl push --bag).
//
//   gpmap-carmen-to-bag --log ../shared/data/intel.gfs.log.gz --out intel.bag [--max-scans N]
//
// Each scan becomes a sensor_msgs/LaserScan on --scan-topic in --laser-frame, preceded by its
// (corrected) laser pose as a /tf message from --fixed-frame to --laser-frame at the scan's
// stamp, and as a nav_msgs/Odometry on --odom-topic ("" for none). Stamps are the log's
// timestamps; a timestamp that does not increase is moved 1 us after the previous one (counted).
// Ranges and angles are float32, as in any LaserScan. Exit codes: 0 done, 1 runtime failure,
// 2 bad command line or log.
#include <cstdio>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "bag_scans.h"
#include "conversions.h"
#include "gpmap/carmen_log.h"

int main(int argc, char** argv) {
  CLI::App app("gpmap-carmen-to-bag: a CARMEN laser log as a rosbag (LaserScan + tf + odometry)");
  std::string log, out;
  long max_scans = 0;
  gpmap::ros_bridge::BagWriteOptions options;
  app.add_option("--log", log, "CARMEN log (plain or .gz)")->required();
  app.add_option("--out", out, "the bag to write")->required();
  app.add_option("--max-scans", max_scans, "only the first N scans (0: all)")->capture_default_str();
  app.add_option("--scan-topic", options.scan_topic)->capture_default_str();
  app.add_option("--fixed-frame", options.fixed_frame)->capture_default_str();
  app.add_option("--laser-frame", options.laser_frame)->capture_default_str();
  app.add_option("--odom-topic", options.odometry_topic, "nav_msgs/Odometry topic (\"\": none)")->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  absl::StatusOr<std::vector<gpmap::LaserScan>> scans = gpmap::ReadCarmenLog(log);
  if (!scans.ok()) {
    std::fprintf(stderr, "gpmap-carmen-to-bag: %s\n", std::string(scans.status().message()).c_str());
    return 2;
  }
  const size_t count = max_scans > 0 ? std::min<size_t>(max_scans, scans->size()) : scans->size();
  std::vector<gpmap::v1::LaserScan> wire(count);
  int moved = 0;
  double previous = 0.0;
  for (size_t i = 0; i < count; ++i) {
    gpmap::LaserScan& scan = (*scans)[i];
    if (!(scan.timestamp > previous)) {
      scan.timestamp = previous + 1e-6;
      ++moved;
    }
    previous = scan.timestamp;
    gpmap::server::ToProto(scan, &wire[i]);
  }
  if (absl::Status status = gpmap::ros_bridge::WriteScansToBag(wire, out, options); !status.ok()) {
    std::fprintf(stderr, "gpmap-carmen-to-bag: %s\n", std::string(status.message()).c_str());
    return 1;
  }
  std::printf("wrote %zu scans to %s (%d timestamps moved to keep them increasing)\n", count, out.c_str(), moved);
  return 0;
}
