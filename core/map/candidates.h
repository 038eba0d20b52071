// Internal to the map module: how map-frame observations become the candidates offered to
// submaps. Hits stay points; a free beam is sampled as points every free_point_spacing
// (FreeSpaceModel::kPoints) or cut into line observations at level-0 tile borders and at most
// max_segment_length long (kSegments), so that each candidate lies in one level-0 tile.
//
// Thread-safety: pure functions of their arguments.
#ifndef GPMAP_MAP_CANDIDATES_H_
#define GPMAP_MAP_CANDIDATES_H_

#include <cstdint>

#include "gpmap/gp/observation.h"
#include "gpmap/io/laser_scan.h"
#include "gpmap/map/occupancy_map.h"

namespace gpmap::map_internal {

Observations MakeCandidates(const OccupancyMapOptions& options, const Observations& observations);

// At least as many candidates as MakeCandidates() would make of the sensor model's conversion
// of `scan` (what CheckScan() compares with max_candidates_per_scan).
std::int64_t CandidateBound(const OccupancyMapOptions& options, const LaserScan& scan);

}  // namespace gpmap::map_internal

#endif  // GPMAP_MAP_CANDIDATES_H_
