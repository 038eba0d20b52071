#include "gpmap/map/frontiers.h"

#include <algorithm>
#include <cmath>

namespace gpmap {
namespace {

// Binary entropy in bits.
double Entropy(double p) {
  if (p <= 0.0 || p >= 1.0) return 0.0;
  return -(p * std::log2(p) + (1.0 - p) * std::log2(1.0 - p));
}

}  // namespace

std::vector<Frontier> FindFrontiers(const Eigen::VectorXd& probability, int width, int height,
                                    double min_x, double min_y, double resolution,
                                    double free_threshold, double occupied_threshold) {
  const std::int64_t cells = static_cast<std::int64_t>(width) * height;
  auto unknown = [&](std::int64_t c) {
    return probability[c] > free_threshold && probability[c] < occupied_threshold;
  };
  // Frontier cells: free with an unknown 4-neighbour inside the grid.
  std::vector<char> frontier(cells, 0);
  for (int j = 0; j < height; ++j) {
    for (int i = 0; i < width; ++i) {
      const std::int64_t c = static_cast<std::int64_t>(j) * width + i;
      if (!(probability[c] <= free_threshold)) continue;
      frontier[c] = (i > 0 && unknown(c - 1)) || (i + 1 < width && unknown(c + 1)) ||
                    (j > 0 && unknown(c - width)) || (j + 1 < height && unknown(c + width));
    }
  }
  // 8-connected components, flood fill with an explicit stack, cells visited in index order.
  std::vector<int> label(cells, -1);
  std::vector<Frontier> frontiers;
  std::vector<std::int64_t> stack;
  for (std::int64_t seed = 0; seed < cells; ++seed) {
    if (!frontier[seed] || label[seed] >= 0) continue;
    const int id = static_cast<int>(frontiers.size());
    Frontier& f = frontiers.emplace_back();  // no other frontier is added while f is in use
    std::vector<std::int64_t> gained;
    label[seed] = id;
    stack.push_back(seed);
    while (!stack.empty()) {
      const std::int64_t c = stack.back();
      stack.pop_back();
      f.cells.push_back(c);
      const int i = static_cast<int>(c % width), j = static_cast<int>(c / width);
      for (int dj = -1; dj <= 1; ++dj) {
        for (int di = -1; di <= 1; ++di) {
          const int ni = i + di, nj = j + dj;
          if ((di == 0 && dj == 0) || ni < 0 || nj < 0 || ni >= width || nj >= height) continue;
          const std::int64_t n = static_cast<std::int64_t>(nj) * width + ni;
          // Unknown 4-neighbours count towards the gain; diagonals only connect frontier cells.
          if ((di == 0 || dj == 0) && unknown(n)) gained.push_back(n);
          if (frontier[n] && label[n] < 0) {
            label[n] = id;
            stack.push_back(n);
          }
        }
      }
    }
    std::sort(f.cells.begin(), f.cells.end());
    std::sort(gained.begin(), gained.end());
    gained.erase(std::unique(gained.begin(), gained.end()), gained.end());
    for (std::int64_t n : gained) f.information_gain += Entropy(probability[n]);
    double sx = 0.0, sy = 0.0;
    for (std::int64_t c : f.cells) {
      sx += min_x + (static_cast<double>(c % width) + 0.5) * resolution;
      sy += min_y + (static_cast<double>(c / width) + 0.5) * resolution;
    }
    f.centroid_x = sx / static_cast<double>(f.cells.size());
    f.centroid_y = sy / static_cast<double>(f.cells.size());
  }
  std::stable_sort(frontiers.begin(), frontiers.end(), [](const Frontier& a, const Frontier& b) {
    return a.information_gain > b.information_gain;
  });
  return frontiers;
}

}  // namespace gpmap
