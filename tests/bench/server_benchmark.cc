// The service path against the engine in-process, on the Intel log (or the simulated room when
// the shared data are absent):
//   1. in-process: OccupancyMap::Insert of every scan, one thread;
//   2. network: the same scans streamed by a ScanStreamWriter over 127.0.0.1 to gpmapd's
//      MapService (gRPC, SQLite commit with fsync, pipeline, map) in this process;
//   3. query latency (QueryPoints of 1,000 points, QueryGrid of 100 x 100 cells) idle and
//      while a robot streams the log, p50 / p99 / max.
// Prints a table; tests/bench/README.md quotes it. Usage: server_benchmark [--scans N]
#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "benchmark_scans.h"
#include "conversions.h"
#include "gpmap_client.h"
#include "map_instance.h"
#include "map_service.h"

namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

struct Latencies {
  std::vector<double> milliseconds;
  double Percentile(double q) {
    if (milliseconds.empty()) return 0.0;
    std::sort(milliseconds.begin(), milliseconds.end());
    return milliseconds[std::min(milliseconds.size() - 1,
                                 static_cast<size_t>(q * milliseconds.size()))];
  }
};

// Streams `scans` as source `source`; returns seconds.
double Stream(gpmap::client::MapClient& client, const std::vector<gpmap::v1::LaserScan>& scans) {
  const auto start = Clock::now();
  auto stream = client.OpenScanStream();
  for (const auto& scan : scans) {
    if (!stream->Write(scan).ok()) std::fprintf(stderr, "write failed\n");
  }
  if (absl::Status status = stream->Finish(); !status.ok()) {
    std::fprintf(stderr, "stream failed: %s\n", std::string(status.message()).c_str());
  }
  return Seconds(start);
}

void MeasureQueries(gpmap::client::MapClient& client, const gpmap::MapBounds& bounds,
                    double seconds, Latencies* points, Latencies* grid) {
  gpmap::v1::QueryPointsRequest request;
  for (int i = 0; i < 1000; ++i) {
    gpmap::v1::Point2D* point = request.add_points();
    point->set_x(bounds.min_x + (bounds.max_x - bounds.min_x) * ((i * 37) % 1000) / 1000.0);
    point->set_y(bounds.min_y + (bounds.max_y - bounds.min_y) * ((i * 91) % 1000) / 1000.0);
  }
  gpmap::v1::QueryGridRequest grid_request;
  grid_request.mutable_grid()->set_min_x(0.5 * (bounds.min_x + bounds.max_x) - 5.0);
  grid_request.mutable_grid()->set_min_y(0.5 * (bounds.min_y + bounds.max_y) - 5.0);
  grid_request.mutable_grid()->set_resolution(0.1);
  grid_request.mutable_grid()->set_width(100);
  grid_request.mutable_grid()->set_height(100);
  const auto until = Clock::now() + std::chrono::duration<double>(seconds);
  while (Clock::now() < until) {
    auto start = Clock::now();
    if (!client.QueryPoints(request).ok()) std::fprintf(stderr, "query failed\n");
    points->milliseconds.push_back(1e3 * Seconds(start));
    start = Clock::now();
    if (!client.QueryGrid(grid_request).ok()) std::fprintf(stderr, "grid failed\n");
    grid->milliseconds.push_back(1e3 * Seconds(start));
  }
}

}  // namespace

int main(int argc, char** argv) {
  int limit = 0;
  for (int i = 1; i + 1 < argc; ++i) {
    if (std::string(argv[i]) == "--scans") limit = std::stoi(argv[i + 1]);
  }
  std::string name;
  const std::vector<gpmap::LaserScan> scans = gpmap::bench::IntelOrSimulatedScans(limit, &name);
  long beams = 0;
  for (const auto& scan : scans) beams += static_cast<long>(scan.ranges.size());
  std::vector<gpmap::v1::LaserScan> wire(scans.size());
  for (size_t i = 0; i < scans.size(); ++i) gpmap::server::ToProto(scans[i], &wire[i]);

  // 1. In-process, through the same float rounding as the wire.
  auto map = std::move(*gpmap::OccupancyMap::Create({}));
  auto start = Clock::now();
  for (const auto& scan : wire) map->Insert(*gpmap::server::FromProto(scan)).IgnoreError();
  const double in_process = Seconds(start);

  // 2. Through gRPC, the store and the pipeline.
  const std::filesystem::path directory = std::filesystem::temp_directory_path() /
                                          ("gpmap_server_benchmark_" + std::to_string(::getpid()));
  gpmap::server::MapInstanceOptions options;
  options.data_directory = directory.string();
  options.snapshot_interval_seconds = 0;
  options.snapshot_every_scans = 0;
  auto instance = std::move(*gpmap::server::MapInstance::Open(options));
  gpmap::server::MapService service;
  service.Attach(instance.get());
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  builder.RegisterService(&service);
  auto server = builder.BuildAndStart();
  gpmap::client::MapClient client("127.0.0.1:" + std::to_string(port));
  const double network = Stream(client, wire);

  // 3. Latencies: idle, then while a second robot streams the log again.
  const gpmap::MapBounds bounds = instance->map().Bounds();
  Latencies idle_points, idle_grid, busy_points, busy_grid;
  MeasureQueries(client, bounds, 3.0, &idle_points, &idle_grid);
  std::vector<gpmap::v1::LaserScan> second = wire;
  for (auto& scan : second) scan.set_source_id("second-robot");
  std::atomic<bool> streaming{true};
  double busy_stream = 0.0;
  std::thread robot([&] {
    busy_stream = Stream(client, second);
    streaming = false;
  });
  while (streaming) MeasureQueries(client, bounds, 0.5, &busy_points, &busy_grid);
  robot.join();

  std::printf("scans: %zu of %s, %ld beams\n", scans.size(), name.c_str(), beams);
  std::printf("| path | scans/s | beams/s |\n|---|---|---|\n");
  std::printf("| in-process OccupancyMap::Insert | %.0f | %.3g |\n", scans.size() / in_process,
              beams / in_process);
  std::printf("| gRPC stream -> SQLite commit -> map (loopback) | %.0f | %.3g |\n",
              scans.size() / network, beams / network);
  std::printf("| second robot, while queries run | %.0f | %.3g |\n", scans.size() / busy_stream,
              beams / busy_stream);
  std::printf(
      "\n| query | while | calls | p50 ms | p99 ms | max ms |\n|---|---|---|---|---|---|\n");
  auto row = [](const char* query, const char* when, Latencies& l) {
    const size_t calls = l.milliseconds.size();
    std::printf("| %s | %s | %zu | %.2f | %.2f | %.2f |\n", query, when, calls, l.Percentile(0.5),
                l.Percentile(0.99), l.Percentile(1.0));
  };
  row("QueryPoints, 1000 points", "idle", idle_points);
  row("QueryPoints, 1000 points", "a robot streams", busy_points);
  row("QueryGrid, 100 x 100", "idle", idle_grid);
  row("QueryGrid, 100 x 100", "a robot streams", busy_grid);
  server->Shutdown();
  instance->Shutdown();
  std::error_code ignored;
  std::filesystem::remove_all(directory, ignored);
  return 0;
}
