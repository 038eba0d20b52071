// The memory budget (OccupancyMapOptions::memory_budget): a released Cholesky factor is rebuilt
// to the same predictions; a map under a budget far smaller than its factors keeps them within
// it, evicts and rebuilds, and answers what the unbounded map answers, through inserts, queries
// from other threads, new hyperparameters and snapshots.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <thread>
#include <vector>

#include "gpmap/gp/kernel_spec.h"
#include "gpmap/map/occupancy_map.h"
#include "gpmap/sim/simulator.h"

namespace gpmap {
namespace {

GaussianProcess MakeGaussianProcess() {
  auto kernel = ParseKernelSpec("matern3(ell=0.7,sf2=1.5)+matern3(ell=2,sf2=0.5)", 2);
  EXPECT_TRUE(kernel.ok());
  GaussianProcessOptions options;
  options.noise_variance = 0.02;
  return GaussianProcess(std::move(*kernel), options);
}

Observations Ring(int n, double radius, double phase) {
  Observations o(2);
  for (int i = 0; i < n; ++i) {
    const double angle = phase + 2.0 * M_PI * i / n;
    const double p[2] = {radius * std::cos(angle), radius * std::sin(angle)};
    o.AddPoint(p, i % 4 == 0 ? 1.0 : -1.0);
  }
  return o;
}

TEST(MemoryBudgetTest, ARebuiltFactorPredictsWhatTheIncrementalOneDid) {
  GaussianProcess incremental = MakeGaussianProcess();
  // Built row by row, as a submap grows.
  for (int batch = 0; batch < 6; ++batch) {
    ASSERT_TRUE(incremental.Append(Ring(20, 1.0 + 0.3 * batch, 0.1 * batch)).ok());
  }
  GaussianProcess released = incremental;
  ASSERT_GT(released.factor_bytes(), 0);
  released.ReleaseFactor();
  EXPECT_FALSE(released.factor_resident());
  EXPECT_EQ(released.factor_bytes(), 0);
  EXPECT_EQ(released.size(), incremental.size());
  ASSERT_TRUE(released.RestoreFactor().ok());
  EXPECT_TRUE(released.factor_resident());
  EXPECT_EQ(released.factor_bytes(),
            static_cast<std::int64_t>(sizeof(double)) * released.size() * released.size());
  const Observations queries = Ring(50, 1.7, 0.05);
  const Prediction a = incremental.Predict(queries);
  const Prediction b = released.Predict(queries);
  EXPECT_LT((a.mean - b.mean).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((a.variance - b.variance).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_NEAR(incremental.LogMarginalLikelihood(), released.LogMarginalLikelihood(), 1e-9);
  // It grows on from there as the other does.
  const Observations more = Ring(15, 3.0, 0.2);
  ASSERT_TRUE(incremental.Append(more).ok());
  ASSERT_TRUE(released.Append(more).ok());
  const Prediction c = incremental.Predict(queries);
  const Prediction d = released.Predict(queries);
  EXPECT_LT((c.mean - d.mean).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((c.variance - d.variance).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(MemoryBudgetTest, AnEmptyProcessHasNothingToRelease) {
  GaussianProcess gp = MakeGaussianProcess();
  gp.ReleaseFactor();
  EXPECT_TRUE(gp.factor_resident());
  ASSERT_TRUE(gp.Append(Ring(5, 1.0, 0.0)).ok());
  EXPECT_EQ(gp.size(), 5);
}

std::vector<LaserScan> RoomScans(int count) {
  SimulatedLaser laser;
  laser.beams = 120;
  return SimulateScans(SimulatedWorld::ThesisRoom(), ThesisTrajectory(count), laser, 7);
}

OccupancyMapOptions Options(std::int64_t budget) {
  OccupancyMapOptions options;
  options.memory_budget = budget;
  return options;
}

std::unique_ptr<OccupancyMap> MakeMap(std::int64_t budget) {
  auto map = OccupancyMap::Create(Options(budget));
  EXPECT_TRUE(map.ok()) << map.status();
  return std::move(*map);
}

void ExpectSameCalibration(const OccupancyMap& a, const OccupancyMap& b) {
  const MapHyperparameters ha = a.hyperparameters();
  const MapHyperparameters hb = b.hyperparameters();
  EXPECT_NEAR(ha.calibration.alpha, hb.calibration.alpha, 1e-9 * std::abs(hb.calibration.alpha));
  EXPECT_NEAR(ha.calibration.beta, hb.calibration.beta,
              1e-9 * (1.0 + std::abs(hb.calibration.beta)));
  ASSERT_EQ(ha.evidence_weight.has_value(), hb.evidence_weight.has_value());
  if (ha.evidence_weight.has_value()) EXPECT_NEAR(*ha.evidence_weight, *hb.evidence_weight, 1e-9);
}

void ExpectSameAnswers(const OccupancyMap& a, const OccupancyMap& b) {
  const GridSpec grid = GridSpec::Covering(-1.0, -1.0, 11.0, 11.0, 0.1);
  auto x = a.QueryGrid(grid);
  auto y = b.QueryGrid(grid);
  ASSERT_TRUE(x.ok() && y.ok());
  EXPECT_LT((x->mean - y->mean).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((x->variance - y->variance).cwiseAbs().maxCoeff(), 1e-9);
  // The probabilities go through the calibration (alpha, beta, the evidence weight) each map
  // refits on its held-out records every few scans: records a few ulps apart fit the same
  // calibration to rounding (the fit's Newton polish), so p agrees as closely as the latent.
  ExpectSameCalibration(a, b);
  EXPECT_LT((x->probability - y->probability).cwiseAbs().maxCoeff(), 1e-9);
}

constexpr std::int64_t kSmallBudget = 2 << 20;

TEST(MemoryBudgetTest, AMapUnderABudgetAnswersWhatTheUnboundedMapAnswers) {
  const std::vector<LaserScan> scans = RoomScans(120);
  auto unbounded = MakeMap(0);
  auto bounded = MakeMap(kSmallBudget);
  for (const LaserScan& scan : scans) {
    ASSERT_TRUE(unbounded->Insert(scan).ok());
    ASSERT_TRUE(bounded->Insert(scan).ok());
    // Each insert ends within the budget.
    ASSERT_LE(bounded->Statistics().resident_factor_bytes, kSmallBudget);
  }
  const MapStatistics u = unbounded->Statistics();
  const MapStatistics b = bounded->Statistics();
  // The unbounded map holds several times the budget; the bounded one evicted and rebuilt.
  EXPECT_GT(u.resident_factor_bytes, 3 * kSmallBudget);
  EXPECT_EQ(u.resident_factors, u.submaps);
  EXPECT_EQ(u.factor_evictions, 0);
  EXPECT_GT(b.factor_evictions, 0);
  EXPECT_GT(b.factor_rebuilds, 0);
  EXPECT_LT(b.resident_factors, b.submaps);
  // The same observations were kept: active sampling saw the same beliefs.
  EXPECT_EQ(b.observations, u.observations);
  EXPECT_EQ(b.submaps, u.submaps);
  EXPECT_NEAR(b.held_out_log_loss, u.held_out_log_loss, 1e-8);
  ExpectSameAnswers(*bounded, *unbounded);
  // A grid over the whole map needs every factor once; it ends within the budget too.
  EXPECT_LE(bounded->Statistics().resident_factor_bytes, kSmallBudget);
}

// Three rooms 30 m apart, a scan of each in turn, under a budget that releases and rebuilds
// factors thousands of times: at every refit of the calibration (every 50 scans) the bounded
// map's alpha, beta and evidence weight are the unbounded map's to rounding. (With the pool's
// opinions clipped rather than squeezed, the objective had kinks, the polish stopped short, and
// the two drifted apart by 1e-3 relative: a daemon's map was then not the replay of its store.)
TEST(MemoryBudgetTest, EveryRefitUnderABudgetFitsTheUnboundedMapsCalibration) {
  constexpr int kRooms = 3;
  std::vector<std::vector<LaserScan>> rooms;
  for (int r = 0; r < kRooms; ++r) {
    SimulatedLaser laser;
    laser.beams = 180;
    rooms.push_back(
        SimulateScans(SimulatedWorld::ThesisRoom(), ThesisTrajectory(120), laser, 100 + r));
    for (LaserScan& scan : rooms.back()) scan.pose.x += 30.0 * r;
  }
  OccupancyMapOptions options;
  options.memory_budget = 0;
  auto unbounded = OccupancyMap::Create(options);
  options.memory_budget = 1 << 20;
  auto bounded = OccupancyMap::Create(options);
  ASSERT_TRUE(unbounded.ok() && bounded.ok());
  int refits = 0;
  for (int i = 0; i < 120; ++i) {
    for (int r = 0; r < kRooms; ++r) {
      ASSERT_TRUE((*unbounded)->Insert(rooms[r][i]).ok());
      ASSERT_TRUE((*bounded)->Insert(rooms[r][i]).ok());
      if ((*unbounded)->Statistics().scans % options.held_out_calibration.refit_every_scans != 0)
        continue;
      ++refits;
      SCOPED_TRACE("after scan " + std::to_string((*unbounded)->Statistics().scans));
      ExpectSameCalibration(**bounded, **unbounded);
    }
  }
  EXPECT_EQ(refits, kRooms * 120 / options.held_out_calibration.refit_every_scans);
  EXPECT_GT((*bounded)->Statistics().factor_rebuilds, 1000);
  EXPECT_NE((*unbounded)->hyperparameters().calibration.alpha, options.calibration.alpha);
}

TEST(MemoryBudgetTest, NewHyperparametersUnderABudgetAnswerAsTheUnboundedMap) {
  const std::vector<LaserScan> scans = RoomScans(80);
  auto unbounded = MakeMap(0);
  auto bounded = MakeMap(kSmallBudget);
  for (const LaserScan& scan : scans) {
    ASSERT_TRUE(unbounded->Insert(scan).ok());
    ASSERT_TRUE(bounded->Insert(scan).ok());
  }
  MapHyperparameters h = unbounded->hyperparameters();
  h.gp[1] = std::log(0.6);  // the first term's length scale
  h.gp[h.gp.size() - 1] = std::log(0.03);
  const std::int64_t resident_before = bounded->Statistics().resident_factors;
  ASSERT_TRUE(unbounded->SetHyperparameters(h).ok());
  ASSERT_TRUE(bounded->SetHyperparameters(h).ok());
  // Released factors stay released: refitting does not bring the whole map into memory.
  EXPECT_LE(bounded->Statistics().resident_factors, resident_before);
  EXPECT_LE(bounded->Statistics().resident_factor_bytes, kSmallBudget);
  ExpectSameAnswers(*bounded, *unbounded);
}

TEST(MemoryBudgetTest, QueriesFromOtherThreadsRebuildWhatTheyNeed) {
  const std::vector<LaserScan> scans = RoomScans(80);
  auto unbounded = MakeMap(0);
  auto bounded = MakeMap(kSmallBudget / 4);
  for (const LaserScan& scan : scans) ASSERT_TRUE(unbounded->Insert(scan).ok());
  std::atomic<bool> done{false};
  std::atomic<int> failures{0};
  std::vector<std::thread> readers;
  for (int r = 0; r < 2; ++r) {
    readers.emplace_back([&, r] {
      const GridSpec grid = GridSpec::Covering(r, 0.0, 10.0, 10.0 - r, 0.3);
      while (!done) {
        auto result = bounded->QueryGrid(grid);
        if (!result.ok() || !result->probability.allFinite()) ++failures;
      }
    });
  }
  for (const LaserScan& scan : scans) ASSERT_TRUE(bounded->Insert(scan).ok());
  done = true;
  for (std::thread& reader : readers) reader.join();
  EXPECT_EQ(failures, 0);
  EXPECT_EQ(bounded->Statistics().observations, unbounded->Statistics().observations);
  ExpectSameAnswers(*bounded, *unbounded);
}

TEST(MemoryBudgetTest, ASnapshotLoadsWithItsFactorsReleasedAndTheLoadersBudget) {
  const std::vector<LaserScan> scans = RoomScans(60);
  auto original = MakeMap(0);
  for (const LaserScan& scan : scans) ASSERT_TRUE(original->Insert(scan).ok());
  const std::string bytes = original->SerializeSnapshot();
  // The loader's budget replaces the stored one (none here).
  auto bounded = OccupancyMap::DeserializeSnapshot(bytes, {.memory_budget = kSmallBudget});
  ASSERT_TRUE(bounded.ok()) << bounded.status();
  EXPECT_EQ((*bounded)->options().memory_budget, kSmallBudget);
  EXPECT_EQ((*bounded)->Statistics().resident_factors, 0);
  ExpectSameAnswers(**bounded, *original);
  EXPECT_GT((*bounded)->Statistics().factor_rebuilds, 0);
  EXPECT_LE((*bounded)->Statistics().resident_factor_bytes, kSmallBudget);
  // Without an override the snapshot's own budget (0: none) stays, and every factor is loaded.
  auto stored = OccupancyMap::DeserializeSnapshot(bytes);
  ASSERT_TRUE(stored.ok());
  EXPECT_EQ((*stored)->options().memory_budget, 0);
  EXPECT_EQ((*stored)->Statistics().resident_factors, (*stored)->Statistics().submaps);
}

// After a split every child that holds observations is counted, also those no candidate of
// the splitting batch reached; the count is the factors' exact size.
TEST(MemoryBudgetTest, TheChildrenOfASplitAreCountedAtOnce) {
  OccupancyMapOptions options = Options(0);
  options.submap.kl_threshold = 0.0;
  options.submap.max_observations = 40;
  auto map = OccupancyMap::Create(options);
  ASSERT_TRUE(map.ok());
  Observations spread(2), corner(2);
  for (int i = 0; i < 40; ++i) {  // fills the tile [0, 2)^2 evenly
    const double p[2] = {0.05 + 0.3 * (i % 6), 0.05 + 0.3 * (i / 6 % 6)};
    spread.AddPoint(p, i % 2 ? 1.0 : -1.0);
  }
  for (int i = 0; i < 5; ++i) {  // then more in one quadrant only
    const double p[2] = {0.1 + 0.1 * i, 0.2};
    corner.AddPoint(p, -1.0);
  }
  ASSERT_TRUE((*map)->InsertObservations(spread).ok());
  ASSERT_TRUE((*map)->InsertObservations(corner).ok());
  std::int64_t holding = 0, bytes = 0;
  for (const SubmapInfo& info : (*map)->Submaps()) {
    if (info.observations == 0) continue;
    ++holding;
    bytes += static_cast<std::int64_t>(sizeof(double)) * info.observations * info.observations;
  }
  const MapStatistics stats = (*map)->Statistics();
  EXPECT_EQ(stats.submaps, 4);
  EXPECT_EQ(stats.resident_factors, holding);
  EXPECT_GE(stats.resident_factor_bytes, bytes);  // at least n^2 doubles each (room to grow)
}

TEST(MemoryBudgetTest, ANegativeBudgetIsRefusedByName) {
  auto map = OccupancyMap::Create(Options(-1));
  ASSERT_FALSE(map.ok());
  EXPECT_EQ(map.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(map.status().message().find("memory_budget"), std::string::npos);
}

}  // namespace
}  // namespace gpmap
