// The held-out calibration (core/map/held_out_calibration.h): which points of a scan are
// predicted and how much each counts, the fit against the calibration that generated the
// labels, the weighted objective's gradient against finite differences, the ring of records,
// and a map that calibrates itself on the scans it had not seen.
#include "held_out_calibration.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "evidence_layer.h"
#include "gpmap/gp/normal.h"
#include "gpmap/map/occupancy_map.h"
#include "gpmap/sim/simulator.h"

namespace gpmap::map_internal {
namespace {

// Four beams from the origin: returns at (d, 0) etc., free segments ending 0.1 m short.
Observations FourBeams() {
  Observations scan(2);
  const double lengths[4] = {0.6, 4.0, 9.0, 2.0};
  for (int b = 0; b < 4; ++b) {
    const double angle = 0.5 * b;
    const double c = std::cos(angle), s = std::sin(angle);
    const double origin[2] = {1.0, 2.0};
    const double hit[2] = {1.0 + lengths[b] * c, 2.0 + lengths[b] * s};
    const double end[2] = {1.0 + (lengths[b] - 0.1) * c, 2.0 + (lengths[b] - 0.1) * s};
    scan.AddPoint(hit, 1.0);
    scan.AddSegment(origin, end, -1.0);
  }
  return scan;
}

TEST(HeldOutCalibrationTest, EveryReturnAndOneFreePointPerBeamWeightedByTheBeamsLength) {
  const Observations scan = FourBeams();
  const HeldOutPoints all = SampleHeldOutPoints(scan, 1, 0.1, 7);
  ASSERT_EQ(all.labels.size(), 8);
  const double expected_free_weights[4] = {1.0, 1.5, 4.0, 1.0};  // max(1, d / 2 - 1 / 2)
  for (int b = 0; b < 4; ++b) {
    EXPECT_EQ(all.labels[2 * b], 1.0);
    EXPECT_EQ(all.weights[2 * b], 1.0);
    EXPECT_EQ(all.points.col(2 * b), Eigen::Vector2d(scan.start(2 * b)[0], scan.start(2 * b)[1]));
    EXPECT_EQ(all.labels[2 * b + 1], -1.0);
    EXPECT_NEAR(all.weights[2 * b + 1], expected_free_weights[b], 1e-12);
    // The free point lies on its segment.
    const Eigen::Vector2d s(scan.start(2 * b + 1)[0], scan.start(2 * b + 1)[1]);
    const Eigen::Vector2d e(scan.end(2 * b + 1)[0], scan.end(2 * b + 1)[1]);
    const Eigen::Vector2d p = all.points.col(2 * b + 1);
    const double t = (p - s).dot(e - s) / (e - s).squaredNorm();
    EXPECT_GE(t, 0.0);
    EXPECT_LE(t, 1.0);
    EXPECT_LT((s + t * (e - s) - p).norm(), 1e-12);
  }
  // The same seed draws the same points; another seed others.
  EXPECT_EQ(SampleHeldOutPoints(scan, 1, 0.1, 7).points, all.points);
  EXPECT_NE(SampleHeldOutPoints(scan, 1, 0.1, 8).points, all.points);
  // A stride keeps every second return and every second free beam.
  const HeldOutPoints half = SampleHeldOutPoints(scan, 2, 0.1, 7);
  ASSERT_EQ(half.labels.size(), 4);
  EXPECT_EQ(half.points.col(0), all.points.col(0));
  EXPECT_EQ(half.points.col(2), all.points.col(4));
}

TEST(HeldOutCalibrationTest, TheWeightedObjectivesGradientIsItsFiniteDifference) {
  std::mt19937_64 random(3);
  std::normal_distribution<double> normal;
  const int n = 50;
  Eigen::VectorXd mean(n), variance(n), labels(n), weights(n);
  for (int i = 0; i < n; ++i) {
    mean[i] = normal(random);
    variance[i] = 0.1 + std::abs(normal(random));
    labels[i] = normal(random) > 0.0 ? 1.0 : -1.0;
    weights[i] = 0.5 + std::abs(normal(random));
  }
  const ProbitCalibration at{2.3, -0.4};
  Eigen::Vector2d gradient;
  ProbitLogProbability(mean, variance, labels, weights, at, &gradient);
  const double h = 1e-6;
  const double d_alpha =
      (ProbitLogProbability(mean, variance, labels, weights, {at.alpha + h, at.beta}, nullptr) -
       ProbitLogProbability(mean, variance, labels, weights, {at.alpha - h, at.beta}, nullptr)) /
      (2 * h);
  const double d_beta =
      (ProbitLogProbability(mean, variance, labels, weights, {at.alpha, at.beta + h}, nullptr) -
       ProbitLogProbability(mean, variance, labels, weights, {at.alpha, at.beta - h}, nullptr)) /
      (2 * h);
  EXPECT_NEAR(gradient[0], d_alpha, 1e-6 * std::max(1.0, std::abs(d_alpha)));
  EXPECT_NEAR(gradient[1], d_beta, 1e-6 * std::max(1.0, std::abs(d_beta)));
}

// Records whose labels were drawn from eq 4.4 with alpha = 3, beta = 0.5: the fit finds them
// (maximum likelihood is consistent; 40,000 records leave a few hundredths), and a record of
// weight 2 counts as that record twice, to the optimiser's precision.
TEST(HeldOutCalibrationTest, TheFitFindsTheCalibrationThatDrewTheLabels) {
  HeldOutCalibrationOptions options;
  options.capacity = 40'000;
  HeldOutCalibration records(options);
  std::mt19937_64 random(11);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> uniform;
  const ProbitCalibration truth{3.0, 0.5};
  HeldOutPoints points;
  const int n = 40'000;
  points.points.setZero(2, n);
  points.labels.resize(n);
  points.weights.setOnes(n);
  Eigen::VectorXd mean(n), variance(n);
  for (int i = 0; i < n; ++i) {
    mean[i] = 1.5 * normal(random);
    variance[i] = 0.01 + 2.0 * uniform(random);
    points.labels[i] = uniform(random) < ProbitProbability(mean[i], variance[i], truth) ? 1 : -1;
  }
  records.Add(mean, variance, {}, points);
  const std::optional<OptimizerSummary> fitted = records.Fit({566.6, -111.8});
  ASSERT_TRUE(fitted.has_value());
  ASSERT_TRUE(fitted->IsSolutionUsable()) << fitted->termination;
  EXPECT_NEAR(fitted->x[0], truth.alpha, 0.2);
  EXPECT_NEAR(fitted->x[1], truth.beta, 0.05);
  EXPECT_NEAR(records.MeanLogLoss({fitted->x[0], fitted->x[1]}), fitted->final_cost, 1e-12);

  // Weight 2 on the first half against the first half added twice.
  const int half = n / 2;
  HeldOutCalibration weighted(options), doubled(options);
  HeldOutPoints first = points;
  first.points = points.points.leftCols(half);
  first.labels = points.labels.head(half);
  first.weights.setConstant(half, 2.0);
  weighted.Add(mean.head(half), variance.head(half), {}, first);
  HeldOutPoints rest = first;
  rest.weights.setOnes(half);
  doubled.Add(mean.head(half), variance.head(half), {}, rest);
  doubled.Add(mean.head(half), variance.head(half), {}, rest);
  const auto a = weighted.Fit({1.0, 0.0});
  const auto b = doubled.Fit({1.0, 0.0});
  ASSERT_TRUE(a.has_value() && b.has_value());
  EXPECT_NEAR(a->x[0], b->x[0], 1e-9);
  EXPECT_NEAR(a->x[1], b->x[1], 1e-9);
}

// Records of a map with an evidence layer, whose labels were drawn from the pool of eq 4.4
// (alpha = 3, beta = 0.5) and the layer's p at weight 0.7: the fit finds all three from the
// start the map uses (0.4), and its answer is the brute-force minimum of the mean log loss over
// a lattice around it. Holding the weight, it fits alpha and beta alone.
TEST(HeldOutCalibrationTest, TheFitFindsTheEvidenceWeightThatDrewTheLabels) {
  HeldOutCalibrationOptions options;
  options.capacity = 40'000;
  HeldOutCalibration records(options, HeldOutCalibration::Pool::kFittedWeight);
  HeldOutCalibration held(options, HeldOutCalibration::Pool::kHeldWeight);
  std::mt19937_64 random(5);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> uniform;
  const ProbitCalibration truth{3.0, 0.5};
  const double truth_weight = 0.7;
  const int n = 40'000;
  HeldOutPoints points;
  points.points.setZero(2, n);
  points.labels.resize(n);
  points.weights.setOnes(n);
  Eigen::VectorXd mean(n), variance(n), evidence(n);
  for (int i = 0; i < n; ++i) {
    mean[i] = 1.5 * normal(random);
    variance[i] = 0.01 + 2.0 * uniform(random);
    evidence[i] = 1.0 / (1.0 + std::exp(-2.0 * normal(random)));
    const double p = PoolProbabilities(ProbitProbability(mean[i], variance[i], truth), evidence[i],
                                       truth_weight);
    points.labels[i] = uniform(random) < p ? 1 : -1;
  }
  records.Add(mean, variance, evidence, points);
  held.Add(mean, variance, evidence, points);
  const std::optional<OptimizerSummary> fitted = records.Fit({1.0, 0.0}, 0.4);
  ASSERT_TRUE(fitted.has_value());
  ASSERT_TRUE(fitted->IsSolutionUsable()) << fitted->termination;
  ASSERT_EQ(fitted->x.size(), 3);
  EXPECT_NEAR(fitted->x[0], truth.alpha, 0.3);
  EXPECT_NEAR(fitted->x[1], truth.beta, 0.08);
  EXPECT_NEAR(fitted->x[2], truth_weight, 0.03);
  const ProbitCalibration at{fitted->x[0], fitted->x[1]};
  const double weight = fitted->x[2];
  const double best = records.MeanLogLoss(at, weight);
  EXPECT_NEAR(best, fitted->final_cost, 1e-12);
  for (int da = -2; da <= 2; ++da) {
    for (int db = -2; db <= 2; ++db) {
      for (int dw = -2; dw <= 2; ++dw) {
        const ProbitCalibration near{at.alpha + 0.01 * da, at.beta + 0.01 * db};
        EXPECT_GE(records.MeanLogLoss(near, weight + 0.01 * dw), best - 1e-12)
            << da << " " << db << " " << dw;
      }
    }
  }
  // The weight held at 0.7: alpha and beta only, and close to the three-way fit's.
  const std::optional<OptimizerSummary> two = held.Fit({1.0, 0.0}, truth_weight);
  ASSERT_TRUE(two.has_value() && two->IsSolutionUsable());
  ASSERT_EQ(two->x.size(), 2);
  EXPECT_NEAR(two->x[0], truth.alpha, 0.3);
  EXPECT_NEAR(held.MeanLogLoss({two->x[0], two->x[1]}, truth_weight), two->final_cost, 1e-12);
  // A weight far from the truth scores worse.
  EXPECT_GT(records.MeanLogLoss(at, 0.1), best + 1e-3);
}

TEST(HeldOutCalibrationTest, KeepsTheNewestRecordsAndNeedsBothLabels) {
  HeldOutCalibrationOptions options;
  options.capacity = 5;
  options.min_per_label = 2;
  HeldOutCalibration records(options);
  HeldOutPoints points;
  points.points.setZero(2, 7);
  points.labels.setConstant(7, -1.0);
  points.labels[6] = 1.0;
  points.weights.setOnes(7);
  Eigen::VectorXd mean(7), variance = Eigen::VectorXd::Ones(7);
  for (int i = 0; i < 7; ++i) mean[i] = i;
  records.Add(mean, variance, {}, points);
  EXPECT_EQ(records.size(), 5);
  EXPECT_FALSE(records.Fit({1.0, 0.0}).has_value());  // one occupied record
  const HeldOutCalibration::State state = records.Save();
  ASSERT_EQ(state.records.size(), 5u);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(state.records[i].mean, i + 2);  // oldest first
  HeldOutCalibration restored(options);
  restored.Restore(state);
  EXPECT_EQ(restored.Save().records.back().mean, 6.0);
  EXPECT_EQ(restored.MeanLogLoss({2.0, 0.1}), records.MeanLogLoss({2.0, 0.1}));
  restored.Clear();
  EXPECT_EQ(restored.size(), 0);
}

// The simulator's room: with the held-out calibration (the default) the map refits alpha and
// beta from the thesis's as it goes, and its predictions of the next scans are better for it
// than those of the same map keeping the thesis's values.
// `poses` scans of 60 beams along the thesis's loop in its room.
std::vector<LaserScan> RoomScans(int poses, std::uint64_t seed = 3) {
  SimulatedLaser laser;
  laser.beams = 60;
  return SimulateScans(SimulatedWorld::ThesisRoom(), ThesisTrajectory(poses), laser, seed);
}

TEST(HeldOutCalibrationTest, AMapCalibratesItselfOnTheScansItHadNotSeen) {
  const std::vector<LaserScan> scans = RoomScans(80);
  OccupancyMapOptions options;
  auto calibrating = OccupancyMap::Create(options);
  options.held_out_calibration.enabled = false;
  auto fixed = OccupancyMap::Create(options);
  ASSERT_TRUE(calibrating.ok() && fixed.ok());
  for (const LaserScan& scan : scans) {
    ASSERT_TRUE((*calibrating)->Insert(scan).ok());
    ASSERT_TRUE((*fixed)->Insert(scan).ok());
  }
  EXPECT_EQ((*fixed)->hyperparameters().calibration.alpha, options.calibration.alpha);
  EXPECT_EQ((*fixed)->Statistics().held_out_records, 0);
  const MapStatistics stats = (*calibrating)->Statistics();
  EXPECT_GT(stats.held_out_records, 80 * 10);  // 60 beams, every 8th: about 15 a scan
  const ProbitCalibration learned = (*calibrating)->hyperparameters().calibration;
  EXPECT_LE(learned.alpha, options.held_out_calibration.max_alpha);
  // Both maps hold the same submaps; only alpha and beta differ. The next scans of the room,
  // scored by eq 4.4 with each map's values.
  const std::vector<LaserScan> next = RoomScans(20, 4);
  double loss_learned = 0.0, loss_fixed = 0.0;
  for (const LaserScan& scan : next) {
    Observations observations(2);
    for (size_t b = 0; b < scan.ranges.size(); ++b) {
      const double d = scan.ranges[b];
      if (!std::isfinite(d) || d >= scan.range_max) continue;
      const double angle = scan.pose.theta + scan.angle_min + b * scan.angle_increment;
      const double origin[2] = {scan.pose.x, scan.pose.y};
      const double hit[2] = {scan.pose.x + d * std::cos(angle), scan.pose.y + d * std::sin(angle)};
      const double end[2] = {scan.pose.x + (d - 0.1) * std::cos(angle),
                             scan.pose.y + (d - 0.1) * std::sin(angle)};
      observations.AddPoint(hit, 1.0);
      observations.AddSegment(origin, end, -1.0);
    }
    const HeldOutPoints points = SampleHeldOutPoints(observations, 1, 0.1, 1);
    auto a = (*calibrating)->Query(points.points);
    auto b = (*fixed)->Query(points.points);
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_LT((a->mean - b->mean).cwiseAbs().maxCoeff(), 1e-12);
    for (Eigen::Index i = 0; i < points.labels.size(); ++i) {
      const bool occupied = points.labels[i] > 0.0;
      const double pa = std::clamp(a->probability[i], 1e-6, 1 - 1e-6);
      const double pb = std::clamp(b->probability[i], 1e-6, 1 - 1e-6);
      loss_learned -= points.weights[i] * std::log(occupied ? pa : 1 - pa);
      loss_fixed -= points.weights[i] * std::log(occupied ? pb : 1 - pb);
    }
  }
  std::printf("next scans' weighted log loss: learned %.1f, thesis's %.1f\n", loss_learned,
              loss_fixed);
  EXPECT_LT(loss_learned, 0.8 * loss_fixed);
}

// A map with the evidence layer fits the layer's weight with alpha and beta (fit_weight, the
// default) on the same records as a map that holds it at 0.4: its held-out log loss after the
// last refit (scan 100) is at most the other's; the weight survives a snapshot.
TEST(HeldOutCalibrationTest, AMapFitsItsEvidenceWeightAndASnapshotKeepsIt) {
  const std::vector<LaserScan> scans = RoomScans(100);
  OccupancyMapOptions options;
  ASSERT_TRUE(options.evidence.fit_weight);
  auto fitting = OccupancyMap::Create(options);
  options.evidence.fit_weight = false;
  auto holding = OccupancyMap::Create(options);
  ASSERT_TRUE(fitting.ok() && holding.ok());
  EXPECT_EQ((*fitting)->hyperparameters().evidence_weight, options.evidence.weight);
  for (const LaserScan& scan : scans) {
    ASSERT_TRUE((*fitting)->Insert(scan).ok());
    ASSERT_TRUE((*holding)->Insert(scan).ok());
  }
  ASSERT_EQ((*fitting)->Statistics().scans % options.held_out_calibration.refit_every_scans, 0);
  const MapHyperparameters fitted = (*fitting)->hyperparameters();
  ASSERT_TRUE(fitted.evidence_weight.has_value());
  EXPECT_NE(*fitted.evidence_weight, options.evidence.weight);
  EXPECT_GE(*fitted.evidence_weight, HeldOutCalibration::kMinWeight);
  EXPECT_LE(*fitted.evidence_weight, HeldOutCalibration::kMaxWeight);
  EXPECT_EQ((*holding)->hyperparameters().evidence_weight, options.evidence.weight);
  EXPECT_NE((*holding)->hyperparameters().calibration.alpha, options.calibration.alpha);
  std::printf("evidence weight %.3f; held-out log loss %.5f (weight held at 0.4: %.5f)\n",
              *fitted.evidence_weight, (*fitting)->Statistics().held_out_log_loss,
              (*holding)->Statistics().held_out_log_loss);
  EXPECT_LE((*fitting)->Statistics().held_out_log_loss,
            (*holding)->Statistics().held_out_log_loss + 1e-12);

  auto restored = OccupancyMap::DeserializeSnapshot((*fitting)->SerializeSnapshot());
  ASSERT_TRUE(restored.ok()) << restored.status();
  EXPECT_EQ((*restored)->hyperparameters().evidence_weight, fitted.evidence_weight);
  const GridSpec grid = GridSpec::Covering(-1.0, -1.0, 11.0, 11.0, 0.25);
  auto a = (*fitting)->QueryGrid(grid);
  auto b = (*restored)->QueryGrid(grid);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_LT((a->probability - b->probability).cwiseAbs().maxCoeff(), 1e-12);
}

// The full BCM answers at most max_full_fusion_points per query: a scan with more points to
// predict is predicted in batches, and inserts.
TEST(HeldOutCalibrationTest, AScanWithMorePointsThanTheFullBcmTakesInserts) {
  OccupancyMapOptions options;
  options.fusion = FusionKind::kFull;
  options.max_full_fusion_points = 16;
  options.held_out_calibration.beam_stride = 1;
  auto map = OccupancyMap::Create(options);
  ASSERT_TRUE(map.ok());
  SimulatedLaser laser;
  laser.beams = 40;  // 40 returns and 40 free points each
  for (const LaserScan& scan :
       SimulateScans(SimulatedWorld::ThesisRoom(), ThesisTrajectory(3), laser, 3)) {
    ASSERT_TRUE((*map)->Insert(scan).ok());
  }
  EXPECT_GT((*map)->Statistics().held_out_records, 150);
}

}  // namespace
}  // namespace gpmap::map_internal
