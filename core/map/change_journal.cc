#include "change_journal.h"

#include <utility>

namespace gpmap::map_internal {

void ChangeJournal::Record(Kind kind, std::vector<TileKey> leaves) {
  absl::MutexLock lock(&mutex_);
  ++version_;
  entries_.push_back({version_, kind, std::move(leaves)});
  while (static_cast<int>(entries_.size()) > capacity_) entries_.pop_front();
  changed_.SignalAll();
}

void ChangeJournal::RecordLeaves(std::vector<TileKey> leaves) {
  if (leaves.empty()) return;
  Record(Kind::kLeaves, std::move(leaves));
}

void ChangeJournal::RecordCalibration() { Record(Kind::kCalibration, {}); }

void ChangeJournal::RecordEverything() { Record(Kind::kEverything, {}); }

std::uint64_t ChangeJournal::version() const {
  absl::MutexLock lock(&mutex_);
  return version_;
}

ChangeJournal::Since ChangeJournal::ChangesSince(std::uint64_t since) const {
  absl::MutexLock lock(&mutex_);
  Since changes;
  changes.version = version_;
  if (since >= version_) {
    changes.everything = since > version_;  // a version this map never had
    return changes;
  }
  // The entries hold versions [front, version_]; they answer `since` if they hold since + 1.
  if (entries_.empty() || entries_.front().version > since + 1) {
    changes.everything = true;
    return changes;
  }
  for (auto it =
           entries_.begin() + static_cast<std::ptrdiff_t>(since + 1 - entries_.front().version);
       it != entries_.end(); ++it) {
    switch (it->kind) {
      case Kind::kEverything:
        changes.everything = true;
        changes.leaves.clear();
        return changes;
      case Kind::kCalibration:
        changes.calibration = true;
        break;
      case Kind::kLeaves:
        changes.leaves.insert(it->leaves.begin(), it->leaves.end());
        break;
    }
  }
  return changes;
}

std::uint64_t ChangeJournal::WaitForChange(std::uint64_t since, absl::Duration timeout) const {
  absl::MutexLock lock(&mutex_);
  const absl::Time deadline = absl::Now() + timeout;
  while (version_ <= since) {
    if (changed_.WaitWithDeadline(&mutex_, deadline)) break;  // timed out
  }
  return version_;
}

}  // namespace gpmap::map_internal
