// Internal: the pieces of OccupancyMap shared by occupancy_map.cc and map_snapshot.cc.
#ifndef GPMAP_MAP_OCCUPANCY_MAP_INTERNAL_H_
#define GPMAP_MAP_OCCUPANCY_MAP_INTERNAL_H_

#include <map>
#include <memory>
#include <shared_mutex>
#include <utility>

#include "gpmap/map/occupancy_map.h"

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
  // Non-stationary maps: per level-0 tile with a learned field, its offsets and a prototype
  // with the tile's NonStationaryKernel (same noise as `prototype`).
  struct Field {
    Eigen::VectorXd log_offsets;
    std::unique_ptr<GaussianProcess> prototype;
  };
  std::map<std::pair<int, int>, Field> fields;

  // The prototype of the submaps of quadtree cell `key` (its level-0 tile's field, if any).
  const GaussianProcess& PrototypeFor(const TileKey& key) const {
    if (fields.empty()) return *prototype;
    // Arithmetic shifts floor negative indices too (C++20).
    auto it = fields.find({key.x >> key.level, key.y >> key.level});
    return it == fields.end() ? *prototype : *it->second.prototype;
  }
};

}  // namespace gpmap

#endif  // GPMAP_MAP_OCCUPANCY_MAP_INTERNAL_H_
