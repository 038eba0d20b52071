#include "scan_store.h"

#include <sqlite3.h>

namespace gpmap::server {
namespace {

constexpr const char* kSchema = R"sql(
  CREATE TABLE IF NOT EXISTS scans (
    row INTEGER PRIMARY KEY AUTOINCREMENT,
    source_id TEXT NOT NULL,
    seq INTEGER NOT NULL,
    scan BLOB NOT NULL,
    UNIQUE (source_id, seq)
  );
  CREATE TABLE IF NOT EXISTS metadata (
    key TEXT PRIMARY KEY,
    value BLOB NOT NULL
  );
  CREATE TABLE IF NOT EXISTS quarantine (
    row INTEGER PRIMARY KEY,
    source_id TEXT NOT NULL,
    seq INTEGER NOT NULL,
    reason TEXT NOT NULL,
    unix_seconds REAL NOT NULL
  );
)sql";

// Finalises a statement when it goes out of scope.
struct Statement {
  sqlite3_stmt* statement = nullptr;
  ~Statement() { sqlite3_finalize(statement); }
};

}  // namespace

ScanStore::ScanStore(std::string path, sqlite3* db) : path_(std::move(path)), db_(db) {}

ScanStore::~ScanStore() {
  sqlite3_finalize(insert_);
  sqlite3_close(db_);
}

absl::Status ScanStore::Error(const char* what) const {
  return absl::InternalError(std::string(what) + " " + path_ + ": " + sqlite3_errmsg(db_));
}

absl::Status ScanStore::Execute(const char* sql) {
  char* message = nullptr;
  if (sqlite3_exec(db_, sql, nullptr, nullptr, &message) != SQLITE_OK) {
    const std::string text = message ? message : "unknown error";
    sqlite3_free(message);
    return absl::InternalError("scan store " + path_ + ": " + text);
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<ScanStore>> ScanStore::Open(const std::string& path) {
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr) !=
      SQLITE_OK) {
    const std::string message = db ? sqlite3_errmsg(db) : "out of memory";
    sqlite3_close(db);
    return absl::InternalError("cannot open scan store " + path + ": " + message);
  }
  std::unique_ptr<ScanStore> store(new ScanStore(path, db));
  sqlite3_busy_timeout(db, 5000);
  // WAL: readers do not block the writer; FULL: a commit is on disk when it returns.
  for (const char* pragma : {"PRAGMA journal_mode=WAL;", "PRAGMA synchronous=FULL;"}) {
    if (absl::Status status = store->Execute(pragma); !status.ok()) return status;
  }
  if (absl::Status status = store->Execute(kSchema); !status.ok()) return status;
  if (sqlite3_prepare_v2(db, "INSERT OR IGNORE INTO scans (source_id, seq, scan) VALUES (?, ?, ?);",
                         -1, &store->insert_, nullptr) != SQLITE_OK) {
    return store->Error("cannot prepare the insert of");
  }
  return store;
}

absl::Status ScanStore::Append(const std::vector<const gpmap::v1::LaserScan*>& scans,
                               std::vector<bool>* inserted, std::vector<std::int64_t>* rows) {
  inserted->assign(scans.size(), false);
  if (rows != nullptr) rows->assign(scans.size(), 0);
  for (const gpmap::v1::LaserScan* scan : scans) {
    if (scan->source_id().empty()) return absl::InvalidArgumentError("scan without a source_id");
  }
  std::lock_guard lock(mutex_);
  if (absl::Status status = Execute("BEGIN IMMEDIATE;"); !status.ok()) return status;
  std::string bytes;
  for (size_t i = 0; i < scans.size(); ++i) {
    const gpmap::v1::LaserScan& scan = *scans[i];
    scan.SerializeToString(&bytes);
    sqlite3_reset(insert_);
    sqlite3_bind_text(insert_, 1, scan.source_id().data(),
                      static_cast<int>(scan.source_id().size()), SQLITE_TRANSIENT);
    sqlite3_bind_int64(insert_, 2, static_cast<sqlite3_int64>(scan.seq()));
    sqlite3_bind_blob(insert_, 3, bytes.data(), static_cast<int>(bytes.size()), SQLITE_TRANSIENT);
    if (sqlite3_step(insert_) != SQLITE_DONE) {
      absl::Status status = Error("cannot insert into");
      Execute("ROLLBACK;").IgnoreError();
      return status;
    }
    (*inserted)[i] = sqlite3_changes(db_) > 0;
    if (rows != nullptr && (*inserted)[i]) (*rows)[i] = sqlite3_last_insert_rowid(db_);
  }
  if (absl::Status status = Execute("COMMIT;"); !status.ok()) {
    Execute("ROLLBACK;").IgnoreError();
    inserted->assign(scans.size(), false);
    if (rows != nullptr) rows->assign(scans.size(), 0);
    return status;
  }
  return absl::OkStatus();
}

absl::StatusOr<std::optional<std::uint64_t>> ScanStore::DurableSeq(const std::string& source_id) {
  std::lock_guard lock(mutex_);
  // Unsigned order over signed storage: seqs of 2^63 and above are stored negative and are the
  // largest; among them, and among the others, signed order is unsigned order. Two lookups on
  // the (source_id, seq) index.
  for (const char* sql : {"SELECT MAX(seq) FROM scans WHERE source_id = ? AND seq < 0;",
                          "SELECT MAX(seq) FROM scans WHERE source_id = ? AND seq >= 0;"}) {
    Statement query;
    if (sqlite3_prepare_v2(db_, sql, -1, &query.statement, nullptr) != SQLITE_OK) {
      return Error("cannot query");
    }
    sqlite3_bind_text(query.statement, 1, source_id.data(), static_cast<int>(source_id.size()),
                      SQLITE_TRANSIENT);
    if (sqlite3_step(query.statement) != SQLITE_ROW) return Error("cannot query");
    if (sqlite3_column_type(query.statement, 0) != SQLITE_NULL) {
      return static_cast<std::uint64_t>(sqlite3_column_int64(query.statement, 0));
    }
  }
  return std::nullopt;
}

absl::StatusOr<std::int64_t> ScanStore::LastRow() {
  std::lock_guard lock(mutex_);
  Statement query;
  if (sqlite3_prepare_v2(db_, "SELECT COALESCE(MAX(row), 0) FROM scans;", -1, &query.statement,
                         nullptr) != SQLITE_OK ||
      sqlite3_step(query.statement) != SQLITE_ROW) {
    return Error("cannot query");
  }
  return sqlite3_column_int64(query.statement, 0);
}

std::int64_t ScanStore::CountScans() {
  std::lock_guard lock(mutex_);
  Statement query;
  if (sqlite3_prepare_v2(db_, "SELECT COUNT(*) FROM scans;", -1, &query.statement, nullptr) !=
          SQLITE_OK ||
      sqlite3_step(query.statement) != SQLITE_ROW) {
    return -1;
  }
  return sqlite3_column_int64(query.statement, 0);
}

absl::Status ScanStore::ForEachAfter(
    std::int64_t after_row,
    const std::function<absl::Status(std::int64_t row, const gpmap::v1::LaserScan&)>& visit,
    const std::function<void(std::int64_t row, const std::string& source_id, std::uint64_t seq)>&
        unparsable) {
  std::unique_lock lock(mutex_);
  Statement query;
  if (sqlite3_prepare_v2(db_,
                         "SELECT row, scan, source_id, seq FROM scans WHERE row > ? ORDER BY row;",
                         -1, &query.statement, nullptr) != SQLITE_OK) {
    return Error("cannot query");
  }
  sqlite3_bind_int64(query.statement, 1, after_row);
  gpmap::v1::LaserScan scan;
  for (;;) {
    const int step = sqlite3_step(query.statement);
    if (step == SQLITE_DONE) return absl::OkStatus();
    if (step != SQLITE_ROW) return Error("cannot read");
    const std::int64_t row = sqlite3_column_int64(query.statement, 0);
    const void* blob = sqlite3_column_blob(query.statement, 1);
    const int size = sqlite3_column_bytes(query.statement, 1);
    if (!scan.ParseFromArray(blob, size)) {
      if (!unparsable) {
        return absl::DataLossError("scan store " + path_ + ": row " + std::to_string(row) +
                                   " does not parse as a gpmap.v1.LaserScan");
      }
      const unsigned char* source = sqlite3_column_text(query.statement, 2);
      const std::string source_id(source ? reinterpret_cast<const char*>(source) : "",
                                  static_cast<size_t>(sqlite3_column_bytes(query.statement, 2)));
      const auto seq = static_cast<std::uint64_t>(sqlite3_column_int64(query.statement, 3));
      // The callback may write to the store (a quarantine entry): not under our lock.
      lock.unlock();
      unparsable(row, source_id, seq);
      lock.lock();
      continue;
    }
    lock.unlock();
    absl::Status status = visit(row, scan);
    lock.lock();
    if (!status.ok()) return status;
  }
}

absl::Status ScanStore::Quarantine(const QuarantinedScan& scan) {
  std::lock_guard lock(mutex_);
  Statement statement;
  if (sqlite3_prepare_v2(
          db_,
          "INSERT OR IGNORE INTO quarantine (row, source_id, seq, reason, unix_seconds) "
          "VALUES (?, ?, ?, ?, ?);",
          -1, &statement.statement, nullptr) != SQLITE_OK) {
    return Error("cannot prepare a quarantine entry in");
  }
  sqlite3_bind_int64(statement.statement, 1, scan.row);
  sqlite3_bind_text(statement.statement, 2, scan.source_id.data(),
                    static_cast<int>(scan.source_id.size()), SQLITE_TRANSIENT);
  sqlite3_bind_int64(statement.statement, 3, static_cast<sqlite3_int64>(scan.seq));
  sqlite3_bind_text(statement.statement, 4, scan.reason.data(),
                    static_cast<int>(scan.reason.size()), SQLITE_TRANSIENT);
  sqlite3_bind_double(statement.statement, 5, scan.unix_seconds);
  if (sqlite3_step(statement.statement) != SQLITE_DONE)
    return Error("cannot write a quarantine entry to");
  return absl::OkStatus();
}

std::int64_t ScanStore::CountQuarantined() {
  std::lock_guard lock(mutex_);
  Statement query;
  if (sqlite3_prepare_v2(db_, "SELECT COUNT(*) FROM quarantine;", -1, &query.statement, nullptr) !=
          SQLITE_OK ||
      sqlite3_step(query.statement) != SQLITE_ROW) {
    return -1;
  }
  return sqlite3_column_int64(query.statement, 0);
}

absl::StatusOr<std::vector<ScanStore::QuarantinedScan>> ScanStore::ListQuarantined(int limit) {
  std::lock_guard lock(mutex_);
  Statement query;
  if (sqlite3_prepare_v2(db_,
                         "SELECT row, source_id, seq, reason, unix_seconds FROM quarantine "
                         "ORDER BY row DESC LIMIT ?;",
                         -1, &query.statement, nullptr) != SQLITE_OK) {
    return Error("cannot query");
  }
  sqlite3_bind_int(query.statement, 1, limit);
  std::vector<QuarantinedScan> out;
  for (;;) {
    const int step = sqlite3_step(query.statement);
    if (step == SQLITE_DONE) return out;
    if (step != SQLITE_ROW) return Error("cannot read the quarantine of");
    QuarantinedScan entry;
    entry.row = sqlite3_column_int64(query.statement, 0);
    const unsigned char* source = sqlite3_column_text(query.statement, 1);
    entry.source_id = source ? reinterpret_cast<const char*>(source) : "";
    entry.seq = static_cast<std::uint64_t>(sqlite3_column_int64(query.statement, 2));
    const unsigned char* reason = sqlite3_column_text(query.statement, 3);
    entry.reason = reason ? reinterpret_cast<const char*>(reason) : "";
    entry.unix_seconds = sqlite3_column_double(query.statement, 4);
    out.push_back(std::move(entry));
  }
}

absl::Status ScanStore::PutMetadata(const std::string& key, const std::string& value) {
  std::lock_guard lock(mutex_);
  Statement statement;
  if (sqlite3_prepare_v2(db_, "INSERT OR REPLACE INTO metadata (key, value) VALUES (?, ?);", -1,
                         &statement.statement, nullptr) != SQLITE_OK) {
    return Error("cannot prepare a metadata write to");
  }
  sqlite3_bind_text(statement.statement, 1, key.data(), static_cast<int>(key.size()),
                    SQLITE_TRANSIENT);
  sqlite3_bind_blob(statement.statement, 2, value.data(), static_cast<int>(value.size()),
                    SQLITE_TRANSIENT);
  if (sqlite3_step(statement.statement) != SQLITE_DONE) return Error("cannot write metadata to");
  return absl::OkStatus();
}

absl::StatusOr<std::optional<std::string>> ScanStore::GetMetadata(const std::string& key) {
  std::lock_guard lock(mutex_);
  Statement query;
  if (sqlite3_prepare_v2(db_, "SELECT value FROM metadata WHERE key = ?;", -1, &query.statement,
                         nullptr) != SQLITE_OK) {
    return Error("cannot query");
  }
  sqlite3_bind_text(query.statement, 1, key.data(), static_cast<int>(key.size()), SQLITE_TRANSIENT);
  const int step = sqlite3_step(query.statement);
  if (step == SQLITE_DONE) return std::nullopt;
  if (step != SQLITE_ROW) return Error("cannot read metadata from");
  const char* blob = static_cast<const char*>(sqlite3_column_blob(query.statement, 0));
  return std::string(blob ? blob : "", sqlite3_column_bytes(query.statement, 0));
}

absl::Status ScanStore::DeleteAllScans() {
  std::lock_guard lock(mutex_);
  return Execute("DELETE FROM scans;");
}

}  // namespace gpmap::server
