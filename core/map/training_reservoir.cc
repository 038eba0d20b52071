#include "training_reservoir.h"

#include <utility>

#include "split_mix.h"

namespace gpmap::map_internal {

void TrainingReservoir::Add(const Observations& scan_observations) {
  if (capacity_ == 0 || scan_observations.empty()) return;
  absl::MutexLock lock(&mutex_);
  ++state_.seen;
  if (static_cast<int>(state_.scans.size()) < capacity_) {
    state_.scans.push_back(scan_observations);
    return;
  }
  const std::uint64_t slot =
      SplitMix64(&state_.generator) % static_cast<std::uint64_t>(state_.seen);
  if (slot < static_cast<std::uint64_t>(capacity_)) state_.scans[slot] = scan_observations;
}

std::vector<Observations> TrainingReservoir::Scans() const {
  absl::ReaderMutexLock lock(&mutex_);
  return state_.scans;
}

TrainingReservoir::State TrainingReservoir::Save() const {
  absl::ReaderMutexLock lock(&mutex_);
  return state_;
}

void TrainingReservoir::Restore(State state) {
  absl::MutexLock lock(&mutex_);
  state_ = std::move(state);
}

void TrainingReservoir::Clear() {
  absl::MutexLock lock(&mutex_);
  state_.scans.clear();
  state_.seen = 0;
}

}  // namespace gpmap::map_internal
