// A simulator of planar laser mapping (the thesis's figs 5.5-5.9 setting): worlds made of walls,
// boxes and discs; a trajectory; a laser that ray-casts into the world with Gaussian range
// noise; CARMEN logs of the scans; and the ground-truth occupancy raster to score maps against.
//
// SimulatedWorld is a value type; const methods are thread-safe. Simulation is deterministic for
// a given seed.
#ifndef GPMAP_SIM_SIMULATOR_H_
#define GPMAP_SIM_SIMULATOR_H_

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "gpmap/io/laser_scan.h"

namespace gpmap {

class SimulatedWorld {
 public:
  void AddWall(const Eigen::Vector2d& a, const Eigen::Vector2d& b);
  // An axis-aligned rectangle's four walls.
  void AddBox(double x0, double y0, double x1, double y1);
  void AddDisc(const Eigen::Vector2d& centre, double radius);

  // Distance from `origin` along the unit `direction` to the first surface; infinity if none.
  double Cast(const Eigen::Vector2d& origin, const Eigen::Vector2d& direction) const;
  // Whether p lies within `thickness` of a surface.
  bool IsOccupied(const Eigen::Vector2d& p, double thickness) const;
  // The bounding box of all surfaces: min x, min y, max x, max y.
  Eigen::Vector4d Bounds() const;

  // The thesis-like 10 x 10 m room: outer walls, three boxes and two discs.
  static SimulatedWorld ThesisRoom();

 private:
  struct Wall {
    Eigen::Vector2d a, b;
  };
  struct Disc {
    Eigen::Vector2d centre;
    double radius;
  };
  std::vector<Wall> walls_;
  std::vector<Disc> discs_;
};

struct SimulatedLaser {
  int beams = 6;
  double angle_min = -1.5707963267948966;  // relative to the heading
  double angle_max = 1.5707963267948966;   // inclusive: beams spread evenly over [min, max]
  double range_max = 8.0;                  // readings at or beyond it are "no return"
  double range_noise = 0.01;               // standard deviation, metres

  absl::Status Validate() const;
};

// A closed loop of `poses` poses through the ThesisRoom's free space, heading along the path.
std::vector<Pose2> ThesisTrajectory(int poses);

// One scan per pose. A beam that hits nothing within range_max reads range_max (no return).
std::vector<LaserScan> SimulateScans(const SimulatedWorld& world, const std::vector<Pose2>& poses,
                                     const SimulatedLaser& laser, std::uint64_t seed);

// Writes the scans as CARMEN ROBOTLASER1 records (which carry the beam geometry), readable by
// ReadCarmenLog(). Written to a temporary file and renamed. Errors: kInternal on I/O.
absl::Status WriteCarmenLog(const std::string& path, const std::vector<LaserScan>& scans);

// Ground truth on the grid of cell centres x = min_x + (i + 1/2) resolution (i < columns),
// likewise y: 1 where a surface is within half a cell (plus `thickness`), else 0.
Eigen::MatrixXd TruthRaster(const SimulatedWorld& world, double min_x, double min_y,
                            double resolution, int columns, int rows, double thickness = 0.0);

}  // namespace gpmap

#endif  // GPMAP_SIM_SIMULATOR_H_
