// A fleet on one gpmapd (issue 15, item 1): several robots streaming at once while planners
// query, against one robot alone measured in the same run, over 127.0.0.1 to the real
// MapService (gRPC, SQLite commit with fsync, the ingest pipeline, the map) in this process.
//
//   1. one robot streams the Intel log (or the simulated room without the shared data) to a
//      fresh data directory: the baseline rate;
//   2. a fresh data directory: --robots robots stream the same log at once, each as its own
//      source_id with its poses shifted 60 m apart (disjoint parts of one map), as fast as the
//      stream allows, while --queriers clients each ask QueryPoints of --points points spread
//      over the robots' areas back to back until the robots are done.
//
// Prints the total ingest rate and its ratio to the single robot, query latencies (p50, p99,
// max), the streams' reconnects (each one a RESOURCE_EXHAUSTED answer from a full queue, or a
// dropped stream) and the peak RSS. tests/bench/README.md quotes it.
// Usage: fleet_benchmark [--robots 8] [--queriers 4] [--points 100] [--scans N]
//                        [--memory-budget BYTES] (map.memory_budget; the default's otherwise)
#include <grpcpp/grpcpp.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "benchmark_scans.h"
#include "benchmark_server.h"
#include "conversions.h"
#include "gpmap_client.h"
#include "map_instance.h"
#include "map_service.h"

namespace {

using gpmap::bench::BenchmarkServer;
using gpmap::bench::Percentile;
using gpmap::bench::StreamResult;
using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// A robot of its own: its own client (channel), as robots are.
StreamResult Stream(const std::string& address, const std::vector<gpmap::v1::LaserScan>& scans) {
  gpmap::client::MapClient client(address);
  return gpmap::bench::StreamScans(client, scans);
}

constexpr double kSpacing = 60.0;  // metres between the robots' copies of the log

// The log as robot `robot` sends it: its own source_id, its poses shifted.
std::vector<gpmap::v1::LaserScan> RobotScans(const std::vector<gpmap::LaserScan>& scans,
                                             int robot) {
  std::vector<gpmap::v1::LaserScan> wire(scans.size());
  for (size_t i = 0; i < scans.size(); ++i) {
    gpmap::LaserScan scan = scans[i];
    scan.source_id = "robot-" + std::to_string(robot);
    scan.seq = i + 1;
    scan.pose.x += kSpacing * robot;
    gpmap::server::ToProto(scan, &wire[i]);
  }
  return wire;
}

double PeakRssMegabytes() {
  struct rusage usage {};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0;
}

}  // namespace

int main(int argc, char** argv) {
  int robots = 8, queriers = 4, points = 100, limit = 0;
  std::int64_t memory_budget = -1;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i], value = argv[i + 1];
    if (flag == "--robots") robots = std::max(1, std::stoi(value));
    if (flag == "--queriers") queriers = std::max(0, std::stoi(value));
    if (flag == "--points") points = std::max(1, std::stoi(value));
    if (flag == "--scans") limit = std::stoi(value);
    if (flag == "--memory-budget") memory_budget = std::stoll(value);
  }
  std::string name;
  const std::vector<gpmap::LaserScan> scans = gpmap::bench::IntelOrSimulatedScans(limit, &name);
  long beams = 0;
  for (const auto& scan : scans) beams += static_cast<long>(scan.ranges.size());

  // 1. One robot alone.
  StreamResult solo;
  gpmap::MapBounds bounds;
  {
    BenchmarkServer server("solo", memory_budget);
    solo = Stream(server.address(), RobotScans(scans, 0));
    server.instance->WaitIdle();
    bounds = server.instance->map().Bounds();
  }

  // 2. The fleet, with planners querying.
  BenchmarkServer server("fleet", memory_budget);
  std::vector<std::vector<gpmap::v1::LaserScan>> fleet;
  for (int r = 0; r < robots; ++r) fleet.push_back(RobotScans(scans, r));
  gpmap::v1::QueryPointsRequest request;
  for (int i = 0; i < points; ++i) {
    const int robot = i % robots;
    gpmap::v1::Point2D* point = request.add_points();
    point->set_x(bounds.min_x + kSpacing * robot +
                 (bounds.max_x - bounds.min_x) * ((i * 37) % 101) / 101.0);
    point->set_y(bounds.min_y + (bounds.max_y - bounds.min_y) * ((i * 61) % 103) / 103.0);
  }
  std::atomic<bool> streaming{true};
  std::atomic<int> query_failures{0};
  std::mutex latencies_mutex;
  std::vector<double> latencies;
  std::vector<std::thread> planners;
  for (int q = 0; q < queriers; ++q) {
    planners.emplace_back([&] {
      gpmap::client::MapClient client(server.address());
      std::vector<double> mine;
      while (streaming) {
        const auto start = Clock::now();
        if (!client.QueryPoints(request).ok()) ++query_failures;
        mine.push_back(1e3 * Seconds(start));
      }
      std::lock_guard lock(latencies_mutex);
      latencies.insert(latencies.end(), mine.begin(), mine.end());
    });
  }
  std::vector<StreamResult> results(robots);
  std::vector<std::thread> pushers;
  const auto start = Clock::now();
  for (int r = 0; r < robots; ++r) {
    pushers.emplace_back([&, r] { results[r] = Stream(server.address(), fleet[r]); });
  }
  for (std::thread& pusher : pushers) pusher.join();
  server.instance->WaitIdle();
  const double fleet_seconds = Seconds(start);
  streaming = false;
  for (std::thread& planner : planners) planner.join();
  int reconnects = 0;
  for (const StreamResult& result : results) reconnects += result.reconnects;

  const double solo_rate = scans.size() / solo.seconds;
  const double fleet_rate = robots * scans.size() / fleet_seconds;
  std::printf("%s: %zu scans, %ld beams per robot\n", name.c_str(), scans.size(), beams);
  std::printf("| run | scans/s | beams/s | of one robot | seconds | reconnects |\n");
  std::printf("|---|---|---|---|---|---|\n");
  std::printf("| one robot alone | %.1f | %.3g | 100 %% | %.1f | %d |\n", solo_rate,
              beams / solo.seconds, solo.seconds, solo.reconnects);
  std::printf("| %d robots at once, %d planners querying | %.1f | %.3g | %.0f %% | %.1f | %d |\n",
              robots, queriers, fleet_rate, robots * beams / fleet_seconds,
              100.0 * fleet_rate / solo_rate, fleet_seconds, reconnects);
  std::printf("\n| QueryPoints, %d points | calls | failed | p50 ms | p99 ms | max ms |\n", points);
  std::printf("|---|---|---|---|---|---|\n");
  std::printf("| during the fleet's push | %zu | %d | %.2f | %.2f | %.2f |\n", latencies.size(),
              query_failures.load(), Percentile(latencies, 0.5), Percentile(latencies, 0.99),
              Percentile(latencies, 1.0));
  const gpmap::MapStatistics stats = server.instance->map().Statistics();
  std::printf(
      "\npeak RSS %.0f MB; %lld observations in %d submaps; %lld factors resident, "
      "%lld evictions, %lld rebuilds\n",
      PeakRssMegabytes(), static_cast<long long>(stats.observations), stats.submaps,
      static_cast<long long>(stats.resident_factors),
      static_cast<long long>(stats.factor_evictions),
      static_cast<long long>(stats.factor_rebuilds));
  return 0;
}
