// The held-out protocol: split shape, test points on their beams, and AUC against brute force.
#include "evaluation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace gpmap::evaluation {
namespace {

TEST(EvaluationTest, SplitHoldsOutBlocksOfFortyConsecutiveScans) {
  const HeldOutSplit split = MakeHeldOutSplit(910, 5);
  EXPECT_EQ(split.train.size() + split.test.size(), 910u);
  EXPECT_EQ(split.test.size() % 40, 0u);
  EXPECT_NEAR(split.test.size() / 910.0, 0.1, 0.05);
  // Runs of consecutive held-out indices are multiples of 40 long.
  size_t run = 1;
  for (size_t i = 1; i <= split.test.size(); ++i) {
    if (i < split.test.size() && split.test[i] == split.test[i - 1] + 1) {
      ++run;
    } else {
      EXPECT_EQ(run % 40, 0u);
      run = 1;
    }
  }
  EXPECT_EQ(MakeHeldOutSplit(910, 5).test, split.test);  // deterministic
}

TEST(EvaluationTest, TestPointsLieOnTheirBeams) {
  LaserScan scan;
  scan.pose = {1.0, -2.0, 0.3};
  scan.angle_min = -0.5;
  scan.angle_increment = 0.5;
  scan.range_max = 80.0;
  scan.ranges = {7.0, 81.0, 0.5, 45.0};  // a return, no return, a short one, beyond 40 m
  const auto points = MakeTestPoints({scan}, {0}, 3);
  // 7 m: endpoint + 3 free points; 0.5 m: endpoint + 1 free point.
  ASSERT_EQ(points.size(), 6u);
  EXPECT_EQ(points[0].label, 1);
  EXPECT_NEAR(points[0].x, 1.0 + 7.0 * std::cos(-0.2), 1e-12);
  for (int i = 1; i <= 3; ++i) {
    EXPECT_EQ(points[i].label, 0);
    const double t = std::hypot(points[i].x - 1.0, points[i].y + 2.0);
    EXPECT_LE(t, 6.9 + 1e-12);
    // On the beam's line.
    EXPECT_NEAR(std::atan2(points[i].y + 2.0, points[i].x - 1.0), -0.2, 1e-9);
  }
  EXPECT_EQ(points[4].label, 1);
  EXPECT_EQ(points[5].label, 0);
}

TEST(EvaluationTest, AucMatchesPairCountingAndNllItsFormula) {
  std::mt19937 random(9);
  std::uniform_int_distribution<int> coarse(0, 9);  // many ties
  std::vector<double> scores;
  std::vector<int> labels;
  for (int i = 0; i < 300; ++i) {
    labels.push_back(i % 3 == 0);
    scores.push_back(coarse(random) + (labels.back() ? 2 : 0));
  }
  double wins = 0, pairs = 0;
  for (size_t i = 0; i < scores.size(); ++i) {
    for (size_t j = 0; j < scores.size(); ++j) {
      if (labels[i] == 1 && labels[j] == 0) {
        pairs += 1;
        wins += scores[i] > scores[j] ? 1.0 : scores[i] == scores[j] ? 0.5 : 0.0;
      }
    }
  }
  EXPECT_NEAR(RocAuc(scores, labels), wins / pairs, 1e-12);
  EXPECT_DOUBLE_EQ(RocAuc({0.1, 0.9}, {0, 1}), 1.0);
  EXPECT_DOUBLE_EQ(RocAuc({0.5, 0.5}, {0, 1}), 0.5);
  EXPECT_NEAR(MeanNegativeLogLikelihood({0.8, 0.0, 1.0}, {1, 0, 0}),
              -(std::log(0.8) + std::log(1.0 - 1e-3) + std::log(1e-3)) / 3, 1e-12);  // clipped
}

// Bins, frequencies and the ECE by hand on a small set; a calibrated set has ECE 0.
TEST(EvaluationTest, ReliabilityDiagramCountsBinsAndTheCalibrationError) {
  // Bin [0, 0.5): predictions 0.1, 0.3 with labels 0, 1; bin [0.5, 1]: 0.8, 0.9, 1.0 with 1, 1, 0.
  const Reliability r = ReliabilityDiagram({0.1, 0.3, 0.8, 0.9, 1.0}, {0, 1, 1, 1, 0}, 2);
  ASSERT_EQ(r.bins.size(), 2u);
  EXPECT_EQ(r.bins[0].count, 2);
  EXPECT_NEAR(r.bins[0].mean_prediction, 0.2, 1e-12);
  EXPECT_NEAR(r.bins[0].frequency, 0.5, 1e-12);
  EXPECT_EQ(r.bins[1].count, 3);
  EXPECT_NEAR(r.bins[1].mean_prediction, 0.9, 1e-12);
  EXPECT_NEAR(r.bins[1].frequency, 2.0 / 3.0, 1e-12);
  EXPECT_NEAR(r.expected_calibration_error, 2.0 / 5.0 * 0.3 + 3.0 / 5.0 * (0.9 - 2.0 / 3.0), 1e-12);
  // Eight points at p = 0.25, two of them occupied: calibrated.
  const Reliability calibrated = ReliabilityDiagram(
      {0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25}, {1, 1, 0, 0, 0, 0, 0, 0});
  EXPECT_NEAR(calibrated.expected_calibration_error, 0.0, 1e-12);
  const RgbImage image = ReliabilityImage(r, 200);
  EXPECT_EQ(image.width, 200);
  // The diagonal's middle is grey; a corner away from every mark is white.
  const auto at = [&](int x, int y) {
    return image.pixels[(static_cast<size_t>(y) * 200 + x) * 3];
  };
  EXPECT_EQ(at(100, 100), 160);
  EXPECT_EQ(at(190, 190), 255);
}

}  // namespace
}  // namespace gpmap::evaluation
