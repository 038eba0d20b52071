// Writing files so that a crash never leaves a half-written one: the bytes go to `path`.tmp,
// which is fsynced and renamed over `path`, then the directory is fsynced so that the rename
// itself survives a power cut. Used for map snapshots. Stateless; thread-safe for distinct
// paths.
#ifndef GPMAP_IO_DURABLE_FILE_H_
#define GPMAP_IO_DURABLE_FILE_H_

#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace gpmap {

// Errors: kInternal naming the path and the system error (the old file, if any, is intact).
absl::Status WriteFileDurably(const std::string& path, std::string_view bytes);
// The whole file. Errors: kNotFound if it cannot be opened, kInternal on a read error.
absl::StatusOr<std::string> ReadWholeFile(const std::string& path);

}  // namespace gpmap

#endif  // GPMAP_IO_DURABLE_FILE_H_
