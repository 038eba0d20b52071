#include "ingest_pipeline.h"

#include <spdlog/spdlog.h>

#include <cassert>
#include <chrono>
#include <exception>
#include <vector>

#include "conversions.h"

namespace gpmap::server {
namespace {

double UnixSeconds() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

// Inserts a committed scan; on any failure (a status or an exception) records it in the
// quarantine and returns false.
bool InsertOrQuarantine(ScanStore& store, OccupancyMap& map, std::int64_t row,
                        const v1::LaserScan& wire, const CheckedScan* converted) {
  std::string reason;
  try {
    absl::Status status;
    if (converted != nullptr) {
      status = map.Insert(*converted).status();
    } else {
      absl::StatusOr<LaserScan> scan = FromProto(wire);
      status = scan.ok() ? map.Insert(*scan).status() : scan.status();
    }
    if (status.ok()) return true;
    reason = std::string(status.message());
  } catch (const std::exception& error) {
    reason = std::string("exception: ") + error.what();
  } catch (...) {
    reason = "unknown exception";
  }
  spdlog::error("quarantined scan {}/{} (store row {}): {}", wire.source_id(), wire.seq(), row,
                reason);
  absl::Status recorded =
      store.Quarantine({row, wire.source_id(), wire.seq(), reason, UnixSeconds()});
  if (!recorded.ok())
    spdlog::error("cannot record the quarantine: {}", std::string(recorded.message()));
  return false;
}

}  // namespace

absl::Status IngestPipelineOptions::Validate() const {
  if (queue_capacity < 1) return absl::InvalidArgumentError("queue_capacity must be >= 1");
  if (max_batch < 1) return absl::InvalidArgumentError("max_batch must be >= 1");
  return absl::OkStatus();
}

IngestPipeline::IngestPipeline(ScanStore* store, OccupancyMap* map, IngestPipelineOptions options)
    : store_(store), map_(map), options_(options), paused_(options.start_paused) {
  assert(options_.Validate().ok());
  worker_ = std::thread([this] { Run(); });
}

IngestPipeline::~IngestPipeline() { Drain(); }

absl::Status IngestPipeline::Submit(v1::LaserScan scan, Done done, std::uint64_t* ticket) {
  absl::StatusOr<LaserScan> converted = FromProto(scan);
  if (!converted.ok()) return converted.status();
  // What the map would refuse is refused now, before it is stored and acknowledged.
  absl::StatusOr<CheckedScan> checked = map_->Check(*std::move(converted));
  if (!checked.ok()) {
    return absl::InvalidArgumentError("scan " + scan.source_id() + "/" +
                                      std::to_string(scan.seq()) + ": " +
                                      std::string(checked.status().message()));
  }
  {
    std::lock_guard lock(mutex_);
    if (draining_ || !accepting_) {
      return absl::UnavailableError("the server is draining; no new scans");
    }
    if (static_cast<int>(queue_.size()) >= options_.queue_capacity) {
      return absl::ResourceExhaustedError("ingest queue is full (" +
                                          std::to_string(options_.queue_capacity) +
                                          " scans); retry after the next ack");
    }
    if (ticket != nullptr) *ticket = next_ticket_;
    queue_.push_back({next_ticket_++, std::move(scan), *std::move(checked), std::move(done)});
  }
  wake_.notify_one();
  return absl::OkStatus();
}

void IngestPipeline::Pause() {
  std::unique_lock lock(mutex_);
  paused_ = true;
  idle_.wait(lock, [&] { return !busy_; });
}

void IngestPipeline::StopAccepting() {
  std::lock_guard lock(mutex_);
  accepting_ = false;
}

void IngestPipeline::Resume() {
  {
    std::lock_guard lock(mutex_);
    paused_ = false;
  }
  wake_.notify_one();
}

void IngestPipeline::Drain() {
  {
    std::lock_guard lock(mutex_);
    draining_ = true;
    paused_ = false;
  }
  wake_.notify_one();
  if (worker_.joinable()) worker_.join();
}

void IngestPipeline::WaitInserted(std::uint64_t ticket) {
  std::unique_lock lock(mutex_);
  idle_.wait(lock, [&] { return inserted_ticket_ >= ticket; });
}

void IngestPipeline::WaitIdle() {
  std::unique_lock lock(mutex_);
  idle_.wait(lock, [&] { return queue_.empty() && !busy_; });
}

int IngestPipeline::depth() const {
  std::lock_guard lock(mutex_);
  return static_cast<int>(queue_.size());
}

IngestCounters IngestPipeline::counters() const {
  std::lock_guard lock(mutex_);
  return counters_;
}

void IngestPipeline::Run() {
  std::vector<Item> batch;
  std::vector<const v1::LaserScan*> wire;
  std::vector<bool> inserted;
  std::vector<std::int64_t> rows;
  for (;;) {
    {
      std::unique_lock lock(mutex_);
      wake_.wait(lock,
                 [&] { return (!paused_ && !queue_.empty()) || (draining_ && queue_.empty()); });
      if (queue_.empty()) return;  // draining and nothing left
      busy_ = true;
      batch.clear();
      while (!queue_.empty() && static_cast<int>(batch.size()) < options_.max_batch) {
        batch.push_back(std::move(queue_.front()));
        queue_.pop_front();
      }
    }
    wire.clear();
    for (const Item& item : batch) wire.push_back(&item.wire);
    const absl::Status committed = store_->Append(wire, &inserted, &rows);
    IngestCounters delta;
    if (!committed.ok()) {
      delta.store_failures = 1;
      for (Item& item : batch) item.done(committed, false);
    } else {
      // Acknowledge first (the scans are durable), then grow the map.
      for (size_t i = 0; i < batch.size(); ++i) {
        (inserted[i] ? delta.committed : delta.duplicates) += 1;
        batch[i].done(absl::OkStatus(), inserted[i]);
      }
      for (size_t i = 0; i < batch.size(); ++i) {
        if (inserted[i] &&
            !InsertOrQuarantine(*store_, *map_, rows[i], batch[i].wire, &batch[i].scan)) {
          ++delta.map_failures;
        }
      }
    }
    std::lock_guard lock(mutex_);
    counters_.committed += delta.committed;
    counters_.duplicates += delta.duplicates;
    counters_.map_failures += delta.map_failures;
    counters_.store_failures += delta.store_failures;
    busy_ = false;
    inserted_ticket_ = batch.back().ticket;
    idle_.notify_all();
  }
}

absl::StatusOr<std::int64_t> IngestPipeline::Recover(
    ScanStore& store, OccupancyMap& map, std::int64_t after_row,
    const std::function<void(std::int64_t row)>& replayed, std::int64_t* quarantined) {
  std::int64_t last = after_row;
  std::int64_t skipped = 0;
  // A stored scan was validated before it was committed, but by the rules of the build that
  // committed it; one that no longer converts, validates or inserts is quarantined, not fatal.
  absl::Status status = store.ForEachAfter(
      after_row,
      [&](std::int64_t row, const v1::LaserScan& wire) {
        last = row;
        if (!InsertOrQuarantine(store, map, row, wire, nullptr)) ++skipped;
        if (replayed) replayed(row);
        return absl::OkStatus();
      },
      [&](std::int64_t row, const std::string& source_id, std::uint64_t seq) {
        last = row;
        ++skipped;
        spdlog::error("quarantined scan {}/{} (store row {}): it does not parse", source_id, seq,
                      row);
        store
            .Quarantine({row, source_id, seq,
                         "the stored bytes do not parse as a gpmap.v1.LaserScan", UnixSeconds()})
            .IgnoreError();
        if (replayed) replayed(row);
      });
  if (quarantined != nullptr) *quarantined = skipped;
  if (!status.ok()) return status;
  return last;
}

}  // namespace gpmap::server
