// DaemonConfig: everything gpmapd can be told, from a YAML file with five sections —
// `server:` (network, data directory, limits, snapshots), `tls:` (certificates), `auth:`
// (bearer tokens, access_control.h), `training:` (defaults of StartTraining) and `map:`
// (map_config.h) — and then command-line overrides. Every key is
// optional; unknown keys are errors naming the key and its line. DaemonConfigReference() is the
// annotated list of every setting with its default, which `gpmapd --help` prints and
// deploy/gpmapd.yaml follows. Stateless functions; thread-safe.
#ifndef GPMAP_SERVER_DAEMON_CONFIG_H_
#define GPMAP_SERVER_DAEMON_CONFIG_H_

#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "map_instance.h"
#include "map_service_options.h"

namespace gpmap::server {

// TLS for the gRPC port (PEM files). With client_ca_file, clients must present a certificate
// it signed (mutual TLS).
struct TlsConfig {
  std::string cert_file;
  std::string key_file;
  std::string client_ca_file;
  bool enabled() const { return !cert_file.empty(); }
};

struct DaemonConfig {
  std::string listen = "127.0.0.1:50051";         // host:port of the gRPC server; port 0 picks one
  std::string metrics_listen = "127.0.0.1:9464";  // host:port of /metrics; empty: none
  int metrics_threads = 4;                        // HTTP workers of /metrics
  double metrics_read_timeout_seconds = 5.0;      // a scraper silent this long is dropped
  std::string log_level = "info";                 // trace, debug, info, warn, error, critical, off
  // On SIGTERM: how long in-flight calls may take to finish before they are cancelled.
  double shutdown_grace_seconds = 10.0;
  TlsConfig tls;
  std::string tokens_file;  // auth.tokens_file: lines "ROLE TOKEN" (access_control.h)
  // Listening beyond loopback without TLS and tokens is refused unless this is true.
  bool insecure = false;
  // gRPC limits: threads of the sync server (calls beyond wait or get RESOURCE_EXHAUSTED),
  // largest request, keepalive pings to clients, idle connections closed.
  int max_threads = 256;
  int max_message_bytes = 4 << 20;
  double keepalive_seconds = 60.0;
  double keepalive_timeout_seconds = 20.0;
  double connection_idle_seconds = 3600.0;
  MapServiceOptions service;
  // data_directory defaults to ./gpmap-data; map, ingest, snapshots and training inside.
  MapInstanceOptions instance;

  DaemonConfig();
  // Also refuses a non-loopback `listen` without TLS and tokens unless `insecure`.
  absl::Status Validate() const;
};

// True for 127.0.0.0/8, ::1, localhost and unix sockets: addresses no other machine reaches.
bool IsLoopbackAddress(const std::string& listen);

// Errors: kInvalidArgument for malformed YAML, unknown sections or keys, wrong types, or a
// config that does not validate; messages name the key.
absl::StatusOr<DaemonConfig> ParseDaemonConfig(std::string_view yaml,
                                               const DaemonConfig& base = {});
// As ParseDaemonConfig on the file; kNotFound if it cannot be read.
absl::StatusOr<DaemonConfig> LoadDaemonConfig(const std::string& path,
                                              const DaemonConfig& base = {});

// The reference of every setting, as YAML with comments and the defaults.
std::string DaemonConfigReference();

}  // namespace gpmap::server

#endif  // GPMAP_SERVER_DAEMON_CONFIG_H_
