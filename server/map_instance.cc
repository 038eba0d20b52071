#include "map_instance.h"

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cinttypes>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <vector>

#include "conversions.h"
#include "gpmap/io/durable_file.h"

namespace gpmap::server {
namespace {

constexpr char kHyperparametersKey[] = "hyperparameters";
constexpr char kSelfTrainedAtKey[] = "self_trained_at_scans";
constexpr char kSnapshotRowKey[] = "snapshot_row";

double UnixSeconds() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

std::uint64_t ResidentMemoryBytes() {
  std::ifstream statm("/proc/self/statm");
  std::uint64_t size = 0, resident = 0;
  if (!(statm >> size >> resident)) return 0;
  return resident * static_cast<std::uint64_t>(::sysconf(_SC_PAGESIZE));
}

bool SameHyperparameters(const MapHyperparameters& a, const MapHyperparameters& b) {
  return a.gp.size() == b.gp.size() && a.gp == b.gp && a.calibration.alpha == b.calibration.alpha &&
         a.calibration.beta == b.calibration.beta && a.evidence_weight == b.evidence_weight;
}

// Snapshot files of the directory, newest row first.
std::vector<std::pair<std::int64_t, std::filesystem::path>> ListSnapshots(
    const std::filesystem::path& directory) {
  std::vector<std::pair<std::int64_t, std::filesystem::path>> snapshots;
  std::error_code error;
  for (const auto& entry : std::filesystem::directory_iterator(directory, error)) {
    const std::int64_t row = SnapshotRow(entry.path().filename().string());
    if (row >= 0) snapshots.emplace_back(row, entry.path());
  }
  std::sort(snapshots.begin(), snapshots.end(),
            [](const auto& a, const auto& b) { return a.first > b.first; });
  return snapshots;
}

}  // namespace

std::string SnapshotFileName(std::int64_t row) {
  char name[64];
  std::snprintf(name, sizeof name, "map-%020" PRId64 ".gpmap", row);
  return name;
}

std::int64_t SnapshotRow(const std::string& file_name) {
  constexpr std::string_view prefix = "map-", suffix = ".gpmap";
  if (file_name.size() != prefix.size() + 20 + suffix.size() || !file_name.starts_with(prefix) ||
      !file_name.ends_with(suffix)) {
    return -1;
  }
  std::int64_t row = 0;
  for (size_t i = prefix.size(); i < prefix.size() + 20; ++i) {
    if (file_name[i] < '0' || file_name[i] > '9') return -1;
    row = row * 10 + (file_name[i] - '0');
  }
  return row;
}

absl::Status MapInstanceOptions::Validate() const {
  if (data_directory.empty()) return absl::InvalidArgumentError("data_directory must be set");
  if (absl::Status status = map.Validate(); !status.ok()) return status;
  if (absl::Status status = ingest.Validate(); !status.ok()) return status;
  if (!(snapshot_interval_seconds >= 0.0)) {
    return absl::InvalidArgumentError("snapshot_interval_seconds must be >= 0");
  }
  if (snapshot_every_scans < 0)
    return absl::InvalidArgumentError("snapshot_every_scans must be >= 0");
  if (snapshots_kept < 1) return absl::InvalidArgumentError("snapshots_kept must be >= 1");
  if (absl::Status status = self_training.Validate(); !status.ok()) return status;
  return training.Validate();
}

namespace {

// The newest snapshot that loads (damaged ones are skipped with a warning) and its row, or a
// new map from `options` and row 0.
absl::StatusOr<std::pair<std::unique_ptr<OccupancyMap>, std::int64_t>> LoadNewestMap(
    const std::filesystem::path& snapshots, const OccupancyMapOptions& options) {
  for (const auto& [row, path] : ListSnapshots(snapshots)) {
    absl::StatusOr<std::unique_ptr<OccupancyMap>> loaded =
        OccupancyMap::LoadSnapshot(path.string(), {.memory_budget = options.memory_budget});
    if (!loaded.ok()) {
      spdlog::warn("skipping snapshot {}: {}", path.string(),
                   std::string(loaded.status().message()));
      continue;
    }
    spdlog::info("loaded snapshot {} ({} observations, scans up to row {})", path.string(),
                 (*loaded)->Statistics().observations, row);
    return std::pair{*std::move(loaded), row};
  }
  absl::StatusOr<std::unique_ptr<OccupancyMap>> created = OccupancyMap::Create(options);
  if (!created.ok()) return created.status();
  return std::pair{*std::move(created), std::int64_t{0}};
}

// Hyperparameters changed after the snapshot (the crash came before the next one) are in the
// store's metadata; applies them if they differ from the map's.
absl::Status ApplyStoredHyperparameters(ScanStore& store, OccupancyMap& map) {
  absl::StatusOr<std::optional<std::string>> saved = store.GetMetadata(kHyperparametersKey);
  if (!saved.ok()) return saved.status();
  if (!saved->has_value()) return absl::OkStatus();
  v1::Hyperparameters wire;
  absl::StatusOr<MapHyperparameters> hyperparameters =
      wire.ParseFromString(**saved) ? FromProto(wire, map.HyperparameterNames())
                                    : absl::DataLossError("unparsable");
  if (!hyperparameters.ok()) {
    spdlog::warn("ignoring the stored hyperparameters: {}",
                 std::string(hyperparameters.status().message()));
  } else if (!SameHyperparameters(*hyperparameters, map.hyperparameters())) {
    spdlog::info("applying the stored hyperparameters (newer than the snapshot)");
    if (absl::Status status = map.SetHyperparameters(*hyperparameters); !status.ok()) {
      spdlog::warn("cannot apply the stored hyperparameters: {}", std::string(status.message()));
    }
  }
  return absl::OkStatus();
}

// Every stored scan after `snapshot_row`, in commit order; returns how many were replayed.
absl::StatusOr<std::int64_t> ReplayStoredScans(
    ScanStore& store, OccupancyMap& map, std::int64_t snapshot_row, std::int64_t last_row,
    const std::function<void(std::int64_t, std::int64_t)>& progress) {
  const std::int64_t total = std::max<std::int64_t>(0, last_row - snapshot_row);
  std::int64_t replayed = 0;
  if (total > 0) spdlog::info("replaying {} stored scans after row {}", total, snapshot_row);
  const auto replay_started = std::chrono::steady_clock::now();
  std::int64_t quarantined = 0;
  absl::StatusOr<std::int64_t> recovered = IngestPipeline::Recover(
      store, map, snapshot_row,
      [&](std::int64_t) {
        ++replayed;
        if (progress) progress(replayed, total);
      },
      &quarantined);
  if (!recovered.ok()) return recovered.status();
  if (replayed > 0) {
    spdlog::info("replayed {} scans in {:.1f} s", replayed, SecondsSince(replay_started));
  }
  if (quarantined > 0) {
    spdlog::warn("{} stored scans could not be replayed and are quarantined (GetStats lists them)",
                 quarantined);
  }
  return replayed;
}

}  // namespace

absl::StatusOr<std::unique_ptr<MapInstance>> MapInstance::Open(
    MapInstanceOptions options, const std::function<void(std::int64_t, std::int64_t)>& progress,
    std::unique_ptr<DataDirectoryLock> lock) {
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  if (lock == nullptr) {
    absl::StatusOr<std::unique_ptr<DataDirectoryLock>> acquired =
        DataDirectoryLock::Acquire(options.data_directory);
    if (!acquired.ok()) return acquired.status();
    lock = std::move(*acquired);
  }
  const std::filesystem::path directory(options.data_directory);
  const std::filesystem::path snapshots = directory / "snapshots";
  std::error_code error;
  std::filesystem::create_directories(snapshots, error);
  if (error) {
    return absl::InternalError("cannot create the data directory " + snapshots.string() + ": " +
                               error.message());
  }
  absl::StatusOr<std::unique_ptr<ScanStore>> store =
      ScanStore::Open((directory / "scans.sqlite").string());
  if (!store.ok()) return store.status();
  absl::StatusOr<std::int64_t> last_row = (*store)->LastRow();
  if (!last_row.ok()) return last_row.status();
  auto loaded = LoadNewestMap(snapshots, options.map);
  if (!loaded.ok()) return loaded.status();
  auto& [map, snapshot_row] = *loaded;
  if (absl::Status status = ApplyStoredHyperparameters(**store, *map); !status.ok()) return status;
  absl::StatusOr<std::int64_t> replayed =
      ReplayStoredScans(**store, *map, snapshot_row, *last_row, progress);
  if (!replayed.ok()) return replayed.status();
  std::int64_t self_trained_at = 0;
  if (absl::StatusOr<std::optional<std::string>> saved = (*store)->GetMetadata(kSelfTrainedAtKey);
      saved.ok() && saved->has_value()) {
    self_trained_at = std::max<std::int64_t>(0, std::atoll((*saved)->c_str()));
  }
  return std::unique_ptr<MapInstance>(new MapInstance(std::move(options), std::move(lock),
                                                      std::move(*store), std::move(map),
                                                      snapshot_row, *replayed, self_trained_at));
}

// 64 random bits in hex: the versions of a map object count from 0, so each instance (a daemon
// run, a map created again) has its own epoch and no version of another is taken for its own.
std::string MapInstance::NewEpoch() {
  std::random_device device;
  std::mt19937_64 generator(
      (static_cast<std::uint64_t>(device()) << 32) ^ device() ^
      static_cast<std::uint64_t>(std::chrono::system_clock::now().time_since_epoch().count()));
  char text[17];
  std::snprintf(text, sizeof text, "%016llx", static_cast<unsigned long long>(generator()));
  return text;
}

MapInstance::MapInstance(MapInstanceOptions options, std::unique_ptr<DataDirectoryLock> lock,
                         std::unique_ptr<ScanStore> store, std::unique_ptr<OccupancyMap> map,
                         std::int64_t snapshot_row, std::int64_t recovered_scans,
                         std::int64_t self_trained_at_scans)
    : options_(std::move(options)),
      epoch_(NewEpoch()),
      lock_(std::move(lock)),
      store_(std::move(store)),
      map_(std::move(map)),
      snapshot_row_(snapshot_row),
      snapshot_time_(std::chrono::steady_clock::now()),
      recovered_scans_(recovered_scans),
      self_training_(options_.self_training, self_trained_at_scans) {
  pipeline_ = std::make_unique<IngestPipeline>(store_.get(), map_.get(), options_.ingest);
  training_ = std::make_unique<TrainingJob>(map_.get(),
                                            [this](const TrainingRun& run) { AfterTraining(run); });
  housekeeping_ = std::thread([this] { Housekeeping(); });
}

MapInstance::~MapInstance() { Shutdown(); }

absl::StatusOr<SnapshotInfo> MapInstance::Snapshot() {
  std::lock_guard admin(admin_mutex_);
  return SnapshotLocked();
}

absl::StatusOr<SnapshotInfo> MapInstance::SnapshotLocked() {
  const auto started = std::chrono::steady_clock::now();
  // Paused, the map holds exactly the committed scans: the store's last row describes it.
  pipeline_->Pause();
  absl::StatusOr<std::int64_t> row = store_->LastRow();
  std::string bytes;
  if (row.ok()) bytes = map_->SerializeSnapshot();
  pipeline_->Resume();
  if (!row.ok()) return row.status();
  const std::filesystem::path directory =
      std::filesystem::path(options_.data_directory) / "snapshots";
  SnapshotInfo info;
  info.path = (directory / SnapshotFileName(*row)).string();
  info.row = *row;
  info.bytes = bytes.size();
  if (absl::Status status = WriteFileDurably(info.path, bytes); !status.ok()) return status;
  store_->PutMetadata(kSnapshotRowKey, std::to_string(*row)).IgnoreError();  // informational
  // Keep the newest snapshots_kept.
  const auto snapshots = ListSnapshots(directory);
  for (size_t i = options_.snapshots_kept; i < snapshots.size(); ++i) {
    std::error_code ignored;
    std::filesystem::remove(snapshots[i].second, ignored);
  }
  info.seconds = SecondsSince(started);
  {
    std::lock_guard lock(state_mutex_);
    snapshot_row_ = *row;
    snapshot_time_ = std::chrono::steady_clock::now();
    ++snapshots_written_;
    snapshot_seconds_total_ += info.seconds;
    last_snapshot_unix_seconds_ = UnixSeconds();
  }
  spdlog::info("snapshot {} ({} bytes, {:.3f} s)", info.path, info.bytes, info.seconds);
  return info;
}

absl::Status MapInstance::Reset() {
  std::lock_guard admin(admin_mutex_);
  if (training_->running()) {
    return absl::FailedPreconditionError("a training is running; wait for it before a reset");
  }
  // The empty map's snapshot comes first: should the process die before the scans are
  // deleted, recovery loads it and replays nothing older.
  pipeline_->Pause();
  {
    std::lock_guard self_training(self_training_mutex_);
    self_training_ = SelfTrainingSchedule(options_.self_training);
    store_->PutMetadata(kSelfTrainedAtKey, "0").IgnoreError();
  }
  map_->Reset();
  absl::StatusOr<std::int64_t> row = store_->LastRow();
  std::string bytes;
  if (row.ok()) bytes = map_->SerializeSnapshot();
  absl::Status status = row.status();
  const std::filesystem::path directory =
      std::filesystem::path(options_.data_directory) / "snapshots";
  if (status.ok()) status = WriteFileDurably((directory / SnapshotFileName(*row)).string(), bytes);
  if (status.ok()) {
    for (const auto& [snapshot_row, path] : ListSnapshots(directory)) {
      std::error_code ignored;
      if (snapshot_row != *row) std::filesystem::remove(path, ignored);
    }
    status = store_->DeleteAllScans();
  }
  pipeline_->Resume();
  if (!status.ok()) return status;
  std::lock_guard lock(state_mutex_);
  snapshot_row_ = *row;
  snapshot_time_ = std::chrono::steady_clock::now();
  spdlog::info("map reset: every observation and stored scan dropped");
  return absl::OkStatus();
}

absl::Status MapInstance::SaveHyperparameters() {
  v1::Hyperparameters wire;
  ToProto(map_->hyperparameters(), map_->HyperparameterNames(), &wire);
  return store_->PutMetadata(kHyperparametersKey, wire.SerializeAsString());
}

absl::Status MapInstance::SetHyperparameters(const MapHyperparameters& hyperparameters) {
  std::lock_guard admin(admin_mutex_);
  if (absl::Status status = map_->SetHyperparameters(hyperparameters); !status.ok()) return status;
  if (absl::Status status = SaveHyperparameters(); !status.ok()) return status;
  return SnapshotLocked().status();
}

absl::StatusOr<TrainingRun> MapInstance::StartTraining(TrainingOptions options) {
  return training_->Start(std::move(options));
}

absl::StatusOr<TrainingRun> MapInstance::GetTraining(std::uint64_t id, double wait_seconds) const {
  return training_->Get(id, wait_seconds);
}

absl::Status MapInstance::Submit(v1::LaserScan scan, IngestPipeline::Done done,
                                 std::uint64_t* ticket) {
  return pipeline_->Submit(std::move(scan), std::move(done), ticket);
}

void MapInstance::WaitInserted(std::uint64_t ticket) { pipeline_->WaitInserted(ticket); }

void MapInstance::WaitIdle() { pipeline_->WaitIdle(); }

absl::StatusOr<std::optional<std::uint64_t>> MapInstance::DurableSeq(const std::string& source_id) {
  return store_->DurableSeq(source_id);
}

absl::StatusOr<std::vector<ScanStore::QuarantinedScan>> MapInstance::RecentQuarantined(int limit) {
  return store_->ListQuarantined(limit);
}

std::int64_t MapInstance::StoredScans() { return store_->CountScans(); }

void MapInstance::StopAccepting() {
  accepting_.store(false);
  pipeline_->StopAccepting();
  training_->Cancel();
}

void MapInstance::AfterTraining(const TrainingRun& run) {
  std::lock_guard admin(admin_mutex_);
  if (absl::Status status = SaveHyperparameters(); !status.ok()) {
    spdlog::error("training {}: cannot save the hyperparameters: {}", run.id,
                  std::string(status.message()));
  }
  if (shut_down_) return;
  if (absl::StatusOr<SnapshotInfo> snapshot = SnapshotLocked(); !snapshot.ok()) {
    spdlog::error("training {}: snapshot failed: {}", run.id,
                  std::string(snapshot.status().message()));
  }
  spdlog::info("training {} done in {:.1f} s", run.id, run.seconds);
}

void MapInstance::MaybeSelfTrain(std::int64_t scans) {
  std::lock_guard lock(self_training_mutex_);
  if (!options_.self_training.enabled || training_->running()) return;
  if (!self_training_.Due(*map_, options_.training, scans)) return;
  absl::StatusOr<TrainingRun> run = training_->Start(options_.training);
  if (!run.ok()) {
    spdlog::warn("self-training could not start: {}", std::string(run.status().message()));
    return;
  }
  self_training_.Started(scans);
  if (absl::Status status = store_->PutMetadata(kSelfTrainedAtKey, std::to_string(scans));
      !status.ok()) {
    spdlog::warn("cannot record the self-training: {}", std::string(status.message()));
  }
  spdlog::info("self-training {} started after {} scans (next after {})", run->id, scans,
               static_cast<std::int64_t>(options_.self_training.growth * scans));
}

void MapInstance::Housekeeping() {
  std::unique_lock lock(state_mutex_);
  while (!stopping_) {
    stop_housekeeping_.wait_for(lock, std::chrono::seconds(1));
    if (stopping_) break;
    const auto now = std::chrono::steady_clock::now();
    const MapStatistics statistics = map_->Statistics();
    beam_samples_.emplace_back(now, statistics.beams_used);
    while (beam_samples_.size() > 61) beam_samples_.pop_front();
    const std::int64_t snapshot_row = snapshot_row_;
    const double since_snapshot = std::chrono::duration<double>(now - snapshot_time_).count();
    lock.unlock();
    MaybeSelfTrain(statistics.scans);
    absl::StatusOr<std::int64_t> last_row = store_->LastRow();
    const std::int64_t fresh = last_row.ok() ? *last_row - snapshot_row : 0;
    const bool due =
        fresh > 0 &&
        ((options_.snapshot_interval_seconds > 0.0 &&
          since_snapshot >= options_.snapshot_interval_seconds) ||
         (options_.snapshot_every_scans > 0 && fresh >= options_.snapshot_every_scans));
    if (due) {
      if (absl::StatusOr<SnapshotInfo> snapshot = Snapshot(); !snapshot.ok()) {
        spdlog::error("periodic snapshot failed: {}", std::string(snapshot.status().message()));
        lock.lock();
        snapshot_time_ = std::chrono::steady_clock::now();  // retry after an interval
        continue;
      }
    }
    lock.lock();
  }
}

InstanceStatistics MapInstance::Statistics() const {
  InstanceStatistics stats;
  stats.map = map_->Statistics();
  stats.ingest = pipeline_->counters();
  stats.queue_depth = pipeline_->depth();
  stats.queue_capacity = pipeline_->capacity();
  stats.resident_memory_bytes = ResidentMemoryBytes();
  stats.trainings_started = training_->started();
  stats.trainings_succeeded = training_->succeeded();
  stats.recovered_scans = recovered_scans_;
  stats.quarantined_scans = std::max<std::int64_t>(0, store_->CountQuarantined());
  std::lock_guard lock(state_mutex_);
  if (beam_samples_.size() >= 2) {
    const double seconds =
        std::chrono::duration<double>(beam_samples_.back().first - beam_samples_.front().first)
            .count();
    if (seconds > 0.0) {
      stats.beams_per_second =
          (beam_samples_.back().second - beam_samples_.front().second) / seconds;
    }
  }
  stats.snapshots_written = snapshots_written_;
  stats.snapshot_seconds_total = snapshot_seconds_total_;
  stats.last_snapshot_unix_seconds = last_snapshot_unix_seconds_;
  return stats;
}

void MapInstance::Shutdown() {
  {
    std::lock_guard lock(state_mutex_);
    stopping_ = true;
  }
  accepting_.store(false);
  stop_housekeeping_.notify_all();
  if (housekeeping_.joinable()) housekeeping_.join();
  training_->Cancel();
  std::lock_guard admin(admin_mutex_);
  if (shut_down_) return;
  shut_down_ = true;
  pipeline_->Drain();
  absl::StatusOr<std::int64_t> last_row = store_->LastRow();
  std::int64_t snapshot_row;
  {
    std::lock_guard lock(state_mutex_);
    snapshot_row = snapshot_row_;
  }
  if (last_row.ok() && *last_row > snapshot_row) {
    if (absl::StatusOr<SnapshotInfo> snapshot = SnapshotLocked(); !snapshot.ok()) {
      spdlog::error("final snapshot failed: {}", std::string(snapshot.status().message()));
    }
  }
  lock_.reset();  // nothing writes the directory any more: another process may take it
}

}  // namespace gpmap::server
