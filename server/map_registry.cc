#include "map_registry.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <system_error>
#include <thread>

namespace gpmap::server {

namespace {

constexpr char kMapsFolder[] = "maps";
constexpr char kDeletedPrefix[] = ".deleted-";

}  // namespace

absl::Status MapRegistry::CheckName(const std::string& name) {
  auto allowed = [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' || c == '-';
  };
  const bool valid = !name.empty() && name.size() <= 64 && allowed(name[0]) && name[0] != '_' &&
                     name[0] != '-' && std::all_of(name.begin(), name.end(), allowed);
  if (!valid) {
    return absl::InvalidArgumentError(
        "map_id must be 1 to 64 characters of a-z, 0-9, '_' and '-', starting with a letter or "
        "a digit");
  }
  return absl::OkStatus();
}

MapRegistry::MapRegistry(MapInstanceOptions options, std::shared_ptr<MapInstance> default_map,
                         bool owns_default)
    : options_(std::move(options)), default_(std::move(default_map)), owns_default_(owns_default) {
  maps_.emplace(kDefaultMap, default_);
}

MapRegistry::MapRegistry(MapInstance* default_map)
    : MapRegistry(MapInstanceOptions{}, std::shared_ptr<MapInstance>(default_map, [](auto*) {}),
                  /*owns_default=*/false) {}

MapRegistry::~MapRegistry() { Shutdown(); }

std::string MapRegistry::FolderOf(const std::string& name) const {
  return (std::filesystem::path(options_.data_directory) / kMapsFolder / name).string();
}

absl::StatusOr<std::unique_ptr<MapRegistry>> MapRegistry::Open(
    const MapInstanceOptions& options,
    const std::function<void(const std::string&, std::int64_t, std::int64_t)>& progress,
    std::unique_ptr<DataDirectoryLock> lock) {
  auto report = [&](const std::string& name) {
    return [&progress, name](std::int64_t done, std::int64_t total) {
      if (progress) progress(name, done, total);
    };
  };
  absl::StatusOr<std::unique_ptr<MapInstance>> opened =
      MapInstance::Open(options, report(kDefaultMap), std::move(lock));
  if (!opened.ok()) return opened.status();
  std::unique_ptr<MapRegistry> registry(
      new MapRegistry(options, std::shared_ptr<MapInstance>(std::move(*opened)),
                      /*owns_default=*/true));
  const std::filesystem::path maps = std::filesystem::path(options.data_directory) / kMapsFolder;
  std::error_code error;
  if (!std::filesystem::is_directory(maps, error)) return registry;
  std::vector<std::string> names;
  for (const std::filesystem::directory_entry& entry :
       std::filesystem::directory_iterator(maps, error)) {
    if (!entry.is_directory()) continue;
    const std::string name = entry.path().filename().string();
    if (name.rfind(kDeletedPrefix, 0) == 0) {
      // A deletion a crash interrupted: finish it.
      std::filesystem::remove_all(entry.path(), error);
      continue;
    }
    if (!CheckName(name).ok() || name == kDefaultMap) {
      spdlog::warn("maps/{}: not a map name; left alone", name);
      continue;
    }
    names.push_back(name);
  }
  std::sort(names.begin(), names.end());
  for (const std::string& name : names) {
    MapInstanceOptions map_options = options;
    map_options.data_directory = registry->FolderOf(name);
    absl::StatusOr<std::unique_ptr<MapInstance>> map = MapInstance::Open(map_options, report(name));
    if (!map.ok()) {
      return absl::Status(map.status().code(),
                          "map " + name + ": " + std::string(map.status().message()));
    }
    std::lock_guard guard(registry->mutex_);
    registry->maps_.emplace(name, std::shared_ptr<MapInstance>(std::move(*map)));
  }
  return registry;
}

absl::StatusOr<std::shared_ptr<MapInstance>> MapRegistry::Find(const std::string& name) const {
  if (name.empty()) return default_;
  if (absl::Status valid = CheckName(name); !valid.ok()) return valid;
  std::lock_guard lock(mutex_);
  auto it = maps_.find(name);
  if (it == maps_.end()) {
    return absl::NotFoundError("no map " + name + " (map_id; CreateMap makes one)");
  }
  return it->second;
}

absl::StatusOr<std::shared_ptr<MapInstance>> MapRegistry::Create(const std::string& name,
                                                                 int max_maps) {
  if (absl::Status valid = CheckName(name); !valid.ok()) return valid;
  std::lock_guard admin(admin_mutex_);
  {
    std::lock_guard lock(mutex_);
    if (maps_.count(name) > 0) return absl::AlreadyExistsError("map " + name + " exists");
    // Checked under admin_mutex_, so concurrent creates cannot pass it together.
    if (static_cast<std::int64_t>(maps_.size()) >= max_maps) {
      return absl::ResourceExhaustedError(
          "max_maps: gpmapd already serves " + std::to_string(maps_.size()) +
          " maps, the default one included (server.max_maps); delete one first");
    }
  }
  if (options_.data_directory.empty()) {
    return absl::FailedPreconditionError("this server serves one map only");
  }
  MapInstanceOptions map_options = options_;
  map_options.data_directory = FolderOf(name);
  absl::StatusOr<std::unique_ptr<MapInstance>> opened = MapInstance::Open(map_options);
  if (!opened.ok()) return opened.status();
  std::shared_ptr<MapInstance> instance(std::move(*opened));
  std::lock_guard lock(mutex_);
  maps_.emplace(name, instance);
  spdlog::info("map {} created in {}", name, map_options.data_directory);
  return instance;
}

absl::Status MapRegistry::Delete(const std::string& name) {
  if (absl::Status valid = CheckName(name); !valid.ok()) return valid;
  if (name == kDefaultMap) return absl::InvalidArgumentError("map_id: the default map stays");
  std::lock_guard admin(admin_mutex_);
  std::shared_ptr<MapInstance> instance;
  {
    std::lock_guard lock(mutex_);
    auto it = maps_.find(name);
    if (it == maps_.end()) return absl::NotFoundError("no map " + name);
    instance = it->second;
  }
  const std::filesystem::path folder = FolderOf(name);
  const std::filesystem::path deleted = folder.parent_path() / (kDeletedPrefix + name);
  std::error_code error;
  std::filesystem::remove_all(deleted, error);
  std::filesystem::rename(folder, deleted, error);
  if (error) {
    return absl::InternalError("cannot delete map " + name + ": " + error.message());
  }
  {
    std::lock_guard lock(mutex_);
    maps_.erase(name);
  }
  // New calls find no map; those in flight see it stop (streams and watches end UNAVAILABLE).
  instance->StopAccepting();
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (instance.use_count() > 1 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  instance->Shutdown();
  std::filesystem::remove_all(deleted, error);
  spdlog::info("map {} deleted", name);
  return absl::OkStatus();
}

std::vector<std::pair<std::string, std::shared_ptr<MapInstance>>> MapRegistry::List() const {
  std::lock_guard lock(mutex_);
  return {maps_.begin(), maps_.end()};
}

void MapRegistry::StopAccepting() {
  for (const auto& [name, instance] : List()) {
    if (instance != default_ || owns_default_) instance->StopAccepting();
  }
}

void MapRegistry::Shutdown() {
  for (const auto& [name, instance] : List()) {
    if (instance != default_ || owns_default_) instance->Shutdown();
  }
}

}  // namespace gpmap::server
