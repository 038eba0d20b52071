// IngestPipeline: acknowledged means committed; re-sends are acknowledged but not inserted
// twice; a full queue refuses instead of growing; draining finishes the queue and refuses new
// scans; recovery from the store rebuilds the same map.
#include "ingest_pipeline.h"

#include <gtest/gtest.h>
#include <sqlite3.h>
#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <future>
#include <thread>

#include "conversions.h"
#include "gpmap/sim/simulator.h"
#include "temporary_directory.h"

namespace gpmap::server {
namespace {

std::vector<v1::LaserScan> WireScans(const std::string& source, int poses, std::uint64_t seed) {
  SimulatedLaser laser;
  laser.beams = 60;
  std::vector<v1::LaserScan> out;
  for (LaserScan scan :
       SimulateScans(SimulatedWorld::ThesisRoom(), ThesisTrajectory(poses), laser, seed)) {
    scan.source_id = source;
    scan.seq = out.size();
    out.emplace_back();
    ToProto(scan, &out.back());
  }
  return out;
}

class IngestPipelineTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto store = ScanStore::Open(directory_.File("scans.sqlite"));
    ASSERT_TRUE(store.ok()) << store.status();
    store_ = std::move(*store);
    map_ = std::move(*OccupancyMap::Create({}));
  }
  testing::TemporaryDirectory directory_{"gpmap_ingest_test"};
  std::unique_ptr<ScanStore> store_;
  std::unique_ptr<OccupancyMap> map_;
};

TEST_F(IngestPipelineTest, AcknowledgesOnlyCommittedScansFromConcurrentRobots) {
  IngestPipeline pipeline(store_.get(), map_.get());
  std::atomic<int> acked{0}, failures{0};
  auto push = [&](const std::string& source) {
    for (v1::LaserScan& scan : WireScans(source, 30, source.size())) {
      const std::uint64_t seq = scan.seq();
      ScanStore* store = store_.get();
      for (;;) {
        const absl::Status status =
            pipeline.Submit(scan, [&, seq, source, store](const absl::Status& s, bool inserted) {
              // At acknowledgement time the scan is in the store.
              auto durable = store->DurableSeq(source);
              if (!s.ok() || !inserted || !durable.ok() || !durable->has_value() || **durable < seq)
                ++failures;
              ++acked;
            });
        if (status.ok()) break;
        ASSERT_EQ(status.code(), absl::StatusCode::kResourceExhausted) << status;
        std::this_thread::yield();
      }
    }
  };
  std::thread a(push, "robot-a"), b(push, "robot-bb");
  a.join();
  b.join();
  pipeline.Drain();
  EXPECT_EQ(acked, 60);
  EXPECT_EQ(failures, 0);
  EXPECT_EQ(store_->CountScans(), 60);
  EXPECT_EQ(map_->Statistics().scans, 60);
  EXPECT_EQ(pipeline.counters().committed, 60);
}

TEST_F(IngestPipelineTest, ResentScansAreAcknowledgedButNotInsertedTwice) {
  IngestPipeline pipeline(store_.get(), map_.get());
  const auto scans = WireScans("robot", 5, 1);
  std::vector<bool> inserted_flags;
  std::mutex mutex;
  for (int round = 0; round < 2; ++round) {
    for (const auto& scan : scans) {
      ASSERT_TRUE(pipeline
                      .Submit(scan,
                              [&](const absl::Status& s, bool inserted) {
                                EXPECT_TRUE(s.ok());
                                std::lock_guard lock(mutex);
                                inserted_flags.push_back(inserted);
                              })
                      .ok());
    }
  }
  pipeline.Drain();
  ASSERT_EQ(inserted_flags.size(), 10u);
  for (int i = 0; i < 10; ++i) EXPECT_EQ(inserted_flags[i], i < 5) << i;
  EXPECT_EQ(map_->Statistics().scans, 5);
  EXPECT_EQ(pipeline.counters().duplicates, 5);
}

TEST_F(IngestPipelineTest, AFullQueueRefusesAndDrainingFinishesTheQueue) {
  IngestPipeline pipeline(store_.get(), map_.get(), {.queue_capacity = 3, .start_paused = true});
  const auto scans = WireScans("robot", 5, 2);
  std::atomic<int> acked{0};
  for (int i = 0; i < 3; ++i)
    ASSERT_TRUE(pipeline.Submit(scans[i], [&](auto&, bool) { ++acked; }).ok());
  const absl::Status full = pipeline.Submit(scans[3], [&](auto&, bool) { ++acked; });
  EXPECT_EQ(full.code(), absl::StatusCode::kResourceExhausted);
  EXPECT_EQ(pipeline.depth(), 3);
  EXPECT_EQ(acked, 0);  // paused: nothing committed yet
  EXPECT_EQ(store_->CountScans(), 0);
  pipeline.Drain();
  EXPECT_EQ(acked, 3);
  EXPECT_EQ(store_->CountScans(), 3);
  EXPECT_EQ(pipeline.Submit(scans[4], [](auto&, bool) {}).code(), absl::StatusCode::kUnavailable);
  v1::LaserScan bad = scans[0];
  bad.mutable_pose()->set_theta(std::nan(""));
  EXPECT_EQ(pipeline.Submit(bad, [](auto&, bool) {}).code(), absl::StatusCode::kInvalidArgument);
}

TEST_F(IngestPipelineTest, RecoveryRebuildsTheSameMapFromTheStore) {
  const auto scans = WireScans("robot", 25, 3);
  {
    IngestPipeline pipeline(store_.get(), map_.get());
    for (const auto& scan : scans) ASSERT_TRUE(pipeline.Submit(scan, [](auto&, bool) {}).ok());
  }
  auto recovered = std::move(*OccupancyMap::Create({}));
  auto last = IngestPipeline::Recover(*store_, *recovered, 0);
  ASSERT_TRUE(last.ok()) << last.status();
  EXPECT_EQ(*last, 25);
  EXPECT_EQ(recovered->Statistics().scans, 25);
  EXPECT_EQ(recovered->Statistics().observations, map_->Statistics().observations);
  const GridSpec grid = GridSpec::Covering(0.0, 0.0, 10.0, 10.0, 0.25);
  auto a = map_->QueryGrid(grid);
  auto b = recovered->QueryGrid(grid);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_LT((a->probability - b->probability).cwiseAbs().maxCoeff(), 1e-12);
  // Replaying only what came after a snapshot's row.
  auto partial = std::move(*OccupancyMap::Create({}));
  EXPECT_EQ(*IngestPipeline::Recover(*store_, *partial, 20), 25);
  EXPECT_EQ(partial->Statistics().scans, 5);
}

TEST_F(IngestPipelineTest, RecoveryQuarantinesStoredScansTheMapCannotTakeAndGoesOn) {
  // Scans committed by an older build or written behind the pipeline's back: one with a pose
  // beyond the extent, one that no longer validates, and a row whose bytes do not parse.
  auto scans = WireScans("robot", 6, 4);
  v1::LaserScan far = scans[2];
  far.mutable_pose()->set_x(1e12);
  v1::LaserScan empty = scans[4];
  empty.clear_ranges();
  std::vector<bool> inserted;
  ASSERT_TRUE(
      store_->Append({&scans[0], &scans[1], &far, &scans[3], &empty, &scans[5]}, &inserted).ok());
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(directory_.File("scans.sqlite").c_str(), &db), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(db, "UPDATE scans SET scan = x'ffffffff0a' WHERE row = 4;", nullptr,
                           nullptr, nullptr),
              SQLITE_OK);
    sqlite3_close(db);
  }
  std::int64_t quarantined = -1;
  int replayed = 0;
  auto last = IngestPipeline::Recover(
      *store_, *map_, 0, [&](std::int64_t) { ++replayed; }, &quarantined);
  ASSERT_TRUE(last.ok()) << last.status();
  EXPECT_EQ(*last, 6);
  EXPECT_EQ(replayed, 6);
  EXPECT_EQ(quarantined, 3);
  EXPECT_EQ(map_->Statistics().scans, 3);  // rows 1, 2 and 6
  auto entries = store_->ListQuarantined(10);
  ASSERT_TRUE(entries.ok());
  ASSERT_EQ(entries->size(), 3u);
  EXPECT_EQ((*entries)[0].row, 5);
  EXPECT_NE((*entries)[0].reason.find("no ranges"), std::string::npos) << (*entries)[0].reason;
  EXPECT_EQ((*entries)[1].row, 4);
  EXPECT_EQ((*entries)[1].seq, 3u);  // from the row's columns: the bytes do not parse
  EXPECT_NE((*entries)[1].reason.find("do not parse"), std::string::npos);
  EXPECT_EQ((*entries)[2].row, 3);
  EXPECT_EQ((*entries)[2].source_id, "robot");
  EXPECT_EQ((*entries)[2].seq, 2u);
  EXPECT_NE((*entries)[2].reason.find("pose.x"), std::string::npos) << (*entries)[2].reason;
  // A second recovery skips them again and records nothing twice.
  auto again = std::move(*OccupancyMap::Create({}));
  ASSERT_TRUE(IngestPipeline::Recover(*store_, *again, 0, nullptr, &quarantined).ok());
  EXPECT_EQ(quarantined, 3);
  EXPECT_EQ(store_->CountQuarantined(), 3);
  EXPECT_EQ(again->Statistics().scans, 3);
}

}  // namespace
}  // namespace gpmap::server
