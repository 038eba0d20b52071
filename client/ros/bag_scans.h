// Laser scans in rosbags, as gpmap's wire scans (gpmap.v1.LaserScan): reading a bag's
// sensor_msgs/LaserScan messages with the sensor pose of each from the bag's transforms, and
// writing scans (with their poses as tf) into a bag. This header holds no ROS types, so C++20
// code (gpmapctl, gpmap-carmen-to-bag) can use it; bag_scans.cc is built as C++17 with ROS.
//
// Reading: every /tf and /tf_static message goes into one tf2 buffer spanning the whole bag
// (or, with odometry_topic, every nav_msgs/Odometry message becomes the transform from its
// frame to its child frame, and only /tf_static adds the sensor's mounting). A scan's pose is
// the transform from fixed_frame to the scan's frame_id at its stamp, interpolated by tf2; a
// scan without one is dropped and counted, never guessed. seq is the stamp in nanoseconds, so
// the same bag replayed twice sends the same (source_id, seq) and gpmapd stores it once; a
// scan whose stamp is not after the previous kept one is dropped and counted.
//
// ForEachBagScan hands each scan on as it is read, so that memory holds the bag's transforms
// but not its scans (what `gpmapctl push --bag` uses); ReadBagScans collects them all.
//
// Stateless functions; thread-safe.
#ifndef GPMAP_CLIENT_ROS_BAG_SCANS_H_
#define GPMAP_CLIENT_ROS_BAG_SCANS_H_

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gpmap/v1/map_service.pb.h"

namespace gpmap::ros_bridge {

struct BagReadOptions {
  std::string scan_topic = "/scan";
  // The map frame the poses are expressed in (ignored with odometry_topic: then the odometry's
  // own frame is the fixed frame).
  std::string fixed_frame = "map";
  // Empty: poses from /tf and /tf_static. Otherwise the nav_msgs/Odometry topic to take them from.
  std::string odometry_topic;
  std::string source_id = "rosbag";
};

struct BagScanCounts {
  std::int64_t laser_messages = 0;
  std::int64_t dropped_no_transform = 0;
  std::int64_t dropped_out_of_order = 0;
};

struct BagScans : BagScanCounts {
  std::vector<v1::LaserScan> scans;  // in bag order
};

// Errors: kNotFound for a missing bag, kInvalidArgument for a bag rosbag cannot read or a scan
// topic with no sensor_msgs/LaserScan message.
absl::StatusOr<BagScans> ReadBagScans(const std::string& path, const BagReadOptions& options = {});

// Calls `visit` with each scan kept, in bag order, as it is read; `visit` answers whether to go
// on (false stops the reading early, an error stops it and is returned). *counts, if given,
// holds what was read when it stopped. Errors as ReadBagScans; the "no sensor_msgs/LaserScan
// message" one only after a reading that was not stopped.
absl::Status ForEachBagScan(const std::string& path, const BagReadOptions& options,
                            const std::function<absl::StatusOr<bool>(v1::LaserScan&&)>& visit,
                            BagScanCounts* counts = nullptr);

// The number of messages on `scan_topic` (an upper bound on the scans ForEachBagScan hands on:
// a progress bar's total). Errors as ReadBagScans, and kInvalidArgument for a topic without one.
absl::StatusOr<std::int64_t> CountBagScanMessages(const std::string& path,
                                                  const std::string& scan_topic);

struct BagWriteOptions {
  std::string scan_topic = "/scan";
  std::string fixed_frame = "map";
  std::string laser_frame = "laser";
  // Besides /tf, each scan's pose as a nav_msgs/Odometry message (fixed frame to laser frame)
  // on this topic; empty for none.
  std::string odometry_topic = "/odom";
};

// Writes each scan (its timestamp as the stamp, which must be positive and increasing) and its
// pose as a /tf message at the same stamp. Errors: kInvalidArgument for bad stamps, kInternal
// when the bag cannot be written.
absl::Status WriteScansToBag(const std::vector<v1::LaserScan>& scans, const std::string& path,
                             const BagWriteOptions& options = {});

}  // namespace gpmap::ros_bridge

#endif  // GPMAP_CLIENT_ROS_BAG_SCANS_H_
