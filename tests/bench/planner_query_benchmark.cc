// What planners' queries cost (issue 16), on a saved map: the same points queried plainly and
// with QueryOptions::gradients, in batches of 100 (a planner's call) and in one batch of all
// the points (points per second and the ratio); then path checks (QueryPaths) of random
// 10-segment polylines of 1 m segments at 5 cm spacing, one path per call and 100 per call
// (paths per second). tests/bench/README.md quotes it.
// Usage: planner_query_benchmark SNAPSHOT [--points N]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "gpmap/map/occupancy_map.h"

namespace {

// Points per second of querying `points` in batches of `batch`, the best of three runs.
double Rate(const gpmap::OccupancyMap& map, const Eigen::Matrix2Xd& points, int batch,
            bool gradients) {
  double best = 0.0;
  for (int run = 0; run < 3; ++run) {
    const auto start = std::chrono::steady_clock::now();
    for (Eigen::Index first = 0; first < points.cols(); first += batch) {
      const Eigen::Index count = std::min<Eigen::Index>(batch, points.cols() - first);
      auto result = map.Query(points.middleCols(first, count), {.gradients = gradients});
      if (!result.ok()) {
        std::fprintf(stderr, "%s\n", std::string(result.status().message()).c_str());
        std::exit(1);
      }
    }
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    best = std::max(best, static_cast<double>(points.cols()) / seconds);
  }
  return best;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s SNAPSHOT [--points N]\n", argv[0]);
    return 2;
  }
  int count = 100'000;
  for (int a = 2; a + 1 < argc; a += 2) {
    if (std::strcmp(argv[a], "--points") == 0) count = std::atoi(argv[a + 1]);
  }
  auto map = gpmap::OccupancyMap::LoadSnapshot(argv[1], {.memory_budget = 0});
  if (!map.ok()) {
    std::fprintf(stderr, "%s\n", std::string(map.status().message()).c_str());
    return 1;
  }
  // Points in the squares of submaps that hold data, uniformly.
  std::vector<gpmap::SubmapInfo> squares;
  for (const gpmap::SubmapInfo& submap : (*map)->Submaps()) {
    if (submap.observations > 0) squares.push_back(submap);
  }
  std::mt19937 random(1);
  std::uniform_int_distribution<size_t> pick(0, squares.size() - 1);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  Eigen::Matrix2Xd points(2, count);
  for (int k = 0; k < count; ++k) {
    const gpmap::SubmapInfo& s = squares[pick(random)];
    points.col(k) << s.min_x + unit(random) * (s.max_x - s.min_x),
        s.min_y + unit(random) * (s.max_y - s.min_y);
  }
  std::printf("| batch | plain, points/s | with gradients, points/s | cost of the gradients |\n");
  std::printf("|---|---|---|---|\n");
  for (const int batch : {100, count}) {
    const double plain = Rate(**map, points, batch, false);
    const double gradients = Rate(**map, points, batch, true);
    std::printf("| %d | %.3g | %.3g | %.2fx |\n", batch, plain, gradients, plain / gradients);
  }
  // Polylines: a random walk of 1 m steps from a random point of the mapped squares.
  std::vector<Eigen::Matrix2Xd> paths(200, Eigen::Matrix2Xd(2, 11));
  std::uniform_real_distribution<double> heading(0.0, 2.0 * M_PI);
  for (Eigen::Matrix2Xd& path : paths) {
    const gpmap::SubmapInfo& s = squares[pick(random)];
    path.col(0) << s.min_x + unit(random) * (s.max_x - s.min_x),
        s.min_y + unit(random) * (s.max_y - s.min_y);
    for (int k = 1; k < path.cols(); ++k) {
      const double angle = heading(random);
      path.col(k) = path.col(k - 1) + Eigen::Vector2d(std::cos(angle), std::sin(angle));
    }
  }
  std::printf("\n| paths per call | paths/s | ms per call |\n|---|---|---|\n");
  for (const size_t per_call : {size_t{1}, size_t{100}}) {
    const auto start = std::chrono::steady_clock::now();
    for (size_t first = 0; first < paths.size(); first += per_call) {
      const std::vector<Eigen::Matrix2Xd> batch(
          paths.begin() + first, paths.begin() + std::min(paths.size(), first + per_call));
      auto result = (*map)->QueryPaths(batch, 0.05);
      if (!result.ok()) {
        std::fprintf(stderr, "%s\n", std::string(result.status().message()).c_str());
        return 1;
      }
    }
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::printf("| %zu | %.3g | %.3g |\n", per_call, paths.size() / seconds,
                1e3 * seconds / (paths.size() / per_call));
  }
  return 0;
}
