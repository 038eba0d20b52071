// TrainingJob: gpmapd's background hyperparameter training. Start() launches
// OccupancyMap::Train() on a thread of its own and returns at once; Get() polls the run, or
// waits for it to finish. One run at a time; the latest runs are remembered by id.
//
// A successful run's hyperparameters are already in the map when `on_success` is called (on the
// training thread, before Get() reports SUCCEEDED); gpmapd persists them there. Inserts and
// queries continue while a run learns (see OccupancyMap::Train()).
//
// Ownership: borrows the map, which must outlive the job. Thread-safety: every method may be
// called from any thread. The destructor cancels a running training and joins its thread.
#ifndef GPMAP_SERVER_TRAINING_JOB_H_
#define GPMAP_SERVER_TRAINING_JOB_H_

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/statusor.h"
#include "gpmap/map/occupancy_map.h"

namespace gpmap::server {

enum class TrainingState { kRunning, kSucceeded, kFailed };

struct TrainingRun {
  std::uint64_t id = 0;  // from 1
  TrainingState state = TrainingState::kRunning;
  std::string stage;      // the last stage reported (see TrainingOptions::progress)
  double progress = 0.0;  // fraction of that stage
  std::string error;      // when kFailed ("training was cancelled" after Cancel())
  MapHyperparameters before;
  MapHyperparameters after;                  // when kSucceeded
  std::vector<std::string> parameter_names;  // of the GP hyperparameters
  std::vector<std::string> at_bounds;        // names of parameters that ended on a bound
  double seconds = 0.0;                      // so far, or in all
  int length_scale_tiles = 0;                // tiles whose length-scale field was learned
};

class TrainingJob {
 public:
  using Callback = std::function<void(const TrainingRun&)>;

  TrainingJob(OccupancyMap* map, Callback on_success);
  ~TrainingJob();
  TrainingJob(const TrainingJob&) = delete;
  TrainingJob& operator=(const TrainingJob&) = delete;

  // Errors: kFailedPrecondition while a run is in progress; kInvalidArgument for options that
  // do not validate (no run is started).
  absl::StatusOr<TrainingRun> Start(TrainingOptions options);
  // The run with this id (0: the latest), after waiting up to wait_seconds for it to finish.
  // Errors: kNotFound for an unknown id or when nothing has run yet.
  absl::StatusOr<TrainingRun> Get(std::uint64_t id, double wait_seconds) const;
  // Cancels a running training (if any) and waits for its thread to end.
  void Cancel();
  bool running() const;
  // Runs started so far, and how many succeeded.
  std::uint64_t started() const;
  std::uint64_t succeeded() const;

 private:
  void Run(TrainingOptions options, std::uint64_t id);
  TrainingRun* FindLocked(std::uint64_t id);

  OccupancyMap* map_;
  const Callback on_success_;
  mutable std::mutex mutex_;
  mutable std::condition_variable finished_;
  std::deque<TrainingRun> runs_;  // the latest kRememberedRuns, oldest first
  std::uint64_t next_id_ = 1;
  std::uint64_t succeeded_ = 0;
  std::atomic<bool> cancel_{false};
  std::thread thread_;
};

}  // namespace gpmap::server

#endif  // GPMAP_SERVER_TRAINING_JOB_H_
