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

#include "gpmap/io/image.h"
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

// Calibration: predicted probabilities in `bins` equal bins of [0, 1]; per bin the number of
// points, their mean prediction and the observed frequency of label 1. The expected calibration
// error is sum_b (n_b / n) |frequency_b - mean prediction_b|.
struct ReliabilityBin {
  int count = 0;
  double mean_prediction = 0.0;
  double frequency = 0.0;
};
struct Reliability {
  std::vector<ReliabilityBin> bins;
  double expected_calibration_error = 0.0;
};
Reliability ReliabilityDiagram(const std::vector<double>& probabilities,
                               const std::vector<int>& labels, int bins = 10);

// A reliability diagram as a picture: the diagonal (perfect calibration) in grey, each bin's
// observed frequency against its mean prediction as a dot whose area follows the bin's share of
// the points, joined by a line, on a white square of `size` pixels.
RgbImage ReliabilityImage(const Reliability& reliability, int size = 320);

}  // namespace gpmap::evaluation

#endif  // GPMAP_TESTS_BENCH_EVALUATION_H_
