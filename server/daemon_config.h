// DaemonConfig: everything gpmapd can be told, from a YAML file with three sections —
// `server:` (network, data directory, limits, snapshots), `training:` (defaults of
// StartTraining) and `map:` (map_config.h) — and then command-line overrides. Every key is
// optional; unknown keys are errors naming the key and its line. DaemonConfigReference() is the
// annotated list of every setting with its default, which `gpmapd --help` prints and
// deploy/gpmapd.yaml follows. Stateless functions; thread-safe.
#ifndef GPMAP_SERVER_DAEMON_CONFIG_H_
#define GPMAP_SERVER_DAEMON_CONFIG_H_

#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "map_instance.h"
#include "map_service.h"

namespace gpmap::server {

struct DaemonConfig {
  std::string listen = "127.0.0.1:50051";  // host:port of the gRPC server; port 0 picks one
  std::string metrics_listen = "127.0.0.1:9464";  // host:port of /metrics; empty: none
  std::string log_level = "info";  // trace, debug, info, warn, error, critical, off
  // On SIGTERM: how long in-flight calls may take to finish before they are cancelled.
  double shutdown_grace_seconds = 10.0;
  MapServiceOptions service;
  // data_directory defaults to ./gpmap-data; map, ingest, snapshots and training inside.
  MapInstanceOptions instance;

  DaemonConfig();
  absl::Status Validate() const;
};

// Errors: kInvalidArgument for malformed YAML, unknown sections or keys, wrong types, or a
// config that does not validate; messages name the key.
absl::StatusOr<DaemonConfig> ParseDaemonConfig(std::string_view yaml, const DaemonConfig& base = {});
// As ParseDaemonConfig on the file; kNotFound if it cannot be read.
absl::StatusOr<DaemonConfig> LoadDaemonConfig(const std::string& path, const DaemonConfig& base = {});

// The reference of every setting, as YAML with comments and the defaults.
std::string DaemonConfigReference();

}  // namespace gpmap::server

#endif  // GPMAP_SERVER_DAEMON_CONFIG_H_
