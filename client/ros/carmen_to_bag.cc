// gpmap-carmen-to-bag: a CARMEN log (the shared datasets) as a rosbag, so that it can be
// replayed the ROS way (rosbag play, then gpmap_ros_bridge; or gpmapctl push --bag).
//
//   gpmap-carmen-to-bag --log ../shared/data/intel.gfs.log.gz --out intel.bag [--max-scans N]
//
// Each scan becomes a sensor_msgs/LaserScan on --scan-topic in --laser-frame, preceded by its
// (corrected) laser pose as a /tf message from --fixed-frame to --laser-frame at the scan's
// stamp, and as a nav_msgs/Odometry on --odom-topic ("" for none). Stamps are the log's
// timestamps when they are usable (positive and increasing, but for at most 1 in 20, which are
// moved 1 us after the previous one); a log without usable timestamps (all 0, or mostly
// repeated) is stamped at a nominal --rate (10 Hz, a laser's usual rate) from 1 s, so that
// `rosbag play` plays it as a laser would, not all at once. Ranges and angles are
// float32, as in any LaserScan. Exit codes: 0 done, 1 runtime failure, 2 bad command line or
// log.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <string>
#include <vector>

#include "bag_scans.h"
#include "conversions.h"
#include "gpmap/io/carmen_log.h"

int main(int argc, char** argv) {
  CLI::App app("gpmap-carmen-to-bag: a CARMEN laser log as a rosbag (LaserScan + tf + odometry)");
  std::string log, out;
  long max_scans = 0;
  gpmap::ros_bridge::BagWriteOptions options;
  app.add_option("--log", log, "CARMEN log (plain or .gz)")->required();
  app.add_option("--out", out, "the bag to write")->required();
  app.add_option("--max-scans", max_scans, "only the first N scans (0: all)")
      ->capture_default_str();
  app.add_option("--scan-topic", options.scan_topic)->capture_default_str();
  app.add_option("--fixed-frame", options.fixed_frame)->capture_default_str();
  app.add_option("--laser-frame", options.laser_frame)->capture_default_str();
  app.add_option("--odom-topic", options.odometry_topic, "nav_msgs/Odometry topic (\"\": none)")
      ->capture_default_str();
  double rate = 10.0;
  bool restamp = false;
  app.add_option("--rate", rate, "scans per second for a log without usable timestamps")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_flag("--restamp", restamp,
               "stamp every scan at --rate even where the log's timestamps are usable");
  CLI11_PARSE(app, argc, argv);

  absl::StatusOr<std::vector<gpmap::LaserScan>> scans = gpmap::ReadCarmenLog(log);
  if (!scans.ok()) {
    std::fprintf(stderr, "gpmap-carmen-to-bag: %s\n",
                 std::string(scans.status().message()).c_str());
    return 2;
  }
  const size_t count = max_scans > 0 ? std::min<size_t>(max_scans, scans->size()) : scans->size();
  std::vector<gpmap::v1::LaserScan> wire(count);
  // Usable: positive, and increasing but for a few (at most 1 in 20, each then moved 1 us
  // after the previous one, as a clock hiccup).
  size_t not_increasing = 0;
  for (size_t i = 0; i < count; ++i) {
    const double t = (*scans)[i].timestamp;
    if (!(t > 0.0) || (i > 0 && !(t > (*scans)[i - 1].timestamp))) ++not_increasing;
  }
  const bool usable = !restamp && 20 * not_increasing <= count;
  int moved = 0;
  double previous = 0.0;
  for (size_t i = 0; i < count; ++i) {
    gpmap::LaserScan& scan = (*scans)[i];
    if (!usable) {
      scan.timestamp = 1.0 + static_cast<double>(i) / rate;
    } else if (!(scan.timestamp > previous)) {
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
  if (usable) {
    std::printf(
        "wrote %zu scans to %s with the log's timestamps (%d moved to keep them increasing)\n",
        count, out.c_str(), moved);
  } else {
    std::printf("wrote %zu scans to %s stamped at %g Hz (the log's timestamps are %s)\n", count,
                out.c_str(), rate, restamp ? "ignored" : "not positive and increasing");
  }
  return 0;
}
