#include "ros_conversions.h"

#include <algorithm>
#include <cmath>

namespace gpmap::ros_bridge {

v1::Pose2D PoseFromTransform(const geometry_msgs::Transform& transform) {
  const geometry_msgs::Quaternion& q = transform.rotation;
  v1::Pose2D pose;
  pose.set_x(transform.translation.x);
  pose.set_y(transform.translation.y);
  pose.set_theta(std::atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z)));
  return pose;
}

geometry_msgs::Transform TransformFromPose(const v1::Pose2D& pose) {
  geometry_msgs::Transform transform;
  transform.translation.x = pose.x();
  transform.translation.y = pose.y();
  transform.translation.z = 0.0;
  transform.rotation.x = 0.0;
  transform.rotation.y = 0.0;
  transform.rotation.z = std::sin(0.5 * pose.theta());
  transform.rotation.w = std::cos(0.5 * pose.theta());
  return transform;
}

v1::LaserScan ScanToProto(const sensor_msgs::LaserScan& scan, const v1::Pose2D& sensor_pose,
                          const std::string& source_id, double max_range) {
  v1::LaserScan out;
  out.set_source_id(source_id);
  out.set_seq(scan.header.stamp.toNSec());
  out.set_timestamp(scan.header.stamp.toSec());
  *out.mutable_pose() = sensor_pose;
  out.set_angle_min(scan.angle_min);
  out.set_angle_increment(scan.angle_increment);
  out.set_range_min(scan.range_min);
  out.set_range_max(max_range > 0.0 ? std::min<float>(scan.range_max, static_cast<float>(max_range))
                                    : scan.range_max);
  out.mutable_ranges()->Add(scan.ranges.begin(), scan.ranges.end());
  return out;
}

sensor_msgs::LaserScan ScanFromProto(const v1::LaserScan& scan, const std::string& frame_id) {
  sensor_msgs::LaserScan out;
  out.header.frame_id = frame_id;
  out.header.stamp = ros::Time(scan.timestamp());
  out.angle_min = scan.angle_min();
  out.angle_increment = scan.angle_increment();
  out.angle_max = scan.angle_min() +
                  scan.angle_increment() * static_cast<float>(std::max(0, scan.ranges_size() - 1));
  out.range_min = scan.range_min();
  out.range_max = scan.range_max();
  out.ranges.assign(scan.ranges().begin(), scan.ranges().end());
  return out;
}

nav_msgs::OccupancyGrid ToOccupancyGrid(const client::Grid& grid, GridLayer layer,
                                        double prior_variance, double unknown_variance_fraction,
                                        const std::string& frame_id, const ros::Time& stamp) {
  nav_msgs::OccupancyGrid out;
  out.header.frame_id = frame_id;
  out.header.stamp = stamp;
  out.info.map_load_time = stamp;
  out.info.resolution = static_cast<float>(grid.spec.resolution());
  out.info.width = grid.spec.width();
  out.info.height = grid.spec.height();
  out.info.origin.position.x = grid.spec.min_x();
  out.info.origin.position.y = grid.spec.min_y();
  out.info.origin.orientation.w = 1.0;
  const size_t cells = static_cast<size_t>(grid.spec.width()) * grid.spec.height();
  out.data.resize(cells);
  const double unknown = unknown_variance_fraction * prior_variance;
  for (size_t i = 0; i < cells; ++i) {
    const double variance = i < grid.variance.size() ? grid.variance[i] : prior_variance;
    if (!(variance < unknown)) {
      out.data[i] = -1;
      continue;
    }
    const double value =
        layer == GridLayer::kProbability ? grid.probability[i] : variance / prior_variance;
    out.data[i] = static_cast<std::int8_t>(std::clamp(std::lround(100.0 * value), 0L, 100L));
  }
  return out;
}

}  // namespace gpmap::ros_bridge
