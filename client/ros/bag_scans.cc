#include "bag_scans.h"

#include <geometry_msgs/TransformStamped.h>
#include <nav_msgs/Odometry.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <sensor_msgs/LaserScan.h>
#include <tf2/buffer_core.h>
#include <tf2/exceptions.h>
#include <tf2_msgs/TFMessage.h>

#include <filesystem>
#include <limits>

#include "ros_conversions.h"

namespace gpmap::ros_bridge {
namespace {

absl::Status NoLaserScans(const std::string& path, const std::string& topic) {
  return absl::InvalidArgumentError(path + ": no sensor_msgs/LaserScan message on " + topic);
}

}  // namespace

absl::Status ForEachBagScan(const std::string& path, const BagReadOptions& options,
                            const std::function<absl::StatusOr<bool>(v1::LaserScan&&)>& visit,
                            BagScanCounts* counts) {
  BagScanCounts local;
  BagScanCounts& counted = counts != nullptr ? *counts : local;
  counted = BagScanCounts{};
  if (!std::filesystem::exists(path)) return absl::NotFoundError("no bag at " + path);
  try {
    rosbag::Bag bag(path, rosbag::bagmode::Read);
    rosbag::View everything(bag);
    if (everything.size() == 0) return absl::InvalidArgumentError(path + ": the bag is empty");
    // One buffer over the whole bag: its cache must hold every transform, not the last 10 s.
    const ros::Duration span = everything.getEndTime() - everything.getBeginTime();
    tf2::BufferCore buffer(span + ros::Duration(60.0));
    const bool from_odometry = !options.odometry_topic.empty();
    std::string fixed_frame = options.fixed_frame;
    std::vector<std::string> pose_topics = {"/tf_static"};
    pose_topics.push_back(from_odometry ? options.odometry_topic : "/tf");
    rosbag::View poses(bag, rosbag::TopicQuery(pose_topics));
    for (const rosbag::MessageInstance& message : poses) {
      if (auto tf = message.instantiate<tf2_msgs::TFMessage>()) {
        const bool is_static = message.getTopic() == "/tf_static";
        for (const geometry_msgs::TransformStamped& transform : tf->transforms) {
          buffer.setTransform(transform, "rosbag", is_static);
        }
      } else if (auto odometry = message.instantiate<nav_msgs::Odometry>()) {
        geometry_msgs::TransformStamped transform;
        transform.header = odometry->header;
        transform.child_frame_id = odometry->child_frame_id;
        transform.transform.translation.x = odometry->pose.pose.position.x;
        transform.transform.translation.y = odometry->pose.pose.position.y;
        transform.transform.translation.z = odometry->pose.pose.position.z;
        transform.transform.rotation = odometry->pose.pose.orientation;
        buffer.setTransform(transform, "rosbag", false);
        fixed_frame = odometry->header.frame_id;
      }
    }
    ros::Time previous;
    bool have_previous = false;
    rosbag::View scans(bag, rosbag::TopicQuery(options.scan_topic));
    for (const rosbag::MessageInstance& message : scans) {
      auto scan = message.instantiate<sensor_msgs::LaserScan>();
      if (!scan) continue;
      ++counted.laser_messages;
      if (have_previous && scan->header.stamp <= previous) {
        ++counted.dropped_out_of_order;
        continue;
      }
      geometry_msgs::TransformStamped pose;
      try {
        pose = buffer.lookupTransform(fixed_frame, scan->header.frame_id, scan->header.stamp);
      } catch (const tf2::TransformException&) {
        ++counted.dropped_no_transform;
        continue;
      }
      previous = scan->header.stamp;
      have_previous = true;
      absl::StatusOr<bool> more =
          visit(ScanToProto(*scan, PoseFromTransform(pose.transform), options.source_id));
      if (!more.ok()) return more.status();
      if (!*more) return absl::OkStatus();
    }
    if (counted.laser_messages == 0) return NoLaserScans(path, options.scan_topic);
    return absl::OkStatus();
  } catch (const rosbag::BagException& error) {
    return absl::InvalidArgumentError(path + ": " + error.what());
  }
}

absl::StatusOr<BagScans> ReadBagScans(const std::string& path, const BagReadOptions& options) {
  BagScans result;
  if (absl::Status status = ForEachBagScan(
          path, options,
          [&](v1::LaserScan&& scan) -> absl::StatusOr<bool> {
            result.scans.push_back(std::move(scan));
            return true;
          },
          &result);
      !status.ok()) {
    return status;
  }
  return result;
}

absl::StatusOr<std::int64_t> CountBagScanMessages(const std::string& path,
                                                  const std::string& scan_topic) {
  if (!std::filesystem::exists(path)) return absl::NotFoundError("no bag at " + path);
  try {
    rosbag::Bag bag(path, rosbag::bagmode::Read);
    rosbag::View scans(bag, rosbag::TopicQuery(scan_topic));
    if (scans.size() == 0) return NoLaserScans(path, scan_topic);
    return static_cast<std::int64_t>(scans.size());
  } catch (const rosbag::BagException& error) {
    return absl::InvalidArgumentError(path + ": " + error.what());
  }
}

absl::Status WriteScansToBag(const std::vector<v1::LaserScan>& scans, const std::string& path,
                             const BagWriteOptions& options) {
  double previous = 0.0;
  for (size_t i = 0; i < scans.size(); ++i) {
    if (!(scans[i].timestamp() > previous)) {
      return absl::InvalidArgumentError("scan " + std::to_string(i) +
                                        ": timestamps must be positive and increasing");
    }
    previous = scans[i].timestamp();
  }
  try {
    rosbag::Bag bag(path, rosbag::bagmode::Write);
    for (const v1::LaserScan& scan : scans) {
      const sensor_msgs::LaserScan message = ScanFromProto(scan, options.laser_frame);
      const ros::Time stamp = message.header.stamp;
      tf2_msgs::TFMessage tf;
      geometry_msgs::TransformStamped transform;
      transform.header.stamp = stamp;
      transform.header.frame_id = options.fixed_frame;
      transform.child_frame_id = options.laser_frame;
      transform.transform = TransformFromPose(scan.pose());
      tf.transforms.push_back(transform);
      // The pose first, as a robot's tf arrives before (or with) its scan.
      bag.write("/tf", stamp, tf);
      if (!options.odometry_topic.empty()) {
        nav_msgs::Odometry odometry;
        odometry.header = transform.header;
        odometry.child_frame_id = options.laser_frame;
        odometry.pose.pose.position.x = transform.transform.translation.x;
        odometry.pose.pose.position.y = transform.transform.translation.y;
        odometry.pose.pose.orientation = transform.transform.rotation;
        bag.write(options.odometry_topic, stamp, odometry);
      }
      bag.write(options.scan_topic, stamp, message);
    }
    bag.close();
  } catch (const rosbag::BagException& error) {
    return absl::InternalError(path + ": " + error.what());
  }
  return absl::OkStatus();
}

}  // namespace gpmap::ros_bridge
