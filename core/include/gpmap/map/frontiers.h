// Frontiers for exploration: on a grid of the map's answers, the free cells (p at or below the
// free threshold) with an unknown 4-neighbour (p strictly between the thresholds), grouped by
// 8-connectivity. Each frontier has its cells, their centroid, and an expected information
// gain: the summed binary entropy, in bits, of the distinct unknown cells 4-adjacent to it (what
// observing the space beyond it would resolve, in the spirit of the GP exploration literature's
// entropy-based gains, e.g. Ghaffari Jadidi et al.'s I-GPOM).
//
// Thread-safety: a stateless function.
#ifndef GPMAP_MAP_FRONTIERS_H_
#define GPMAP_MAP_FRONTIERS_H_

#include <Eigen/Core>
#include <cstdint>
#include <vector>

namespace gpmap {

struct Frontier {
  std::vector<std::int64_t> cells;  // grid indices (row-major, i + j * width), ascending
  double centroid_x = 0.0, centroid_y = 0.0;
  double information_gain = 0.0;  // bits
};

// `probability` row-major over a width x height grid of cells of `resolution` with its
// lower-left corner at (min_x, min_y). Frontiers come ordered by information gain, largest
// first (ties by their first cell).
std::vector<Frontier> FindFrontiers(const Eigen::VectorXd& probability, int width, int height,
                                    double min_x, double min_y, double resolution,
                                    double free_threshold, double occupied_threshold);

}  // namespace gpmap

#endif  // GPMAP_MAP_FRONTIERS_H_
