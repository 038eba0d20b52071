// Fuzz target: what a client generated from the proto can send. The input is parsed as a
// gpmap.v1.PushScanRequest, converted and validated as gpmapd does before it commits a scan
// (FromProto, CheckScan), and an accepted scan is inserted into a default map: it must insert
// in bounded time and memory (with a lower cap on candidates, for speed). The same bytes are also
// tried as a QueryGridRequest's grid and a SetHyperparametersRequest (the other conversions of
// untrusted input).
#include <google/protobuf/stubs/logging.h>

#include <cstddef>
#include <cstdint>

#include "conversions.h"
#include "gpmap/map/occupancy_map.h"

namespace {
// Strings that are not UTF-8 make protobuf log an error for each input: quiet.
const bool kQuiet = [] {
  google::protobuf::SetLogHandler(nullptr);
  return true;
}();
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static auto map = [] {
    // The default limits but for the candidates per scan: a scan at the default cap takes up
    // to a second (tests/bench/admissible_scan_benchmark.cc), too slow to fuzz the parser.
    gpmap::OccupancyMapOptions options;
    options.max_candidates_per_scan = 5000;
    return std::move(*gpmap::OccupancyMap::Create(options));
  }();
  gpmap::v1::PushScanRequest request;
  if (request.ParseFromArray(data, static_cast<int>(size))) {
    absl::StatusOr<gpmap::LaserScan> scan = gpmap::server::FromProto(request.scan());
    if (scan.ok() && map->CheckScan(*scan).ok()) {
      map->Insert(*scan).IgnoreError();
      if (map->Statistics().scans > 10) map->Reset();
    }
  }
  gpmap::v1::QueryGridRequest grid;
  if (grid.ParseFromArray(data, static_cast<int>(size))) {
    absl::StatusOr<gpmap::GridSpec> spec = gpmap::server::FromProto(grid.grid(), 50'000'000);
    // Accepted grids are queried a row at a time, as the service streams them.
    if (spec.ok() && spec->width <= 4096) {
      gpmap::GridSpec row = *spec;
      row.height = 1;
      map->QueryGrid(row).IgnoreError();
    }
  }
  gpmap::v1::SetHyperparametersRequest hyperparameters;
  if (hyperparameters.ParseFromArray(data, static_cast<int>(size))) {
    gpmap::server::FromProto(hyperparameters.hyperparameters(), map->HyperparameterNames())
        .IgnoreError();
  }
  return 0;
}
