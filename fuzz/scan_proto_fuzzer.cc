// Fuzz target: what a client generated from the proto can send. The input is parsed as a
// gpmap.v1.PushScanRequest, converted and validated as gpmapd does before it commits a scan
// (FromProto, CheckScan), and an accepted scan is inserted into a default map: it must insert
// in bounded time and memory. The same bytes are also tried as a QueryGridRequest's grid and
// a SetHyperparametersRequest (the other conversions of untrusted input).
#include <cstddef>
#include <cstdint>

#include "conversions.h"
#include "gpmap/occupancy_map.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static auto map = std::move(*gpmap::OccupancyMap::Create({}));
  gpmap::v1::PushScanRequest request;
  if (request.ParseFromArray(data, static_cast<int>(size))) {
    absl::StatusOr<gpmap::LaserScan> scan = gpmap::server::FromProto(request.scan());
    if (scan.ok() && map->CheckScan(*scan).ok()) {
      map->Insert(*scan).IgnoreError();
      if (map->Statistics().scans > 50) map->Reset();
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
    gpmap::server::FromProto(hyperparameters.hyperparameters(), map->HyperparameterNames()).IgnoreError();
  }
  return 0;
}
