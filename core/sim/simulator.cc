#include "gpmap/sim/simulator.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <numbers>
#include <random>

namespace gpmap {

void SimulatedWorld::AddWall(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  walls_.push_back({a, b});
}

void SimulatedWorld::AddBox(double x0, double y0, double x1, double y1) {
  AddWall({x0, y0}, {x1, y0});
  AddWall({x1, y0}, {x1, y1});
  AddWall({x1, y1}, {x0, y1});
  AddWall({x0, y1}, {x0, y0});
}

void SimulatedWorld::AddDisc(const Eigen::Vector2d& centre, double radius) {
  discs_.push_back({centre, radius});
}

double SimulatedWorld::Cast(const Eigen::Vector2d& origin, const Eigen::Vector2d& direction) const {
  double best = std::numeric_limits<double>::infinity();
  for (const Wall& wall : walls_) {
    const Eigen::Vector2d e = wall.b - wall.a;
    const double denominator = direction.x() * e.y() - direction.y() * e.x();
    if (std::abs(denominator) < 1e-12) continue;  // parallel
    const Eigen::Vector2d w = wall.a - origin;
    const double t = (w.x() * e.y() - w.y() * e.x()) / denominator;
    const double s = (w.x() * direction.y() - w.y() * direction.x()) / denominator;
    if (t > 1e-9 && s >= 0 && s <= 1) best = std::min(best, t);
  }
  for (const Disc& disc : discs_) {
    const Eigen::Vector2d w = origin - disc.centre;
    const double b = w.dot(direction);
    const double c = w.squaredNorm() - disc.radius * disc.radius;
    const double discriminant = b * b - c;
    if (discriminant < 0) continue;
    const double root = std::sqrt(discriminant);
    // The first crossing in front of the origin (from outside: -b - root; inside: -b + root).
    const double t = -b - root > 1e-9 ? -b - root : -b + root;
    if (t > 1e-9) best = std::min(best, t);
  }
  return best;
}

bool SimulatedWorld::IsOccupied(const Eigen::Vector2d& p, double thickness) const {
  for (const Wall& wall : walls_) {
    const Eigen::Vector2d e = wall.b - wall.a;
    const double t = std::clamp((p - wall.a).dot(e) / e.squaredNorm(), 0.0, 1.0);
    if ((wall.a + t * e - p).norm() <= thickness) return true;
  }
  for (const Disc& disc : discs_) {
    if (std::abs((p - disc.centre).norm() - disc.radius) <= thickness) return true;
  }
  return false;
}

Eigen::Vector4d SimulatedWorld::Bounds() const {
  const double inf = std::numeric_limits<double>::infinity();
  Eigen::Vector4d bounds(inf, inf, -inf, -inf);
  auto include = [&](const Eigen::Vector2d& p) {
    bounds[0] = std::min(bounds[0], p.x());
    bounds[1] = std::min(bounds[1], p.y());
    bounds[2] = std::max(bounds[2], p.x());
    bounds[3] = std::max(bounds[3], p.y());
  };
  for (const Wall& wall : walls_) {
    include(wall.a);
    include(wall.b);
  }
  for (const Disc& disc : discs_) {
    include(disc.centre - Eigen::Vector2d::Constant(disc.radius));
    include(disc.centre + Eigen::Vector2d::Constant(disc.radius));
  }
  return bounds;
}

SimulatedWorld SimulatedWorld::ThesisRoom() {
  SimulatedWorld world;
  world.AddBox(0, 0, 10, 10);
  world.AddBox(6.0, 2.0, 7.5, 3.2);
  world.AddBox(6.0, 5.5, 7.5, 6.7);
  world.AddBox(2.0, 7.0, 3.5, 8.0);
  world.AddDisc({3.0, 3.0}, 0.6);
  world.AddDisc({8.4, 4.3}, 0.35);
  return world;
}

absl::Status SimulatedLaser::Validate() const {
  if (beams < 1) return absl::InvalidArgumentError("beams must be >= 1");
  if (!(angle_max >= angle_min) || !std::isfinite(angle_min) || !std::isfinite(angle_max)) {
    return absl::InvalidArgumentError("need finite angle_min <= angle_max");
  }
  if (beams > 1 && angle_max == angle_min)
    return absl::InvalidArgumentError("several beams need a field of view");
  if (!(range_max > 0) || !(range_noise >= 0)) {
    return absl::InvalidArgumentError("range_max must be > 0 and range_noise >= 0");
  }
  return absl::OkStatus();
}

std::vector<Pose2> ThesisTrajectory(int poses) {
  std::vector<Pose2> trajectory;
  for (int k = 0; k < poses; ++k) {
    const double s = 2.0 * std::numbers::pi * k / poses;
    const double x = 5.0 - 3.2 * std::cos(s);
    const double y = 5.0 + 2.9 * std::sin(s) * std::cos(0.5 * s);
    // Heading along the path: the derivative of (x, y) with respect to s.
    const double dx = 3.2 * std::sin(s);
    const double dy =
        2.9 * (std::cos(s) * std::cos(0.5 * s) - 0.5 * std::sin(s) * std::sin(0.5 * s));
    trajectory.push_back({x, y, std::atan2(dy, dx)});
  }
  return trajectory;
}

std::vector<LaserScan> SimulateScans(const SimulatedWorld& world, const std::vector<Pose2>& poses,
                                     const SimulatedLaser& laser, std::uint64_t seed) {
  std::mt19937_64 random(seed);
  std::normal_distribution<double> noise(0.0, laser.range_noise);
  const double increment =
      laser.beams > 1 ? (laser.angle_max - laser.angle_min) / (laser.beams - 1) : 1.0;
  std::vector<LaserScan> scans;
  for (size_t k = 0; k < poses.size(); ++k) {
    LaserScan scan;
    scan.pose = poses[k];
    scan.timestamp = static_cast<double>(k);
    scan.angle_min = laser.angle_min;
    scan.angle_increment = increment;
    scan.range_min = 0.0;
    scan.range_max = laser.range_max;
    scan.source_id = "simulator";
    scan.seq = k;
    const Eigen::Vector2d origin(poses[k].x, poses[k].y);
    for (int b = 0; b < laser.beams; ++b) {
      const double angle = poses[k].theta + laser.angle_min + b * increment;
      const double hit = world.Cast(origin, {std::cos(angle), std::sin(angle)});
      scan.ranges.push_back(hit < laser.range_max ? std::max(0.0, hit + noise(random))
                                                  : laser.range_max);
    }
    scans.push_back(std::move(scan));
  }
  return scans;
}

absl::Status WriteCarmenLog(const std::string& path, const std::vector<LaserScan>& scans) {
  const std::string temporary = path + ".tmp";
  FILE* file = std::fopen(temporary.c_str(), "w");
  if (!file) return absl::InternalError("cannot open " + temporary + " for writing");
  std::fprintf(file, "# gpmap-sim: ROBOTLASER1 records, laser pose = robot pose\n");
  for (const LaserScan& scan : scans) {
    const double fov = scan.angle_increment * (scan.ranges.size() - 1);
    std::fprintf(file, "ROBOTLASER1 0 %.17g %.17g %.17g %.17g 0.01 0 %zu", scan.angle_min, fov,
                 scan.angle_increment, scan.range_max, scan.ranges.size());
    for (double range : scan.ranges) std::fprintf(file, " %.9g", range);
    std::fprintf(file, " 0 %.17g %.17g %.17g %.17g %.17g %.17g 0 0 0 0 0 %.17g gpmap-sim %.17g\n",
                 scan.pose.x, scan.pose.y, scan.pose.theta, scan.pose.x, scan.pose.y,
                 scan.pose.theta, scan.timestamp, scan.timestamp);
  }
  const bool failed = std::ferror(file) != 0;
  if (std::fclose(file) != 0 || failed) return absl::InternalError("cannot write " + temporary);
  std::error_code error;
  std::filesystem::rename(temporary, path, error);
  if (error) return absl::InternalError("cannot rename " + temporary + ": " + error.message());
  return absl::OkStatus();
}

Eigen::MatrixXd TruthRaster(const SimulatedWorld& world, double min_x, double min_y,
                            double resolution, int columns, int rows, double thickness) {
  Eigen::MatrixXd truth(columns, rows);
  for (int i = 0; i < columns; ++i) {
    for (int j = 0; j < rows; ++j) {
      const Eigen::Vector2d centre(min_x + (i + 0.5) * resolution, min_y + (j + 0.5) * resolution);
      truth(i, j) = world.IsOccupied(centre, 0.5 * resolution + thickness) ? 1.0 : 0.0;
    }
  }
  return truth;
}

}  // namespace gpmap
