// Live updates under a full-rate push (issue 16, item 1): how long after a scan is acknowledged
// a WatchMap client holds a grid that shows it, over 127.0.0.1 to the real MapService (gRPC,
// SQLite commit with fsync, the ingest pipeline, the map) in this process.
//
//   1. one robot streams the Intel log (or the simulated room without the shared data) to a
//      fresh data directory as fast as the stream allows: the baseline ingest rate;
//   2. a fresh data directory: the same stream, while a MapWatch (the client library) watches
//      a grid over the whole log's area and a probe robot pushes one scan every 100 ms with
//      PushScan, which answers once its scan is in the map with the map's version then. The
//      latency of a probe scan is the time from that answer to the watcher's first complete
//      update of that version or later. The probe's scans wait in the ingest queue behind the
//      stream's, so there are few of them; every change of the map is also timed from the moment
//      the map reached its version (a thread in this process waiting on the map) to the update
//      that delivered it.
//
// Prints both ingest rates, both latencies (p50, p99, max), the updates the watcher received
// and the cells they carried. tests/bench/README.md quotes it.
// Usage: watch_benchmark [--scans N] [--resolution R] [--min-change C] [--interval S]
#include <grpcpp/grpcpp.h>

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
using Clock = std::chrono::steady_clock;

}  // namespace

int main(int argc, char** argv) {
  int limit = 4000;
  double resolution = 0.1, min_change = 0.0, interval = 0.0;
  for (int i = 1; i + 1 < argc; ++i) {
    const std::string flag = argv[i];
    if (flag == "--scans") limit = std::stoi(argv[i + 1]);
    if (flag == "--resolution") resolution = std::stod(argv[i + 1]);
    if (flag == "--min-change") min_change = std::stod(argv[i + 1]);
    if (flag == "--interval") interval = std::stod(argv[i + 1]);
  }
  std::string name;
  const std::vector<gpmap::LaserScan> scans = gpmap::bench::IntelOrSimulatedScans(limit, &name);
  long beams = 0;
  double min_x = 1e300, min_y = 1e300, max_x = -1e300, max_y = -1e300;
  std::vector<gpmap::v1::LaserScan> wire(scans.size());
  for (size_t i = 0; i < scans.size(); ++i) {
    beams += static_cast<long>(scans[i].ranges.size());
    min_x = std::min(min_x, scans[i].pose.x);
    min_y = std::min(min_y, scans[i].pose.y);
    max_x = std::max(max_x, scans[i].pose.x);
    max_y = std::max(max_y, scans[i].pose.y);
    gpmap::LaserScan scan = scans[i];
    scan.source_id = "robot";
    scan.seq = i + 1;
    gpmap::server::ToProto(scan, &wire[i]);
  }

  // 1. The stream alone.
  double alone = 0.0;
  {
    BenchmarkServer daemon("watch_alone");
    gpmap::client::MapClient client(daemon.address());
    alone = gpmap::bench::StreamScans(client, wire).seconds;
  }

  // 2. The stream, a watcher of the whole area and a probe robot.
  BenchmarkServer daemon("watched");
  gpmap::client::MapClient client(daemon.address());
  const double margin = 8.0;  // the sensor's reach beyond the poses
  const gpmap::GridSpec spec = gpmap::GridSpec::Covering(
      min_x - margin, min_y - margin, max_x + margin, max_y + margin, resolution);
  gpmap::v1::GridSpec grid;
  grid.set_min_x(spec.min_x);
  grid.set_min_y(spec.min_y);
  grid.set_resolution(spec.resolution);
  grid.set_width(static_cast<std::uint32_t>(spec.width));
  grid.set_height(static_cast<std::uint32_t>(spec.height));
  gpmap::client::WatchOptions watch_options;
  watch_options.min_change = min_change;
  watch_options.min_interval_seconds = interval;
  std::unique_ptr<gpmap::client::MapWatch> watch = client.Watch(grid, watch_options);
  std::mutex mutex;
  std::vector<std::pair<Clock::time_point, std::uint64_t>> updates;  // completed, version
  std::uint64_t cells_sent = 0;
  std::thread watcher([&] {
    for (;;) {
      absl::StatusOr<const gpmap::client::WatchedGrid*> next = watch->Next();
      if (!next.ok()) return;
      std::lock_guard lock(mutex);
      updates.push_back({Clock::now(), (*next)->version});
      cells_sent += (*next)->updated_cells;
    }
  });
  while (true) {  // the first (full) update
    std::lock_guard lock(mutex);
    if (!updates.empty()) break;
  }
  std::atomic<bool> streaming{true};
  // When the map reached each version it was seen at.
  std::vector<std::pair<Clock::time_point, std::uint64_t>> changes;
  std::thread recorder([&] {
    const gpmap::OccupancyMap& map = daemon.instance->map();
    std::uint64_t seen = map.version();
    while (streaming) {
      const std::uint64_t now = map.WaitForChange(seen, 0.1);
      if (now > seen) changes.push_back({Clock::now(), now});
      seen = now;
    }
  });
  std::vector<std::pair<Clock::time_point, std::uint64_t>> probes;  // acknowledged, version
  std::thread probe([&] {
    gpmap::client::MapClient probe_client(daemon.address());
    for (std::uint64_t seq = 1; streaming; ++seq) {
      gpmap::v1::LaserScan scan = wire[(seq * 97) % wire.size()];
      scan.set_source_id("probe");
      scan.set_seq(seq);
      absl::StatusOr<gpmap::v1::PushScanResponse> pushed = probe_client.PushScan(scan);
      if (pushed.ok()) probes.push_back({Clock::now(), pushed->map_version()});
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  });
  const double watched = gpmap::bench::StreamScans(client, wire).seconds;
  streaming = false;
  probe.join();
  recorder.join();
  // The last probes' updates.
  const std::uint64_t final_version = daemon.instance->map().version();
  for (int wait = 0; wait < 600; ++wait) {
    {
      std::lock_guard lock(mutex);
      if (!updates.empty() && updates.back().second >= final_version) break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  watch->Cancel();
  watcher.join();

  // The first update of `version` or later completed after `since`, in ms (-1: none).
  auto delivered = [&](Clock::time_point since, std::uint64_t version) {
    for (const auto& [done, update_version] : updates) {
      if (update_version >= version && done >= since)
        return 1e3 * std::chrono::duration<double>(done - since).count();
    }
    return -1.0;
  };
  std::vector<double> latencies, change_latencies;
  for (const auto& [acknowledged, version] : probes) {
    if (const double ms = delivered(acknowledged, version); ms >= 0.0) latencies.push_back(ms);
  }
  for (const auto& [reached, version] : changes) {
    if (const double ms = delivered(reached, version); ms >= 0.0) change_latencies.push_back(ms);
  }
  std::printf("scans: %zu of %s, %ld beams; watched grid %d x %d cells at %g m, min_change %g\n",
              scans.size(), name.c_str(), beams, spec.width, spec.height, resolution, min_change);
  std::printf("| stream | scans/s | beams/s |\n|---|---|---|\n");
  std::printf("| alone | %.0f | %.3g |\n", scans.size() / alone, beams / alone);
  std::printf("| with a watcher and a probe robot | %.0f | %.3g |\n", scans.size() / watched,
              beams / watched);
  std::printf("\n| latency | samples | p50 ms | p99 ms | max ms |\n|---|---|---|---|---|\n");
  std::printf("| probe scan acknowledged -> update delivered | %zu | %.1f | %.1f | %.1f |\n",
              latencies.size(), Percentile(latencies, 0.5), Percentile(latencies, 0.99),
              Percentile(latencies, 1.0));
  std::printf("| map changed -> update delivered | %zu | %.1f | %.1f | %.1f |\n",
              change_latencies.size(), Percentile(change_latencies, 0.5),
              Percentile(change_latencies, 0.99), Percentile(change_latencies, 1.0));
  std::printf("updates: %zu (%.1f per second of streaming), %.0f cells each on average\n",
              updates.size(), updates.size() / watched,
              static_cast<double>(cells_sent) / std::max<size_t>(1, updates.size()));
  return 0;
}
