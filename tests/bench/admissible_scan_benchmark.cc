// The worst scans the default limits admit (docs/security.md): how long one takes to insert
// and how much memory it adds, on a fresh map and on a map that already holds a room. Each
// case is a scan CheckScan() accepts at the edge of a limit:
//   dense    16,384 beams of 2.45 m in one place (99,999 candidates, the cap): full submaps split
//   wide     1,000 beams of 49 m in every direction (99,000 candidates): many new tiles
//   far      16,384 beams of 1e9 m with range_max 3e38 (no-return readings: nothing inserted)
// Run: build-bench/bin/admissible_scan_benchmark (Google Benchmark; peak RSS in the counters).
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <cmath>
#include <fstream>

#include "gpmap/map/occupancy_map.h"
#include "gpmap/sim/simulator.h"

namespace {

std::uint64_t ResidentBytes() {
  std::ifstream statm("/proc/self/statm");
  std::uint64_t size = 0, resident = 0;
  statm >> size >> resident;
  return resident * static_cast<std::uint64_t>(::sysconf(_SC_PAGESIZE));
}

gpmap::LaserScan Fan(int beams, double range, double range_max) {
  gpmap::LaserScan scan;
  scan.source_id = "edge";
  scan.range_max = range_max;
  scan.angle_min = -M_PI;
  scan.angle_increment = 2.0 * M_PI / beams;
  scan.ranges.assign(static_cast<size_t>(beams), range);
  scan.pose = {5.0, 5.0, 0.0};
  return scan;
}

void Insert(benchmark::State& state, const gpmap::LaserScan& scan, bool with_room) {
  std::int64_t candidates = 0;
  double added = 0.0;
  for (auto _ : state) {
    state.PauseTiming();
    auto map = std::move(*gpmap::OccupancyMap::Create({}));
    if (with_room) {
      gpmap::SimulatedLaser laser;
      laser.beams = 180;
      for (gpmap::LaserScan room : gpmap::SimulateScans(gpmap::SimulatedWorld::ThesisRoom(),
                                                        gpmap::ThesisTrajectory(50), laser, 1)) {
        room.source_id = "room";
        map->Insert(room).IgnoreError();
      }
    }
    if (!map->CheckScan(scan).ok()) state.SkipWithError("the scan is not admissible");
    const std::uint64_t before = ResidentBytes();
    state.ResumeTiming();
    absl::StatusOr<gpmap::InsertSummary> summary = map->Insert(scan);
    state.PauseTiming();
    added = static_cast<double>(ResidentBytes() - before);
    candidates = summary.ok() ? summary->offers.offered : -1;
    state.ResumeTiming();
  }
  state.counters["candidates"] = static_cast<double>(candidates);
  state.counters["added_MB"] = added / 1e6;
}

void BM_Dense(benchmark::State& state) { Insert(state, Fan(16'384, 2.45, 30.0), state.range(0)); }
void BM_Wide(benchmark::State& state) { Insert(state, Fan(1'000, 49.0, 80.0), state.range(0)); }
void BM_Far(benchmark::State& state) { Insert(state, Fan(16'384, 1e9, 3e38), state.range(0)); }

BENCHMARK(BM_Dense)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_Wide)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_Far)->Arg(0)->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace

BENCHMARK_MAIN();
