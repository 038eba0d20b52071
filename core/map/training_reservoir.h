// Internal to the map module: the training reservoir — the observations of a uniform random
// sample of the scans inserted so far (Algorithm R), before active sampling filtered them.
// Train() learns from it (OccupancyMapOptions::training_reservoir_scans).
//
// The generator is splitmix64, whose state is one integer, so a snapshot restores the sample
// and its future draws exactly. Thread-safety: every method may be called from any thread (one
// internal mutex).
#ifndef GPMAP_MAP_TRAINING_RESERVOIR_H_
#define GPMAP_MAP_TRAINING_RESERVOIR_H_

#include <cstdint>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "gpmap/gp/observation.h"

namespace gpmap::map_internal {

class TrainingReservoir {
 public:
  // What a snapshot stores.
  struct State {
    std::int64_t seen = 0;  // scans offered so far
    std::uint64_t generator = 0x9e3779b97f4a7c15ULL;
    std::vector<Observations> scans;
  };

  explicit TrainingReservoir(int capacity) : capacity_(capacity) {}

  int capacity() const { return capacity_; }
  // Offers one scan's observations (empty ones and a zero capacity are ignored).
  void Add(const Observations& scan_observations) ABSL_LOCKS_EXCLUDED(mutex_);
  std::vector<Observations> Scans() const ABSL_LOCKS_EXCLUDED(mutex_);
  State Save() const ABSL_LOCKS_EXCLUDED(mutex_);
  // The caller has checked that state.scans holds at most capacity() scans.
  void Restore(State state) ABSL_LOCKS_EXCLUDED(mutex_);
  // Empties the sample and its count; the generator goes on.
  void Clear() ABSL_LOCKS_EXCLUDED(mutex_);

 private:
  const int capacity_;
  mutable absl::Mutex mutex_;
  State state_ ABSL_GUARDED_BY(mutex_);
};

}  // namespace gpmap::map_internal

#endif  // GPMAP_MAP_TRAINING_RESERVOIR_H_
