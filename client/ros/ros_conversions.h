// Conversions between ROS 1 messages and gpmap's wire types: a sensor_msgs/LaserScan with its
// sensor pose to a gpmap.v1.LaserScan and back, a tf transform to a 2D pose, a grid of the
// map to nav_msgs/OccupancyGrid the way map_server publishes maps, and the difference of two
// such grids as a map_msgs/OccupancyGridUpdate (what costmaps subscribe to between full maps).
//
// C++17 only (ROS 1's message headers do not compile as C++20). Stateless; thread-safe.
#ifndef GPMAP_CLIENT_ROS_ROS_CONVERSIONS_H_
#define GPMAP_CLIENT_ROS_ROS_CONVERSIONS_H_

#include <geometry_msgs/Transform.h>
#include <map_msgs/OccupancyGridUpdate.h>
#include <nav_msgs/OccupancyGrid.h>
#include <sensor_msgs/LaserScan.h>

#include <cstdint>
#include <optional>
#include <string>

#include "gpmap/v1/map_service.pb.h"
#include "gpmap_client.h"

namespace gpmap::ros_bridge {

// x, y and the yaw of the rotation (roll and pitch are ignored: gpmap maps a plane).
v1::Pose2D PoseFromTransform(const geometry_msgs::Transform& transform);
geometry_msgs::Transform TransformFromPose(const v1::Pose2D& pose);

// seq is the stamp in nanoseconds (see bag_scans.h); ranges, angles and range limits as they
// are (gpmap treats readings at or beyond range_max as no return, NaN and inf as invalid).
// max_range > 0 lowers range_max to it.
v1::LaserScan ScanToProto(const sensor_msgs::LaserScan& scan, const v1::Pose2D& sensor_pose,
                          const std::string& source_id, double max_range = 0.0);
// The message of a wire scan, stamped with its timestamp, in `frame_id`.
sensor_msgs::LaserScan ScanFromProto(const v1::LaserScan& scan, const std::string& frame_id);

// Which layer of a grid to publish.
enum class GridLayer { kProbability, kVariance };

// map_server's layout: row-major from the lower-left cell at info.origin, cells 0..100. For
// kProbability, round(100 p); for kVariance, round(100 v / prior_variance) clamped to 100.
// Either way -1 where the cell is unknown: its latent variance is at least
// unknown_variance_fraction of the prior variance (nothing observed near it). The grid must
// have been queried with variance.
nav_msgs::OccupancyGrid ToOccupancyGrid(const client::Grid& grid, GridLayer layer,
                                        double prior_variance, double unknown_variance_fraction,
                                        const std::string& frame_id, const ros::Time& stamp);
// The same of a grid kept by a watch (WatchMap).
nav_msgs::OccupancyGrid ToOccupancyGrid(const client::WatchedGrid& grid, GridLayer layer,
                                        double prior_variance, double unknown_variance_fraction,
                                        const std::string& frame_id, const ros::Time& stamp);

// The smallest window (x, y, width, height in cells) holding every cell where `now` differs
// from `held`, with now's values there; nullopt where they do not differ. Both grids must have
// the same size (checked: nullopt otherwise).
std::optional<map_msgs::OccupancyGridUpdate> GridUpdate(const nav_msgs::OccupancyGrid& held,
                                                        const nav_msgs::OccupancyGrid& now);
// Writes the update's window into `grid`; false (and `grid` unchanged) if it does not fit.
bool ApplyGridUpdate(const map_msgs::OccupancyGridUpdate& update, nav_msgs::OccupancyGrid* grid);

}  // namespace gpmap::ros_bridge

#endif  // GPMAP_CLIENT_ROS_ROS_CONVERSIONS_H_
