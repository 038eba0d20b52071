// Internal to the map module: MapState, the state behind OccupancyMap's public API (its pimpl),
// shared by the files that implement it:
//
//   occupancy_map.cc   creation, insertion (scan -> sensor model -> candidates -> submaps),
//                      hyperparameters, statistics, reset
//   map_queries.cc     queries: collect the experts, predict, fuse (BCM), probit, classify
//   map_paths.cc       path checks: samples along polylines, latent averages along segments
//   map_training.cc    Train(): sample local GPs, kernel, length-scale fields, calibration,
//                      classes, then publish
//   map_snapshot.cc    the binary snapshot
//   tile_index.*       the quadtree of submaps and the published model
//   candidates.*       free beams as points or segments
//   training_reservoir.*  the uniform sample of scans Train() learns from
//   held_out_calibration.*  predictions of each scan before it is inserted; alpha, beta
//                      fitted to them
//   evidence_layer.*   kernel-weighted counts of every beam, pooled with the GP's p
//
// Locking: writer_mutex serialises mutations; the tile index and each tile have their own
// reader/writer mutex, held briefly (tile_index.h); the reservoir and the class layer lock
// themselves, as do the held-out records; counters are atomics. Lock order: writer_mutex, then the
// index's, then a tile's.
#ifndef GPMAP_MAP_OCCUPANCY_MAP_INTERNAL_H_
#define GPMAP_MAP_OCCUPANCY_MAP_INTERNAL_H_

#include <array>
#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "change_journal.h"
#include "evidence_layer.h"
#include "gpmap/map/occupancy_map.h"
#include "held_out_calibration.h"
#include "tile_index.h"
#include "training_reservoir.h"

namespace gpmap {

namespace map_internal {

// Level-0 tile (x, y) -> log-length offsets of its field.
using LengthScaleOffsets = std::map<std::pair<int, int>, Eigen::VectorXd>;

// The offsets of the model's fields (occupancy_map.cc).
LengthScaleOffsets FieldOffsets(const MapModel& model);

// The insertion counters of MapStatistics, in snapshot order.
struct MapCounters {
  static constexpr int kCount = 7;
  std::atomic<std::int64_t> scans{0}, scans_gated{0}, beams_used{0}, invalid{0}, no_return{0},
      candidates{0}, refused_full{0};

  std::array<std::int64_t, kCount> Load() const;
  void Store(const std::array<std::int64_t, kCount>& values);
};

// How the held-out records are scored for a map with `evidence` options: as the map answers.
HeldOutCalibration::Pool HeldOutPool(const EvidenceOptions& evidence);
// The evidence weight of a held-out fit (its third value), if it fitted one.
std::optional<double> FittedEvidenceWeight(const OptimizerSummary& fitted);

// OccupancyMap's state.
struct MapState {
  MapState(OccupancyMapOptions map_options, std::shared_ptr<const MapModel> model);

  // Offers map-frame candidates to the leaves that hold them; full leaves split and pass what
  // they refused to their children (occupancy_map.cc). The leaves that kept a candidate and the
  // ones that split are recorded in the change journal, with `also_changed` (the level-0 tiles
  // whose evidence changed) in the same entry.
  absl::StatusOr<OfferSummary> Offer(const Observations& candidates,
                                     std::vector<TileKey> also_changed = {})
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(writer_mutex);
  // Publishes a new model and refactorises every submap with it, a chunk of submaps at a time
  // (queries meanwhile may see some submaps refitted and others not yet); `fields` null keeps
  // the current length-scale fields. If a submap cannot be factorised, the previous model is
  // applied again (`revert_on_failure`) and the error returned (occupancy_map.cc). Journalled
  // as a change of everything once a new model was published.
  absl::Status ApplyHyperparameters(const MapHyperparameters& hyperparameters,
                                    const LengthScaleOffsets* fields = nullptr,
                                    bool revert_on_failure = true)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(writer_mutex);
  // Publishes the current model with `calibration` and `evidence_weight` (nullopt: the current
  // one); nothing is refactorised: the submaps depend on neither. Journalled as a calibration
  // change.
  absl::Status PublishCalibration(const ProbitCalibration& calibration,
                                  std::optional<double> evidence_weight)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(writer_mutex);
  // Alpha and beta (and the evidence weight, EvidenceOptions::fit_weight) refitted to the
  // held-out records and published, once there are enough.
  absl::Status RefitCalibration() ABSL_EXCLUSIVE_LOCKS_REQUIRED(writer_mutex);
  // The training reservoir's scans as candidates, grouped by level-0 tile, all of them or only
  // those of the tiles in `only` (map_training.cc).
  std::map<TileKey, Observations> ReservoirByTile(const std::set<TileKey>* only = nullptr) const;
  // How many of the reservoir's candidates each level-0 tile holds, and how many of them are
  // occupied, without keeping the candidates (map_training.cc).
  struct TileCount {
    int size = 0;
    int positives = 0;
  };
  std::map<TileKey, TileCount> ReservoirTileCounts() const;

  const OccupancyMapOptions options;
  absl::Mutex writer_mutex;  // serialises Insert, SetHyperparameters, Train's last step, Reset
  TileIndex index;
  // The sensor model of each source_id, for movement gating (SensorModelOptions::min_travel),
  // the only state a sensor model keeps. Without gating (the default) every scan goes through
  // `stateless_sensor` and nothing is kept per source, so a client cannot grow the map's memory
  // by inventing source ids; with it the table holds at most kMaxGatedSources and is emptied
  // when a new source would pass that (each source's next scan is then used, as after a
  // restart: gating state is not in snapshots).
  static constexpr size_t kMaxGatedSources = 4096;
  SensorModel stateless_sensor ABSL_GUARDED_BY(writer_mutex);
  std::unordered_map<std::string, SensorModel> sensor_models ABSL_GUARDED_BY(writer_mutex);
  TrainingReservoir reservoir;
  HeldOutCalibration held_out;
  MapCounters counters;
  ChangeJournal journal{16'384};
  std::unique_ptr<ClassLayer> class_layer;  // null without classes; thread-safe itself
  std::unique_ptr<EvidenceLayer> evidence;  // null unless options.evidence.enabled; thread-safe
};

// `predict(submap)` under the tile's reader lock; if the memory budget released its factor, the
// factor is rebuilt and `predict` runs under the writer lock instead, and then the budget is
// enforced at once, so that a query over many cold submaps (a grid over the whole map) holds
// little more than the budget at any time. A factor that cannot be rebuilt (not seen in
// practice: it was factorised before) makes the expert answer its prior.
template <class Predict>
Prediction PredictWith(TileIndex& index, Tile& tile, const MapModel& model,
                       const Predict& predict) {
  {
    absl::ReaderMutexLock lock(&tile.mutex);
    if (tile.submap.resident()) {
      index.Touch(tile);
      return predict(tile.submap);
    }
  }
  Prediction prediction;
  {
    absl::MutexLock lock(&tile.mutex);
    prediction = index.Use(tile).ok()
                     ? predict(tile.submap)
                     : predict(Submap(model.PrototypeFor(tile.key), tile.submap.options()));
  }
  index.EnforceBudget();
  return prediction;
}

}  // namespace map_internal
}  // namespace gpmap

#endif  // GPMAP_MAP_OCCUPANCY_MAP_INTERNAL_H_
