// DataDirectoryLock: one gpmapd per data directory. Acquire() takes an exclusive advisory lock
// (flock) on DIR/LOCK for the life of the object and writes the holder's pid into the file, the
// way LevelDB locks its LOCK file and PostgreSQL its postmaster.pid. A second process that tries
// fails at once, told the directory and the holder's pid. The kernel drops the lock when the
// holder exits, however it exits (kill -9 included), so a stale LOCK file never blocks a
// restart.
//
// Ownership: owns the open file descriptor; the lock is released when the object is destroyed.
// Thread-safety: immutable after Acquire().
#ifndef GPMAP_SERVER_DATA_DIRECTORY_LOCK_H_
#define GPMAP_SERVER_DATA_DIRECTORY_LOCK_H_

#include <memory>
#include <string>

#include "absl/status/statusor.h"

namespace gpmap::server {

class DataDirectoryLock {
 public:
  // Creates the directory if missing. Errors: kFailedPrecondition if another process holds the
  // lock (the message names the directory and the holder's pid), kInternal if the directory or
  // the lock file cannot be created.
  static absl::StatusOr<std::unique_ptr<DataDirectoryLock>> Acquire(const std::string& directory);
  ~DataDirectoryLock();
  DataDirectoryLock(const DataDirectoryLock&) = delete;
  DataDirectoryLock& operator=(const DataDirectoryLock&) = delete;

  const std::string& path() const { return path_; }

 private:
  DataDirectoryLock(std::string path, int descriptor)
      : path_(std::move(path)), descriptor_(descriptor) {}

  const std::string path_;
  const int descriptor_;
};

}  // namespace gpmap::server

#endif  // GPMAP_SERVER_DATA_DIRECTORY_LOCK_H_
