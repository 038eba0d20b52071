// ScanStore: gpmapd's durable log of scans, in SQLite (WAL mode, synchronous=FULL) in one file
// of the data directory. A scan is acknowledged to a robot only after Append() returned: it is
// then on disk and survives a kill -9 or a power cut. Scans are keyed by (source_id, seq), so a
// re-sent scan is recognised and not stored twice. Rows are numbered in commit order; on start
// the daemon loads its newest map snapshot and replays the rows after the one the snapshot
// covers (ForEachAfter). A small key-value table holds what else must survive (the map's
// hyperparameters, the snapshot's row), and a quarantine table lists the stored scans the map
// could not take (skipped on every replay, never fatal).
//
// Scans are stored as serialised gpmap.v1.LaserScan messages (proto/gpmap/v1). seq is unsigned
// on the wire and in every answer; SQLite's integers are signed, so it is stored as the same 64
// bits (seqs of 2^63 and above read back as negative numbers in the sqlite3 shell).
//
// Ownership: owns its SQLite connection. Thread-safety: all methods may be called from any
// thread; they are serialised by an internal mutex (one writer at a time is what SQLite allows
// anyway). Errors: kInternal naming the file and SQLite's message; kInvalidArgument for a scan
// without a source_id.
#ifndef GPMAP_SERVER_SCAN_STORE_H_
#define GPMAP_SERVER_SCAN_STORE_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gpmap/v1/map_service.pb.h"

struct sqlite3;
struct sqlite3_stmt;

namespace gpmap::server {

class ScanStore {
 public:
  // Opens or creates the store at `path` (its directory must exist).
  static absl::StatusOr<std::unique_ptr<ScanStore>> Open(const std::string& path);
  ~ScanStore();
  ScanStore(const ScanStore&) = delete;
  ScanStore& operator=(const ScanStore&) = delete;

  // Commits the scans in one transaction (all or none). (*inserted)[i] tells whether scan i was
  // new; a scan whose (source_id, seq) is already stored is left as it is. Durable on return.
  // `rows`, if given, receives each new scan's row (0 for a re-send).
  absl::Status Append(const std::vector<const gpmap::v1::LaserScan*>& scans,
                      std::vector<bool>* inserted, std::vector<std::int64_t>* rows = nullptr);

  // The highest seq stored for the source, or nullopt if it has none.
  absl::StatusOr<std::optional<std::uint64_t>> DurableSeq(const std::string& source_id);
  // The number of the newest row (0 for an empty store).
  absl::StatusOr<std::int64_t> LastRow();
  std::int64_t CountScans();
  // Calls `visit` for every scan with row > after_row, in commit order; stops at the first
  // error `visit` returns (and returns it). A stored scan that does not parse goes to
  // `unparsable(row, source_id, seq)` if given (and the visit goes on), else kDataLoss.
  absl::Status ForEachAfter(
      std::int64_t after_row,
      const std::function<absl::Status(std::int64_t row, const gpmap::v1::LaserScan&)>& visit,
      const std::function<void(std::int64_t row, const std::string& source_id, std::uint64_t seq)>&
          unparsable = nullptr);

  // A stored scan the map could not take: recorded once per row (the first reason stays).
  struct QuarantinedScan {
    std::int64_t row = 0;
    std::string source_id;
    std::uint64_t seq = 0;
    std::string reason;
    double unix_seconds = 0.0;
  };
  absl::Status Quarantine(const QuarantinedScan& scan);
  std::int64_t CountQuarantined();
  // The newest `limit` entries, newest first.
  absl::StatusOr<std::vector<QuarantinedScan>> ListQuarantined(int limit);

  absl::Status PutMetadata(const std::string& key, const std::string& value);
  absl::StatusOr<std::optional<std::string>> GetMetadata(const std::string& key);

  // Deletes every scan (metadata stays); row numbers keep growing.
  absl::Status DeleteAllScans();

  const std::string& path() const { return path_; }

 private:
  ScanStore(std::string path, sqlite3* db);
  absl::Status Error(const char* what) const;
  absl::Status Execute(const char* sql);

  const std::string path_;
  std::mutex mutex_;
  sqlite3* db_;
  sqlite3_stmt* insert_ = nullptr;
};

}  // namespace gpmap::server

#endif  // GPMAP_SERVER_SCAN_STORE_H_
