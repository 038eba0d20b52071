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
#include <cstdio>
#include <memory>
#include <optional>
#include <shared_mutex>
#include <string>
#include <thread>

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

int Run(int argc, char** argv) {
  const sigset_t signals = BlockShutdownSignals();

  CLI::App app{"gpmapd: the gpmap occupancy map service (Gaussian-process maps over gRPC)"};
  std::string config_path, listen, data_dir, metrics_listen, log_level, port_file,
      metrics_port_file;
  app.add_option("--config", config_path, "YAML config file (settings below)")
      ->check(CLI::ExistingFile);
  app.add_option("--listen", listen, "gRPC host:port, overrides server.listen; port 0 picks one");
  app.add_option("--data-dir", data_dir, "data directory, overrides server.data_dir");
  app.add_option("--metrics-listen", metrics_listen,
                 "Prometheus host:port, overrides server.metrics_listen; \"none\" disables");
  app.add_option("--log-level", log_level, "overrides server.log_level");
  app.add_option("--port-file", port_file, "write the bound gRPC port to this file once listening");
  app.add_option("--metrics-port-file", metrics_port_file,
                 "write the bound metrics port to this file");
  app.footer("Settings (YAML, every key optional; shown with the defaults):\n\n" +
             DaemonConfigReference());
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& error) {
    return app.exit(error) == 0 ? 0 : 2;
  }

  DaemonConfig config;
  if (!config_path.empty()) {
    absl::StatusOr<DaemonConfig> loaded = LoadDaemonConfig(config_path);
    if (!loaded.ok()) {
      std::fprintf(stderr, "gpmapd: %s\n", std::string(loaded.status().message()).c_str());
      return 2;
    }
    config = *loaded;
  }
  if (!listen.empty()) config.listen = listen;
  if (!data_dir.empty()) config.instance.data_directory = data_dir;
  if (!metrics_listen.empty())
    config.metrics_listen = metrics_listen == "none" ? "" : metrics_listen;
  if (!log_level.empty()) config.log_level = log_level;
  if (absl::Status status = config.Validate(); !status.ok()) {
    std::fprintf(stderr, "gpmapd: %s\n", std::string(status.message()).c_str());
    return 2;
  }
  auto logger = spdlog::stderr_color_mt("gpmapd");
  spdlog::set_default_logger(logger);
  spdlog::set_level(spdlog::level::from_str(config.log_level));
  spdlog::flush_on(spdlog::level::info);

  // One process per data directory, decided before anything listens.
  absl::StatusOr<std::unique_ptr<DataDirectoryLock>> lock =
      DataDirectoryLock::Acquire(config.instance.data_directory);
  if (!lock.ok()) {
    spdlog::critical("{}", std::string(lock.status().message()));
    return 1;
  }
  AccessControl open_access;
  std::unique_ptr<AccessControl> tokens;
  if (!config.tokens_file.empty()) {
    absl::StatusOr<std::unique_ptr<AccessControl>> loaded =
        AccessControl::FromFile(config.tokens_file);
    if (!loaded.ok()) {
      spdlog::critical("auth.tokens_file: {}", std::string(loaded.status().message()));
      return 2;
    }
    tokens = std::move(*loaded);
    spdlog::info("{} tokens in force from {}", tokens->size(), config.tokens_file);
  }
  const AccessControl* access = tokens ? tokens.get() : &open_access;
  absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> credentials =
      ServerCredentialsFor(config.tls);
  if (!credentials.ok()) {
    spdlog::critical("{}", std::string(credentials.status().message()));
    return 2;
  }
  if (!IsLoopbackAddress(config.listen) && (!config.tls.enabled() || !tokens)) {
    spdlog::warn("listening on {} without {} (server.insecure is true)", config.listen,
                 config.tls.enabled() ? "tokens" : (tokens ? "TLS" : "TLS or tokens"));
  }

  // The instance the metrics read, under a lock so that a scrape never outlives it.
  std::shared_mutex ready_mutex;
  MapInstance* ready_instance = nullptr;
  MapService service(config.service, access);
  ServerMetrics metrics([&]() -> std::optional<InstanceStatistics> {
    std::shared_lock lock(ready_mutex);
    if (ready_instance == nullptr) return std::nullopt;
    InstanceStatistics statistics = ready_instance->Statistics();
    statistics.active_streams = service.active_streams();
    return statistics;
  });
  if (!config.metrics_listen.empty()) {
    if (absl::Status status = metrics.Expose(config.metrics_listen, config.metrics_threads,
                                             config.metrics_read_timeout_seconds);
        !status.ok()) {
      spdlog::critical("{}", std::string(status.message()));
      return 1;
    }
    spdlog::info("metrics on http://{}/metrics (port {})", config.metrics_listen, metrics.port());
    if (!metrics_port_file.empty()) {
      WriteFileDurably(metrics_port_file, std::to_string(metrics.port()) + "\n").IgnoreError();
    }
  }

  // Health is gpmapd's own service (it checks tokens like the others). Reflection only serves
  // the public schema, but with tokens nothing answers a caller without one: it is left out.
  HealthService health(access);
  grpc::EnableDefaultHealthCheckService(false);
  if (!tokens) grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort(config.listen, *credentials, &port);
  builder.RegisterService(&service);
  builder.RegisterService(&health);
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
  if (server == nullptr || port == 0) {
    spdlog::critical(
        "cannot listen on {} (address in use or invalid, or TLS files gRPC cannot use?)",
        config.listen);
    return 1;
  }
  spdlog::info("listening on {} (port {}{}{}); recovering the map from {}", config.listen, port,
               config.tls.enabled() ? ", TLS" : "",
               config.tls.client_ca_file.empty() ? "" : " with client certificates",
               config.instance.data_directory);
  if (!port_file.empty()) {
    if (absl::Status status = WriteFileDurably(port_file, std::to_string(port) + "\n");
        !status.ok()) {
      spdlog::critical("{}", std::string(status.message()));
      return 1;
    }
  }

  // The signal thread: the first SIGTERM/SIGINT asks for shutdown.
  std::atomic<bool> stop{false};
  std::mutex stop_mutex;
  std::condition_variable stop_requested;
  std::thread signal_thread([&] {
    for (;;) {
      int received = 0;
      if (sigwait(&signals, &received) != 0) continue;
      if (received == SIGHUP) {
        if (!tokens) {
          spdlog::info("SIGHUP: no tokens file to re-read (restart gpmapd to change its config)");
        } else if (absl::Status status = tokens->Reload(); !status.ok()) {
          spdlog::error("SIGHUP: the tokens file was not re-read, the previous tokens stay: {}",
                        std::string(status.message()));
        } else {
          spdlog::info("SIGHUP: {} tokens in force from {}", tokens->size(), config.tokens_file);
        }
        continue;
      }
      spdlog::info("received {}; shutting down", received == SIGTERM ? "SIGTERM" : "SIGINT");
      {
        std::lock_guard lock(stop_mutex);
        stop = true;
      }
      stop_requested.notify_all();
      return;
    }
  });

  Notify("STATUS=recovering the map");
  auto last_report = std::chrono::steady_clock::now();
  absl::StatusOr<std::unique_ptr<MapInstance>> opened = MapInstance::Open(
      config.instance,
      [&](std::int64_t done, std::int64_t total) {
        const auto now = std::chrono::steady_clock::now();
        if (now - last_report > std::chrono::seconds(2) || done == total) {
          last_report = now;
          spdlog::info("recovery: replayed {} of {} scans", done, total);
          Notify("STATUS=recovery: replayed " + std::to_string(done) + " of " +
                 std::to_string(total) + " scans");
        }
      },
      std::move(*lock));
  if (!opened.ok()) {
    spdlog::critical("cannot open the data directory: {}", std::string(opened.status().message()));
    server->Shutdown();
    kill(getpid(), SIGTERM);  // release the signal thread
    signal_thread.join();
    return 1;
  }
  std::unique_ptr<MapInstance> instance = std::move(*opened);
  service.Attach(instance.get());
  {
    std::unique_lock lock(ready_mutex);
    ready_instance = instance.get();
  }
  health.SetServing(true);
  const MapStatistics statistics = instance->map().Statistics();
  spdlog::info("serving: {} scans, {} observations in {} submaps", statistics.scans,
               statistics.observations, statistics.submaps);
  Notify("READY=1\nSTATUS=serving on port " + std::to_string(port));

  {
    std::unique_lock lock(stop_mutex);
    stop_requested.wait(lock, [&] { return stop.load(); });
  }
  Notify("STOPPING=1\nSTATUS=draining");
  health.ShutDown();
  instance->StopAccepting();
  const auto grace = std::chrono::duration_cast<std::chrono::system_clock::duration>(
      std::chrono::duration<double>(config.shutdown_grace_seconds));
  server->Shutdown(std::chrono::system_clock::now() + grace);
  server->Wait();
  instance->Shutdown();
  {
    std::unique_lock lock(ready_mutex);
    ready_instance = nullptr;
  }
  const IngestCounters counters = instance->Statistics().ingest;
  spdlog::info("stopped cleanly: {} scans committed by this process, {} duplicates",
               counters.committed, counters.duplicates);
  signal_thread.join();
  return 0;
}

}  // namespace
}  // namespace gpmap::server

int main(int argc, char** argv) { return gpmap::server::Run(argc, argv); }
