// The scans the service benchmarks stream: the Intel log from the shared data, or the
// simulated room (180 beams) where the shared data are absent. Header-only, for the benchmark
// programs of tests/bench; needs GPMAP_SHARED_DATA_DIR.
//
// Thread-safety: a free function without state.
#ifndef GPMAP_TESTS_BENCH_BENCHMARK_SCANS_H_
#define GPMAP_TESTS_BENCH_BENCHMARK_SCANS_H_

#include <string>
#include <vector>

#include "gpmap/io/carmen_log.h"
#include "gpmap/io/laser_scan.h"
#include "gpmap/sim/simulator.h"

namespace gpmap::bench {

// At most `limit` scans (0: all); *name says which data they are.
inline std::vector<LaserScan> IntelOrSimulatedScans(int limit, std::string* name) {
  const std::string log = std::string(GPMAP_SHARED_DATA_DIR) + "/intel.gfs.log.gz";
  auto scans = ReadCarmenLog(log);
  if (scans.ok()) {
    *name = "Intel (180 beams)";
    if (limit > 0 && static_cast<int>(scans->size()) > limit) scans->resize(limit);
    return *scans;
  }
  *name = "simulated room (180 beams)";
  SimulatedLaser laser;
  laser.beams = 180;
  return SimulateScans(SimulatedWorld::ThesisRoom(), ThesisTrajectory(limit > 0 ? limit : 900),
                       laser, 1);
}

}  // namespace gpmap::bench

#endif  // GPMAP_TESTS_BENCH_BENCHMARK_SCANS_H_
