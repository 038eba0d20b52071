// Wire messages of the daemon's own types: training runs, statistics, submaps and bounds, and
// the cells of a grid chunk. The engine's types (scans, grids, query results,
// hyperparameters) and status codes are in conversions.h; this half needs the MapInstance's
// types, so it lives with the service.
//
// Thread-safety: pure functions of their arguments.
#ifndef GPMAP_SERVER_SERVICE_CONVERSIONS_H_
#define GPMAP_SERVER_SERVICE_CONVERSIONS_H_

#include <vector>

#include "absl/status/statusor.h"
#include "gpmap/map/occupancy_map.h"
#include "gpmap/v1/map_service.pb.h"
#include "map_instance.h"
#include "scan_store.h"
#include "training_job.h"

namespace gpmap::server {

void ToProto(const TrainingRun& run, v1::TrainingStatus* out);
// `recent` are the newest quarantined scans (listed only if the statistics count any).
void ToProto(const InstanceStatistics& statistics,
             const std::vector<ScanStore::QuarantinedScan>& recent, v1::Stats* out);
void ToProto(const MapBounds& bounds, v1::GetBoundsResponse* out);
void ToProto(const SubmapInfo& info, v1::SubmapInfo* out);
// A StartTraining request over the daemon's defaults (fields left unset keep them). Errors:
// kInvalidArgument naming the field, for a sample_size above max_sample, max_evaluations above
// max_evaluations or an unknown optimizer.
absl::StatusOr<TrainingOptions> FromProto(const v1::StartTrainingRequest& request,
                                          const TrainingOptions& defaults, int max_sample,
                                          int max_evaluations);
// Appends the cells of `result` to the chunk: probability always, the rest as asked.
void AppendCells(const OccupancyQueryResult& result, const v1::QueryGridRequest& request,
                 v1::GridChunk* chunk);

}  // namespace gpmap::server

#endif  // GPMAP_SERVER_SERVICE_CONVERSIONS_H_
