// The held-out-beam protocol of docs/evaluation.md (Ramos & Ott's, for Hilbert maps) and its
// scores, shared by the comparison programs in tests/bench/.
//
//   split   hold out ~10 % of the scans as blocks of 40 consecutive scans at random starts
//   points  every held-out beam with a return at range d <= 40 m gives its endpoint (label 1)
//           and max(1, int(d / 2)) free points drawn uniformly on [0, d - 0.1] (label 0)
//   scores  ROC AUC, and the mean negative log likelihood with p clipped to [1e-3, 1 - 1e-3]
//
// Pure functions, deterministic for a seed; thread-safe.
#ifndef GPMAP_TESTS_BENCH_EVALUATION_H_
#define GPMAP_TESTS_BENCH_EVALUATION_H_

#include <cstdint>
#include <vector>

#include "gpmap/io/laser_scan.h"

namespace gpmap::evaluation {

struct HeldOutSplit {
  std::vector<int> train;  // scan indices, increasing
  std::vector<int> test;
};

HeldOutSplit MakeHeldOutSplit(int scans, std::uint64_t seed, double fraction = 0.1, int block = 40);

struct TestPoint {
  double x, y;
  int label;  // 1 occupied, 0 free
};

std::vector<TestPoint> MakeTestPoints(const std::vector<LaserScan>& scans,
                                      const std::vector<int>& test_scans, std::uint64_t seed,
                                      double max_range = 40.0);

// Area under the ROC curve of `scores` for `labels` (1 positive), ties counted as half.
double RocAuc(const std::vector<double>& scores, const std::vector<int>& labels);
double MeanNegativeLogLikelihood(const std::vector<double>& probabilities,
                                 const std::vector<int>& labels, double clip = 1e-3);

}  // namespace gpmap::evaluation

#endif  // GPMAP_TESTS_BENCH_EVALUATION_H_
