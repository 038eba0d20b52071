#include "training_reservoir.h"

#include <utility>

namespace gpmap::map_internal {

void TrainingReservoir::Add(const Observations& scan_observations) {
  if (capacity_ == 0 || scan_observations.empty()) return;
  absl::MutexLock lock(&mutex_);
  ++state_.seen;
  if (static_cast<int>(state_.scans.size()) < capacity_) {
    state_.scans.push_back(scan_observations);
    return;
  }
  std::uint64_t z = (state_.generator += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  z ^= z >> 31;
  const std::uint64_t slot = z % static_cast<std::uint64_t>(state_.seen);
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
