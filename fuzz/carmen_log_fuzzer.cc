// Fuzz target: the CARMEN reader (ParseCarmenLine) on every line of the input, and each scan
// it parses through the map's CheckScan() and, if accepted, Insert() into a default map. What
// passes must insert in bounded time and memory (with a lower cap on candidates, for speed).
#include <cstddef>
#include <cstdint>
#include <string>

#include "gpmap/io/carmen_log.h"
#include "gpmap/map/occupancy_map.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static auto map = [] {
    // The default limits but for the candidates per scan: a scan at the default cap takes up
    // to a second (tests/bench/admissible_scan_benchmark.cc), too slow to fuzz the parser.
    gpmap::OccupancyMapOptions options;
    options.max_candidates_per_scan = 5000;
    return std::move(*gpmap::OccupancyMap::Create(options));
  }();
  const std::string text(reinterpret_cast<const char*>(data), size);
  std::size_t start = 0;
  while (start <= text.size()) {
    std::size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    gpmap::LaserScan scan;
    bool is_scan = false;
    if (gpmap::ParseCarmenLine(text.substr(start, end - start), {}, &scan, &is_scan).ok() &&
        is_scan && map->CheckScan(scan).ok()) {
      map->Insert(scan).IgnoreError();
      if (map->Statistics().scans > 10) map->Reset();  // keep the state small (and the runs fast)
    }
    start = end + 1;
  }
  return 0;
}
