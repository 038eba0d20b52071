// ScanStore: idempotent appends by (source_id, seq), persistence across reopening, replay in
// commit order, metadata, and no acknowledged scan lost when the writer is killed with SIGKILL.
#include "scan_store.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <limits>
#include <set>

#include "temporary_directory.h"

namespace gpmap::server {
namespace {

gpmap::v1::LaserScan Scan(const std::string& source, std::uint64_t seq) {
  gpmap::v1::LaserScan scan;
  scan.set_source_id(source);
  scan.set_seq(seq);
  scan.mutable_pose()->set_x(0.1 * seq);
  scan.set_angle_increment(0.01f);
  scan.set_range_max(30.0f);
  for (int i = 0; i < 181; ++i) scan.add_ranges(1.0f + 0.001f * (i + seq));
  return scan;
}

class ScanStoreTest : public ::testing::Test {
 protected:
  testing::TemporaryDirectory directory_{"gpmap_scan_store_test"};
  const std::filesystem::path& directory() const { return directory_.path(); }
  std::string path_ = directory_.File("scans.sqlite");
};

TEST_F(ScanStoreTest, AppendsAreIdempotentBySourceAndSeq) {
  auto store = ScanStore::Open(path_);
  ASSERT_TRUE(store.ok()) << store.status();
  const auto a0 = Scan("a", 0), a1 = Scan("a", 1), b0 = Scan("b", 0), a2 = Scan("a", 2);
  std::vector<bool> inserted;
  ASSERT_TRUE((*store)->Append({&a0, &a1, &b0}, &inserted).ok());
  EXPECT_EQ(inserted, (std::vector<bool>{true, true, true}));
  ASSERT_TRUE((*store)->Append({&a1, &a2, &b0}, &inserted).ok());
  EXPECT_EQ(inserted, (std::vector<bool>{false, true, false}));
  EXPECT_EQ((*store)->CountScans(), 4);
  EXPECT_EQ(*(*store)->DurableSeq("a"), std::optional<std::uint64_t>(2));
  EXPECT_EQ(*(*store)->DurableSeq("b"), std::optional<std::uint64_t>(0));
  EXPECT_FALSE((*store)->DurableSeq("c")->has_value());
  gpmap::v1::LaserScan anonymous = Scan("", 5);
  EXPECT_EQ((*store)->Append({&anonymous}, &inserted).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ((*store)->CountScans(), 4);
}

TEST_F(ScanStoreTest, SeqIsUnsignedEndToEnd) {
  // seq 2^64 - 1 after seq 7: the durable seq is 2^64 - 1, not 7 (SQLite's integers are signed).
  auto store = ScanStore::Open(path_);
  ASSERT_TRUE(store.ok());
  constexpr std::uint64_t kTop = std::numeric_limits<std::uint64_t>::max();
  const auto seven = Scan("robot", 7), top = Scan("robot", kTop), half = Scan("robot", 1ull << 63);
  std::vector<bool> inserted;
  std::vector<std::int64_t> rows;
  ASSERT_TRUE((*store)->Append({&seven, &top}, &inserted, &rows).ok());
  EXPECT_EQ(rows, (std::vector<std::int64_t>{1, 2}));
  EXPECT_EQ(*(*store)->DurableSeq("robot"), std::optional<std::uint64_t>(kTop));
  ASSERT_TRUE((*store)->Append({&half, &top}, &inserted, &rows).ok());
  EXPECT_EQ(inserted, (std::vector<bool>{true, false}));  // 2^64 - 1 is recognised as a re-send
  EXPECT_EQ(rows, (std::vector<std::int64_t>{3, 0}));
  EXPECT_EQ(*(*store)->DurableSeq("robot"), std::optional<std::uint64_t>(kTop));
  const auto low = Scan("other", 1ull << 62), high = Scan("other", (1ull << 63) + 5);
  ASSERT_TRUE((*store)->Append({&high, &low}, &inserted).ok());
  EXPECT_EQ(*(*store)->DurableSeq("other"), std::optional<std::uint64_t>((1ull << 63) + 5));
  std::vector<std::uint64_t> replayed;
  ASSERT_TRUE((*store)
                  ->ForEachAfter(0,
                                 [&](std::int64_t, const gpmap::v1::LaserScan& scan) {
                                   replayed.push_back(scan.seq());
                                   return absl::OkStatus();
                                 })
                  .ok());
  EXPECT_EQ(replayed,
            (std::vector<std::uint64_t>{7, kTop, 1ull << 63, (1ull << 63) + 5, 1ull << 62}));
}

TEST_F(ScanStoreTest, QuarantineKeepsOneEntryPerRowNewestFirst) {
  auto store = ScanStore::Open(path_);
  ASSERT_TRUE(store.ok());
  EXPECT_EQ((*store)->CountQuarantined(), 0);
  ASSERT_TRUE((*store)->Quarantine({4, "robot", 9, "pose.x out of the extent", 100.0}).ok());
  ASSERT_TRUE(
      (*store)->Quarantine({4, "robot", 9, "again", 101.0}).ok());  // the first reason stays
  ASSERT_TRUE(
      (*store)
          ->Quarantine({7, "other", std::numeric_limits<std::uint64_t>::max(), "bad", 102.0})
          .ok());
  EXPECT_EQ((*store)->CountQuarantined(), 2);
  auto listed = (*store)->ListQuarantined(10);
  ASSERT_TRUE(listed.ok());
  ASSERT_EQ(listed->size(), 2u);
  EXPECT_EQ((*listed)[0].row, 7);
  EXPECT_EQ((*listed)[0].seq, std::numeric_limits<std::uint64_t>::max());
  EXPECT_EQ((*listed)[1].source_id, "robot");
  EXPECT_EQ((*listed)[1].reason, "pose.x out of the extent");
  EXPECT_EQ((*listed)[1].unix_seconds, 100.0);
  store->reset();
  auto reopened = ScanStore::Open(path_);
  ASSERT_TRUE(reopened.ok());
  EXPECT_EQ((*reopened)->CountQuarantined(), 2);
}

TEST_F(ScanStoreTest, PersistsAndReplaysInCommitOrder) {
  {
    auto store = ScanStore::Open(path_);
    ASSERT_TRUE(store.ok());
    std::vector<bool> inserted;
    for (std::uint64_t seq = 0; seq < 10; ++seq) {
      const auto scan = Scan(seq % 2 ? "odd" : "even", seq);
      ASSERT_TRUE((*store)->Append({&scan}, &inserted).ok());
    }
    ASSERT_TRUE((*store)->PutMetadata("snapshot_row", "4").ok());
  }
  auto store = ScanStore::Open(path_);
  ASSERT_TRUE(store.ok());
  EXPECT_EQ(*(*store)->LastRow(), 10);
  EXPECT_EQ(**(*store)->GetMetadata("snapshot_row"), "4");
  std::vector<std::uint64_t> seqs;
  std::int64_t previous = 4;
  ASSERT_TRUE((*store)
                  ->ForEachAfter(4,
                                 [&](std::int64_t row, const gpmap::v1::LaserScan& scan) {
                                   EXPECT_GT(row, previous);
                                   previous = row;
                                   EXPECT_EQ(scan.ranges_size(), 181);
                                   EXPECT_EQ(
                                       scan.SerializeAsString(),
                                       Scan(scan.source_id(), scan.seq()).SerializeAsString());
                                   seqs.push_back(scan.seq());
                                   return absl::OkStatus();
                                 })
                  .ok());
  EXPECT_EQ(seqs, (std::vector<std::uint64_t>{4, 5, 6, 7, 8, 9}));
  // A visitor's error stops the replay and comes back.
  int visited = 0;
  const absl::Status stopped = (*store)->ForEachAfter(0, [&](std::int64_t, const auto&) {
    return ++visited == 3 ? absl::CancelledError("enough") : absl::OkStatus();
  });
  EXPECT_EQ(stopped.code(), absl::StatusCode::kCancelled);
  EXPECT_EQ(visited, 3);
}

TEST_F(ScanStoreTest, MetadataAndDeletion) {
  auto store = ScanStore::Open(path_);
  ASSERT_TRUE(store.ok());
  EXPECT_FALSE((*store)->GetMetadata("hyperparameters")->has_value());
  const std::string binary("\0\1\2hyper", 8);
  ASSERT_TRUE((*store)->PutMetadata("hyperparameters", binary).ok());
  ASSERT_TRUE((*store)->PutMetadata("hyperparameters", binary + "2").ok());
  EXPECT_EQ(**(*store)->GetMetadata("hyperparameters"), binary + "2");
  std::vector<bool> inserted;
  const auto a = Scan("a", 0), b = Scan("a", 1);
  ASSERT_TRUE((*store)->Append({&a, &b}, &inserted).ok());
  ASSERT_TRUE((*store)->DeleteAllScans().ok());
  EXPECT_EQ((*store)->CountScans(), 0);
  EXPECT_TRUE((*store)->GetMetadata("hyperparameters")->has_value());
  ASSERT_TRUE((*store)->Append({&a}, &inserted).ok());
  EXPECT_EQ(*(*store)->LastRow(), 3);  // row numbers keep growing
}

TEST_F(ScanStoreTest, OpenFailuresNameThePath) {
  auto store = ScanStore::Open((directory() / "missing" / "scans.sqlite").string());
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), absl::StatusCode::kInternal);
  EXPECT_NE(store.status().message().find("missing/scans.sqlite"), std::string::npos)
      << store.status();
}

// A writer process appends scans one by one and reports each acknowledged seq on a pipe; it is
// killed with SIGKILL mid-stream. Every acknowledged scan must be in the store afterwards, and
// re-sending everything must add only what was never committed.
TEST_F(ScanStoreTest, NoAcknowledgedScanIsLostToSigkill) {
  int pipe_fds[2];
  ASSERT_EQ(pipe(pipe_fds), 0);
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    close(pipe_fds[0]);
    auto store = ScanStore::Open(path_);
    if (!store.ok()) _exit(3);
    std::vector<bool> inserted;
    for (std::uint64_t seq = 0;; ++seq) {
      const auto scan = Scan("robot", seq);
      if (!(*store)->Append({&scan}, &inserted).ok()) _exit(4);
      if (write(pipe_fds[1], &seq, sizeof seq) != sizeof seq) _exit(5);
    }
  }
  close(pipe_fds[1]);
  std::uint64_t acknowledged = 0, seq = 0;
  int acks = 0;
  while (acks < 40 && read(pipe_fds[0], &seq, sizeof seq) == sizeof seq) {
    acknowledged = seq;
    ++acks;
  }
  kill(child, SIGKILL);
  int status = 0;
  waitpid(child, &status, 0);
  close(pipe_fds[0]);
  ASSERT_TRUE(WIFSIGNALED(status)) << "the writer stopped by itself: " << status;
  ASSERT_EQ(acks, 40);

  auto store = ScanStore::Open(path_);
  ASSERT_TRUE(store.ok()) << store.status();
  const std::optional<std::uint64_t> durable = *(*store)->DurableSeq("robot");
  ASSERT_TRUE(durable.has_value());
  EXPECT_GE(*durable, acknowledged);
  std::set<std::uint64_t> stored;
  ASSERT_TRUE((*store)
                  ->ForEachAfter(0,
                                 [&](std::int64_t, const gpmap::v1::LaserScan& scan) {
                                   EXPECT_TRUE(stored.insert(scan.seq()).second);
                                   return absl::OkStatus();
                                 })
                  .ok());
  for (std::uint64_t s = 0; s <= acknowledged; ++s) EXPECT_TRUE(stored.count(s)) << s;
  // Resend everything the client could not be sure of, and more.
  std::vector<gpmap::v1::LaserScan> resend;
  for (std::uint64_t s = 0; s < *durable + 5; ++s) resend.push_back(Scan("robot", s));
  std::vector<const gpmap::v1::LaserScan*> pointers;
  for (const auto& scan : resend) pointers.push_back(&scan);
  std::vector<bool> inserted;
  ASSERT_TRUE((*store)->Append(pointers, &inserted).ok());
  int added = 0;
  for (bool i : inserted) added += i ? 1 : 0;
  EXPECT_EQ(added, 4);  // seqs durable + 1 ... durable + 4
  EXPECT_EQ((*store)->CountScans(), static_cast<std::int64_t>(*durable + 5));
}

}  // namespace
}  // namespace gpmap::server
