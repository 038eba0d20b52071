// gpmapd as a real process against what a buggy or hostile client sends (issue 12's table,
// row by row): each gets a clear status or is absorbed within bounded memory, gpmapd stays
// SERVING and restarts on its data directory; a second gpmapd on a locked data directory exits
// at once naming the holder; a store poisoned with scans the map cannot take still recovers
// (quarantined, listed in GetStats and the metrics); a half-sent scrape does not block /metrics;
// idle streams beyond the limit are refused and the threads stay bounded; a non-loopback
// address without TLS and tokens is refused.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <limits>
#include <thread>

#include "conversions.h"
#include "daemon_process.h"
#include "gpmap_client.h"
#include "scan_store.h"
#include "temporary_directory.h"
#include "tools/run_tool.h"
#include "wait_serving.h"

namespace gpmap {
namespace {

using client::MapClient;
using testing::DaemonProcess;
using testing::RunTool;

v1::LaserScan Scan(const std::string& source, std::uint64_t seq, int beams, float range,
                   float range_max) {
  v1::LaserScan scan;
  scan.set_source_id(source);
  scan.set_seq(seq);
  scan.set_angle_min(-3.1f);
  scan.set_angle_increment(6.2f / static_cast<float>(std::max(1, beams)));
  scan.set_range_max(range_max);
  for (int i = 0; i < beams; ++i) scan.add_ranges(range);
  return scan;
}

int Threads(pid_t pid) {
  int count = 0;
  std::error_code error;
  for (const auto& entry :
       std::filesystem::directory_iterator("/proc/" + std::to_string(pid) + "/task", error)) {
    (void)entry;
    ++count;
  }
  return count;
}

class HostileClientsTest : public ::testing::Test {
 protected:
  std::unique_ptr<DaemonProcess> Start(std::vector<std::string> extra = {}) {
    auto daemon = std::make_unique<DaemonProcess>(directory_.path(), std::move(extra));
    std::string error;
    EXPECT_TRUE(daemon->Start(0, &error)) << error;
    WaitServing(daemon->address());
    return daemon;
  }
  static void WaitServing(const std::string& address) {
    MapClient probe(address, {.deadline_seconds = 5, .max_attempts = 1});
    ASSERT_TRUE(testing::WaitServing(probe)) << "gpmapd never became SERVING";
  }

  testing::TemporaryDirectory directory_{"gpmap_hostile_clients_test"};
};

TEST_F(HostileClientsTest, EveryRowOfTheTableGetsAClearAnswerAndGpmapdStaysServing) {
  auto daemon = Start();
  MapClient client(daemon->address(), {.deadline_seconds = 60, .max_attempts = 1});
  const std::uint64_t rss_before = client.GetStats()->resident_memory_bytes();

  // Absorbed: beams far beyond any laser's range are no-return readings (range_max 3e38).
  for (auto [seq, beams, range] :
       {std::tuple{1u, 1, 1.07e9f}, std::tuple{2u, 1, 1e5f}, std::tuple{3u, 180, 1000.0f}}) {
    absl::StatusOr<v1::PushScanResponse> pushed =
        client.PushScan(Scan("hostile", seq, beams, range, 3e38f));
    ASSERT_TRUE(pushed.ok()) << pushed.status();
    EXPECT_TRUE(pushed->inserted());
  }
  absl::StatusOr<v1::Stats> stats = client.GetStats();
  ASSERT_TRUE(stats.ok());
  EXPECT_EQ(stats->scans(), 3u);
  EXPECT_EQ(stats->no_return_readings(), 182u);
  EXPECT_EQ(stats->candidates(), 0u);
  EXPECT_EQ(stats->submaps(), 0u);

  // Refused with INVALID_ARGUMENT naming the field.
  auto expect_invalid = [&](const v1::LaserScan& scan, const std::string& words) {
    absl::StatusOr<v1::PushScanResponse> pushed = client.PushScan(scan);
    ASSERT_EQ(pushed.status().code(), absl::StatusCode::kInvalidArgument) << pushed.status();
    EXPECT_NE(pushed.status().message().find(words), std::string::npos)
        << pushed.status().message();
  };
  for (double x : {1e12, 1e300}) {
    v1::LaserScan far = Scan("hostile", 10, 10, 2.0f, 30.0f);
    far.mutable_pose()->set_x(x);
    expect_invalid(far, "pose.x");
  }
  expect_invalid(Scan("hostile", 11, 100'000, 2.0f, 30.0f), "map.max_beams_per_scan");
  expect_invalid(Scan("hostile", 12, 16'000, 90.0f, 3e38f), "map.max_candidates_per_scan");

  // A grid of (2^32 - 1)^2 cells.
  v1::QueryGridRequest grid;
  grid.mutable_grid()->set_resolution(0.05);
  grid.mutable_grid()->set_width(std::numeric_limits<std::uint32_t>::max());
  grid.mutable_grid()->set_height(std::numeric_limits<std::uint32_t>::max());
  EXPECT_EQ(client.QueryGrid(grid).status().code(), absl::StatusCode::kInvalidArgument);

  // seq 2^64 - 1 after seq 7, on one stream: acknowledged as durable.
  {
    grpc::ClientContext context;
    auto stream = client.stub().PushScans(&context);
    for (std::uint64_t seq : {std::uint64_t{7}, std::numeric_limits<std::uint64_t>::max()}) {
      v1::PushScansRequest request;
      *request.mutable_scan() = Scan("counter", seq, 30, 3.0f, 30.0f);
      ASSERT_TRUE(stream->Write(request));
    }
    stream->WritesDone();
    v1::PushScansAck ack, last;
    while (stream->Read(&ack)) last = ack;
    ASSERT_TRUE(stream->Finish().ok());
    EXPECT_EQ(last.durable_seq(), std::numeric_limits<std::uint64_t>::max());
  }
  // Two sources on one stream: refused naming the field.
  {
    grpc::ClientContext context;
    auto stream = client.stub().PushScans(&context);
    v1::PushScansRequest request;
    *request.mutable_scan() = Scan("first", 1, 30, 3.0f, 30.0f);
    stream->Write(request);
    *request.mutable_scan() = Scan("second", 1, 30, 3.0f, 30.0f);
    stream->Write(request);
    stream->WritesDone();
    v1::PushScansAck ack;
    while (stream->Read(&ack)) {
    }
    const grpc::Status status = stream->Finish();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(status.error_message().find("scan.source_id"), std::string::npos);
  }

  absl::StatusOr<bool> serving = client.Health();
  ASSERT_TRUE(serving.ok());
  EXPECT_TRUE(*serving);
  stats = client.GetStats();
  ASSERT_TRUE(stats.ok());
  // Bounded: all of the above cost less than 100 MB (the 1e5 m beam alone used to cost 190 MB).
  EXPECT_LT(stats->resident_memory_bytes(), rss_before + (100u << 20));
  const std::uint64_t scans = stats->scans();
  EXPECT_EQ(scans, 6u);  // three absorbed, 7 and 2^64 - 1 of "counter", "first"

  // Restarts on its data directory, after kill -9 and after SIGTERM, with everything stored.
  daemon->KillNow();
  daemon = Start();
  MapClient again(daemon->address(), {.deadline_seconds = 60, .max_attempts = 1});
  ASSERT_TRUE(again.GetStats().ok());
  EXPECT_EQ(again.GetStats()->scans(), scans);
  EXPECT_EQ(again.GetStats()->quarantined_scans(), 0u);
  daemon->Signal(SIGTERM);
  EXPECT_EQ(daemon->Wait(30), 0);
  daemon = Start();
  MapClient third(daemon->address(), {.deadline_seconds = 60, .max_attempts = 1});
  EXPECT_EQ(third.GetStats()->scans(), scans);
}

TEST_F(HostileClientsTest, ASecondGpmapdOnALockedDataDirExitsAtOnceNamingTheHolder) {
  auto first = Start();
  testing::TemporaryDirectory other{"gpmap_hostile_clients_second"};
  DaemonProcess second(other.path(), {}, directory_.path() / "data");
  std::string error;
  const auto started = std::chrono::steady_clock::now();
  EXPECT_FALSE(second.Start(0, &error));
  EXPECT_LT(std::chrono::steady_clock::now() - started, std::chrono::seconds(1));
  EXPECT_EQ(second.exit_code(), 1);
  EXPECT_NE(error.find("is in use by another gpmapd (pid " + std::to_string(first->pid())),
            std::string::npos)
      << error;
  EXPECT_NE(error.find((directory_.path() / "data").string()), std::string::npos) << error;
  // The holder is untouched; once it is killed, its stale LOCK file does not block a restart.
  MapClient client(first->address(), {.deadline_seconds = 10, .max_attempts = 1});
  ASSERT_TRUE(client.PushScan(Scan("robot", 1, 30, 3.0f, 30.0f)).ok());
  first->KillNow();
  EXPECT_TRUE(std::filesystem::exists(directory_.path() / "data" / "LOCK"));
  ASSERT_TRUE(second.Start(0, &error)) << error;
  WaitServing(second.address());
  MapClient after(second.address(), {.deadline_seconds = 10, .max_attempts = 1});
  EXPECT_EQ(after.GetStats()->scans(), 1u);
}

TEST_F(HostileClientsTest, StoredScansTheMapCannotTakeAreQuarantinedAndGpmapdComesUp) {
  // A data directory whose store holds, between good scans, one with a pose far outside the
  // extent: committed by a build without the limits, it used to crash every restart.
  std::filesystem::create_directories(directory_.path() / "data");
  {
    auto store = server::ScanStore::Open((directory_.path() / "data" / "scans.sqlite").string());
    ASSERT_TRUE(store.ok());
    std::vector<v1::LaserScan> scans;
    for (int i = 0; i < 5; ++i) scans.push_back(Scan("robot", i, 60, 2.5f, 30.0f));
    scans[2].mutable_pose()->set_x(1e300);
    std::vector<const v1::LaserScan*> pointers;
    for (const auto& scan : scans) pointers.push_back(&scan);
    std::vector<bool> inserted;
    ASSERT_TRUE((*store)->Append(pointers, &inserted).ok());
  }
  for (int restart = 0; restart < 2; ++restart) {
    auto daemon = Start();
    MapClient client(daemon->address(), {.deadline_seconds = 10, .max_attempts = 1});
    absl::StatusOr<v1::Stats> stats = client.GetStats();
    ASSERT_TRUE(stats.ok());
    EXPECT_EQ(stats->scans(), 4u);
    EXPECT_EQ(stats->quarantined_scans(), 1u);
    ASSERT_EQ(stats->recent_quarantined_size(), 1);
    EXPECT_EQ(stats->recent_quarantined(0).source_id(), "robot");
    EXPECT_EQ(stats->recent_quarantined(0).seq(), 2u);
    EXPECT_NE(stats->recent_quarantined(0).reason().find("pose.x"), std::string::npos);
    EXPECT_NE(testing::HttpGet(daemon->metrics_port(), "/metrics")
                  .find("gpmap_quarantined_scans{map=\"default\"} 1"),
              std::string::npos);
    EXPECT_NE(daemon->Log().find("quarantined scan robot/2"), std::string::npos);
    auto stats_tool = RunTool(GPMAPCTL_BINARY, "--server " + daemon->address() + " stats");
    EXPECT_NE(stats_tool.output.find("quarantined_scans 1\n"), std::string::npos)
        << stats_tool.output;
    EXPECT_NE(stats_tool.output.find("quarantined robot 2 "), std::string::npos)
        << stats_tool.output;
    daemon->KillNow();  // no snapshot: the next start replays (and skips) the same rows
  }
}

TEST_F(HostileClientsTest, IdleStreamsBeyondTheLimitAndSlowScrapersAreBounded) {
  auto daemon = Start();
  const int threads_at_rest = Threads(daemon->pid());
  // A half-sent HTTP request held open on the metrics port.
  const int slow = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<std::uint16_t>(daemon->metrics_port()));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::connect(slow, reinterpret_cast<sockaddr*>(&address), sizeof address), 0);
  const std::string partial = "GET /metrics HTTP/1.1\r\nHost: 127.0.0.1\r\n";
  ::send(slow, partial.data(), partial.size(), 0);
  for (int i = 0; i < 5; ++i) {
    EXPECT_NE(testing::HttpGet(daemon->metrics_port(), "/metrics").find("gpmap_ready 1"),
              std::string::npos);
  }

  // 200 idle PushScans streams: 64 (server.max_streams) are served, the rest refused.
  auto channel = grpc::CreateChannel(daemon->address(), grpc::InsecureChannelCredentials());
  auto stub = v1::MapService::NewStub(channel);
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<std::unique_ptr<grpc::ClientReaderWriter<v1::PushScansRequest, v1::PushScansAck>>>
      streams;
  // The served ones end at their deadline; the refused ones have ended already.
  const auto deadline = std::chrono::system_clock::now() + std::chrono::seconds(5);
  for (int i = 0; i < 200; ++i) {
    contexts.push_back(std::make_unique<grpc::ClientContext>());
    contexts.back()->set_deadline(deadline);
    streams.push_back(stub->PushScans(contexts.back().get()));
  }
  // Each waits for its status at once (a status that arrives while nobody waits for it is
  // reported as the deadline's).
  std::atomic<int> exhausted{0};
  std::vector<std::thread> finishers;
  for (int i = 0; i < 200; ++i) {
    finishers.emplace_back([&, i] {
      if (streams[i]->Finish().error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED) ++exhausted;
    });
  }
  MapClient client(daemon->address(), {.deadline_seconds = 10, .max_attempts = 1});
  for (int i = 0; i < 500 && client.GetStats()->active_streams() < 64; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  EXPECT_EQ(client.GetStats()->active_streams(), 64u);
  // Each served stream holds a gRPC thread and an ack thread: bounded by the limit.
  EXPECT_LT(Threads(daemon->pid()), threads_at_rest + 2 * 64 + 40);
  for (auto& finisher : finishers) finisher.join();
  EXPECT_EQ(exhausted.load(), 200 - 64);
  // Queries still answer, and the streams' threads are gone.
  absl::StatusOr<bool> serving = client.Health();
  ASSERT_TRUE(serving.ok());
  EXPECT_TRUE(*serving);
  for (int i = 0; i < 200 && client.GetStats()->active_streams() > 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(client.GetStats()->active_streams(), 0u);
  ::close(slow);
}

TEST_F(HostileClientsTest, ANonLoopbackAddressNeedsTlsAndTokensOrInsecure) {
  const std::string data = (directory_.path() / "plain").string();
  auto refused =
      RunTool(GPMAPD_BINARY, "--listen 0.0.0.0:0 --metrics-listen none --data-dir " + data);
  EXPECT_EQ(refused.exit_code, 2) << refused.output;
  EXPECT_NE(refused.output.find("server.listen 0.0.0.0:0 is not a loopback address"),
            std::string::npos)
      << refused.output;
}

}  // namespace
}  // namespace gpmap
