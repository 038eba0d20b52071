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

namespace {

// map_server's layout of any grid of p and variance (float or double, by cell index).
template <typename Values>
nav_msgs::OccupancyGrid Occupancy(const v1::GridSpec& spec, const Values& probability,
                                  const Values& variances, GridLayer layer, double prior_variance,
                                  double unknown_variance_fraction, const std::string& frame_id,
                                  const ros::Time& stamp) {
  nav_msgs::OccupancyGrid out;
  out.header.frame_id = frame_id;
  out.header.stamp = stamp;
  out.info.map_load_time = stamp;
  out.info.resolution = static_cast<float>(spec.resolution());
  out.info.width = spec.width();
  out.info.height = spec.height();
  out.info.origin.position.x = spec.min_x();
  out.info.origin.position.y = spec.min_y();
  out.info.origin.orientation.w = 1.0;
  const size_t cells = static_cast<size_t>(spec.width()) * spec.height();
  out.data.resize(cells);
  const double unknown = unknown_variance_fraction * prior_variance;
  for (size_t i = 0; i < cells; ++i) {
    const double variance = i < variances.size() ? variances[i] : prior_variance;
    if (!(variance < unknown)) {
      out.data[i] = -1;
      continue;
    }
    const double value =
        layer == GridLayer::kProbability ? probability[i] : variance / prior_variance;
    out.data[i] = static_cast<std::int8_t>(std::clamp(std::lround(100.0 * value), 0L, 100L));
  }
  return out;
}

}  // namespace

nav_msgs::OccupancyGrid ToOccupancyGrid(const client::Grid& grid, GridLayer layer,
                                        double prior_variance, double unknown_variance_fraction,
                                        const std::string& frame_id, const ros::Time& stamp) {
  return Occupancy(grid.spec, grid.probability, grid.variance, layer, prior_variance,
                   unknown_variance_fraction, frame_id, stamp);
}

nav_msgs::OccupancyGrid ToOccupancyGrid(const client::WatchedGrid& grid, GridLayer layer,
                                        double prior_variance, double unknown_variance_fraction,
                                        const std::string& frame_id, const ros::Time& stamp) {
  return Occupancy(grid.spec, grid.probability, grid.variance, layer, prior_variance,
                   unknown_variance_fraction, frame_id, stamp);
}

std::optional<map_msgs::OccupancyGridUpdate> GridUpdate(const nav_msgs::OccupancyGrid& held,
                                                        const nav_msgs::OccupancyGrid& now) {
  const std::uint32_t width = now.info.width, height = now.info.height;
  if (held.info.width != width || held.info.height != height ||
      held.data.size() != now.data.size() ||
      now.data.size() != static_cast<size_t>(width) * height) {
    return std::nullopt;
  }
  std::uint32_t x0 = width, y0 = height, x1 = 0, y1 = 0;
  for (std::uint32_t y = 0; y < height; ++y) {
    for (std::uint32_t x = 0; x < width; ++x) {
      const size_t i = static_cast<size_t>(y) * width + x;
      if (held.data[i] == now.data[i]) continue;
      x0 = std::min(x0, x);
      y0 = std::min(y0, y);
      x1 = std::max(x1, x);
      y1 = std::max(y1, y);
    }
  }
  if (x0 == width) return std::nullopt;
  map_msgs::OccupancyGridUpdate update;
  update.header = now.header;
  update.x = static_cast<std::int32_t>(x0);
  update.y = static_cast<std::int32_t>(y0);
  update.width = x1 - x0 + 1;
  update.height = y1 - y0 + 1;
  update.data.reserve(static_cast<size_t>(update.width) * update.height);
  for (std::uint32_t y = y0; y <= y1; ++y) {
    const size_t row = static_cast<size_t>(y) * width;
    update.data.insert(update.data.end(), now.data.begin() + row + x0,
                       now.data.begin() + row + x1 + 1);
  }
  return update;
}

bool ApplyGridUpdate(const map_msgs::OccupancyGridUpdate& update, nav_msgs::OccupancyGrid* grid) {
  const std::int64_t width = grid->info.width, height = grid->info.height;
  if (update.x < 0 || update.y < 0 || update.x + static_cast<std::int64_t>(update.width) > width ||
      update.y + static_cast<std::int64_t>(update.height) > height ||
      update.data.size() != static_cast<size_t>(update.width) * update.height ||
      grid->data.size() != static_cast<size_t>(width * height)) {
    return false;
  }
  for (std::uint32_t j = 0; j < update.height; ++j) {
    std::copy(update.data.begin() + static_cast<std::ptrdiff_t>(j) * update.width,
              update.data.begin() + static_cast<std::ptrdiff_t>(j + 1) * update.width,
              grid->data.begin() + (update.y + j) * width + update.x);
  }
  return true;
}

}  // namespace gpmap::ros_bridge
