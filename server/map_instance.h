// MapInstance: the state gpmapd serves — one OccupancyMap, the ScanStore beneath it, the
// IngestPipeline that feeds it, its snapshots in the data directory and the background
// TrainingJob — with the operations that must keep them consistent: snapshots, reset,
// hyperparameter changes, recovery at start and shutdown.
//
// Data directory:
//   LOCK                         held by the one process that serves it (DataDirectoryLock)
//   scans.sqlite (-wal, -shm)    every acknowledged scan (ScanStore)
//   snapshots/map-<row>.gpmap    map snapshots; <row> (20 digits) is the last store row whose
//                                scan the snapshot contains
//
// Recovery (Open): the newest snapshot that loads (a damaged one is skipped with a warning; the
// map options then come from the snapshot, not from `options.map`), then the hyperparameters
// saved in the store's metadata if they differ from the snapshot's (a change the crash
// interrupted), then every scan after the snapshot's row, in commit order. A snapshot is taken
// while the pipeline is paused, so the map holds exactly the scans up to its row; the recovered
// map is the map before the crash up to factorisation round-off.
//
// Self-training: the housekeeping thread asks the SelfTrainingSchedule every second and starts
// a background training when one is due (options.self_training; off with enabled = false); the
// scan count of the last one is kept in the store's metadata, so that a restart goes on with
// the same schedule. Reset() starts the schedule over.
//
// What triggers a snapshot: Snapshot(), every snapshot_interval_seconds or snapshot_every_scans
// (whichever comes first, only if scans arrived), after every hyperparameter change (trained
// or set), after Reset(), and at Shutdown(). Writing is durable (gpmap/io/durable_file.h); the
// newest snapshots_kept files are kept.
//
// Ownership: owns everything above. Thread-safety: every method may be called from any thread;
// Snapshot, Reset and SetHyperparameters are serialised among themselves. Queries go straight
// to map(), which is safe during all of them. Nothing outside reaches the store, the pipeline
// or the training job: this class is the one door to the daemon's state.
#ifndef GPMAP_SERVER_MAP_INSTANCE_H_
#define GPMAP_SERVER_MAP_INSTANCE_H_

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "data_directory_lock.h"
#include "gpmap/map/occupancy_map.h"
#include "gpmap/map/self_training.h"
#include "ingest_pipeline.h"
#include "scan_store.h"
#include "training_job.h"

namespace gpmap::server {

struct MapInstanceOptions {
  std::string data_directory;  // created if missing
  OccupancyMapOptions map;     // for a data directory without a snapshot
  IngestPipelineOptions ingest;
  double snapshot_interval_seconds = 300.0;  // 0: no periodic snapshots by time
  std::int64_t snapshot_every_scans = 5000;  // 0: none by count
  int snapshots_kept = 2;                    // >= 1
  // Defaults of StartTraining() for fields a request leaves unset; self-training uses them too.
  TrainingOptions training;
  // The map trains itself in the background (SelfTrainingSchedule, checked every second): once
  // the data allow, then each time the scans grow by self_training.growth.
  SelfTrainingOptions self_training;

  absl::Status Validate() const;
};

struct SnapshotInfo {
  std::string path;
  std::int64_t row = 0;  // the last store row the snapshot contains
  std::uint64_t bytes = 0;
  double seconds = 0.0;  // pause + serialise + write
};

struct InstanceStatistics {
  MapStatistics map;
  IngestCounters ingest;
  int queue_depth = 0;
  int queue_capacity = 0;
  double beams_per_second = 0.0;  // over the last minute
  std::uint64_t resident_memory_bytes = 0;
  std::uint64_t trainings_started = 0;
  std::uint64_t trainings_succeeded = 0;
  std::uint64_t snapshots_written = 0;
  double snapshot_seconds_total = 0.0;
  double last_snapshot_unix_seconds = 0.0;  // 0: none written by this process
  std::int64_t recovered_scans = 0;         // replayed from the store at start
  std::int64_t quarantined_scans = 0;       // in the store's quarantine (ScanStore), all time
  std::int64_t active_streams = 0;          // PushScans streams open (set by the service)
};

class MapInstance {
 public:
  // Locks the data directory (DataDirectoryLock: `lock` if the caller took it already, else
  // taken here), opens it and recovers (see above); `progress(done, total)` is called during
  // the replay of stored scans. Errors: kInvalidArgument for invalid options,
  // kFailedPrecondition if another process holds the directory, kInternal if the directory
  // or the store cannot be opened, the store's errors.
  static absl::StatusOr<std::unique_ptr<MapInstance>> Open(
      MapInstanceOptions options,
      const std::function<void(std::int64_t done, std::int64_t total)>& progress = nullptr,
      std::unique_ptr<DataDirectoryLock> lock = nullptr);
  ~MapInstance();  // Shutdown()
  MapInstance(const MapInstance&) = delete;
  MapInstance& operator=(const MapInstance&) = delete;

  // Queries: the map, read-only; every change goes through the methods below.
  const OccupancyMap& map() const { return *map_; }
  const MapInstanceOptions& options() const { return options_; }
  // This instance's epoch (WatchMap's map_epoch): its map's versions count within it.
  const std::string& epoch() const { return epoch_; }

  // Ingestion, by the pipeline's rules (IngestPipeline::Submit): `done` runs once the scan is
  // committed to the store (or refused); WaitInserted(ticket) returns once it is in the map.
  absl::Status Submit(v1::LaserScan scan, IngestPipeline::Done done,
                      std::uint64_t* ticket = nullptr);
  void WaitInserted(std::uint64_t ticket);
  // Every scan submitted so far committed and inserted.
  void WaitIdle();
  // The newest committed seq of a source (nullopt if none). Errors: the store's.
  absl::StatusOr<std::optional<std::uint64_t>> DurableSeq(const std::string& source_id);
  // The newest quarantined scans, at most `limit`. Errors: the store's.
  absl::StatusOr<std::vector<ScanStore::QuarantinedScan>> RecentQuarantined(int limit);
  // Scans in the store (a full count: for tests and tools, not for every request).
  std::int64_t StoredScans();
  // The first step of a shutdown: new scans are refused (kUnavailable), a training is
  // cancelled; what is queued is still committed. Shutdown() finishes.
  void StopAccepting();
  // False once StopAccepting() or Shutdown() ran.
  bool accepting() const { return accepting_.load(); }

  // Errors: kInternal if the file cannot be written (the previous snapshots stay).
  absl::StatusOr<SnapshotInfo> Snapshot();
  // Drops every observation and stored scan; hyperparameters stay. Scans still queued when it
  // runs are committed after it. Errors: kFailedPrecondition while a training runs; the
  // store's and the snapshot's errors.
  absl::Status Reset();
  // Sets, saves in the store and snapshots. Errors: as OccupancyMap::SetHyperparameters.
  absl::Status SetHyperparameters(const MapHyperparameters& hyperparameters);
  // Starts a background training; see TrainingJob::Start().
  absl::StatusOr<TrainingRun> StartTraining(TrainingOptions options);
  // A training run's state, waiting up to wait_seconds for it to end; see TrainingJob::Get().
  absl::StatusOr<TrainingRun> GetTraining(std::uint64_t id, double wait_seconds) const;

  InstanceStatistics Statistics() const;

  // Stops periodic snapshots, cancels a training, drains the pipeline (everything queued is
  // committed and inserted), writes a last snapshot if scans arrived since the previous one
  // and releases the data directory's lock. Idempotent.
  void Shutdown();

 private:
  MapInstance(MapInstanceOptions options, std::unique_ptr<DataDirectoryLock> lock,
              std::unique_ptr<ScanStore> store, std::unique_ptr<OccupancyMap> map,
              std::int64_t snapshot_row, std::int64_t recovered_scans,
              std::int64_t self_trained_at_scans);
  absl::StatusOr<SnapshotInfo> SnapshotLocked();
  absl::Status SaveHyperparameters();
  void AfterTraining(const TrainingRun& run);
  void Housekeeping();
  // Starts a background training if the self-training schedule says one is due with `scans`
  // inserted.
  void MaybeSelfTrain(std::int64_t scans);

  static std::string NewEpoch();

  const MapInstanceOptions options_;
  const std::string epoch_;
  std::unique_ptr<DataDirectoryLock> lock_;  // released by Shutdown(), or last
  std::unique_ptr<ScanStore> store_;
  std::unique_ptr<OccupancyMap> map_;
  std::unique_ptr<IngestPipeline> pipeline_;
  std::unique_ptr<TrainingJob> training_;

  std::atomic<bool> accepting_{true};
  std::mutex admin_mutex_;  // Snapshot, Reset, SetHyperparameters, Shutdown
  mutable std::mutex state_mutex_;
  std::int64_t snapshot_row_ = 0;  // the newest snapshot's row
  std::chrono::steady_clock::time_point snapshot_time_;
  std::uint64_t snapshots_written_ = 0;
  double snapshot_seconds_total_ = 0.0;
  double last_snapshot_unix_seconds_ = 0.0;
  const std::int64_t recovered_scans_;
  std::deque<std::pair<std::chrono::steady_clock::time_point, std::int64_t>> beam_samples_;

  std::mutex self_training_mutex_;
  // When the map trains itself; its last training's scan count is kept in the store's metadata.
  SelfTrainingSchedule self_training_;  // under self_training_mutex_

  std::condition_variable stop_housekeeping_;
  bool stopping_ = false;   // under state_mutex_
  bool shut_down_ = false;  // under admin_mutex_
  std::thread housekeeping_;
};

// The snapshot file of a row, and the row of a snapshot file name (-1 if it is not one).
std::string SnapshotFileName(std::int64_t row);
std::int64_t SnapshotRow(const std::string& file_name);

}  // namespace gpmap::server

#endif  // GPMAP_SERVER_MAP_INSTANCE_H_
