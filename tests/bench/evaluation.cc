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

Reliability ReliabilityDiagram(const std::vector<double>& probabilities,
                               const std::vector<int>& labels, int bins) {
  Reliability reliability;
  reliability.bins.resize(bins);
  std::vector<double> positives(bins, 0.0);
  for (size_t i = 0; i < probabilities.size(); ++i) {
    const double p = std::clamp(probabilities[i], 0.0, 1.0);
    const int b = std::min(bins - 1, static_cast<int>(p * bins));
    ++reliability.bins[b].count;
    reliability.bins[b].mean_prediction += p;
    positives[b] += labels[i] == 1 ? 1.0 : 0.0;
  }
  const double total = static_cast<double>(probabilities.size());
  for (int b = 0; b < bins; ++b) {
    ReliabilityBin& bin = reliability.bins[b];
    if (bin.count == 0) continue;
    bin.mean_prediction /= bin.count;
    bin.frequency = positives[b] / bin.count;
    reliability.expected_calibration_error +=
        bin.count / total * std::abs(bin.frequency - bin.mean_prediction);
  }
  return reliability;
}

RgbImage ReliabilityImage(const Reliability& reliability, int size) {
  RgbImage image(size, size);
  std::fill(image.pixels.begin(), image.pixels.end(), 255);
  const int margin = size / 16;
  const double span = size - 2.0 * margin;
  auto pixel_x = [&](double p) { return static_cast<int>(std::lround(margin + p * span)); };
  auto pixel_y = [&](double f) { return static_cast<int>(std::lround(size - margin - f * span)); };
  auto plot = [&](int x, int y, std::uint8_t r, std::uint8_t g, std::uint8_t b) {
    if (x >= 0 && y >= 0 && x < size && y < size) image.Set(x, y, r, g, b);
  };
  auto line = [&](double p0, double f0, double p1, double f1, std::uint8_t grey) {
    const int steps = static_cast<int>(span * 1.5) + 1;
    for (int k = 0; k <= steps; ++k) {
      const double t = static_cast<double>(k) / steps;
      plot(pixel_x(p0 + t * (p1 - p0)), pixel_y(f0 + t * (f1 - f0)), grey, grey, grey);
    }
  };
  // The frame and the diagonal.
  line(0, 0, 1, 0, 0);
  line(0, 0, 0, 1, 0);
  line(1, 0, 1, 1, 160);
  line(0, 1, 1, 1, 160);
  line(0, 0, 1, 1, 160);
  double total = 0.0;
  for (const ReliabilityBin& bin : reliability.bins) total += bin.count;
  const ReliabilityBin* previous = nullptr;
  for (const ReliabilityBin& bin : reliability.bins) {
    if (bin.count == 0) continue;
    if (previous != nullptr) {
      line(previous->mean_prediction, previous->frequency, bin.mean_prediction, bin.frequency, 60);
    }
    previous = &bin;
    const double radius = 2.0 + 0.1 * span * std::sqrt(bin.count / std::max(total, 1.0));
    const int cx = pixel_x(bin.mean_prediction), cy = pixel_y(bin.frequency);
    for (int dy = -static_cast<int>(radius); dy <= radius; ++dy) {
      for (int dx = -static_cast<int>(radius); dx <= radius; ++dx) {
        if (dx * dx + dy * dy <= radius * radius) plot(cx + dx, cy + dy, 200, 30, 30);
      }
    }
  }
  return image;
}

}  // namespace gpmap::evaluation
