// Frontiers (issue 16, item 4): FindFrontiers on a grid worked out by hand, and
// OccupancyMap::QueryFrontiers against a brute-force scan of the same QueryGrid — the same
// frontier cells, grouped into maximal 8-connected sets, with the gains recomputed.
#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <vector>

#include "gpmap/map/frontiers.h"
#include "gpmap/map/occupancy_map.h"
#include "gpmap/sim/simulator.h"

namespace gpmap {
namespace {

double Bits(double p) { return -(p * std::log2(p) + (1 - p) * std::log2(1 - p)); }

TEST(FrontierTest, AGridWorkedOutByHand) {
  // 5 x 3, row 0 at the bottom:  F F U O F
  //                              F F U O F
  //                              F F F O U
  // F = 0.1 (free), U = 0.5 / 0.6 (unknown), O = 0.9 (occupied).
  const int width = 5, height = 3;
  Eigen::VectorXd p(width * height);
  p << 0.1, 0.1, 0.1, 0.9, 0.6,  //
      0.1, 0.1, 0.5, 0.9, 0.1,   //
      0.1, 0.1, 0.5, 0.9, 0.1;
  const std::vector<Frontier> frontiers =
      FindFrontiers(p, width, height, 10.0, 20.0, 0.5, 0.3, 0.7);
  ASSERT_EQ(frontiers.size(), 2u);
  // Left: (1,1), (1,2) beside the unknown column, and (2,0) below it — 8-connected.
  // Gain: the unknown cells (2,1) and (2,2), each 1 bit.
  EXPECT_EQ(frontiers[0].cells, (std::vector<std::int64_t>{2, 6, 11}));
  EXPECT_NEAR(frontiers[0].information_gain, 2.0, 1e-12);
  EXPECT_NEAR(frontiers[0].centroid_x, 10.0 + 0.5 * (2.5 + 1.5 + 1.5) / 3.0, 1e-12);
  EXPECT_NEAR(frontiers[0].centroid_y, 20.0 + 0.5 * (0.5 + 1.5 + 2.5) / 3.0, 1e-12);
  // Right: (4,1) above the unknown (4,0) of p = 0.6.
  EXPECT_EQ(frontiers[1].cells, (std::vector<std::int64_t>{9}));
  EXPECT_NEAR(frontiers[1].information_gain, Bits(0.6), 1e-12);
  EXPECT_NEAR(frontiers[1].centroid_x, 10.0 + 0.5 * 4.5, 1e-12);
}

TEST(FrontierTest, QueryFrontiersMatchesABruteForceScanOfTheGrid) {
  auto map = OccupancyMap::Create({});
  ASSERT_TRUE(map.ok());
  // A few scans from one corner: much of the room is still unknown.
  SimulatedLaser laser;
  laser.beams = 90;
  laser.range_max = 4.0;
  for (const LaserScan& scan :
       SimulateScans(SimulatedWorld::ThesisRoom(), ThesisTrajectory(6), laser, 7)) {
    ASSERT_TRUE((*map)->Insert(scan).ok());
  }
  const GridSpec grid = GridSpec::Covering(-1.0, -1.0, 11.0, 11.0, 0.1);
  auto frontiers = (*map)->QueryFrontiers(grid);
  ASSERT_TRUE(frontiers.ok()) << frontiers.status();
  auto values = (*map)->QueryGrid(grid);
  ASSERT_TRUE(values.ok());
  const Eigen::VectorXd& p = values->probability;
  const double free = (*map)->options().free_threshold;
  const double occupied = (*map)->options().occupied_threshold;
  auto unknown = [&](int i, int j) {
    if (i < 0 || j < 0 || i >= grid.width || j >= grid.height) return false;
    const double v = p[j * grid.width + i];
    return v > free && v < occupied;
  };
  std::set<std::int64_t> expected;
  for (int j = 0; j < grid.height; ++j) {
    for (int i = 0; i < grid.width; ++i) {
      if (p[j * grid.width + i] <= free &&
          (unknown(i - 1, j) || unknown(i + 1, j) || unknown(i, j - 1) || unknown(i, j + 1)))
        expected.insert(static_cast<std::int64_t>(j) * grid.width + i);
    }
  }
  ASSERT_GT(expected.size(), 20u);
  std::set<std::int64_t> found;
  std::vector<int> owner(grid.cells(), -1);
  for (size_t f = 0; f < frontiers->size(); ++f) {
    for (std::int64_t c : (*frontiers)[f].cells) {
      EXPECT_TRUE(found.insert(c).second) << "cell " << c << " in two frontiers";
      owner[c] = static_cast<int>(f);
    }
  }
  EXPECT_EQ(found, expected);
  double previous_gain = INFINITY;
  for (size_t f = 0; f < frontiers->size(); ++f) {
    const Frontier& frontier = (*frontiers)[f];
    // Largest gain first, and the gain recomputed from the frontier's unknown neighbours.
    EXPECT_LE(frontier.information_gain, previous_gain);
    previous_gain = frontier.information_gain;
    std::set<std::int64_t> neighbours;
    double sx = 0.0, sy = 0.0;
    for (std::int64_t c : frontier.cells) {
      const int i = static_cast<int>(c % grid.width), j = static_cast<int>(c / grid.width);
      sx += grid.min_x + (i + 0.5) * grid.resolution;
      sy += grid.min_y + (j + 0.5) * grid.resolution;
      for (const auto& [di, dj] : {std::pair{-1, 0}, {1, 0}, {0, -1}, {0, 1}}) {
        if (unknown(i + di, j + dj)) neighbours.insert((j + dj) * grid.width + i + di);
      }
      // Maximal: no 8-neighbour that is a frontier cell belongs to another frontier.
      for (int dj = -1; dj <= 1; ++dj) {
        for (int di = -1; di <= 1; ++di) {
          const int ni = i + di, nj = j + dj;
          if (ni < 0 || nj < 0 || ni >= grid.width || nj >= grid.height) continue;
          const int other = owner[nj * grid.width + ni];
          if (other >= 0) {
            EXPECT_EQ(other, static_cast<int>(f));
          }
        }
      }
    }
    double gain = 0.0;
    for (std::int64_t n : neighbours) gain += Bits(p[n]);
    EXPECT_NEAR(frontier.information_gain, gain, 1e-9);
    EXPECT_NEAR(frontier.centroid_x, sx / frontier.cells.size(), 1e-9);
    EXPECT_NEAR(frontier.centroid_y, sy / frontier.cells.size(), 1e-9);
  }
  // min_cells leaves the small ones out.
  auto large = (*map)->QueryFrontiers(grid, 10);
  ASSERT_TRUE(large.ok());
  for (const Frontier& f : *large) EXPECT_GE(f.cells.size(), 10u);
  EXPECT_LT(large->size(), frontiers->size());
}

}  // namespace
}  // namespace gpmap
