// IngestPipeline: the path of a scan through gpmapd — a bounded queue, then one worker thread
// that commits batches of scans to the ScanStore (one transaction per batch), acknowledges them,
// and inserts the new ones into the OccupancyMap. A scan is acknowledged only once committed;
// the map is derived state that Recover() rebuilds from the store after a crash.
//
// A committed scan can never take the daemon down: one the map refuses or fails on (an error,
// or an exception such as std::bad_alloc), live or during Recover(), is quarantined — recorded
// in the store's quarantine table with its source, seq and reason, logged, counted — and
// skipped; the pipeline and the recovery go on.
//
// Flow control: Submit() never blocks and never lets the queue grow past queue_capacity; a full
// queue answers kResourceExhausted (the service maps it to RESOURCE_EXHAUSTED, and a stream
// slows down by waiting for its acks). After StopAccepting() or Drain(), Submit() answers
// kUnavailable.
//
// Ownership: borrows the store and the map, which must outlive it. Thread-safety: Submit(),
// Resume(), Drain() and depth() may be called from any thread; `done` callbacks run on the
// worker thread, in submission order, and must not call back into the pipeline.
#ifndef GPMAP_SERVER_INGEST_PIPELINE_H_
#define GPMAP_SERVER_INGEST_PIPELINE_H_

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gpmap/map/occupancy_map.h"
#include "gpmap/v1/map_service.pb.h"
#include "scan_store.h"

namespace gpmap::server {

struct IngestPipelineOptions {
  int queue_capacity = 1024;  // scans waiting to be committed, at most
  int max_batch = 64;         // scans per store transaction, at most
  // Start with the worker paused (queued scans wait for Resume()), e.g. until recovery is done.
  bool start_paused = false;

  absl::Status Validate() const;
};

struct IngestCounters {
  std::int64_t committed = 0;     // new scans written to the store
  std::int64_t duplicates = 0;    // re-sends of scans already stored
  std::int64_t map_failures = 0;  // committed scans the map could not insert: quarantined
  std::int64_t store_failures =
      0;  // batches the store could not commit (their scans were not acked)
};

class IngestPipeline {
 public:
  // `done(status, inserted)`: status OK once the scan is committed (inserted = false for a
  // re-send of a stored scan), or the store's error (the scan was not stored).
  using Done = std::function<void(const absl::Status& status, bool inserted)>;

  // Options must validate (checked).
  IngestPipeline(ScanStore* store, OccupancyMap* map, IngestPipelineOptions options = {});
  ~IngestPipeline();  // Drain()s
  IngestPipeline(const IngestPipeline&) = delete;
  IngestPipeline& operator=(const IngestPipeline&) = delete;

  // Queues the scan; *ticket (if given) numbers it for WaitInserted(). A scan is checked twice
  // on its way in, once per boundary: the wire's (FromProto, conversions.h) and the map's
  // (OccupancyMap::Check, before it is stored; the insertion does not check again). Errors,
  // with `done` not called: kInvalidArgument if either refuses it, kResourceExhausted if the
  // queue is full, kUnavailable once draining.
  absl::Status Submit(v1::LaserScan scan, Done done, std::uint64_t* ticket = nullptr);
  // Blocks until the scan with this ticket (and every one before it) has been offered to the
  // map, so that a query sees it. Not while paused.
  void WaitInserted(std::uint64_t ticket);
  // Pause() returns once the batch in flight (if any) is committed and inserted; the worker
  // then holds until Resume(). Queued scans stay queued; Submit() keeps accepting. While
  // paused, every committed scan is in the map, so the store's last row describes the map.
  void Pause();
  void Resume();
  // Blocks until everything submitted so far is committed and inserted into the map (the map
  // lags the acknowledgements by the insertion of the current batch). Not while paused.
  void WaitIdle();
  // From now on Submit() answers kUnavailable; what is queued is still committed.
  void StopAccepting();
  // Stops accepting, commits and inserts everything queued, and joins the worker.
  void Drain();

  int depth() const;
  int capacity() const { return options_.queue_capacity; }
  IngestCounters counters() const;

  // Inserts every stored scan after `after_row` into the map, in commit order; returns the last
  // row replayed (after_row if none); `replayed(row)` is called after each scan. Scans that do
  // not parse, convert, validate or insert are quarantined (*quarantined counts them). Errors:
  // the store's.
  static absl::StatusOr<std::int64_t> Recover(
      ScanStore& store, OccupancyMap& map, std::int64_t after_row,
      const std::function<void(std::int64_t row)>& replayed = nullptr,
      std::int64_t* quarantined = nullptr);

 private:
  struct Item {
    std::uint64_t ticket;
    v1::LaserScan wire;
    CheckedScan scan;  // checked by the map at Submit()
    Done done;
  };
  void Run();

  ScanStore* store_;
  OccupancyMap* map_;
  const IngestPipelineOptions options_;
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::condition_variable idle_;
  bool busy_ = false;  // the worker holds a batch
  std::uint64_t next_ticket_ = 1;
  std::uint64_t inserted_ticket_ = 0;  // every scan up to it is in the map (or failed)
  std::deque<Item> queue_;
  bool paused_;
  bool accepting_ = true;
  bool draining_ = false;
  IngestCounters counters_;
  std::thread worker_;
};

}  // namespace gpmap::server

#endif  // GPMAP_SERVER_INGEST_PIPELINE_H_
