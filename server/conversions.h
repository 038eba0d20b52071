// Conversions between the gpmap.v1 wire messages (proto/gpmap/v1) and the engine's types
// (core/), and the one-to-one mapping of absl::Status onto grpc::Status (the codes are equal;
// proto/gpmap/v1/map_service.proto says which means what). Pure functions; thread-safe.
#ifndef GPMAP_SERVER_CONVERSIONS_H_
#define GPMAP_SERVER_CONVERSIONS_H_

#include <grpcpp/support/status.h>

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gpmap/io/laser_scan.h"
#include "gpmap/map/occupancy_map.h"
#include "gpmap/v1/map_service.pb.h"

namespace gpmap::server {

// The same code and message (absl and gRPC share the canonical codes).
grpc::Status ToGrpcStatus(const absl::Status& status);

// Beams per scan on the wire, at most, before anything is copied; the map's own, lower limit
// (OccupancyMapOptions::max_beams_per_scan) is applied by OccupancyMap::CheckScan().
inline constexpr int kMaxRangesPerScan = 100'000;
// A source_id names a robot or a sensor: at most this many bytes, no control characters (it is
// stored with every scan and shown in logs and stats).
inline constexpr size_t kMaxSourceIdBytes = 128;

// Errors: kInvalidArgument from LaserScan::Validate() (non-finite pose or angles, empty scan,
// bad range limits, negative readings), for a missing, too long or unprintable source_id, or
// more than kMaxRangesPerScan ranges.
absl::StatusOr<LaserScan> FromProto(const v1::LaserScan& scan);
void ToProto(const LaserScan& scan, v1::LaserScan* out);

v1::OccupancyClass ToProto(OccupancyClass value);
void ToProto(const OccupancyQueryResult& result, v1::QueryPointsResponse* out);

// Errors: kInvalidArgument for a non-finite origin or extent, a non-positive resolution or
// size, a side above 10^9 or more than max_cells cells (counted without overflow).
absl::StatusOr<GridSpec> FromProto(const v1::GridSpec& grid, std::int64_t max_cells);

// `names` are the map's GP hyperparameter names (OccupancyMap::HyperparameterNames()).
void ToProto(const MapHyperparameters& hyperparameters, const std::vector<std::string>& names,
             v1::Hyperparameters* out);
// Errors: kInvalidArgument naming a missing or unknown hyperparameter.
absl::StatusOr<MapHyperparameters> FromProto(const v1::Hyperparameters& hyperparameters,
                                             const std::vector<std::string>& names);

}  // namespace gpmap::server

#endif  // GPMAP_SERVER_CONVERSIONS_H_
