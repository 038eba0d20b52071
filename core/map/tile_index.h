// Internal to the map module: the quadtree of square tiles that holds the occupancy map's
// submaps, and the shared model (kernel, noise, calibration, length-scale fields) they use.
//
// Level 0 has side tile_size; a full leaf is replaced by its four children (level + 1), down to
// max_split_depth. Leaves hold disjoint data. A split leaf stays in the index as a marker (no
// observations, split = true) so that lookups descend through it.
//
// Ownership: the index owns its tiles through shared pointers; a query that holds a tile keeps
// it alive after a split replaced it. The model is immutable once published and replaced as a
// whole. Thread-safety: every method may be called from any thread; the index and the model
// pointer are guarded by one reader/writer mutex held only while they are read or swapped;
// each tile's submap is guarded by the tile's own mutex.
#ifndef GPMAP_MAP_TILE_INDEX_H_
#define GPMAP_MAP_TILE_INDEX_H_

#include <Eigen/Core>
#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "gpmap/gp/gaussian_process.h"
#include "gpmap/gp/probabilistic_least_squares.h"
#include "gpmap/map/submap.h"

namespace gpmap::map_internal {

// A quadtree cell: level 0 has side tile_size, level l side tile_size / 2^l.
struct TileKey {
  int level = 0, x = 0, y = 0;
  auto operator<=>(const TileKey&) const = default;
  // The level-0 tile that contains this cell (arithmetic shifts floor negative indices too).
  TileKey LevelZero() const { return {0, x >> level, y >> level}; }
};

// One quadtree cell: a leaf's submap, or a marker for a leaf that was split.
struct Tile {
  Tile(TileKey k, Submap s, bool is_split = false)
      : key(k), split(is_split), submap(std::move(s)) {}
  const TileKey key;
  const bool split;  // replaced by its four children; a marker holds no observations
  mutable absl::Mutex mutex;
  Submap submap ABSL_GUARDED_BY(mutex);
  // The memory budget's bookkeeping (TileIndex): the factor bytes the index counts for this
  // tile, and whether the tile has left the index (a split or a reset replaced it; it is
  // counted no more). `last_used` orders the leaves for eviction (least recent first).
  std::int64_t counted_bytes ABSL_GUARDED_BY(mutex) = 0;
  bool retired ABSL_GUARDED_BY(mutex) = false;
  mutable std::atomic<std::uint64_t> last_used{0};
};

// The memory budget's counters (TileIndex::factor_statistics()).
struct FactorStatistics {
  std::int64_t resident_factors = 0;  // leaves whose Cholesky factor is in memory
  std::int64_t resident_bytes = 0;    // the bytes of those factors
  std::int64_t evictions = 0;         // factors released to stay within the budget
  std::int64_t rebuilds = 0;          // released factors rebuilt because a leaf was used
};

// The shared hyperparameters, immutable once published.
struct MapModel {
  std::unique_ptr<GaussianProcess> prototype;  // no observations; kernel + noise
  ProbitCalibration calibration;
  // The evidence layer's weight in every answer's pool (PoolProbabilities); unused without one.
  double evidence_weight = 0.0;
  // Non-stationary maps: per level-0 tile with a learned field, its offsets and a prototype
  // with the tile's NonStationaryKernel (same noise as `prototype`).
  struct Field {
    Eigen::VectorXd log_offsets;
    std::unique_ptr<GaussianProcess> prototype;
  };
  std::map<std::pair<int, int>, Field> fields;

  // The prototype of the submaps of quadtree cell `key` (its level-0 tile's field, if any).
  const GaussianProcess& PrototypeFor(const TileKey& key) const;
};

// The leaves that answer a batch of query points (TileIndex::CollectExperts): expert e answers
// the points queries[e], and its answer for queries[e][i] goes to slot slots[e][i]; point q's
// answers take the slots [offsets[q], offsets[q + 1]).
struct QueryExperts {
  std::shared_ptr<const MapModel> model;  // the model the experts were read under
  std::vector<std::shared_ptr<Tile>> tiles;
  std::vector<std::vector<int>> queries;
  std::vector<std::vector<int>> slots;
  std::vector<int> offsets;
  // Per slot: the expert's weight in the committee, 1 for a leaf within the margin of the
  // point, falling smoothly to 0 over the next half margin, so that a point's committee changes
  // continuously as it moves (no seams where a neighbour enters it).
  std::vector<double> weights;
  // Per slot, when asked for: d weight / dx and d weight / dy (two values per slot).
  std::vector<double> weight_gradients;
};

// The memory budget (OccupancyMapOptions::memory_budget): the index counts the bytes of the
// leaves' resident Cholesky factors. A leaf that is used (an insert offers it candidates, a
// query asks it) gets its factor back if it was released (Use()); EnforceBudget() releases the
// factors of the least recently used leaves until the count is below the budget again. A
// released factor keeps the observations and their noise, so rebuilding it gives the same
// answers (to rounding).
class TileIndex {
 public:
  // `factor_budget` bytes of resident factors; 0 for no budget.
  TileIndex(double tile_size, int max_split_depth, SubmapOptions submap_options,
            std::shared_ptr<const MapModel> model, std::int64_t factor_budget = 0);

  double SideAt(int level) const;
  // The cell at `level` holding (x, y); clamped, so that points far beyond the map's extent
  // (queries may ask anywhere) give cells that do not exist instead of overflowing.
  TileKey KeyAt(int level, double x, double y) const;

  std::shared_ptr<const MapModel> model() const ABSL_LOCKS_EXCLUDED(mutex_);
  void Publish(std::shared_ptr<const MapModel> model) ABSL_LOCKS_EXCLUDED(mutex_);

  // The leaves (submaps holding observations), in key order.
  std::vector<std::shared_ptr<Tile>> Leaves() const ABSL_LOCKS_EXCLUDED(mutex_);
  // Leaves and split markers, in key order (what a snapshot stores).
  std::vector<std::shared_ptr<Tile>> Cells() const ABSL_LOCKS_EXCLUDED(mutex_);
  // Replaces every cell (snapshot loading).
  void Restore(std::vector<std::shared_ptr<Tile>> cells) ABSL_LOCKS_EXCLUDED(mutex_);
  void Clear() ABSL_LOCKS_EXCLUDED(mutex_);

  // Candidates grouped by the leaf that holds them (by midpoint), creating level-0 tiles.
  using Batch = std::pair<std::shared_ptr<Tile>, Observations>;
  std::vector<Batch> GroupByLeaf(const Observations& candidates) ABSL_LOCKS_EXCLUDED(mutex_);
  // Replaces a full leaf by its four children, which share its observations by position. The
  // leaf stays valid (and unchanged) for queries that already hold it.
  absl::Status SplitLeaf(const std::shared_ptr<Tile>& leaf) ABSL_LOCKS_EXCLUDED(mutex_);

  // For each point, every leaf that meets the square of half-side 1.5 `margin` around it, with
  // its weight (QueryExperts::weights) and, if asked, the weight's gradient.
  QueryExperts CollectExperts(const Eigen::Ref<const Eigen::Matrix2Xd>& points, double margin,
                              bool with_weight_gradients = false) const ABSL_LOCKS_EXCLUDED(mutex_);

  // For each segment (columns: x0, y0, x1, y1), every leaf within 1.5 `margin` of it, with the
  // weight CollectExperts() gives a point at the segment's nearest approach to the leaf's square
  // (QueryExperts's `queries` index the segments).
  QueryExperts CollectSegmentExperts(const Eigen::Ref<const Eigen::Matrix4Xd>& segments,
                                     double margin) const ABSL_LOCKS_EXCLUDED(mutex_);

  // The memory budget (see the class comment). Use(): marks the leaf used and rebuilds its
  // factor if it was released (errors: RestoreFactor()'s). Touch(): marks it used. Account():
  // counts the leaf's factor bytes after its submap changed (nothing for a retired tile).
  // Retire(): the tile left the index; its factor is released and no longer counted.
  absl::Status Use(Tile& tile) ABSL_EXCLUSIVE_LOCKS_REQUIRED(tile.mutex);
  void Touch(const Tile& tile) const;
  void Account(Tile& tile) ABSL_EXCLUSIVE_LOCKS_REQUIRED(tile.mutex);
  void Retire(Tile& tile) ABSL_EXCLUSIVE_LOCKS_REQUIRED(tile.mutex);
  // Releases least recently used factors until the resident bytes are at most 90 % of the
  // budget (leaves locked by others are skipped; one caller evicts at a time, others return).
  void EnforceBudget() ABSL_LOCKS_EXCLUDED(mutex_);
  std::int64_t factor_budget() const { return factor_budget_; }
  FactorStatistics factor_statistics() const;

 private:
  Tile* FindLeafLocked(double x, double y) const ABSL_SHARED_LOCKS_REQUIRED(mutex_);
  struct Box {
    double min_x, min_y, max_x, max_y;  // closed
  };
  // Appends the leaves that meet the box, depth first from `key`.
  void VisitLocked(const TileKey& key, const Box& box, std::vector<Tile*>* leaves) const
      ABSL_SHARED_LOCKS_REQUIRED(mutex_);
  // Appends the leaves that meet the box.
  void CollectLeavesLocked(const Box& box, std::vector<Tile*>* leaves) const
      ABSL_SHARED_LOCKS_REQUIRED(mutex_);

  const double tile_size_;
  const int max_split_depth_;
  const SubmapOptions submap_options_;
  const std::int64_t factor_budget_;
  mutable std::atomic<std::uint64_t> clock_{0};  // ticks once per use of a leaf
  std::atomic<std::int64_t> resident_bytes_{0}, resident_factors_{0}, evictions_{0}, rebuilds_{0};
  absl::Mutex eviction_mutex_;  // held by the one caller that evicts
  mutable absl::Mutex mutex_;
  std::map<TileKey, std::shared_ptr<Tile>> tiles_ ABSL_GUARDED_BY(mutex_);
  std::shared_ptr<const MapModel> model_ ABSL_GUARDED_BY(mutex_);
};

}  // namespace gpmap::map_internal

#endif  // GPMAP_MAP_TILE_INDEX_H_
