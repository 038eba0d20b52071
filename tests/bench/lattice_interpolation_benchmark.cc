// How far would a query cache be from the exact answer (issue 15, item 3)? For a saved map,
// takes up to 40 level-0 tiles that hold data, computes the exact latent mean and variance on
// lattices of spacing 5, 2.5 and 1.25 cm over each, and compares p from a bilinear and from a
// Catmull-Rom bicubic interpolation of mean and variance with the exact p at 500 random points
// per tile. Prints the median, 99th percentile and largest |p - p_exact| and the share above
// 1e-3 (the bar); then the same for bilinear interpolation only in the cells whose
// interpolated centre is within a tolerance of the exact p at the centre (a cache that leaves
// the other cells to the GP), with the share of points that would be left to the GP.
// tests/bench/README.md quotes it.
// Usage: lattice_interpolation_benchmark SNAPSHOT   (e.g. gpmap-replay --save-snapshot)
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <utility>
#include <vector>

#include "gpmap/map/occupancy_map.h"

namespace {

// Catmull-Rom through p1 (t = 0) and p2 (t = 1).
double CatmullRom(double t, double p0, double p1, double p2, double p3) {
  return p1 +
         0.5 * t * (p2 - p0 + t * (2 * p0 - 5 * p1 + 4 * p2 - p3 + t * (3 * (p1 - p2) + p3 - p0)));
}

constexpr double kTolerances[3] = {1e-4, 2.5e-4, 5e-4};

void Report(double spacing, const char* method, std::vector<double> errors) {
  std::sort(errors.begin(), errors.end());
  const auto over = std::count_if(errors.begin(), errors.end(), [](double e) { return e > 1e-3; });
  std::printf("| %.4g m | %s | %.1e | %.1e | %.1e | %.1f %% |\n", spacing, method,
              errors[errors.size() / 2], errors[errors.size() * 99 / 100], errors.back(),
              100.0 * static_cast<double>(over) / static_cast<double>(errors.size()));
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s SNAPSHOT\n", argv[0]);
    return 2;
  }
  auto map = gpmap::OccupancyMap::LoadSnapshot(argv[1], {.memory_budget = 0});
  if (!map.ok()) {
    std::fprintf(stderr, "%s\n", std::string(map.status().message()).c_str());
    return 1;
  }
  const double side = (*map)->options().tile_size;
  std::vector<std::pair<int, int>> tiles;
  for (const gpmap::SubmapInfo& submap : (*map)->Submaps()) {
    if (submap.observations == 0) continue;
    tiles.emplace_back(static_cast<int>(std::floor(submap.min_x / side)),
                       static_cast<int>(std::floor(submap.min_y / side)));
  }
  std::sort(tiles.begin(), tiles.end());
  tiles.erase(std::unique(tiles.begin(), tiles.end()), tiles.end());
  std::mt19937 random(1);
  std::shuffle(tiles.begin(), tiles.end(), random);
  tiles.resize(std::min<size_t>(tiles.size(), 40));
  std::printf("| spacing | interpolation | median | p99 | max | above 1e-3 |\n");
  std::printf("|---|---|---|---|---|---|\n");
  for (const double spacing : {0.05, 0.025, 0.0125}) {
    const int cells = static_cast<int>(std::lround(side / spacing));
    const int nodes = cells + 3;  // one more ring on each side for the bicubic stencil
    std::vector<double> bilinear, bicubic;
    // Cells whose interpolated centre is within a tolerance of the exact p there: the errors of
    // the probes in them, and how many probes fell in the other cells (left to the GP).
    std::vector<double> checked[3];
    int left_to_gp[3] = {0, 0, 0};
    for (const auto& [tx, ty] : tiles) {
      const double x0 = tx * side, y0 = ty * side;
      Eigen::Matrix2Xd lattice(2, nodes * nodes);
      for (int j = 0; j < nodes; ++j) {
        for (int i = 0; i < nodes; ++i)
          lattice.col(j * nodes + i) << x0 + (i - 1) * spacing, y0 + (j - 1) * spacing;
      }
      auto at_nodes = (*map)->Query(lattice);
      Eigen::Matrix2Xd centres(2, cells * cells);
      for (int j = 0; j < cells; ++j) {
        for (int i = 0; i < cells; ++i)
          centres.col(j * cells + i) << x0 + (i + 0.5) * spacing, y0 + (j + 0.5) * spacing;
      }
      auto at_centres = (*map)->Query(centres);
      std::vector<double> centre_error(cells * cells);
      std::uniform_real_distribution<double> uniform(0.0, side);
      Eigen::Matrix2Xd probes(2, 500);
      for (int k = 0; k < probes.cols(); ++k)
        probes.col(k) << x0 + uniform(random), y0 + uniform(random);
      auto exact = (*map)->Query(probes);
      if (!at_nodes.ok() || !exact.ok()) return 1;
      auto node = [&](const Eigen::VectorXd& v, int i, int j) {
        return v[(j + 1) * nodes + i + 1];
      };
      for (int j = 0; j < cells; ++j) {
        for (int i = 0; i < cells; ++i) {
          auto avg = [&](const Eigen::VectorXd& v) {
            return 0.25 *
                   (node(v, i, j) + node(v, i + 1, j) + node(v, i, j + 1) + node(v, i + 1, j + 1));
          };
          centre_error[j * cells + i] =
              std::abs((*map)->Probability(avg(at_nodes->mean), avg(at_nodes->variance)) -
                       at_centres->probability[j * cells + i]);
        }
      }
      for (int k = 0; k < probes.cols(); ++k) {
        const double fx = (probes(0, k) - x0) / spacing, fy = (probes(1, k) - y0) / spacing;
        const int i = std::min(cells - 1, static_cast<int>(fx));
        const int j = std::min(cells - 1, static_cast<int>(fy));
        const double a = fx - i, b = fy - j;
        auto linear = [&](const Eigen::VectorXd& v) {
          return (1 - a) * (1 - b) * node(v, i, j) + a * (1 - b) * node(v, i + 1, j) +
                 (1 - a) * b * node(v, i, j + 1) + a * b * node(v, i + 1, j + 1);
        };
        auto cubic = [&](const Eigen::VectorXd& v) {
          double rows[4];
          for (int r = 0; r < 4; ++r) {
            rows[r] = CatmullRom(a, node(v, i - 1, j - 1 + r), node(v, i, j - 1 + r),
                                 node(v, i + 1, j - 1 + r), node(v, i + 2, j - 1 + r));
          }
          return CatmullRom(b, rows[0], rows[1], rows[2], rows[3]);
        };
        const double p = exact->probability[k];
        const double linear_error = std::abs(
            (*map)->Probability(linear(at_nodes->mean), std::max(0.0, linear(at_nodes->variance))) -
            p);
        bilinear.push_back(linear_error);
        for (int t = 0; t < 3; ++t) {
          if (centre_error[j * cells + i] <= kTolerances[t])
            checked[t].push_back(linear_error);
          else
            ++left_to_gp[t];
        }
        bicubic.push_back(std::abs(
            (*map)->Probability(cubic(at_nodes->mean), std::max(0.0, cubic(at_nodes->variance))) -
            p));
      }
    }
    Report(spacing, "bilinear", bilinear);
    Report(spacing, "bicubic (Catmull-Rom)", bicubic);
    for (int t = 0; t < 3; ++t) {
      char method[128];
      std::snprintf(
          method, sizeof(method),
          "bilinear where the centre is within %.1e (%.1f %% of points left to the GP)",
          kTolerances[t],
          100.0 * left_to_gp[t] / (left_to_gp[t] + static_cast<double>(checked[t].size())));
      Report(spacing, method, checked[t]);
    }
  }
  return 0;
}
