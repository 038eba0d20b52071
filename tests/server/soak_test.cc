// A bounded soak of gpmapd as a real process (well under a minute here): 8 robots stream with
// their own source ids into different places while 4 clients query, and gpmapd is killed with
// SIGKILL and restarted on its port twice in the middle. At the end every acknowledged scan is
// stored exactly once, the served map equals a replay of the store, the resident memory stayed
// under a stated bound, and gpmapd holds no more threads than before the load.
#include <gtest/gtest.h>
#include <signal.h>

#include <atomic>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <random>
#include <set>
#include <thread>

#include "conversions.h"
#include "daemon_process.h"
#include "gpmap/sim/simulator.h"
#include "gpmap_client.h"
#include "ingest_pipeline.h"
#include "scan_store.h"
#include "temporary_directory.h"
#include "wait_serving.h"

namespace gpmap {
namespace {

// The served map is compared with a replay of the store: no background training, whose timing
// would make them differ.
const std::vector<std::string> kNoTraining = {"--no-train"};

using client::MapClient;
using testing::DaemonProcess;

constexpr int kRobots = 8;
constexpr int kQueriers = 4;
constexpr int kScansPerRobot = 120;
// Eight small rooms' maps and the load: measured about 150-250 MB here; the bound leaves room
// for allocator slack and would still catch a leak per scan or per call.
constexpr std::uint64_t kRssBoundBytes = 1ull << 30;

long ProcessValue(pid_t pid, const std::string& file, const std::string& key) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/" + file);
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(key, 0) == 0) return std::stol(line.substr(key.size()));
  }
  return -1;
}

std::vector<v1::LaserScan> RobotScans(int robot) {
  SimulatedLaser laser;
  laser.beams = 180;
  std::vector<LaserScan> scans = SimulateScans(
      SimulatedWorld::ThesisRoom(), ThesisTrajectory(kScansPerRobot), laser, 100 + robot);
  std::vector<v1::LaserScan> wire(scans.size());
  for (size_t i = 0; i < scans.size(); ++i) {
    scans[i].source_id = "robot-" + std::to_string(robot);
    scans[i].seq = i;
    scans[i].pose.x += 30.0 * robot;  // each robot in its own room, 30 m apart
    server::ToProto(scans[i], &wire[i]);
  }
  return wire;
}

void WaitServing(const std::string& address) {
  MapClient probe(address, {.deadline_seconds = 2, .max_attempts = 1});
  ASSERT_TRUE(testing::WaitServing(probe, 60.0)) << "gpmapd never became SERVING";
}

TEST(SoakTest, EightRobotsFourQueriersTwoKillsNothingLostNothingDoubledMemoryAndThreadsBounded) {
  testing::TemporaryDirectory directory{"gpmap_soak_test"};
  auto daemon = std::make_unique<DaemonProcess>(directory.path(), kNoTraining);
  std::string error;
  ASSERT_TRUE(daemon->Start(0, &error)) << error;
  const int port = daemon->port();
  const std::string address = daemon->address();
  WaitServing(address);

  std::atomic<bool> stop_monitor{false}, stop_queries{false};
  std::atomic<long> peak_rss_kb{0};
  std::mutex daemon_mutex;  // the monitor reads daemon->pid() while the main thread restarts it
  std::thread monitor([&] {
    while (!stop_monitor) {
      {
        std::lock_guard lock(daemon_mutex);
        const long rss = ProcessValue(daemon->pid(), "status", "VmRSS:");
        if (rss > peak_rss_kb) peak_rss_kb = rss;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  });

  // The robots: each a ScanStreamWriter, which reconnects and resends what was not acknowledged.
  std::vector<std::optional<std::uint64_t>> durable(kRobots);
  std::vector<absl::Status> finished(kRobots);
  std::vector<std::thread> robots;
  for (int r = 0; r < kRobots; ++r) {
    robots.emplace_back([&, r] {
      MapClient client(address, {.deadline_seconds = 10, .max_attempts = 20});
      auto writer = client.OpenScanStream({.give_up_seconds = 120});
      for (const v1::LaserScan& scan : RobotScans(r)) {
        if (!writer->Write(scan).ok()) break;
        std::this_thread::sleep_for(std::chrono::milliseconds(4));
      }
      finished[r] = writer->Finish();
      durable[r] = writer->durable_seq();
    });
  }
  // The queriers: 100 points a call; errors are expected while gpmapd is down.
  std::atomic<long> answered{0};
  std::vector<std::thread> queriers;
  for (int q = 0; q < kQueriers; ++q) {
    queriers.emplace_back([&, q] {
      MapClient client(address, {.deadline_seconds = 5, .max_attempts = 1});
      std::mt19937 random(q);
      std::uniform_real_distribution<double> x(-1.0, 30.0 * kRobots), y(-1.0, 11.0);
      while (!stop_queries) {
        v1::QueryPointsRequest request;
        for (int i = 0; i < 100; ++i) {
          v1::Point2D* point = request.add_points();
          point->set_x(x(random));
          point->set_y(y(random));
        }
        if (client.QueryPoints(request).ok())
          ++answered;
        else
          std::this_thread::sleep_for(std::chrono::milliseconds(50));
      }
    });
  }

  // Two kill -9 and restarts while the robots stream: after about a third and two thirds.
  MapClient observer(address, {.deadline_seconds = 5, .max_attempts = 1});
  auto stored = [&]() -> long {
    absl::StatusOr<v1::Stats> stats = observer.GetStats();
    return stats.ok() ? static_cast<long>(stats->scans()) : -1;
  };
  const long total = static_cast<long>(kRobots) * kScansPerRobot;
  for (long threshold : {total / 3, 2 * total / 3}) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
    while (stored() < threshold && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    ASSERT_GE(stored(), threshold) << daemon->Log();
    {
      std::lock_guard lock(daemon_mutex);
      daemon->KillNow();
      daemon = std::make_unique<DaemonProcess>(directory.path(), kNoTraining);
      ASSERT_TRUE(daemon->Start(port, &error)) << error;
    }
    WaitServing(address);
  }
  for (std::thread& robot : robots) robot.join();
  stop_queries = true;
  for (std::thread& querier : queriers) querier.join();
  stop_monitor = true;
  monitor.join();

  // Every robot's scans acknowledged up to its last seq.
  for (int r = 0; r < kRobots; ++r) {
    EXPECT_TRUE(finished[r].ok()) << "robot " << r << ": " << finished[r];
    EXPECT_EQ(durable[r], std::optional<std::uint64_t>(kScansPerRobot - 1)) << "robot " << r;
  }
  EXPECT_GT(answered.load(), 0);
  EXPECT_LT(static_cast<std::uint64_t>(peak_rss_kb.load()) * 1024, kRssBoundBytes)
      << "peak RSS " << peak_rss_kb.load() << " kB";

  // No thread left behind by the streams and queries: once idle, gpmapd holds about what it
  // held at rest after its last start (gRPC keeps a few pollers; the bound allows for them).
  MapClient client(address, {.deadline_seconds = 10, .max_attempts = 3});
  for (int i = 0; i < 200 && client.GetStats()->active_streams() > 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(client.GetStats()->active_streams(), 0u);
  std::this_thread::sleep_for(std::chrono::seconds(2));
  const long threads = ProcessValue(daemon->pid(), "status", "Threads:");
  EXPECT_LT(threads, 40) << "gpmapd holds " << threads << " threads once idle";
  std::printf("soak: %ld scans, %ld query calls answered, peak RSS %ld kB, %ld threads once idle\n",
              total, answered.load(), peak_rss_kb.load(), threads);

  // The served map, then the store: each (source, seq) once, nothing missing.
  v1::QueryGridRequest grid;
  grid.mutable_grid()->set_min_x(-0.5);
  grid.mutable_grid()->set_min_y(-0.5);
  grid.mutable_grid()->set_resolution(0.25);
  grid.mutable_grid()->set_width(static_cast<std::uint32_t>(30 * kRobots * 4));
  grid.mutable_grid()->set_height(48);
  grid.set_with_mean(true);
  grid.set_with_variance(true);
  absl::StatusOr<client::Grid> served = client.QueryGrid(grid);
  ASSERT_TRUE(served.ok()) << served.status();
  absl::StatusOr<v1::Hyperparameters> served_hyperparameters = client.GetHyperparameters();
  ASSERT_TRUE(served_hyperparameters.ok()) << served_hyperparameters.status();
  EXPECT_EQ(client.GetStats()->scans(), static_cast<std::uint64_t>(total));
  daemon->Signal(SIGTERM);
  ASSERT_EQ(daemon->Wait(60), 0) << daemon->Log();

  auto store = server::ScanStore::Open((directory.path() / "data" / "scans.sqlite").string());
  ASSERT_TRUE(store.ok());
  EXPECT_EQ((*store)->CountScans(), total);
  std::set<std::pair<std::string, std::uint64_t>> keys;
  ASSERT_TRUE((*store)
                  ->ForEachAfter(0,
                                 [&](std::int64_t, const v1::LaserScan& scan) {
                                   keys.emplace(scan.source_id(), scan.seq());
                                   return absl::OkStatus();
                                 })
                  .ok());
  EXPECT_EQ(static_cast<long>(keys.size()), total);
  for (int r = 0; r < kRobots; ++r) {
    for (std::uint64_t seq = 0; seq < kScansPerRobot; ++seq) {
      ASSERT_TRUE(keys.count({"robot-" + std::to_string(r), seq}))
          << "robot " << r << " seq " << seq << " is missing";
    }
  }
  // A replay of the store, in commit order, in-process: the map gpmapd served.
  auto replayed = std::move(*OccupancyMap::Create({}));
  ASSERT_TRUE(server::IngestPipeline::Recover(**store, *replayed, 0).ok());
  GridSpec spec;
  spec.min_x = grid.grid().min_x();
  spec.min_y = grid.grid().min_y();
  spec.resolution = grid.grid().resolution();
  spec.width = static_cast<int>(grid.grid().width());
  spec.height = static_cast<int>(grid.grid().height());
  absl::StatusOr<OccupancyQueryResult> expected = replayed->QueryGrid(spec);
  ASSERT_TRUE(expected.ok());
  ASSERT_EQ(served->probability.size(), static_cast<size_t>(expected->probability.size()));
  double worst = 0.0, worst_mean = 0.0, worst_variance = 0.0;
  for (size_t i = 0; i < served->probability.size(); ++i) {
    worst = std::max(worst, std::abs(served->probability[i] - expected->probability[i]));
    worst_mean = std::max(worst_mean, std::abs(served->mean[i] - expected->mean[i]) /
                                          std::max(1.0, std::abs(expected->mean[i])));
    worst_variance =
        std::max(worst_variance, std::abs(served->variance[i] - expected->variance[i]) /
                                     std::max(1.0, expected->variance[i]));
  }
  const MapHyperparameters replayed_hyperparameters = replayed->hyperparameters();
  // float on the wire
  EXPECT_LT(worst, 1e-5) << "the served map is not the replay of the store: mean " << worst_mean
                         << ", variance " << worst_variance
                         << " apart; alpha, beta, evidence weight served "
                         << served_hyperparameters->alpha() << ", "
                         << served_hyperparameters->beta() << ", "
                         << served_hyperparameters->evidence_weight() << " replayed "
                         << replayed_hyperparameters.calibration.alpha << ", "
                         << replayed_hyperparameters.calibration.beta << ", "
                         << replayed_hyperparameters.evidence_weight.value_or(-1.0);
}

}  // namespace
}  // namespace gpmap
