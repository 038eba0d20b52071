// OccupancyMap: tiling, BCM queries against hand-built submaps, the probit and classes, grid
// queries, splitting, hyperparameters, training, concurrency, and the thesis's simulated
// experiment (section 5.3.1).
#include "gpmap/map/occupancy_map.h"

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <thread>

#include "bench/evaluation.h"
#include "gpmap/gp/active_sampling.h"
#include "gpmap/gp/kernel_spec.h"
#include "gpmap/gp/normal.h"
#include "gpmap/sim/simulator.h"
#include "occupancy_map_internal.h"

namespace gpmap {
namespace {

OccupancyMapOptions SmallOptions() {
  OccupancyMapOptions options;
  options.kernel = "matern3(ell=0.5,sf2=1)";
  options.noise_variance = 0.01;
  options.calibration = {2.0, -0.2};
  options.tile_size = 2.0;
  options.max_split_depth = 2;  // smallest tile 0.5 m
  options.committee_margin = 0.25;
  options.submap.kl_threshold = 0.0;
  options.submap.max_observations = 600;
  return options;
}

std::unique_ptr<OccupancyMap> MakeMap(const OccupancyMapOptions& options) {
  auto map = OccupancyMap::Create(options);
  EXPECT_TRUE(map.ok()) << map.status();
  return std::move(*map);
}

Eigen::Matrix2Xd Points(std::initializer_list<std::pair<double, double>> xy) {
  Eigen::Matrix2Xd points(2, xy.size());
  int i = 0;
  for (const auto& [x, y] : xy) points.col(i++) << x, y;
  return points;
}

TEST(OccupancyMapTest, AnEmptyMapAnswersThePrior) {
  auto map = MakeMap(SmallOptions());
  auto result = map->Query(Points({{0.3, 0.4}, {-7.0, 12.0}}));
  ASSERT_TRUE(result.ok());
  for (int q = 0; q < 2; ++q) {
    EXPECT_EQ(result->mean[q], 0.0);
    EXPECT_DOUBLE_EQ(result->variance[q], 1.0);
    // Eq 4.4 at the prior, Phi(beta / sqrt(1 + alpha^2 sf2)), squeezed into [1e-4, 1 - 1e-4]
    // and pooled with the evidence layer's 0.5: sigmoid((1 - w) logit p).
    const double probit = 1e-4 + (1.0 - 2e-4) * NormalCdf(-0.2 / std::sqrt(1.0 + 4.0));
    const double w = *map->hyperparameters().evidence_weight;
    EXPECT_NEAR(result->probability[q], 1.0 / (1.0 + std::pow((1.0 - probit) / probit, 1.0 - w)),
                1e-12);
    EXPECT_EQ(result->evidence_probability[q], 0.5);
    EXPECT_EQ(result->classes[q], OccupancyClass::kUnknown);
  }
}

TEST(OccupancyMapTest, InsideOneTileItIsExactlyThatTilesGaussianProcess) {
  OccupancyMapOptions options = SmallOptions();
  options.submap.kl_threshold = 2.0;
  options.evidence.enabled = false;  // p is the GP's probit alone
  auto map = MakeMap(options);
  Observations o(2);
  // Everything inside tile (0, 0) = [0, 2)^2, away from its borders.
  for (int i = 0; i < 30; ++i) {
    const double p[2] = {0.5 + 0.03 * i, 0.6 + 0.02 * (i % 7)};
    o.AddPoint(p, i % 3 ? -1.0 : 1.0);
  }
  const double s[2] = {0.4, 0.5}, e[2] = {1.5, 1.4};
  o.AddSegment(s, e, -1.0);  // kPoints: becomes free points every 0.5 m from (0.4, 0.5)
  ASSERT_TRUE(map->InsertObservations(o).ok());
  // The same candidates by hand, offered one by one to a plain GP.
  Observations candidates(2);
  for (int i = 0; i < 30; ++i) candidates.AddFrom(o, i);
  const double length = std::hypot(1.1, 0.9);
  for (int k = 0; k < static_cast<int>(std::floor(length / 0.5 + 0.5)); ++k) {
    const double t = (k + 0.5) * 0.5 / length;
    const double p[2] = {0.4 + 1.1 * t, 0.5 + 0.9 * t};
    candidates.AddPoint(p, -1.0);
  }
  GaussianProcessOptions gp_options;
  gp_options.noise_variance = 0.01;
  GaussianProcess gp(std::move(*ParseKernelSpec("matern3(ell=0.5,sf2=1)", 2)), gp_options);
  ActiveSamplingSummary sampling;
  ASSERT_TRUE(AddWithActiveSampling(&gp, candidates, {.threshold = 2.0}, &sampling).ok());
  EXPECT_EQ(map->Statistics().observations, gp.size());
  EXPECT_EQ(map->Statistics().candidates, candidates.size());

  const Eigen::Matrix2Xd probes = Points({{0.7, 0.7}, {1.0, 1.2}, {1.5, 0.5}});
  auto result = map->Query(probes);
  ASSERT_TRUE(result.ok());
  Observations queries(2);
  for (int q = 0; q < 3; ++q) queries.AddPoint(probes.col(q).data(), 0.0);
  const Prediction expected = gp.Predict(queries);
  for (int q = 0; q < 3; ++q) {
    EXPECT_NEAR(result->mean[q], expected.mean[q], 1e-10);
    EXPECT_NEAR(result->variance[q], expected.variance[q], 1e-10);
    EXPECT_NEAR(result->probability[q],
                ProbitProbability(expected.mean[q], expected.variance[q], {2.0, -0.2}), 1e-10);
  }
}

// Two tiles either side of x = 2, and the same two GPs built by hand.
struct TwoTiles {
  Observations all{2}, left{2}, right{2};
  GaussianProcess a, b;
  TwoTiles() : a(std::move(*ParseKernelSpec("matern3(ell=0.5,sf2=1)", 2)), NoiseOption()), b(a) {
    for (int i = 0; i < 10; ++i) {
      const double p[2] = {1.6 + 0.03 * i, 0.5 + 0.1 * i};    // tile (0, 0)
      const double q[2] = {2.05 + 0.03 * i, 0.55 + 0.1 * i};  // tile (1, 0)
      all.AddPoint(p, 1.0);
      all.AddPoint(q, -1.0);
      left.AddPoint(p, 1.0);
      right.AddPoint(q, -1.0);
    }
    EXPECT_TRUE(a.Fit(left).ok());
    EXPECT_TRUE(b.Fit(right).ok());
  }
  static GaussianProcessOptions NoiseOption() {
    GaussianProcessOptions options;
    options.noise_variance = 0.01;
    return options;
  }
};

void ExpectDiagonalFusion(FusionKind fusion, FusionKind kind) {
  OccupancyMapOptions options = SmallOptions();
  options.fusion = fusion;
  auto map = MakeMap(options);
  TwoTiles tiles;
  ASSERT_TRUE(map->InsertObservations(tiles.all).ok());
  EXPECT_EQ(map->Statistics().submaps, 2);
  // 1.9 and 2.1 are within the 0.25 m margin of the border at x = 2; 1.5 is not.
  const Eigen::Matrix2Xd probes = Points({{1.9, 1.0}, {2.1, 1.0}, {1.5, 1.0}});
  auto result = map->Query(probes);
  ASSERT_TRUE(result.ok());
  Observations queries(2);
  for (int q = 0; q < 3; ++q) queries.AddPoint(probes.col(q).data(), 0.0);
  const Prediction pa = tiles.a.Predict(queries), pb = tiles.b.Predict(queries);
  for (int q = 0; q < 2; ++q) {
    const double means[2] = {pa.mean[q], pb.mean[q]};
    const double variances[2] = {pa.variance[q], pb.variance[q]};
    const FusedEstimate fused = FusePoint(means, variances, 2, 1.0, kind);
    EXPECT_NEAR(result->mean[q], fused.mean, 1e-10) << q;
    EXPECT_NEAR(result->variance[q], fused.variance, 1e-10) << q;
  }
  const FusedEstimate own = FusePoint(&pa.mean[2], &pa.variance[2], 1, 1.0, kind);
  EXPECT_NEAR(result->mean[2], own.mean, 1e-10);  // only its own tile
  EXPECT_NEAR(result->variance[2], own.variance, 1e-10);
}

TEST(OccupancyMapTest, NearABorderTheTwoTilesAreFusedByTheSlimBcm) {
  ExpectDiagonalFusion(FusionKind::kSlim, FusionKind::kSlim);
}

// Beyond committee_margin a neighbour's weight falls from 1 to 0 over half a margin
// (smoothstep), so that the committee, and with it p and the variance, change continuously.
TEST(OccupancyMapTest, ANeighbourFadesOutOfTheCommitteeContinuously) {
  auto map = MakeMap(SmallOptions());  // margin 0.25 m, the border at x = 2
  TwoTiles tiles;
  ASSERT_TRUE(map->InsertObservations(tiles.all).ok());
  const double margin = SmallOptions().committee_margin;
  for (const double distance : {0.26, 0.3, 0.35, 0.37}) {
    const Eigen::Matrix2Xd probe = Points({{2.0 - distance, 1.0}});
    auto result = map->Query(probe);
    ASSERT_TRUE(result.ok());
    Observations query(2);
    query.AddPoint(probe.col(0).data(), 0.0);
    const Prediction pa = tiles.a.Predict(query), pb = tiles.b.Predict(query);
    const double t = (distance - margin) / (0.5 * margin);
    const double weights[2] = {1.0, 1.0 - t * t * (3.0 - 2.0 * t)};
    const double means[2] = {pa.mean[0], pb.mean[0]};
    const double variances[2] = {pa.variance[0], pb.variance[0]};
    const FusedEstimate fused =
        FusePoint(means, variances, 2, 1.0, FusionKind::kSlim, 0.0, weights);
    EXPECT_NEAR(result->mean[0], fused.mean, 1e-10) << distance;
    EXPECT_NEAR(result->variance[0], fused.variance, 1e-10) << distance;
  }
}

// No seams: along a line that crosses many tile and sub-tile borders of a mapped room, the
// largest change between neighbouring samples shrinks with the spacing, as it does for a
// continuous function (a jump where an expert enters the committee would not).
TEST(OccupancyMapTest, ProbabilityAndVarianceAreContinuousAcrossTileBorders) {
  const SimulatedWorld world = SimulatedWorld::ThesisRoom();
  SimulatedLaser laser;
  laser.beams = 181;
  auto map = MakeMap(OccupancyMapOptions());
  for (const LaserScan& scan : SimulateScans(world, ThesisTrajectory(40), laser, 3)) {
    ASSERT_TRUE(map->Insert(scan).ok());
  }
  ASSERT_GT(map->Statistics().submaps, 20);
  auto largest_steps = [&](double spacing) {
    const int n = static_cast<int>(9.6 / spacing);
    Eigen::Matrix2Xd line(2, n);
    for (int i = 0; i < n; ++i) line.col(i) << 0.2 + i * spacing, 3.3;
    auto result = map->Query(line);
    EXPECT_TRUE(result.ok());
    double dp = 0.0, dv = 0.0;
    for (int i = 1; i < n; ++i) {
      dp = std::max(dp, std::abs(result->probability[i] - result->probability[i - 1]));
      dv = std::max(dv, std::abs(result->variance[i] - result->variance[i - 1]));
    }
    return std::pair{dp, dv};
  };
  const auto [coarse_p, coarse_v] = largest_steps(0.004);
  const auto [fine_p, fine_v] = largest_steps(0.001);
  EXPECT_LT(fine_p, 0.5 * coarse_p + 1e-6) << coarse_p << " -> " << fine_p;
  EXPECT_LT(fine_v, 0.5 * coarse_v + 1e-6) << coarse_v << " -> " << fine_v;
}

TEST(OccupancyMapTest, TheRobustBcmWeighsTheTilesByWhatTheyKnow) {
  ExpectDiagonalFusion(FusionKind::kRobust, FusionKind::kRobust);
}

TEST(OccupancyMapTest, TheFullBcmFusesJointCovariances) {
  OccupancyMapOptions options = SmallOptions();
  options.fusion = FusionKind::kFull;
  options.max_full_fusion_points = 8;
  auto map = MakeMap(options);
  TwoTiles tiles;
  ASSERT_TRUE(map->InsertObservations(tiles.all).ok());
  const Eigen::Matrix2Xd probes = Points({{1.9, 1.0}, {2.1, 1.0}, {1.95, 0.7}});
  auto result = map->Query(probes);
  ASSERT_TRUE(result.ok()) << result.status();
  Observations queries(2);
  for (int q = 0; q < 3; ++q) queries.AddPoint(probes.col(q).data(), 0.0);
  auto fused = FuseFull({tiles.a.Predict(queries, true), tiles.b.Predict(queries, true)},
                        tiles.a.covariance().Matrix(queries));
  ASSERT_TRUE(fused.ok());
  EXPECT_LT((result->mean - fused->mean).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((result->variance - fused->variance).cwiseAbs().maxCoeff(), 1e-9);
  // Joint fusion has a size limit, and says so.
  EXPECT_EQ(map->Query(Eigen::Matrix2Xd::Zero(2, 9)).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(OccupancyMapTest, SegmentsAreCutAtTileBordersIntoPiecesOfBoundedLength) {
  OccupancyMapOptions options = SmallOptions();
  options.free_space = FreeSpaceModel::kSegments;
  options.max_segment_length = 0.7;
  auto map = MakeMap(options);
  Observations o(2);
  const double s[2] = {0.5, 1.0}, e[2] = {5.5, 1.0};  // crosses x = 2 and x = 4
  o.AddSegment(s, e, -1.0);
  ASSERT_TRUE(map->InsertObservations(o).ok());
  // Pieces: [0.5, 2] -> 3 of 0.5, [2, 4] -> 3 of 0.667, [4, 5.5] -> 3 of 0.5.
  EXPECT_EQ(map->Statistics().candidates, 9);
  EXPECT_EQ(map->Statistics().observations, 9);
  const std::vector<SubmapInfo> submaps = map->Submaps();
  ASSERT_EQ(submaps.size(), 3u);
  for (const SubmapInfo& info : submaps) EXPECT_EQ(info.observations, 3);
  const MapBounds bounds = map->Bounds();
  EXPECT_DOUBLE_EQ(bounds.min_x, 0.5);
  EXPECT_DOUBLE_EQ(bounds.max_x, 5.5);
}

TEST(OccupancyMapTest, FreePointsSitEverySpacingAlongTheBeam) {
  auto map = MakeMap(SmallOptions());
  Observations o(2);
  const double s[2] = {0.1, 0.1}, e[2] = {2.1, 0.1};  // 2 m: points at 0.25, 0.75, 1.25, 1.75
  o.AddSegment(s, e, -1.0);
  ASSERT_TRUE(map->InsertObservations(o).ok());
  EXPECT_EQ(map->Statistics().observations, 4);
  const MapBounds bounds = map->Bounds();
  EXPECT_NEAR(bounds.min_x, 0.35, 1e-12);
  EXPECT_NEAR(bounds.max_x, 1.85, 1e-12);
}

TEST(OccupancyMapTest, AFullSubmapSplitsIntoFourAndKeepsEveryObservation) {
  OccupancyMapOptions options = SmallOptions();
  options.submap.max_observations = 40;
  options.max_split_depth = 1;
  auto map = MakeMap(options);
  Observations o(2);
  for (int i = 0; i < 100; ++i) {
    const double p[2] = {0.05 + 0.019 * i, 0.1 + std::fmod(0.37 * i, 1.8)};
    o.AddPoint(p, i % 2 ? 1.0 : -1.0);
  }
  auto offered = map->InsertObservations(o);
  ASSERT_TRUE(offered.ok());
  EXPECT_EQ(offered->kept, 100);
  EXPECT_EQ(offered->refused_full, 0);
  const std::vector<SubmapInfo> submaps = map->Submaps();
  EXPECT_EQ(submaps.size(), 4u);
  int total = 0;
  for (const SubmapInfo& info : submaps) {
    EXPECT_EQ(info.level, 1);
    EXPECT_DOUBLE_EQ(info.max_x - info.min_x, 1.0);
    EXPECT_LE(info.observations, 40);
    total += info.observations;
  }
  EXPECT_EQ(total, 100);
  // At the deepest level a full submap refuses, and says so.
  Observations more(2);
  for (int i = 0; i < 200; ++i) {
    const double p[2] = {0.1 + 0.004 * i, 0.2 + 0.003 * i};  // all in child (0, 0)
    more.AddPoint(p, -1.0);
  }
  auto refused = map->InsertObservations(more);
  ASSERT_TRUE(refused.ok());
  EXPECT_GT(refused->refused_full, 0);
  EXPECT_EQ(map->Statistics().refused_full, refused->refused_full);
}

TEST(OccupancyMapTest, GridQueriesEqualPointQueriesAtTheCellCentres) {
  auto map = MakeMap(SmallOptions());
  Observations o(2);
  for (int i = 0; i < 40; ++i) {
    const double p[2] = {-1.0 + 0.1 * i, 0.5 + 0.05 * i};
    o.AddPoint(p, i % 4 ? -1.0 : 1.0);
  }
  ASSERT_TRUE(map->InsertObservations(o).ok());
  const GridSpec grid = GridSpec::Covering(-1.5, 0.0, 3.5, 3.0, 0.25);
  EXPECT_EQ(grid.width, 20);
  EXPECT_EQ(grid.height, 12);
  auto cells = map->QueryGrid(grid);
  ASSERT_TRUE(cells.ok());
  Eigen::Matrix2Xd centres(2, grid.cells());
  for (int j = 0; j < grid.height; ++j) {
    for (int i = 0; i < grid.width; ++i) {
      centres.col(j * grid.width + i) << -1.5 + (i + 0.5) * 0.25, (j + 0.5) * 0.25;
    }
  }
  auto points = map->Query(centres);
  ASSERT_TRUE(points.ok());
  EXPECT_LT((cells->probability - points->probability).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((cells->variance - points->variance).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_FALSE(map->QueryGrid({.resolution = 0.0, .width = 3, .height = 3}).ok());
  EXPECT_FALSE(map->QueryGrid({.resolution = 0.1, .width = 0, .height = 3}).ok());
  EXPECT_EQ(map->QueryGrid(grid, 100).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(OccupancyMapTest, ClassesFollowTheThresholds) {
  OccupancyMapOptions options = SmallOptions();
  options.occupied_threshold = 0.9;
  options.free_threshold = 0.1;
  auto map = MakeMap(options);
  EXPECT_EQ(map->Classify(0.95), OccupancyClass::kOccupied);
  EXPECT_EQ(map->Classify(0.9), OccupancyClass::kOccupied);
  EXPECT_EQ(map->Classify(0.5), OccupancyClass::kUnknown);
  EXPECT_EQ(map->Classify(0.05), OccupancyClass::kFree);
}

TEST(OccupancyMapTest, BadInputIsRefusedAndLeavesTheMapUnchanged) {
  auto map = MakeMap(SmallOptions());
  Eigen::Matrix2Xd bad = Points({{0.0, 0.0}});
  bad(1, 0) = std::nan("");
  EXPECT_EQ(map->Query(bad).status().code(), absl::StatusCode::kInvalidArgument);
  Observations o(2);
  const double p[2] = {std::numeric_limits<double>::infinity(), 0.0};
  o.AddPoint(p, 1.0);
  EXPECT_EQ(map->InsertObservations(o).status().code(), absl::StatusCode::kInvalidArgument);
  LaserScan scan;
  scan.range_max = 10.0;
  EXPECT_EQ(map->Insert(scan).status().code(), absl::StatusCode::kInvalidArgument);  // empty
  EXPECT_EQ(map->Statistics().observations, 0);
  EXPECT_EQ(map->Statistics().scans, 0);
  OccupancyMapOptions options = SmallOptions();
  options.kernel = "matern3(ell=";
  EXPECT_EQ(OccupancyMap::Create(options).status().code(), absl::StatusCode::kInvalidArgument);
  options = SmallOptions();
  options.committee_margin = 1.5;  // more than half a tile
  EXPECT_FALSE(OccupancyMap::Create(options).ok());
  EXPECT_FALSE(map->SetHyperparameters({Eigen::VectorXd::Zero(2), {1.0, 0.0}, std::nullopt}).ok());
  // The evidence layer's weight: in [0, 1], and only for a map that has the layer.
  MapHyperparameters h = map->hyperparameters();
  ASSERT_TRUE(h.evidence_weight.has_value());
  h.evidence_weight = 1.2;
  absl::Status status = map->SetHyperparameters(h);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("evidence_weight"), std::string::npos) << status;
  options = SmallOptions();
  options.evidence.enabled = false;
  auto without = MakeMap(options);
  EXPECT_FALSE(without->hyperparameters().evidence_weight.has_value());
  h = without->hyperparameters();
  h.evidence_weight = 0.5;
  status = without->SetHyperparameters(h);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("evidence_weight"), std::string::npos) << status;
}

// Movement gating keeps a sensor model per source_id, and no more than kMaxGatedSources of
// them: a source's second scan in the same place is gated while the table holds the source,
// and used again once more new sources than that have emptied it. (Without gating nothing is
// kept per source.)
TEST(OccupancyMapTest, GatingStateIsKeptPerSourceForABoundedNumberOfSources) {
  OccupancyMapOptions options = SmallOptions();
  options.sensor.min_travel = 1.0;
  options.held_out_calibration.enabled = false;
  auto map = MakeMap(options);
  auto scan_of = [](const std::string& source) {
    LaserScan scan;
    scan.source_id = source;
    scan.angle_min = 0.0;
    scan.angle_increment = 0.01;
    scan.range_max = 10.0;
    scan.ranges = {1.5};
    return scan;
  };
  auto gated = [&](const std::string& source) {
    absl::StatusOr<InsertSummary> summary = map->Insert(scan_of(source));
    EXPECT_TRUE(summary.ok()) << summary.status();
    return summary.ok() && summary->gated;
  };
  EXPECT_FALSE(gated("first"));
  EXPECT_TRUE(gated("first"));  // it has not moved
  for (int i = 0; i < 10; ++i) EXPECT_FALSE(gated("other-" + std::to_string(i)));
  EXPECT_TRUE(gated("first"));  // still known
  const int sources = static_cast<int>(map_internal::MapState::kMaxGatedSources);
  int used = 0;
  for (int i = 10; i < sources; ++i) used += gated("other-" + std::to_string(i)) ? 0 : 1;
  EXPECT_EQ(used, sources - 10);
  EXPECT_FALSE(gated("first"));  // forgotten with the rest: used, as after a restart
  EXPECT_TRUE(gated("first"));
  EXPECT_EQ(map->Statistics().scans_gated, 3);
}

TEST(OccupancyMapTest, NewHyperparametersRefactoriseEverySubmap) {
  auto map = MakeMap(SmallOptions());
  Observations o(2);
  for (int i = 0; i < 60; ++i) {
    const double p[2] = {0.1 * i, 0.3 + 0.02 * i};
    o.AddPoint(p, i % 3 ? -1.0 : 1.0);
  }
  ASSERT_TRUE(map->InsertObservations(o).ok());
  MapHyperparameters h = map->hyperparameters();
  h.gp[0] = std::log(0.5);   // sf2
  h.gp[1] = std::log(0.25);  // ell
  h.calibration = {3.0, 0.1};
  ASSERT_TRUE(map->SetHyperparameters(h).ok());
  // A fresh map with those values from the start, fed the same data, answers the same.
  OccupancyMapOptions options = SmallOptions();
  options.kernel = "matern3(ell=0.25,sf2=0.5)";
  options.calibration = {3.0, 0.1};
  auto fresh = MakeMap(options);
  ASSERT_TRUE(fresh->InsertObservations(o).ok());
  const Eigen::Matrix2Xd probes = Points({{0.5, 0.4}, {2.0, 0.7}, {4.1, 1.3}});
  auto a = map->Query(probes);
  auto b = fresh->Query(probes);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_LT((a->mean - b->mean).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((a->variance - b->variance).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((a->probability - b->probability).cwiseAbs().maxCoeff(), 1e-9);
}

// The simulator's room, scanned with many beams: training must improve the summed marginal
// likelihood and the LOO objective, and the trained map must beat the untrained one on the
// held-out-beam protocol (test points along the beams of scans from other poses).
TEST(OccupancyMapTest, TrainingImprovesItsObjectivesAndTheMap) {
  const SimulatedWorld world = SimulatedWorld::ThesisRoom();
  SimulatedLaser laser;
  laser.beams = 60;
  const std::vector<LaserScan> scans = SimulateScans(world, ThesisTrajectory(50), laser, 3);
  const std::vector<LaserScan> held_out = SimulateScans(world, ThesisTrajectory(13), laser, 4);
  std::vector<int> all(held_out.size());
  for (size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int>(i);
  const auto test_points = evaluation::MakeTestPoints(held_out, all, 5);
  Eigen::Matrix2Xd xy(2, test_points.size());
  std::vector<int> labels;
  for (size_t i = 0; i < test_points.size(); ++i) {
    xy.col(i) << test_points[i].x, test_points[i].y;
    labels.push_back(test_points[i].label);
  }
  auto score = [&](const OccupancyMap& m, double* nll) {
    auto result = m.Query(xy);
    EXPECT_TRUE(result.ok());
    std::vector<double> p(result->probability.data(), result->probability.data() + xy.cols());
    *nll = evaluation::MeanNegativeLogLikelihood(p, labels);
    return evaluation::RocAuc(p, labels);
  };
  OccupancyMapOptions options;  // the defaults: thesis kernel until trained
  auto map = MakeMap(options);
  for (const LaserScan& scan : scans) ASSERT_TRUE(map->Insert(scan).ok());
  double nll_before, nll_after;
  const double before = score(*map, &nll_before);
  TrainingOptions training;
  int progress_calls = 0;
  training.progress = [&](std::string_view, double) { ++progress_calls; };
  auto summary = map->Train(training);
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_LT(summary->kernel.final_cost, summary->kernel.initial_cost);
  EXPECT_LE(summary->calibration.final_cost, summary->calibration.initial_cost);
  EXPECT_GT(summary->sampled_observations, 500);
  EXPECT_GE(progress_calls, 3);
  EXPECT_TRUE(summary->after.gp.isApprox(map->hyperparameters().gp));
  EXPECT_NE(summary->after.gp, summary->before.gp);
  // Measured: AUC 0.9927 -> 0.9963, NLL 0.148 -> 0.142 (the untrained map's held-out refits
  // fit the evidence layer's weight, 0.78 here, which did most of the work: holding it at 0.4,
  // 0.9856 / 0.234 -> 0.9930 / 0.209).
  const double after = score(*map, &nll_after);
  EXPECT_GT(after, 0.99);
  EXPECT_GT(after, before - 1e-3);
  EXPECT_LT(nll_after, nll_before);
}

// Cancelling mid-kernel stops the optimiser within a few evaluations, answers kCancelled
// and leaves the hyperparameters as they were.
TEST(OccupancyMapTest, CancelledTrainingLeavesTheMapAsItWas) {
  const SimulatedWorld world = SimulatedWorld::ThesisRoom();
  SimulatedLaser laser;
  laser.beams = 60;
  auto map = MakeMap(OccupancyMapOptions{});
  for (const LaserScan& scan : SimulateScans(world, ThesisTrajectory(30), laser, 3)) {
    ASSERT_TRUE(map->Insert(scan).ok());
  }
  const MapHyperparameters before = map->hyperparameters();
  TrainingOptions training;
  int kernel_evaluations = 0;
  bool cancel = false;
  training.progress = [&](std::string_view stage, double fraction) {
    if (stage == "kernel" && fraction < 1.0) cancel = ++kernel_evaluations >= 3;
  };
  training.cancelled = [&] { return cancel; };
  auto summary = map->Train(training);
  EXPECT_EQ(summary.status().code(), absl::StatusCode::kCancelled);
  EXPECT_EQ(kernel_evaluations, 3);
  EXPECT_EQ(map->hyperparameters().gp, before.gp);
  EXPECT_EQ(map->hyperparameters().calibration.alpha, before.calibration.alpha);
}

TEST(OccupancyMapTest, QueriesRunWhileScansAreInserted) {
  const SimulatedWorld world = SimulatedWorld::ThesisRoom();
  SimulatedLaser laser;
  laser.beams = 90;
  const std::vector<LaserScan> scans = SimulateScans(world, ThesisTrajectory(60), laser, 5);
  auto map = MakeMap(OccupancyMapOptions{});
  auto sequential = MakeMap(OccupancyMapOptions{});
  for (const LaserScan& scan : scans) ASSERT_TRUE(sequential->Insert(scan).ok());
  std::atomic<bool> done{false};
  std::atomic<int> failures{0}, queries{0};
  std::vector<std::thread> readers;
  for (int r = 0; r < 2; ++r) {
    readers.emplace_back([&] {
      const GridSpec grid = GridSpec::Covering(0.0, 0.0, 10.0, 10.0, 0.25);
      while (!done) {
        auto result = map->QueryGrid(grid);
        if (!result.ok() || !result->probability.allFinite() ||
            (result->variance.array() < 0).any()) {
          ++failures;
        }
        ++queries;
      }
    });
  }
  for (const LaserScan& scan : scans) ASSERT_TRUE(map->Insert(scan).ok());
  done = true;
  for (std::thread& reader : readers) reader.join();
  EXPECT_EQ(failures, 0);
  EXPECT_GT(queries, 0);
  // Concurrent readers do not change what the map keeps.
  EXPECT_EQ(map->Statistics().observations, sequential->Statistics().observations);
  const GridSpec grid = GridSpec::Covering(0.0, 0.0, 10.0, 10.0, 0.5);
  auto a = map->QueryGrid(grid);
  auto b = sequential->QueryGrid(grid);
  EXPECT_LT((a->probability - b->probability).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(OccupancyMapTest, ResetForgetsEverythingButTheHyperparameters) {
  auto map = MakeMap(SmallOptions());
  Observations o(2);
  const double p[2] = {0.5, 0.5};
  o.AddPoint(p, 1.0);
  ASSERT_TRUE(map->InsertObservations(o).ok());
  MapHyperparameters h = map->hyperparameters();
  h.calibration.alpha = 5.0;
  ASSERT_TRUE(map->SetHyperparameters(h).ok());
  map->Reset();
  EXPECT_EQ(map->Statistics().observations, 0);
  EXPECT_EQ(map->Statistics().submaps, 0);
  EXPECT_TRUE(map->Bounds().empty);
  EXPECT_EQ(map->hyperparameters().calibration.alpha, 5.0);
}

// Thesis section 5.3.1 (figs 5.5-5.9): 50 poses x 6 beams, free beams as line observations,
// active sampling at threshold 2 with the thesis's kernel. The thesis kept about 275 of 600
// measurements; one submap holds the whole room, as in the thesis.
TEST(OccupancyMapTest, ThesisSimulatedExperiment) {
  const SimulatedWorld world = SimulatedWorld::ThesisRoom();
  SimulatedLaser laser;  // 6 beams
  const std::vector<LaserScan> scans = SimulateScans(world, ThesisTrajectory(50), laser, 7);
  OccupancyMapOptions options;
  options.free_space = FreeSpaceModel::kSegments;
  options.max_segment_length = 100.0;
  options.tile_size = 16.0;  // one tile over the 10 x 10 m room
  options.sensor.usable_range = laser.range_max;
  options.submap.kl_threshold = 2.0;
  options.occupied_threshold = 0.9;
  options.free_threshold = 0.1;
  auto map = MakeMap(options);
  int measurements = 0;
  for (const LaserScan& scan : scans) {
    auto inserted = map->Insert(scan);
    ASSERT_TRUE(inserted.ok());
    measurements += inserted->offers.offered;
  }
  const MapStatistics stats = map->Statistics();
  // The room's walls lie on tile borders (x, y = 0 and 10), so noisy hits fall on both sides.
  EXPECT_LE(stats.submaps, 4);
  EXPECT_GT(measurements, 550);
  EXPECT_LE(measurements, 600);
  // The thesis kept ~46 %; it does not give its noise variance. With 0.01 we keep ~30 %.
  EXPECT_GT(stats.observations, 0.2 * measurements);
  EXPECT_LT(stats.observations, 0.6 * measurements);
  // Calibrate alpha and beta (the thesis took them from its reference), then compare with the
  // truth raster of the room (surfaces occupied) over every cell.
  TrainingOptions training;
  training.learn_kernel = false;
  ASSERT_TRUE(map->Train(training).ok());
  const GridSpec grid = GridSpec::Covering(0.0, 0.0, 10.0, 10.0, 0.05);
  auto cells = map->QueryGrid(grid);
  ASSERT_TRUE(cells.ok());
  const Eigen::MatrixXd truth = TruthRaster(world, 0.0, 0.0, 0.05, grid.width, grid.height);
  std::vector<double> p;
  std::vector<int> labels;
  for (int j = 0; j < grid.height; ++j) {
    for (int i = 0; i < grid.width; ++i) {
      p.push_back(cells->probability[j * grid.width + i]);
      labels.push_back(truth(i, j) > 0.5 ? 1 : 0);
    }
  }
  EXPECT_GT(evaluation::RocAuc(p, labels), 0.85);  // measured 0.894
}

}  // namespace
}  // namespace gpmap
