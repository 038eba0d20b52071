// WatchMap over a real gRPC server on 127.0.0.1: the grid a client assembles from the updates
// (MapWatch, WatchedGrid) equals the map's own QueryGrid within 1e-9 after every batch of
// scans, with calibrations and new hyperparameters in between; updates after the first carry
// only the cells that changed; a resume with the last version gets only what changed since; a
// daemon restart is survived with a full refresh; the limits answer their codes.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <cmath>
#include <thread>

#include "conversions.h"
#include "gpmap/sim/simulator.h"
#include "gpmap_client.h"
#include "in_process_server.h"
#include "temporary_directory.h"

namespace gpmap::server {
namespace {

std::vector<v1::LaserScan> Scans(int poses, int first_seq = 0) {
  SimulatedLaser laser;
  laser.beams = 60;
  std::vector<LaserScan> scans =
      SimulateScans(SimulatedWorld::ThesisRoom(), ThesisTrajectory(poses), laser, 9);
  std::vector<v1::LaserScan> wire(scans.size());
  for (size_t i = 0; i < scans.size(); ++i) {
    scans[i].source_id = "robot";
    scans[i].seq = first_seq + i;
    ToProto(scans[i], &wire[i]);
  }
  return wire;
}

// A grid beyond the room on every side, so that most of it never changes.
v1::GridSpec WatchedSpec() {
  v1::GridSpec grid;
  grid.set_min_x(-5.0);
  grid.set_min_y(-5.0);
  grid.set_resolution(0.1);
  grid.set_width(200);
  grid.set_height(200);
  return grid;
}

GridSpec EngineSpec(const v1::GridSpec& grid) {
  return GridSpec{grid.min_x(), grid.min_y(), grid.resolution(), static_cast<int>(grid.width()),
                  static_cast<int>(grid.height())};
}

// The largest difference between the watched grid and the map's own grid.
double LargestDifference(const client::WatchedGrid& watched, const OccupancyMap& map) {
  absl::StatusOr<OccupancyQueryResult> expected = map.QueryGrid(EngineSpec(watched.spec));
  EXPECT_TRUE(expected.ok());
  if (!expected.ok()) return INFINITY;
  double largest = 0.0;
  for (size_t c = 0; c < watched.probability.size(); ++c) {
    const double dp = std::abs(watched.probability[c] - expected->probability[c]);
    const double dv = std::abs(watched.variance[c] - expected->variance[c]);
    if (!(dp <= largest)) largest = std::isnan(dp) ? INFINITY : dp;
    if (!(dv <= largest)) largest = std::isnan(dv) ? INFINITY : dv;
  }
  return largest;
}

// Next() until the watched grid holds `version` (updates coalesce, so it may take fewer
// updates than versions); the updates seen are appended to `seen`.
void WaitForVersion(client::MapWatch& watch, std::uint64_t version,
                    std::vector<std::pair<std::uint32_t, bool>>* seen = nullptr) {
  while (watch.grid().version < version) {
    absl::StatusOr<const client::WatchedGrid*> grid = watch.Next();
    ASSERT_TRUE(grid.ok()) << grid.status();
    if (seen != nullptr) seen->push_back({(*grid)->updated_cells, (*grid)->full_refresh});
  }
}

class WatchMapTest : public ::testing::Test {
 protected:
  void Start(int port = 0, const MapServiceOptions& service = {.grid_chunk_cells = 1000}) {
    if (server_) server_->Stop();
    server_.reset();
    server_ = std::make_unique<testing::InProcessServer>(
        testing::TestInstanceOptions(directory_.File("data")), service, nullptr, port);
    ASSERT_TRUE(server_->started());
    if (client_ == nullptr) {
      client_ = std::make_unique<client::MapClient>("127.0.0.1:" + std::to_string(server_->port()));
    }
  }
  std::uint64_t Push(const std::vector<v1::LaserScan>& scans) {
    std::uint64_t version = 0;
    for (const v1::LaserScan& scan : scans) {
      absl::StatusOr<v1::PushScanResponse> pushed = client_->PushScan(scan);
      EXPECT_TRUE(pushed.ok()) << pushed.status();
      if (pushed.ok()) version = pushed->map_version();
    }
    return version;
  }

  testing::TemporaryDirectory directory_{"gpmap_watch_map_test"};
  std::unique_ptr<testing::InProcessServer> server_;
  std::unique_ptr<client::MapClient> client_;
};

TEST_F(WatchMapTest, TheAssembledGridEqualsTheMapAfterEveryChange) {
  ASSERT_NO_FATAL_FAILURE(Start());
  const OccupancyMap& map = server_->instance().map();
  std::unique_ptr<client::MapWatch> watch = client_->Watch(WatchedSpec());
  const std::int64_t cells = 200 * 200;

  // The first update: every cell, the empty map's prior.
  absl::StatusOr<const client::WatchedGrid*> first = watch->Next();
  ASSERT_TRUE(first.ok()) << first.status();
  EXPECT_TRUE((*first)->full_refresh);
  EXPECT_EQ((*first)->updated_cells, cells);
  EXPECT_EQ((*first)->version, map.version());
  EXPECT_FALSE((*first)->map_epoch.empty());
  EXPECT_LT(LargestDifference(**first, map), 1e-9);

  // Scans in batches (the held-out calibration refits alpha and beta every 50 scans on the way).
  const std::vector<v1::LaserScan> scans = Scans(120);
  std::vector<std::pair<std::uint32_t, bool>> seen;
  for (size_t begin = 0; begin < scans.size(); begin += 20) {
    const std::uint64_t version =
        Push({scans.begin() + begin, scans.begin() + std::min(begin + 20, scans.size())});
    ASSERT_GT(version, 0u);
    ASSERT_NO_FATAL_FAILURE(WaitForVersion(*watch, version, &seen));
    EXPECT_LT(LargestDifference(watch->grid(), map), 1e-9) << "after scan " << begin + 20;
  }
  // Deltas: cells near the room only (a new calibration moves p everywhere, so some deltas hold
  // every cell).
  int local_deltas = 0;
  for (const auto& [updated, full] : seen) local_deltas += !full && updated < cells;
  EXPECT_GT(local_deltas, 0);
  EXPECT_GT(map.Statistics().held_out_records, 0);

  // New hyperparameters change everything: a full refresh, equal to the map again.
  absl::StatusOr<v1::Hyperparameters> hyperparameters = client_->GetHyperparameters();
  ASSERT_TRUE(hyperparameters.ok());
  (*hyperparameters->mutable_gp())["log_noise_variance"] += 0.3;
  ASSERT_TRUE(client_->SetHyperparameters(*hyperparameters).ok());
  seen.clear();
  ASSERT_NO_FATAL_FAILURE(WaitForVersion(*watch, map.version(), &seen));
  ASSERT_FALSE(seen.empty());
  EXPECT_TRUE(seen.back().second);
  EXPECT_LT(LargestDifference(watch->grid(), map), 1e-9);
}

TEST_F(WatchMapTest, AResumeGetsWhatChangedSinceAndARestartAFullRefresh) {
  ASSERT_NO_FATAL_FAILURE(Start());
  const std::vector<v1::LaserScan> scans = Scans(60);
  const std::uint64_t pushed = Push({scans.begin(), scans.begin() + 30});
  client::WatchedGrid held;
  {
    std::unique_ptr<client::MapWatch> watch = client_->Watch(WatchedSpec());
    ASSERT_NO_FATAL_FAILURE(WaitForVersion(*watch, pushed));
    held = watch->grid();
  }  // the client goes away
  // Scans of a corner of the room only: what a resume then needs is local.
  std::vector<v1::LaserScan> corner(scans.begin() + 30, scans.begin() + 34);
  const std::uint64_t later = Push(corner);
  ASSERT_GT(later, held.version);

  // Resume through the raw stub, applying the updates as the client library does.
  v1::WatchMapRequest request;
  *request.mutable_grid() = WatchedSpec();
  request.set_map_epoch(held.map_epoch);
  request.set_since_version(held.version);
  grpc::ClientContext context;
  auto reader = server_->stub().WatchMap(&context, request);
  v1::MapUpdate chunk;
  bool complete = false;
  while (!complete && reader->Read(&chunk)) {
    EXPECT_FALSE(chunk.full_refresh());
    absl::StatusOr<bool> applied = held.Apply(chunk);
    ASSERT_TRUE(applied.ok()) << applied.status();
    complete = *applied;
  }
  ASSERT_TRUE(complete);
  EXPECT_GE(held.version, later);
  EXPECT_LT(held.updated_cells, 200u * 200u / 2);
  EXPECT_GT(held.updated_cells, 0u);
  EXPECT_LT(LargestDifference(held, server_->instance().map()), 1e-9);
  context.TryCancel();
  reader->Finish();

  // A version of another epoch (an earlier daemon run) gets a full refresh.
  request.set_map_epoch("0123456789abcdef");
  grpc::ClientContext other_context;
  auto other = server_->stub().WatchMap(&other_context, request);
  ASSERT_TRUE(other->Read(&chunk));
  EXPECT_TRUE(chunk.full_refresh());
  other_context.TryCancel();
  other->Finish();

  // The client library across a restart of the daemon on the same port: the watch reconnects by
  // itself, and the recovered map's new epoch makes it a full refresh.
  std::unique_ptr<client::MapWatch> watch = client_->Watch(WatchedSpec());
  ASSERT_NO_FATAL_FAILURE(WaitForVersion(*watch, server_->instance().map().version()));
  const std::string epoch = watch->grid().map_epoch;
  const int port = server_->port();
  ASSERT_NO_FATAL_FAILURE(Start(port));
  const std::uint64_t after_restart = Push({scans.begin() + 34, scans.end()});
  std::vector<std::pair<std::uint32_t, bool>> seen;
  while (watch->grid().map_epoch == epoch || watch->grid().version < after_restart) {
    absl::StatusOr<const client::WatchedGrid*> grid = watch->Next();
    ASSERT_TRUE(grid.ok()) << grid.status();
    seen.push_back({(*grid)->updated_cells, (*grid)->full_refresh});
  }
  EXPECT_GE(watch->reconnects(), 1);
  EXPECT_TRUE(std::any_of(seen.begin(), seen.end(), [](const auto& s) { return s.second; }));
  EXPECT_LT(LargestDifference(watch->grid(), server_->instance().map()), 1e-9);
}

// With min_change, a cell is sent once it moved by more than that: the assembled grid stays
// within it of the map, with fewer cells sent than without.
TEST_F(WatchMapTest, MinChangeBoundsTheAssembledGridsError) {
  ASSERT_NO_FATAL_FAILURE(Start());
  const OccupancyMap& map = server_->instance().map();
  client::WatchOptions coarse_options;
  coarse_options.min_change = 0.01;
  std::unique_ptr<client::MapWatch> coarse = client_->Watch(WatchedSpec(), coarse_options);
  std::unique_ptr<client::MapWatch> exact = client_->Watch(WatchedSpec());
  ASSERT_TRUE(coarse->Next().ok());
  ASSERT_TRUE(exact->Next().ok());
  const std::vector<v1::LaserScan> scans = Scans(120);
  std::vector<std::pair<std::uint32_t, bool>> coarse_seen, exact_seen;
  for (size_t begin = 0; begin < scans.size(); begin += 40) {
    const std::uint64_t version = Push({scans.begin() + begin, scans.begin() + begin + 40});
    ASSERT_NO_FATAL_FAILURE(WaitForVersion(*coarse, version, &coarse_seen));
    ASSERT_NO_FATAL_FAILURE(WaitForVersion(*exact, version, &exact_seen));
    absl::StatusOr<OccupancyQueryResult> expected = map.QueryGrid(EngineSpec(WatchedSpec()));
    ASSERT_TRUE(expected.ok());
    double largest = 0.0;
    for (size_t c = 0; c < coarse->grid().probability.size(); ++c) {
      largest =
          std::max(largest, std::abs(coarse->grid().probability[c] - expected->probability[c]));
    }
    EXPECT_LE(largest, 0.01 + 1e-12);
    EXPECT_GT(largest, 0.0);  // it did hold some changes back
    EXPECT_LT(LargestDifference(exact->grid(), map), 1e-9);
  }
  auto total = [](const std::vector<std::pair<std::uint32_t, bool>>& seen) {
    std::uint64_t sum = 0;
    for (const auto& [cells, full] : seen) sum += cells;
    return sum;
  };
  EXPECT_LT(total(coarse_seen), total(exact_seen));
}

TEST_F(WatchMapTest, LimitsAnswerTheirCodes) {
  MapServiceOptions service;
  service.max_watches = 1;
  service.max_watch_cells = 10'000;
  ASSERT_NO_FATAL_FAILURE(Start(0, service));
  v1::WatchMapRequest request;
  v1::GridSpec* grid = request.mutable_grid();
  *grid = WatchedSpec();  // 40,000 cells
  v1::MapUpdate update;
  {
    grpc::ClientContext context;
    auto reader = server_->stub().WatchMap(&context, request);
    EXPECT_FALSE(reader->Read(&update));
    const grpc::Status status = reader->Finish();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(status.error_message().find("max_watch_cells"), std::string::npos)
        << status.error_message();
  }
  grid->set_width(100);
  grid->set_height(100);
  for (double change : {-0.1, std::nan(""), 1.5}) {
    request.set_min_change(change);
    grpc::ClientContext context;
    auto reader = server_->stub().WatchMap(&context, request);
    EXPECT_FALSE(reader->Read(&update));
    const grpc::Status status = reader->Finish();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << change;
    EXPECT_NE(status.error_message().find("min_change"), std::string::npos);
  }
  request.set_min_change(0.0);
  for (double interval : {-1.0, std::nan(""), 4000.0}) {
    request.set_min_interval_seconds(interval);
    grpc::ClientContext context;
    auto reader = server_->stub().WatchMap(&context, request);
    EXPECT_FALSE(reader->Read(&update));
    const grpc::Status status = reader->Finish();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << interval;
    EXPECT_NE(status.error_message().find("min_interval_seconds"), std::string::npos);
  }
  request.set_min_interval_seconds(0.0);
  // One watch open: a second is refused until the first ends.
  grpc::ClientContext first_context;
  auto first = server_->stub().WatchMap(&first_context, request);
  ASSERT_TRUE(first->Read(&update));
  {
    grpc::ClientContext context;
    auto reader = server_->stub().WatchMap(&context, request);
    EXPECT_FALSE(reader->Read(&update));
    const grpc::Status status = reader->Finish();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
    EXPECT_NE(status.error_message().find("max_watches"), std::string::npos);
  }
  first_context.TryCancel();
  EXPECT_EQ(first->Finish().error_code(), grpc::StatusCode::CANCELLED);
  // The slot is free again (the handler may take a moment to return).
  bool served = false;
  for (int attempt = 0; attempt < 100 && !served; ++attempt) {
    grpc::ClientContext context;
    auto reader = server_->stub().WatchMap(&context, request);
    served = reader->Read(&update);
    context.TryCancel();
    reader->Finish();
    if (!served) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_TRUE(served);
}

}  // namespace
}  // namespace gpmap::server
