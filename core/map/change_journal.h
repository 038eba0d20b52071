// Internal to the map module: the change journal — a version number that grows with every
// change of the map's answers, and what each change touched (the leaves whose data changed, a
// new probit calibration, or everything), so that a client keeping a view of the map (gpmapd's
// WatchMap) can recompute only what may have changed since the version it holds.
//
// The journal keeps the newest `capacity` changes; a question about an older version is
// answered "everything". Entries are recorded once a change is complete, so a reader that sees
// version v sees at least every change up to v (it may see parts of the next one, which the
// next entry then reports again).
//
// Thread-safety: every method may be called from any thread (one internal mutex).
#ifndef GPMAP_MAP_CHANGE_JOURNAL_H_
#define GPMAP_MAP_CHANGE_JOURNAL_H_

#include <cstdint>
#include <deque>
#include <set>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "tile_index.h"

namespace gpmap::map_internal {

class ChangeJournal {
 public:
  // What changed after a version (ChangesSince).
  struct Since {
    std::uint64_t version = 0;  // the newest version
    bool everything = false;    // any answer may have changed
    bool calibration = false;   // alpha, beta changed (p everywhere, not mean or variance)
    std::set<TileKey> leaves;   // quadtree cells whose data changed
  };

  explicit ChangeJournal(int capacity) : capacity_(capacity) {}

  // Each records one change (one new version); RecordLeaves ignores an empty list.
  void RecordLeaves(std::vector<TileKey> leaves) ABSL_LOCKS_EXCLUDED(mutex_);
  void RecordCalibration() ABSL_LOCKS_EXCLUDED(mutex_);
  void RecordEverything() ABSL_LOCKS_EXCLUDED(mutex_);

  std::uint64_t version() const ABSL_LOCKS_EXCLUDED(mutex_);
  // Everything recorded after `since` (a version above the current one, or one older than the
  // journal reaches, answers everything).
  Since ChangesSince(std::uint64_t since) const ABSL_LOCKS_EXCLUDED(mutex_);
  // Blocks until version() > since or `timeout` passed; returns version().
  std::uint64_t WaitForChange(std::uint64_t since, absl::Duration timeout) const
      ABSL_LOCKS_EXCLUDED(mutex_);

 private:
  enum class Kind { kLeaves, kCalibration, kEverything };
  struct Entry {
    std::uint64_t version;
    Kind kind;
    std::vector<TileKey> leaves;
  };
  void Record(Kind kind, std::vector<TileKey> leaves) ABSL_LOCKS_EXCLUDED(mutex_);

  const int capacity_;
  mutable absl::Mutex mutex_;
  std::uint64_t version_ ABSL_GUARDED_BY(mutex_) = 0;
  std::deque<Entry> entries_ ABSL_GUARDED_BY(mutex_);  // oldest first, versions consecutive
  mutable absl::CondVar changed_;                      // signalled by every Record
};

}  // namespace gpmap::map_internal

#endif  // GPMAP_MAP_CHANGE_JOURNAL_H_
