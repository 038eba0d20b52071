#include "data_directory_lock.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

namespace gpmap::server {

absl::StatusOr<std::unique_ptr<DataDirectoryLock>> DataDirectoryLock::Acquire(
    const std::string& directory) {
  std::error_code error;
  std::filesystem::create_directories(directory, error);
  if (error) {
    return absl::InternalError("cannot create the data directory " + directory + ": " +
                               error.message());
  }
  const std::string path = (std::filesystem::path(directory) / "LOCK").string();
  const int descriptor = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (descriptor < 0) {
    return absl::InternalError("cannot open the lock file " + path + ": " + std::strerror(errno));
  }
  if (::flock(descriptor, LOCK_EX | LOCK_NB) != 0) {
    const int lock_error = errno;
    char holder[32] = {0};
    const ssize_t got = ::pread(descriptor, holder, sizeof holder - 1, 0);
    ::close(descriptor);
    if (lock_error != EWOULDBLOCK) {
      return absl::InternalError("cannot lock " + path + ": " + std::strerror(lock_error));
    }
    std::string pid = got > 0 ? std::string(holder, static_cast<size_t>(got)) : "unknown";
    while (!pid.empty() && (pid.back() == '\n' || pid.back() == ' ')) pid.pop_back();
    return absl::FailedPreconditionError("the data directory " + directory +
                                         " is in use by another gpmapd (pid " + pid + ", holding " +
                                         path + ")");
  }
  const std::string pid = std::to_string(::getpid()) + "\n";
  if (::ftruncate(descriptor, 0) != 0 ||
      ::pwrite(descriptor, pid.data(), pid.size(), 0) != static_cast<ssize_t>(pid.size())) {
    const std::string message = std::strerror(errno);
    ::close(descriptor);
    return absl::InternalError("cannot write the lock file " + path + ": " + message);
  }
  return std::unique_ptr<DataDirectoryLock>(new DataDirectoryLock(path, descriptor));
}

DataDirectoryLock::~DataDirectoryLock() {
  // The pid stays in the file; the lock, not the file, is what excludes.
  ::flock(descriptor_, LOCK_UN);
  ::close(descriptor_);
}

}  // namespace gpmap::server
