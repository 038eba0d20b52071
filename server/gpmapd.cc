// gpmapd: the gpmap map service. Serves gpmap.v1.MapService (proto/gpmap/v1), grpc.health.v1
// and server reflection on --listen, Prometheus metrics on --metrics-listen, and keeps its
// scans and snapshots in --data-dir. See server/README.md.
//
//   start:    listen first (health NOT_SERVING, map calls UNAVAILABLE), recover the map from the
//             data directory, then SERVING and sd_notify READY=1
//   SIGTERM:  NOT_SERVING, STOPPING=1, refuse new scans, cancel training, let in-flight calls
//   SIGINT    finish (shutdown_grace_seconds), commit what is queued, write a last snapshot,
//             exit 0
//   SIGHUP:   re-read the tokens file (auth.tokens_file)
//
// Before anything listens it takes the data directory's lock (one gpmapd per directory), reads
// the tokens and the TLS files, and refuses a non-loopback address without TLS and tokens
// (docs/security.md).
//
// Exit codes: 0 after a clean shutdown, 1 if it cannot start (address in use, data directory
// unusable or held by another gpmapd), 2 for a bad command line or config (TLS and tokens
// files included).
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/resource_quota.h>
#include <signal.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <memory>
#include <optional>
#include <shared_mutex>
#include <string>
#include <thread>
#include <vector>

#ifdef GPMAP_HAVE_SYSTEMD
#include <systemd/sd-daemon.h>
#endif

#include "access_control.h"
#include "daemon_config.h"
#include "data_directory_lock.h"
#include "gpmap/io/durable_file.h"
#include "health_service.h"
#include "map_instance.h"
#include "map_service.h"
#include "metrics.h"
#include "tools/allocator.h"

namespace gpmap::server {
namespace {

void Notify(const std::string& state) {
#ifdef GPMAP_HAVE_SYSTEMD
  sd_notify(0, state.c_str());
#else
  (void)state;
#endif
}

// Blocks the signals gpmapd handles in every thread (call before any thread starts); one
// thread then takes them with sigwait.
sigset_t BlockShutdownSignals() {
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  signal(SIGPIPE, SIG_IGN);
  return signals;
}

// TLS credentials from the config's PEM files, or plaintext without them. Errors:
// kInvalidArgument naming the file that cannot be read.
absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> ServerCredentialsFor(
    const TlsConfig& tls) {
  if (!tls.enabled()) return grpc::InsecureServerCredentials();
  auto read = [](const char* key, const std::string& path) -> absl::StatusOr<std::string> {
    absl::StatusOr<std::string> text = ReadWholeFile(path);
    if (!text.ok() || text->empty()) {
      return absl::InvalidArgumentError(std::string(key) + ": cannot read " + path);
    }
    return text;
  };
  absl::StatusOr<std::string> cert = read("tls.cert_file", tls.cert_file);
  if (!cert.ok()) return cert.status();
  absl::StatusOr<std::string> key = read("tls.key_file", tls.key_file);
  if (!key.ok()) return key.status();
  grpc::SslServerCredentialsOptions options(GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE);
  if (!tls.client_ca_file.empty()) {
    absl::StatusOr<std::string> ca = read("tls.client_ca_file", tls.client_ca_file);
    if (!ca.ok()) return ca.status();
    options.pem_root_certs = *ca;
    options.client_certificate_request = GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
  }
  options.pem_key_cert_pairs.push_back({*key, *cert});
  return grpc::SslServerCredentials(options);
}

// Exit code of a failed start step: 2 for a config (or a file it names) that cannot be used,
// 1 for anything else.
int ExitCodeFor(const absl::Status& status) {
  return status.code() == absl::StatusCode::kInvalidArgument ? 2 : 1;
}

struct CommandLine {
  std::string config_path, listen, data_dir, metrics_listen, log_level, port_file,
      metrics_port_file;
  bool no_train = false;
};

// The exit code if the program stops here (--help, a bad command line).
std::optional<int> ParseCommandLine(int argc, char** argv, CommandLine* line) {
  CLI::App app{"gpmapd: the gpmap occupancy map service (Gaussian-process maps over gRPC)"};
  app.add_option("--config", line->config_path, "YAML config file (settings below)")
      ->check(CLI::ExistingFile);
  app.add_option("--listen", line->listen,
                 "gRPC host:port, overrides server.listen; port 0 picks one");
  app.add_option("--data-dir", line->data_dir, "data directory, overrides server.data_dir");
  app.add_option("--metrics-listen", line->metrics_listen,
                 "Prometheus host:port, overrides server.metrics_listen; \"none\" disables");
  app.add_option("--log-level", line->log_level, "overrides server.log_level");
  app.add_option("--port-file", line->port_file,
                 "write the bound gRPC port to this file once listening");
  app.add_option("--metrics-port-file", line->metrics_port_file,
                 "write the bound metrics port to this file");
  app.add_flag("--no-train", line->no_train,
               "no self-training (training.self_training: false); gpmapctl train still works");
  app.footer("Settings (YAML, every key optional; shown with the defaults):\n\n" +
             DaemonConfigReference());
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& error) {
    return app.exit(error) == 0 ? 0 : 2;
  }
  return std::nullopt;
}

// The config file (or the defaults) with the command line's overrides. Errors:
// kInvalidArgument from the file or Validate().
absl::StatusOr<DaemonConfig> ConfigFrom(const CommandLine& line) {
  DaemonConfig config;
  if (!line.config_path.empty()) {
    absl::StatusOr<DaemonConfig> loaded = LoadDaemonConfig(line.config_path);
    if (!loaded.ok()) return absl::InvalidArgumentError(loaded.status().message());
    config = *loaded;
  }
  if (!line.listen.empty()) config.listen = line.listen;
  if (!line.data_dir.empty()) config.instance.data_directory = line.data_dir;
  if (!line.metrics_listen.empty())
    config.metrics_listen = line.metrics_listen == "none" ? "" : line.metrics_listen;
  if (!line.log_level.empty()) config.log_level = line.log_level;
  if (line.no_train) config.instance.self_training.enabled = false;
  if (absl::Status status = config.Validate(); !status.ok()) {
    return absl::InvalidArgumentError(status.message());
  }
  return config;
}

// Who may call: the tokens file's tokens, or everyone without one; and the port's credentials.
struct Security {
  std::unique_ptr<AccessControl> tokens;  // null without auth.tokens_file
  AccessControl open_access;
  std::shared_ptr<grpc::ServerCredentials> credentials;
  const AccessControl* access() const { return tokens ? tokens.get() : &open_access; }
};

absl::Status LoadSecurity(const DaemonConfig& config, Security* security) {
  if (!config.tokens_file.empty()) {
    absl::StatusOr<std::unique_ptr<AccessControl>> loaded =
        AccessControl::FromFile(config.tokens_file);
    if (!loaded.ok()) {
      return absl::InvalidArgumentError("auth.tokens_file: " +
                                        std::string(loaded.status().message()));
    }
    security->tokens = std::move(*loaded);
    spdlog::info("{} tokens in force from {}", security->tokens->size(), config.tokens_file);
  }
  absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> credentials =
      ServerCredentialsFor(config.tls);
  if (!credentials.ok()) return absl::InvalidArgumentError(credentials.status().message());
  security->credentials = *std::move(credentials);
  if (!IsLoopbackAddress(config.listen) && (!config.tls.enabled() || !security->tokens)) {
    spdlog::warn("listening on {} without {} (server.insecure is true)", config.listen,
                 config.tls.enabled() ? "tokens" : (security->tokens ? "TLS" : "TLS or tokens"));
  }
  return absl::OkStatus();
}

absl::Status ExposeMetrics(const DaemonConfig& config, const std::string& port_file,
                           ServerMetrics& metrics) {
  if (config.metrics_listen.empty()) return absl::OkStatus();
  if (absl::Status status = metrics.Expose(config.metrics_listen, config.metrics_threads,
                                           config.metrics_read_timeout_seconds);
      !status.ok()) {
    return absl::UnavailableError(status.message());
  }
  spdlog::info("metrics on http://{}/metrics (port {})", config.metrics_listen, metrics.port());
  if (!port_file.empty()) {
    WriteFileDurably(port_file, std::to_string(metrics.port()) + "\n").IgnoreError();
  }
  return absl::OkStatus();
}

// The gRPC server with the config's limits, keepalives and the metrics interceptor; *port is
// the bound port. Errors: kUnavailable if it cannot listen.
absl::StatusOr<std::unique_ptr<grpc::Server>> StartServer(
    const DaemonConfig& config, const Security& security,
    const std::vector<grpc::Service*>& services, ServerMetrics& metrics, int* port) {
  // Reflection only serves the public schema, but with tokens nothing answers a caller
  // without one: it is left out then.
  grpc::EnableDefaultHealthCheckService(false);
  if (!security.tokens) grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(config.listen, security.credentials, port);
  for (grpc::Service* service : services) builder.RegisterService(service);
  grpc::ResourceQuota quota("gpmapd");
  quota.SetMaxThreads(config.max_threads);
  builder.SetResourceQuota(quota);
  builder.SetMaxReceiveMessageSize(config.max_message_bytes);
  auto milliseconds = [](double seconds) {
    return static_cast<int>(std::min(seconds * 1000.0, 2e9));
  };
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, milliseconds(config.keepalive_seconds));
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS,
                             milliseconds(config.keepalive_timeout_seconds));
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  // Clients may ping every 10 s without being told "too many pings".
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, 10'000);
  builder.AddChannelArgument(GRPC_ARG_MAX_CONNECTION_IDLE_MS,
                             milliseconds(config.connection_idle_seconds));
  std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> interceptors;
  interceptors.push_back(metrics.InterceptorFactory());
  builder.experimental().SetInterceptorCreators(std::move(interceptors));
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (server == nullptr || *port == 0) {
    return absl::UnavailableError("cannot listen on " + config.listen +
                                  " (address in use or invalid, or TLS files gRPC cannot use?)");
  }
  return server;
}

// The signal thread: SIGHUP re-reads the tokens; the first SIGTERM or SIGINT asks for
// shutdown, which WaitForStop() returns on.
class SignalWatcher {
 public:
  SignalWatcher(sigset_t signals, AccessControl* tokens, std::string tokens_file)
      : signals_(signals), tokens_(tokens), tokens_file_(std::move(tokens_file)) {
    thread_ = std::thread([this] { Watch(); });
  }
  ~SignalWatcher() {
    if (!stop_requested()) kill(getpid(), SIGTERM);  // release the thread
    thread_.join();
  }
  void WaitForStop() {
    std::unique_lock lock(mutex_);
    changed_.wait(lock, [&] { return stop_; });
  }

 private:
  bool stop_requested() {
    std::lock_guard lock(mutex_);
    return stop_;
  }
  void Reload() {
    if (tokens_ == nullptr) {
      spdlog::info("SIGHUP: no tokens file to re-read (restart gpmapd to change its config)");
    } else if (absl::Status status = tokens_->Reload(); !status.ok()) {
      spdlog::error("SIGHUP: the tokens file was not re-read, the previous tokens stay: {}",
                    std::string(status.message()));
    } else {
      spdlog::info("SIGHUP: {} tokens in force from {}", tokens_->size(), tokens_file_);
    }
  }
  void Watch() {
    for (;;) {
      int received = 0;
      if (sigwait(&signals_, &received) != 0) continue;
      if (received == SIGHUP) {
        Reload();
        continue;
      }
      spdlog::info("received {}; shutting down", received == SIGTERM ? "SIGTERM" : "SIGINT");
      {
        std::lock_guard lock(mutex_);
        stop_ = true;
      }
      changed_.notify_all();
      return;
    }
  }

  sigset_t signals_;
  AccessControl* const tokens_;
  const std::string tokens_file_;
  std::mutex mutex_;
  std::condition_variable changed_;
  bool stop_ = false;
  std::thread thread_;
};

absl::StatusOr<std::unique_ptr<MapRegistry>> Recover(const DaemonConfig& config,
                                                     std::unique_ptr<DataDirectoryLock> lock) {
  Notify("STATUS=recovering the maps");
  auto last_report = std::chrono::steady_clock::now();
  return MapRegistry::Open(
      config.instance,
      [&](const std::string& map, std::int64_t done, std::int64_t total) {
        const auto now = std::chrono::steady_clock::now();
        if (now - last_report > std::chrono::seconds(2) || done == total) {
          last_report = now;
          spdlog::info("recovery of map {}: replayed {} of {} scans", map, done, total);
          Notify("STATUS=recovery of map " + map + ": replayed " + std::to_string(done) + " of " +
                 std::to_string(total) + " scans");
        }
      },
      std::move(lock));
}

// What the metrics read: every map once recovered, under a lock so that a scrape never
// outlives the registry.
class ReadyMaps {
 public:
  void Set(MapRegistry* maps) {
    std::unique_lock lock(mutex_);
    maps_ = maps;
  }
  std::optional<DaemonStatistics> Statistics(const MapService& service) {
    std::shared_lock lock(mutex_);
    if (maps_ == nullptr) return std::nullopt;
    DaemonStatistics statistics;
    for (const auto& [name, map] : maps_->List())
      statistics.maps.emplace_back(name, map->Statistics());
    statistics.active_streams = service.active_streams();
    // The process's, the same in every map's statistics.
    if (!statistics.maps.empty())
      statistics.resident_memory_bytes = statistics.maps.front().second.resident_memory_bytes;
    return statistics;
  }

 private:
  std::shared_mutex mutex_;
  MapRegistry* maps_ = nullptr;
};

// SIGTERM's way out: NOT_SERVING, no new scans, no training, in-flight calls get the grace
// period, then everything queued is committed and a last snapshot written.
void Drain(const DaemonConfig& config, grpc::Server& server, HealthService& health,
           MapRegistry& maps) {
  Notify("STOPPING=1\nSTATUS=draining");
  health.ShutDown();
  maps.StopAccepting();
  const auto grace = std::chrono::duration_cast<std::chrono::system_clock::duration>(
      std::chrono::duration<double>(config.shutdown_grace_seconds));
  server.Shutdown(std::chrono::system_clock::now() + grace);
  server.Wait();
  maps.Shutdown();
}

int Run(int argc, char** argv) {
  const sigset_t signals = BlockShutdownSignals();
  CommandLine line;
  if (std::optional<int> exit_code = ParseCommandLine(argc, argv, &line)) return *exit_code;
  absl::StatusOr<DaemonConfig> parsed = ConfigFrom(line);
  if (!parsed.ok()) {
    std::fprintf(stderr, "gpmapd: %s\n", std::string(parsed.status().message()).c_str());
    return 2;
  }
  const DaemonConfig& config = *parsed;
  spdlog::set_default_logger(spdlog::stderr_color_mt("gpmapd"));
  spdlog::set_level(spdlog::level::from_str(config.log_level));
  spdlog::flush_on(spdlog::level::info);
  auto fail = [](const absl::Status& status) {
    spdlog::critical("{}", std::string(status.message()));
    return ExitCodeFor(status);
  };
  // One process per data directory, decided before anything listens.
  absl::StatusOr<std::unique_ptr<DataDirectoryLock>> lock =
      DataDirectoryLock::Acquire(config.instance.data_directory);
  if (!lock.ok()) return fail(absl::FailedPreconditionError(lock.status().message()));
  Security security;
  if (absl::Status status = LoadSecurity(config, &security); !status.ok()) return fail(status);
  MapService service(config.service, security.access());
  ReadyMaps ready;
  ServerMetrics metrics([&] { return ready.Statistics(service); });
  if (absl::Status status = ExposeMetrics(config, line.metrics_port_file, metrics); !status.ok())
    return fail(status);
  // Health is gpmapd's own service (it checks tokens like the others).
  HealthService health(security.access());
  int port = 0;
  absl::StatusOr<std::unique_ptr<grpc::Server>> server =
      StartServer(config, security, {&service, &health}, metrics, &port);
  if (!server.ok()) return fail(server.status());
  spdlog::info("listening on {} (port {}{}{}); recovering the map from {}", config.listen, port,
               config.tls.enabled() ? ", TLS" : "",
               config.tls.client_ca_file.empty() ? "" : " with client certificates",
               config.instance.data_directory);
  spdlog::info("allocator: {}", tools::AllocatorDescription());
  if (!line.port_file.empty()) {
    if (absl::Status status = WriteFileDurably(line.port_file, std::to_string(port) + "\n");
        !status.ok()) {
      return fail(absl::UnavailableError(status.message()));
    }
  }
  SignalWatcher watcher(signals, security.tokens.get(), config.tokens_file);
  absl::StatusOr<std::unique_ptr<MapRegistry>> opened = Recover(config, std::move(*lock));
  if (!opened.ok()) {
    (*server)->Shutdown();
    return fail(absl::UnavailableError("cannot open the data directory: " +
                                       std::string(opened.status().message())));
  }
  std::unique_ptr<MapRegistry> maps = std::move(*opened);
  MapInstance* const instance = &maps->default_map();
  service.Attach(maps.get());
  ready.Set(maps.get());
  health.SetServing(true);
  for (const auto& [name, map] : maps->List()) {
    const MapStatistics statistics = map->map().Statistics();
    spdlog::info("serving map {}: {} scans, {} observations in {} submaps", name, statistics.scans,
                 statistics.observations, statistics.submaps);
  }
  Notify("READY=1\nSTATUS=serving on port " + std::to_string(port));
  watcher.WaitForStop();
  Drain(config, **server, health, *maps);
  ready.Set(nullptr);
  const IngestCounters counters = instance->Statistics().ingest;
  spdlog::info("stopped cleanly: {} scans committed by this process, {} duplicates",
               counters.committed, counters.duplicates);
  return 0;
}

}  // namespace
}  // namespace gpmap::server

int main(int argc, char** argv) { return gpmap::server::Run(argc, argv); }
