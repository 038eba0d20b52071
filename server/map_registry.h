// MapRegistry: the maps one gpmapd serves, by name. "default" is the data directory itself (the
// layout of a daemon with one map, so that a data directory of an earlier gpmapd serves as
// before); every other map NAME is a MapInstance of its own in DATA_DIR/maps/NAME/, with its
// own store, snapshots, hyperparameters, training and change journal, opened at start and
// recovered as the default one is.
//
// Names: 1 to 64 characters of a-z, 0-9, '_' and '-', starting with a letter or a digit (so a
// name is a safe folder name). Create() makes the folder and opens the map; Delete() first
// renames the folder to maps/.deleted-NAME (atomic: a crash after it never brings the map
// back; Open() removes such folders), refuses new work, waits for calls in flight, shuts the
// instance down and removes the folder.
//
// Ownership: owns the instances (but for a default one given to the constructor); a caller
// holds the shared pointer Find() returned for the duration of one call, which keeps a deleted
// map's instance alive until that call ends. Thread-safety: every method may be called from
// any thread; Create and Delete are serialised among themselves.
#ifndef GPMAP_SERVER_MAP_REGISTRY_H_
#define GPMAP_SERVER_MAP_REGISTRY_H_

#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "map_instance.h"

namespace gpmap::server {

inline constexpr char kDefaultMap[] = "default";

class MapRegistry {
 public:
  // Opens the default map on `options.data_directory` (with `lock`, see MapInstance::Open) and
  // every map under its maps/ folder, each with `options` but its own folder. `progress(map,
  // done, total)` reports the replay of each. Errors: MapInstance::Open()'s, naming the map.
  static absl::StatusOr<std::unique_ptr<MapRegistry>> Open(
      const MapInstanceOptions& options,
      const std::function<void(const std::string& map, std::int64_t done, std::int64_t total)>&
          progress = nullptr,
      std::unique_ptr<DataDirectoryLock> lock = nullptr);
  // A registry of one map the caller owns (tests, tools); Create() answers kFailedPrecondition.
  explicit MapRegistry(MapInstance* default_map);
  ~MapRegistry();  // Shutdown()
  MapRegistry(const MapRegistry&) = delete;
  MapRegistry& operator=(const MapRegistry&) = delete;

  // "" means the default map. Errors: kInvalidArgument for a malformed name, kNotFound.
  absl::StatusOr<std::shared_ptr<MapInstance>> Find(const std::string& name) const;
  // Errors: kInvalidArgument for a malformed name, kAlreadyExists, kResourceExhausted when the
  // registry already holds `max_maps` maps (the default one included), kFailedPrecondition for
  // a registry without a data directory of its own, MapInstance::Open()'s.
  absl::StatusOr<std::shared_ptr<MapInstance>> Create(
      const std::string& name, int max_maps = std::numeric_limits<int>::max());
  // Errors: kInvalidArgument for "default" or a malformed name, kNotFound, kInternal if the
  // folder cannot be renamed (the map then stays).
  absl::Status Delete(const std::string& name);
  // Every map, by name.
  std::vector<std::pair<std::string, std::shared_ptr<MapInstance>>> List() const;
  MapInstance& default_map() const { return *default_; }

  // Every map's StopAccepting() and Shutdown() (MapInstance; but a default map the caller owns);
  // idempotent.
  void StopAccepting();
  void Shutdown();

  // kInvalidArgument naming the field unless `name` is a valid map name.
  static absl::Status CheckName(const std::string& name);

 private:
  MapRegistry(MapInstanceOptions options, std::shared_ptr<MapInstance> default_map,
              bool owns_default);
  std::string FolderOf(const std::string& name) const;

  const MapInstanceOptions options_;  // data_directory empty: no maps beyond the default one
  const std::shared_ptr<MapInstance> default_;
  const bool owns_default_;
  std::mutex admin_mutex_;  // Create, Delete
  mutable std::mutex mutex_;
  std::map<std::string, std::shared_ptr<MapInstance>> maps_;  // under mutex_; with the default
};

}  // namespace gpmap::server

#endif  // GPMAP_SERVER_MAP_REGISTRY_H_
