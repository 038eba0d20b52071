// The evidence layer (core/map/evidence_layer.h) against straightforward computations: the
// sparse kernel's closed form, BGKOctoMap's training data and counts written as loops over
// every cell, the bilinear p and its gradient against finite differences, the opinion pool,
// the snapshot bytes; and the map's answers as the pool of its probit and the layer.
#include "evidence_layer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <numbers>
#include <random>
#include <set>

#include "gpmap/map/occupancy_map.h"
#include "gpmap/sim/simulator.h"

namespace gpmap::map_internal {
namespace {

TEST(EvidenceLayerTest, SparseKernelIsItsClosedForm) {
  EXPECT_DOUBLE_EQ(SparseKernel(0.0, 0.2), 1.0);
  EXPECT_DOUBLE_EQ(SparseKernel(0.1, 0.2, 2.0), 2.0 / 6.0);  // r = 1/2: (2 - 1) / 2 / 3
  const double r = 0.3,
               expected = ((2.0 + std::cos(2.0 * std::numbers::pi * r)) * (1.0 - r) / 3.0 +
                           std::sin(2.0 * std::numbers::pi * r) / (2.0 * std::numbers::pi));
  EXPECT_NEAR(SparseKernel(0.06, 0.2), expected, 1e-15);
  EXPECT_EQ(SparseKernel(0.2, 0.2), 0.0);
  EXPECT_EQ(SparseKernel(0.5, 0.2), 0.0);
  EXPECT_LT(SparseKernel(0.2 * (1.0 - 1e-6), 0.2), 1e-12);  // continuous at the support's edge
}

TEST(EvidenceLayerTest, InterpolatedSparseKernelIsTheClosedFormToRounding) {
  double largest = 0.0;
  for (int i = 0; i <= 100000; ++i) {
    const double d = 0.2 * i / 100000.0;
    largest = std::max(largest, std::abs(InterpolatedSparseKernel(d, 0.2) - SparseKernel(d, 0.2)));
  }
  EXPECT_LT(largest, 1e-14);
  EXPECT_EQ(InterpolatedSparseKernel(0.2, 0.2), 0.0);
  EXPECT_EQ(InterpolatedSparseKernel(0.7, 0.2), 0.0);
  EXPECT_NEAR(InterpolatedSparseKernel(0.0, 0.5), 1.0, 1e-14);
}

TEST(EvidenceLayerTest, PoolIsTheWeightedGeometricMeanOfTheOddsWithItsDerivatives) {
  // Each opinion squeezed into [1e-4, 1 - 1e-4] first: q = 1e-4 + (1 - 2e-4) p.
  const auto squeeze = [](double p) { return 1e-4 + (1.0 - 2e-4) * p; };
  for (const auto& [g, e, w] :
       {std::tuple{0.2, 0.6, 0.4}, {0.9, 0.3, 0.25}, {0.5, 0.5, 1.0}, {1e-5, 0.7, 0.3}}) {
    const double qg = squeeze(g), qe = squeeze(e);
    const double odds = std::pow(qg / (1 - qg), 1 - w) * std::pow(qe / (1 - qe), w);
    std::array<double, 3> derivative;
    EXPECT_NEAR(PoolProbabilities(g, e, w, &derivative), odds / (1 + odds), 1e-14);
    const double h = 1e-7;
    EXPECT_NEAR(derivative[0],
                (PoolProbabilities(g + h, e, w) - PoolProbabilities(g - h, e, w)) / (2 * h),
                1e-6 * std::abs(derivative[0]));
    EXPECT_NEAR(derivative[1],
                (PoolProbabilities(g, e + h, w) - PoolProbabilities(g, e - h, w)) / (2 * h),
                1e-6 * std::abs(derivative[1]) + 1e-9);
    EXPECT_NEAR(derivative[2],
                (PoolProbabilities(g, e, w + h) - PoolProbabilities(g, e, w - h)) / (2 * h), 1e-8);
  }
  EXPECT_NEAR(PoolProbabilities(0.3, 0.3, 0.4), squeeze(0.3), 1e-15);  // one opinion
  EXPECT_NEAR(PoolProbabilities(0.3, 0.8, 0.0), squeeze(0.3), 1e-15);  // the GP alone
  // Certainty does not overrule the other opinion: p = 1 pools as 1 - 1e-4 does, finitely.
  EXPECT_NEAR(PoolProbabilities(1.0, 0.5, 0.5), 1.0 / (1.0 + std::sqrt(1e-4 / (1.0 - 1e-4))),
              1e-15);
  EXPECT_NEAR(PoolProbabilities(0.0, 1.0, 0.0), 1e-4, 1e-15);
  // Smooth where a clip would have a kink: the derivative in p at p -> 0 is the slope there.
  std::array<double, 3> at_zero;
  PoolProbabilities(0.0, 0.5, 0.0, &at_zero);
  EXPECT_NEAR(at_zero[0], 1.0 - 2e-4, 1e-12);
}

// One scan's points with label and weight. With downsample > 0, BGKOctoMap's training data as
// la3dm's loops make them: returns averaged per voxel; per averaged return the sensor and free
// points at f, 2f, ... < l and l - f, all of weight 1, those averaged too. With 0: every
// return; the sensor once; free points d short of the return with weight min(1, d / f).
struct WeightedPoint {
  Eigen::Vector2d point;
  double label, weight;
};
std::vector<WeightedPoint> ReferencePoints(const Eigen::Vector2d& origin,
                                           const Eigen::Matrix2Xd& hits,
                                           const EvidenceOptions& options) {
  const bool averaged = options.downsample > 0.0;
  auto average = [&](const std::vector<Eigen::Vector2d>& points) {
    if (!averaged) return points;
    std::map<std::pair<long, long>, std::vector<Eigen::Vector2d>> voxels;
    for (const Eigen::Vector2d& p : points) {
      voxels[{static_cast<long>(std::floor(p.x() / options.downsample)),
              static_cast<long>(std::floor(p.y() / options.downsample))}]
          .push_back(p);
    }
    std::vector<Eigen::Vector2d> out;
    for (const auto& [key, members] : voxels) {
      Eigen::Vector2d sum = Eigen::Vector2d::Zero();
      for (const Eigen::Vector2d& p : members) sum += p;
      out.push_back(sum / members.size());
    }
    return out;
  };
  std::vector<Eigen::Vector2d> returns;
  for (Eigen::Index i = 0; i < hits.cols(); ++i) returns.push_back(hits.col(i));
  returns = average(returns);
  std::vector<WeightedPoint> points;
  for (const Eigen::Vector2d& p : returns) points.push_back({p, 1.0, 1.0});
  std::vector<Eigen::Vector2d> free;
  std::vector<double> weights;
  const double f = options.free_spacing;
  for (const Eigen::Vector2d& hit : returns) {
    if (averaged || free.empty()) {
      free.push_back(origin);
      weights.push_back(1.0);
    }
    const double l = (hit - origin).norm();
    const Eigen::Vector2d unit = (hit - origin) / l;
    double d = f;
    int k = 1;
    while (d < l) {
      free.push_back(origin + unit * d);
      weights.push_back(std::min(1.0, (l - d) / f));
      d = ++k * f;
    }
    if (l > f) {
      free.push_back(origin + unit * (l - f));
      weights.push_back(std::min(1.0, (l - f) / f));
    }
  }
  if (averaged) {
    free = average(free);
    weights.assign(free.size(), 1.0);
  }
  for (size_t i = 0; i < free.size(); ++i) points.push_back({free[i], 0.0, weights[i]});
  return points;
}

struct Scan {
  Eigen::Vector2d origin;
  Eigen::Matrix2Xd hits;
};

std::vector<Scan> RandomScans(int count, std::uint64_t seed) {
  std::mt19937_64 random(seed);
  std::uniform_real_distribution<double> position(-3.0, 3.0), range(0.3, 4.0);
  std::vector<Scan> scans;
  for (int s = 0; s < count; ++s) {
    Scan scan{{position(random), position(random)}, Eigen::Matrix2Xd(2, 60)};
    for (int b = 0; b < 60; ++b) {
      const double angle = 2.0 * std::numbers::pi * b / 60.0;
      scan.hits.col(b) =
          scan.origin + range(random) * Eigen::Vector2d(std::cos(angle), std::sin(angle));
    }
    scans.push_back(std::move(scan));
  }
  return scans;
}

// Both ways of making the points: the default (every return, free points fading in) and
// BGKOctoMap's (averaged per 0.1 m voxel).
class EvidenceCountsTest : public ::testing::TestWithParam<double> {};

TEST_P(EvidenceCountsTest, CountsAndProbabilityAreABruteForceSumInterpolatedBetweenCellCentres) {
  EvidenceOptions options;
  options.downsample = GetParam();
  EvidenceLayer layer(options, 2.0, 100'000);
  const std::vector<Scan> scans = RandomScans(4, 11);
  std::vector<WeightedPoint> all;
  std::set<TileKey> reported;
  for (const Scan& scan : scans) {
    for (const auto& point : ReferencePoints(scan.origin, scan.hits, options)) all.push_back(point);
    for (const TileKey& key : layer.AddScan(scan.origin, scan.hits)) reported.insert(key);
  }
  // A cell's counts: every point's kernel at the cell centre.
  auto counts = [&](long i, long j) {
    const Eigen::Vector2d centre((i + 0.5) * options.resolution, (j + 0.5) * options.resolution);
    double a = 0.0, b = 0.0;
    for (const auto& [point, label, weight] : all) {
      const double k = weight * SparseKernel((centre - point).norm(), options.length);
      a += k * label;
      b += k * (1.0 - label);
    }
    return std::pair{a, b};
  };
  std::mt19937_64 random(5);
  std::uniform_real_distribution<double> coordinate(-8.0, 8.0);
  Eigen::Matrix2Xd queries(2, 300);
  // Half anywhere, half near a training point (where the counts are).
  std::uniform_real_distribution<double> jitter(-0.15, 0.15);
  std::uniform_int_distribution<size_t> pick(0, all.size() - 1);
  for (Eigen::Index q = 0; q < queries.cols(); ++q) {
    queries.col(q) = q % 2 == 0 ? Eigen::Vector2d(coordinate(random), coordinate(random))
                                : Eigen::Vector2d(all[pick(random)].point +
                                                  Eigen::Vector2d(jitter(random), jitter(random)));
  }
  queries.col(0) = Eigen::Vector2d(100.0, -100.0);  // nothing near: the prior's 0.5
  Eigen::VectorXd p;
  Eigen::Matrix2Xd gradient;
  layer.Probability(queries, &p, &gradient);
  EXPECT_EQ(p[0], 0.5);
  int informed = 0;
  for (Eigen::Index q = 0; q < queries.cols(); ++q) {
    const double u = queries(0, q) / options.resolution - 0.5,
                 v = queries(1, q) / options.resolution - 0.5;
    const long i = static_cast<long>(std::floor(u)), j = static_cast<long>(std::floor(v));
    const double s = u - i, t = v - j;
    double a = options.prior, b = options.prior;
    for (const auto& [di, dj, w] : {std::tuple{0, 0, (1 - s) * (1 - t)},
                                    {1, 0, s * (1 - t)},
                                    {0, 1, (1 - s) * t},
                                    {1, 1, s * t}}) {
      const auto [ca, cb] = counts(i + di, j + dj);
      a += w * ca;
      b += w * cb;
      // Every cell that holds counts lies in a tile AddScan reported.
      if (ca + cb > 0.0) {
        const TileKey key{0,
                          static_cast<int>(std::floor((i + di + 0.5) * options.resolution / 2.0)),
                          static_cast<int>(std::floor((j + dj + 0.5) * options.resolution / 2.0))};
        EXPECT_TRUE(reported.count(key)) << key.x << ", " << key.y;
      }
    }
    EXPECT_NEAR(p[q], a / (a + b), 1e-6) << q;  // the counts are held as floats
    informed += a + b > 0.1;
  }
  EXPECT_GT(informed, 100);
  // The gradient against central differences (inside one cell: bilinear is smooth there).
  const double h = 1e-7;
  for (Eigen::Index q = 1; q < queries.cols(); ++q) {
    for (int k = 0; k < 2; ++k) {
      Eigen::Matrix2Xd plus = queries.col(q), minus = queries.col(q);
      plus(k, 0) += h;
      minus(k, 0) -= h;
      Eigen::VectorXd p_plus, p_minus;
      layer.Probability(plus, &p_plus);
      layer.Probability(minus, &p_minus);
      EXPECT_NEAR(gradient(k, q), (p_plus[0] - p_minus[0]) / (2 * h),
                  1e-5 * std::max(1.0, std::abs(gradient(k, q))))
          << q << " " << k;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(PointsAsTheyAreAndAveragedPerVoxel, EvidenceCountsTest,
                         ::testing::Values(0.0, 0.1));

// By default p is continuous in the data: ranges that differ by rounding give p that differs by
// rounding (averaging per voxel would move a point across a voxel border).
TEST(EvidenceLayerTest, RangesThatDifferByRoundingGiveProbabilitiesThatDifferByRounding) {
  EvidenceLayer layer(EvidenceOptions{}, 2.0, 100'000), nudged(EvidenceOptions{}, 2.0, 100'000);
  for (const Scan& scan : RandomScans(6, 21)) {
    layer.AddScan(scan.origin, scan.hits);
    Eigen::Matrix2Xd hits = scan.hits;
    for (Eigen::Index b = 0; b < hits.cols(); ++b)
      hits.col(b) = scan.origin + (hits.col(b) - scan.origin) * (1.0 + 1e-9);
    nudged.AddScan(scan.origin, hits);
  }
  Eigen::Matrix2Xd queries(2, 2000);
  std::mt19937_64 random(8);
  std::uniform_real_distribution<double> coordinate(-5.0, 5.0);
  for (Eigen::Index q = 0; q < queries.cols(); ++q)
    queries.col(q) = Eigen::Vector2d(coordinate(random), coordinate(random));
  Eigen::VectorXd p, q;
  layer.Probability(queries, &p);
  nudged.Probability(queries, &q);
  EXPECT_LT((p - q).cwiseAbs().maxCoeff(), 1e-5);  // float counts
}

TEST(EvidenceLayerTest, SnapshotBytesReadBackToTheSameLayerAndCorruptionIsDataLoss) {
  EvidenceLayer layer(EvidenceOptions{}, 2.0, 100'000);
  for (const Scan& scan : RandomScans(3, 2)) layer.AddScan(scan.origin, scan.hits);
  std::string bytes;
  layer.Serialize(&bytes);
  EvidenceLayer again(EvidenceOptions{}, 2.0, 100'000);
  std::string_view in(bytes);
  ASSERT_TRUE(again.Deserialize(&in).ok());
  EXPECT_TRUE(in.empty());
  std::string twice;
  again.Serialize(&twice);
  EXPECT_EQ(twice, bytes);
  EXPECT_EQ(again.cells(), layer.cells());
  std::string_view truncated(bytes.data(), bytes.size() - 9);
  EXPECT_EQ(again.Deserialize(&truncated).code(), absl::StatusCode::kDataLoss);
  EXPECT_EQ(again.cells(), 0);
  std::string negative = bytes;
  const float minus = -1.0f;
  std::memcpy(negative.data() + 4 + 8, &minus, sizeof minus);  // the first block's first A
  std::string_view corrupt(negative);
  EXPECT_EQ(again.Deserialize(&corrupt).code(), absl::StatusCode::kDataLoss);
}

TEST(EvidenceLayerTest, MemoryStaysWithinMaxBytesAndNewPlacesAreRefused) {
  EvidenceOptions options;
  options.max_bytes = 3 * 8 * 1024;  // three blocks of 32 x 32 float pairs
  EvidenceLayer layer(options, 2.0, 100'000);
  Eigen::Matrix2Xd hits(2, 1);
  hits << 1.0, 1.0;
  layer.AddScan(Eigen::Vector2d(0.5, 1.0), hits);  // one block (cells 0..31 on both axes)
  EXPECT_EQ(layer.refused_points(), 0);
  EXPECT_EQ(layer.bytes(), 8 * 1024);
  hits << 200.0, 200.0;
  layer.AddScan(Eigen::Vector2d(190.0, 200.0), hits);  // ten metres of free points: blocks
  EXPECT_LE(layer.bytes(), options.max_bytes);
  EXPECT_GT(layer.refused_points(), 0);
  // What was there before is untouched.
  Eigen::VectorXd p;
  layer.Probability(Eigen::Matrix2Xd(Eigen::Vector2d(1.0, 1.0)), &p);
  EXPECT_GT(p[0], 0.9);
}

TEST(EvidenceLayerTest, AScanMakesBoundedWork) {
  // A scan's free points beyond max_points_per_scan are not added.
  EvidenceLayer small(EvidenceOptions{}, 2.0, 10);
  Eigen::Matrix2Xd far(2, 1);
  far << 50.0, 0.0;
  small.AddScan(Eigen::Vector2d::Zero(), far);
  Eigen::VectorXd p;
  small.Probability(Eigen::Matrix2Xd(Eigen::Vector2d(20.0, 0.0)), &p);
  EXPECT_EQ(p[0], 0.5);  // the 40th free point was never added
  small.Probability(Eigen::Matrix2Xd(Eigen::Vector2d(2.0, 0.0)), &p);
  EXPECT_LT(p[0], 0.05);  // the 4th was: about one free count against the prior's 0.01
}

// A query point may be anywhere finite (a client's): beyond every cell a scan can reach it
// answers the prior, 1/2, with no gradient (the fuzzer's find: its cell index overflowed).
// A map whose extent would need more cells than the layer indexes is refused by name.
TEST(EvidenceLayerTest, PointsBeyondEveryCellAnswerThePriorAndTooLargeAnExtentIsRefused) {
  EvidenceLayer layer(EvidenceOptions{}, 2.0, 100'000);
  Eigen::Matrix2Xd hit(2, 1);
  hit << 3.0, 0.0;
  layer.AddScan(Eigen::Vector2d::Zero(), hit);
  Eigen::Matrix2Xd points(2, 5);
  points << 2.5e181, -1e300, 1e12, 3.0, std::numeric_limits<double>::max(),  //
      0.0, 4.0, -1e12, 0.0, -std::numeric_limits<double>::max();
  Eigen::VectorXd p;
  Eigen::Matrix2Xd gradient;
  layer.Probability(points, &p, &gradient);
  for (int q : {0, 1, 2, 4}) {
    EXPECT_EQ(p[q], 0.5) << q;
    EXPECT_EQ(gradient.col(q), Eigen::Vector2d::Zero()) << q;
  }
  EXPECT_GT(p[3], 0.9);  // the return itself

  OccupancyMapOptions options;
  options.max_extent = 1e10;  // 1e8 tiles across, 1e11 cells of 0.1 m
  options.tile_size = 100.0;
  options.max_split_depth = 0;
  const absl::StatusOr<std::unique_ptr<OccupancyMap>> refused = OccupancyMap::Create(options);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(refused.status().message().find("evidence.resolution"), std::string::npos)
      << refused.status();
  options.evidence.enabled = false;
  EXPECT_TRUE(OccupancyMap::Create(options).ok());
  // The default map answers such points too.
  absl::StatusOr<std::unique_ptr<OccupancyMap>> map = OccupancyMap::Create(OccupancyMapOptions{});
  ASSERT_TRUE(map.ok());
  absl::StatusOr<OccupancyQueryResult> answer = (*map)->Query(points);
  ASSERT_TRUE(answer.ok()) << answer.status();
  EXPECT_TRUE(answer->probability.allFinite());
  EXPECT_EQ(answer->evidence_probability[0], 0.5);
}

std::vector<LaserScan> RoomScans(int poses) {
  SimulatedLaser laser;
  laser.beams = 60;
  return SimulateScans(SimulatedWorld::ThesisRoom(), ThesisTrajectory(poses), laser, 3);
}

TEST(EvidenceLayerTest, TheMapAnswersThePoolOfItsProbitAndTheLayerAndKeepsItInSnapshots) {
  OccupancyMapOptions options;
  absl::StatusOr<std::unique_ptr<OccupancyMap>> map = OccupancyMap::Create(options);
  ASSERT_TRUE(map.ok());
  for (const LaserScan& scan : RoomScans(30)) ASSERT_TRUE((*map)->Insert(scan).ok());
  Eigen::Matrix2Xd points(2, 200);
  std::mt19937_64 random(3);
  std::uniform_real_distribution<double> coordinate(-4.0, 4.0);
  for (Eigen::Index q = 0; q < points.cols(); ++q)
    points.col(q) = Eigen::Vector2d(coordinate(random), coordinate(random));
  absl::StatusOr<OccupancyQueryResult> answer = (*map)->Query(points);
  ASSERT_TRUE(answer.ok());
  ASSERT_EQ(answer->evidence_probability.size(), points.cols());
  const ProbitCalibration calibration = (*map)->hyperparameters().calibration;
  int pooled = 0;
  for (Eigen::Index q = 0; q < points.cols(); ++q) {
    const double probit = ProbitProbability(answer->mean[q], answer->variance[q], calibration);
    EXPECT_NEAR(answer->probability[q],
                PoolProbabilities(probit, answer->evidence_probability[q],
                                  *(*map)->hyperparameters().evidence_weight),
                1e-14);
    EXPECT_NEAR(
        answer->probability[q],
        (*map)->Probability(answer->mean[q], answer->variance[q], answer->evidence_probability[q]),
        1e-14);
    pooled += std::abs(answer->evidence_probability[q] - 0.5) > 0.1;
  }
  EXPECT_GT(pooled, 40);
  EXPECT_GT((*map)->Statistics().evidence_cells, 0);
  // A snapshot keeps the counts: the same answers after loading.
  absl::StatusOr<std::unique_ptr<OccupancyMap>> loaded =
      OccupancyMap::DeserializeSnapshot((*map)->SerializeSnapshot());
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  absl::StatusOr<OccupancyQueryResult> again = (*loaded)->Query(points);
  ASSERT_TRUE(again.ok());
  EXPECT_LT((again->probability - answer->probability).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_EQ(again->evidence_probability, answer->evidence_probability);
  // Without the layer the answer is the probit.
  options.evidence.enabled = false;
  absl::StatusOr<std::unique_ptr<OccupancyMap>> plain = OccupancyMap::Create(options);
  ASSERT_TRUE(plain.ok());
  for (const LaserScan& scan : RoomScans(30)) ASSERT_TRUE((*plain)->Insert(scan).ok());
  absl::StatusOr<OccupancyQueryResult> probit = (*plain)->Query(points);
  ASSERT_TRUE(probit.ok());
  EXPECT_EQ(probit->evidence_probability.size(), 0);
  for (Eigen::Index q = 0; q < points.cols(); ++q) {
    EXPECT_NEAR(probit->probability[q],
                ProbitProbability(probit->mean[q], probit->variance[q], calibration), 1e-14);
  }
}

}  // namespace
}  // namespace gpmap::map_internal
