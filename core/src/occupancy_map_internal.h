// Internal: the pieces of OccupancyMap shared by occupancy_map.cc and map_snapshot.cc.
#ifndef GPMAP_OCCUPANCY_MAP_INTERNAL_H_
#define GPMAP_OCCUPANCY_MAP_INTERNAL_H_

#include <memory>
#include <shared_mutex>

#include "gpmap/occupancy_map.h"

namespace gpmap {

// One tile's submap and the reader/writer lock that guards it.
struct OccupancyMap::Tile {
  Tile(TileKey k, Submap s) : key(k), submap(std::move(s)) {}
  const TileKey key;
  bool split = false;  // replaced by its four children; guarded by OccupancyMap::index_mutex_
  mutable std::shared_mutex mutex;  // guards submap
  Submap submap;
};

// The shared hyperparameters, immutable once published: replaced as a whole.
struct OccupancyMap::Model {
  std::unique_ptr<GaussianProcess> prototype;  // no observations; kernel + noise
  ProbitCalibration calibration;
};

}  // namespace gpmap

#endif  // GPMAP_OCCUPANCY_MAP_INTERNAL_H_
