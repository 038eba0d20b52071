#include "evaluation.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>

namespace gpmap::evaluation {

HeldOutSplit MakeHeldOutSplit(int scans, std::uint64_t seed, double fraction, int block) {
  std::mt19937_64 random(seed);
  const int blocks = std::max(1, static_cast<int>(std::lround(fraction * scans / block)));
  std::vector<bool> held(scans, false);
  std::uniform_int_distribution<int> start(0, std::max(0, scans - block));
  for (int placed = 0, attempts = 0; placed < blocks && attempts < 10000; ++attempts) {
    const int s = start(random);
    bool overlaps = false;
    for (int i = s; i < std::min(scans, s + block); ++i) overlaps = overlaps || held[i];
    if (overlaps) continue;
    for (int i = s; i < std::min(scans, s + block); ++i) held[i] = true;
    ++placed;
  }
  HeldOutSplit split;
  for (int i = 0; i < scans; ++i) (held[i] ? split.test : split.train).push_back(i);
  return split;
}

std::vector<TestPoint> MakeTestPoints(const std::vector<LaserScan>& scans,
                                      const std::vector<int>& test_scans, std::uint64_t seed,
                                      double max_range) {
  std::mt19937_64 random(seed);
  std::vector<TestPoint> points;
  for (int index : test_scans) {
    const LaserScan& scan = scans[index];
    for (size_t b = 0; b < scan.ranges.size(); ++b) {
      const double d = scan.ranges[b];
      if (!std::isfinite(d) || d < scan.range_min || d >= scan.range_max || d > max_range) continue;
      const double angle = scan.pose.theta + scan.angle_min + b * scan.angle_increment;
      const double c = std::cos(angle), s = std::sin(angle);
      points.push_back({scan.pose.x + d * c, scan.pose.y + d * s, 1});
      const int free_points = std::max(1, static_cast<int>(d / 2));
      std::uniform_real_distribution<double> along(0.0, std::max(0.0, d - 0.1));
      for (int k = 0; k < free_points; ++k) {
        const double t = along(random);
        points.push_back({scan.pose.x + t * c, scan.pose.y + t * s, 0});
      }
    }
  }
  return points;
}

double RocAuc(const std::vector<double>& scores, const std::vector<int>& labels) {
  const size_t n = scores.size();
  std::vector<size_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return scores[a] < scores[b]; });
  // Mann-Whitney U with average ranks for ties.
  double positive_rank_sum = 0.0;
  size_t positives = 0;
  for (size_t i = 0; i < n;) {
    size_t j = i;
    while (j < n && scores[order[j]] == scores[order[i]]) ++j;
    const double average_rank = 0.5 * (i + 1 + j);  // ranks i+1 .. j
    for (size_t k = i; k < j; ++k) {
      if (labels[order[k]] == 1) {
        positive_rank_sum += average_rank;
        ++positives;
      }
    }
    i = j;
  }
  const size_t negatives = n - positives;
  if (positives == 0 || negatives == 0) return 0.5;
  return (positive_rank_sum - 0.5 * positives * (positives + 1.0)) /
         (static_cast<double>(positives) * negatives);
}

double MeanNegativeLogLikelihood(const std::vector<double>& probabilities,
                                 const std::vector<int>& labels, double clip) {
  double sum = 0.0;
  for (size_t i = 0; i < probabilities.size(); ++i) {
    const double p = std::clamp(probabilities[i], clip, 1.0 - clip);
    sum -= labels[i] == 1 ? std::log(p) : std::log(1.0 - p);
  }
  return probabilities.empty() ? 0.0 : sum / probabilities.size();
}

}  // namespace gpmap::evaluation
