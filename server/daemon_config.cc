#include "daemon_config.h"

#include <spdlog/common.h>

#include "gpmap/io/durable_file.h"
#include "gpmap/io/yaml_section.h"
#include "gpmap/map/map_config.h"

namespace gpmap::server {

DaemonConfig::DaemonConfig() { instance.data_directory = "gpmap-data"; }

bool IsLoopbackAddress(const std::string& listen) {
  if (listen.starts_with("unix:") || listen.starts_with("unix-abstract:")) return true;
  std::string host = listen;
  if (host.starts_with("ipv4:")) host = host.substr(5);
  if (host.starts_with("ipv6:")) host = host.substr(5);
  if (host.starts_with("[")) {
    const size_t close = host.find(']');
    host = close == std::string::npos ? host : host.substr(1, close - 1);
  } else if (const size_t colon = host.rfind(':'); colon != std::string::npos) {
    host = host.substr(0, colon);
  }
  return host == "localhost" || host == "::1" || host.starts_with("127.");
}

absl::Status DaemonConfig::Validate() const {
  if (listen.empty()) return absl::InvalidArgumentError("server.listen must be host:port");
  if (!IsLoopbackAddress(listen) && !insecure && (!tls.enabled() || tokens_file.empty())) {
    return absl::InvalidArgumentError(
        "server.listen " + listen +
        " is not a loopback address: gpmapd listens beyond loopback only "
        "with TLS (tls.cert_file, tls.key_file) and tokens (auth.tokens_file), or with "
        "server.insecure: true");
  }
  if (tls.cert_file.empty() != tls.key_file.empty()) {
    return absl::InvalidArgumentError("tls.cert_file and tls.key_file go together");
  }
  if (!tls.client_ca_file.empty() && !tls.enabled()) {
    return absl::InvalidArgumentError("tls.client_ca_file needs tls.cert_file and tls.key_file");
  }
  if (metrics_threads < 1) return absl::InvalidArgumentError("server.metrics_threads must be >= 1");
  if (!(metrics_read_timeout_seconds > 0.0)) {
    return absl::InvalidArgumentError("server.metrics_read_timeout_seconds must be > 0");
  }
  if (max_threads < 4) return absl::InvalidArgumentError("server.max_threads must be >= 4");
  if (max_message_bytes < 1024)
    return absl::InvalidArgumentError("server.max_message_bytes must be >= 1024");
  if (!(keepalive_seconds >= 1.0) || !(keepalive_timeout_seconds >= 1.0)) {
    return absl::InvalidArgumentError(
        "server.keepalive_seconds and keepalive_timeout_seconds must be >= 1");
  }
  if (!(connection_idle_seconds >= 1.0)) {
    return absl::InvalidArgumentError("server.connection_idle_seconds must be >= 1");
  }
  if (service.max_streams < 1) return absl::InvalidArgumentError("server.max_streams must be >= 1");
  if (!(service.stream_idle_seconds >= 0.0)) {
    return absl::InvalidArgumentError("server.stream_idle_seconds must be >= 0");
  }
  if (spdlog::level::from_str(log_level) == spdlog::level::off && log_level != "off") {
    return absl::InvalidArgumentError(
        "server.log_level: expected trace, debug, info, warn, error, "
        "critical or off, got " +
        log_level);
  }
  if (!(shutdown_grace_seconds >= 0.0)) {
    return absl::InvalidArgumentError("server.shutdown_grace_seconds must be >= 0");
  }
  if (service.max_query_points < 1)
    return absl::InvalidArgumentError("server.max_query_points must be >= 1");
  if (service.max_grid_cells < 1)
    return absl::InvalidArgumentError("server.max_grid_cells must be >= 1");
  if (service.max_path_samples < 1)
    return absl::InvalidArgumentError("server.max_path_samples must be >= 1");
  if (service.grid_chunk_cells < 1)
    return absl::InvalidArgumentError("server.grid_chunk_cells must be >= 1");
  if (service.max_watches < 0) return absl::InvalidArgumentError("server.max_watches must be >= 0");
  if (service.max_maps < 1) return absl::InvalidArgumentError("server.max_maps must be >= 1");
  // Watched cells are numbered by 32-bit indices (MapUpdate.cell_indices).
  if (service.max_watch_cells < 1 || service.max_watch_cells > 4'000'000'000LL) {
    return absl::InvalidArgumentError("server.max_watch_cells must be in [1, 4000000000]");
  }
  if (!(service.queue_wait_seconds >= 0.0)) {
    return absl::InvalidArgumentError("server.queue_wait_seconds must be >= 0");
  }
  return instance.Validate();
}

namespace {

absl::Status ReadServer(const YAML::Node& node, DaemonConfig& config) {
  if (!node.IsMap()) return absl::InvalidArgumentError("server: must be a mapping");
  YamlSection server(node, "server.");
  GPMAP_RETURN_IF_ERROR(server.Read("listen", &config.listen));
  GPMAP_RETURN_IF_ERROR(server.Read("data_dir", &config.instance.data_directory));
  GPMAP_RETURN_IF_ERROR(server.Read("metrics_listen", &config.metrics_listen));
  GPMAP_RETURN_IF_ERROR(server.Read("log_level", &config.log_level));
  GPMAP_RETURN_IF_ERROR(server.Read("shutdown_grace_seconds", &config.shutdown_grace_seconds));
  GPMAP_RETURN_IF_ERROR(server.Read("max_query_points", &config.service.max_query_points));
  GPMAP_RETURN_IF_ERROR(server.Read("max_grid_cells", &config.service.max_grid_cells));
  GPMAP_RETURN_IF_ERROR(server.Read("max_path_samples", &config.service.max_path_samples));
  GPMAP_RETURN_IF_ERROR(server.Read("grid_chunk_cells", &config.service.grid_chunk_cells));
  GPMAP_RETURN_IF_ERROR(server.Read("max_watches", &config.service.max_watches));
  GPMAP_RETURN_IF_ERROR(server.Read("max_maps", &config.service.max_maps));
  GPMAP_RETURN_IF_ERROR(server.Read("max_watch_cells", &config.service.max_watch_cells));
  GPMAP_RETURN_IF_ERROR(server.Read("queue_wait_seconds", &config.service.queue_wait_seconds));
  GPMAP_RETURN_IF_ERROR(
      server.Read("ingest_queue_capacity", &config.instance.ingest.queue_capacity));
  GPMAP_RETURN_IF_ERROR(server.Read("ingest_max_batch", &config.instance.ingest.max_batch));
  GPMAP_RETURN_IF_ERROR(
      server.Read("snapshot_interval_seconds", &config.instance.snapshot_interval_seconds));
  GPMAP_RETURN_IF_ERROR(server.Read("snapshot_every_scans", &config.instance.snapshot_every_scans));
  GPMAP_RETURN_IF_ERROR(server.Read("snapshots_kept", &config.instance.snapshots_kept));
  GPMAP_RETURN_IF_ERROR(server.Read("insecure", &config.insecure));
  GPMAP_RETURN_IF_ERROR(server.Read("max_streams", &config.service.max_streams));
  GPMAP_RETURN_IF_ERROR(server.Read("stream_idle_seconds", &config.service.stream_idle_seconds));
  GPMAP_RETURN_IF_ERROR(server.Read("max_training_sample", &config.service.max_training_sample));
  GPMAP_RETURN_IF_ERROR(
      server.Read("max_training_evaluations", &config.service.max_training_evaluations));
  GPMAP_RETURN_IF_ERROR(server.Read("max_threads", &config.max_threads));
  GPMAP_RETURN_IF_ERROR(server.Read("max_message_bytes", &config.max_message_bytes));
  GPMAP_RETURN_IF_ERROR(server.Read("keepalive_seconds", &config.keepalive_seconds));
  GPMAP_RETURN_IF_ERROR(
      server.Read("keepalive_timeout_seconds", &config.keepalive_timeout_seconds));
  GPMAP_RETURN_IF_ERROR(server.Read("connection_idle_seconds", &config.connection_idle_seconds));
  GPMAP_RETURN_IF_ERROR(server.Read("metrics_threads", &config.metrics_threads));
  GPMAP_RETURN_IF_ERROR(
      server.Read("metrics_read_timeout_seconds", &config.metrics_read_timeout_seconds));
  GPMAP_RETURN_IF_ERROR(server.CheckUnknown());
  return absl::OkStatus();
}

absl::Status ReadTls(const YAML::Node& node, DaemonConfig& config) {
  if (!node.IsMap()) return absl::InvalidArgumentError("tls: must be a mapping");
  YamlSection tls(node, "tls.");
  GPMAP_RETURN_IF_ERROR(tls.Read("cert_file", &config.tls.cert_file));
  GPMAP_RETURN_IF_ERROR(tls.Read("key_file", &config.tls.key_file));
  GPMAP_RETURN_IF_ERROR(tls.Read("client_ca_file", &config.tls.client_ca_file));
  GPMAP_RETURN_IF_ERROR(tls.CheckUnknown());
  return absl::OkStatus();
}

absl::Status ReadAuth(const YAML::Node& node, DaemonConfig& config) {
  if (!node.IsMap()) return absl::InvalidArgumentError("auth: must be a mapping");
  YamlSection auth(node, "auth.");
  GPMAP_RETURN_IF_ERROR(auth.Read("tokens_file", &config.tokens_file));
  GPMAP_RETURN_IF_ERROR(auth.CheckUnknown());
  return absl::OkStatus();
}

absl::Status ReadTraining(const YAML::Node& node, DaemonConfig& config) {
  if (!node.IsMap()) return absl::InvalidArgumentError("training: must be a mapping");
  YamlSection training(node, "training.");
  TrainingOptions& options = config.instance.training;
  std::string optimizer = OptimizerAlgorithmName(options.optimizer.algorithm);
  GPMAP_RETURN_IF_ERROR(training.Read("sample_size", &options.sample_size));
  GPMAP_RETURN_IF_ERROR(training.Read("max_per_submap", &options.max_per_submap));
  GPMAP_RETURN_IF_ERROR(training.Read("optimizer", &optimizer));
  GPMAP_RETURN_IF_ERROR(training.Read("max_evaluations", &options.optimizer.max_evaluations));
  GPMAP_RETURN_IF_ERROR(training.Read("learn_kernel", &options.learn_kernel));
  GPMAP_RETURN_IF_ERROR(training.Read("learn_calibration", &options.learn_calibration));
  GPMAP_RETURN_IF_ERROR(training.Read("learn_noise", &options.learn_noise));
  GPMAP_RETURN_IF_ERROR(training.Read("learn_classes", &options.learn_classes));
  GPMAP_RETURN_IF_ERROR(training.Read("class_sample", &options.class_sample));
  GPMAP_RETURN_IF_ERROR(training.Read("learn_length_scales", &options.learn_length_scales));
  GPMAP_RETURN_IF_ERROR(training.Read("max_alpha", &options.max_alpha));
  GPMAP_RETURN_IF_ERROR(training.Read("min_noise_variance", &options.min_noise_variance));
  GPMAP_RETURN_IF_ERROR(training.Read("log_range", &options.log_range));
  SelfTrainingOptions& self = config.instance.self_training;
  GPMAP_RETURN_IF_ERROR(training.Read("self_training", &self.enabled));
  GPMAP_RETURN_IF_ERROR(training.Read("first_observations", &self.first_observations));
  GPMAP_RETURN_IF_ERROR(training.Read("growth", &self.growth));
  GPMAP_RETURN_IF_ERROR(training.CheckUnknown());
  absl::StatusOr<OptimizerAlgorithm> algorithm = ParseOptimizerAlgorithm(optimizer);
  if (!algorithm.ok()) {
    return absl::InvalidArgumentError("training.optimizer: " +
                                      std::string(algorithm.status().message()));
  }
  options.optimizer.algorithm = *algorithm;
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<DaemonConfig> ParseDaemonConfig(std::string_view yaml, const DaemonConfig& base) {
  YAML::Node root;
  try {
    root = YAML::Load(std::string(yaml));
  } catch (const YAML::Exception& error) {
    return absl::InvalidArgumentError(std::string("malformed YAML: ") + error.what());
  }
  DaemonConfig config = base;
  if (root && !root.IsNull()) {
    if (!root.IsMap()) return absl::InvalidArgumentError("config must be a YAML mapping");
    YamlSection top(root, "");
    top.Child("map");  // parsed below
    if (const YAML::Node node = top.Child("server"))
      GPMAP_RETURN_IF_ERROR(ReadServer(node, config));
    if (const YAML::Node node = top.Child("tls")) GPMAP_RETURN_IF_ERROR(ReadTls(node, config));
    if (const YAML::Node node = top.Child("auth")) GPMAP_RETURN_IF_ERROR(ReadAuth(node, config));
    if (const YAML::Node node = top.Child("training"))
      GPMAP_RETURN_IF_ERROR(ReadTraining(node, config));
    GPMAP_RETURN_IF_ERROR(top.CheckUnknown());
    absl::StatusOr<OccupancyMapOptions> map = ParseMapConfig(yaml, config.instance.map);
    if (!map.ok()) return map.status();
    config.instance.map = *map;
  }
  if (absl::Status status = config.Validate(); !status.ok()) return status;
  return config;
}

absl::StatusOr<DaemonConfig> LoadDaemonConfig(const std::string& path, const DaemonConfig& base) {
  absl::StatusOr<std::string> text = ReadWholeFile(path);
  if (!text.ok()) return absl::NotFoundError("cannot read config " + path);
  absl::StatusOr<DaemonConfig> config = ParseDaemonConfig(*text, base);
  if (!config.ok())
    return absl::InvalidArgumentError(path + ": " + std::string(config.status().message()));
  return config;
}

namespace {

std::string Number(double value) { return ReferenceNumber(value); }

// The server:, tls: and auth: sections of the reference, with the defaults.
void AppendServerReference(const DaemonConfig& d, std::string& out) {
  const auto number = Number;
  AppendReferenceLine(&out, "server:", "");
  AppendReferenceLine(&out, "  listen: " + d.listen, "gRPC host:port; port 0 picks a free one");
  AppendReferenceLine(&out, "  data_dir: " + d.instance.data_directory,
                      "scans.sqlite + snapshots/ (created if missing)");
  AppendReferenceLine(&out, "  metrics_listen: " + d.metrics_listen,
                      "Prometheus /metrics host:port; \"\" for none");
  AppendReferenceLine(&out, "  log_level: " + d.log_level,
                      "trace debug info warn error critical off");
  AppendReferenceLine(&out, "  shutdown_grace_seconds: " + number(d.shutdown_grace_seconds),
                      "SIGTERM: in-flight calls get this long");
  AppendReferenceLine(&out, "  max_query_points: " + std::to_string(d.service.max_query_points),
                      "per QueryPoints call");
  AppendReferenceLine(&out, "  max_grid_cells: " + std::to_string(d.service.max_grid_cells),
                      "per QueryGrid call");
  AppendReferenceLine(&out, "  max_path_samples: " + std::to_string(d.service.max_path_samples),
                      "per QueryPaths call: samples (cells crossed: 1/100 of it)");
  AppendReferenceLine(&out, "  grid_chunk_cells: " + std::to_string(d.service.grid_chunk_cells),
                      "cells per streamed grid chunk or map update");
  AppendReferenceLine(&out, "  max_watches: " + std::to_string(d.service.max_watches),
                      "WatchMap calls at once (0: none)");
  AppendReferenceLine(&out, "  max_watch_cells: " + std::to_string(d.service.max_watch_cells),
                      "per WatchMap call (24 bytes each while it lasts)");
  AppendReferenceLine(&out, "  max_maps: " + std::to_string(d.service.max_maps),
                      "maps served, the default one included (CreateMap beyond: refused)");
  AppendReferenceLine(&out, "  queue_wait_seconds: " + number(d.service.queue_wait_seconds),
                      "wait for queue room, then RESOURCE_EXHAUSTED");
  AppendReferenceLine(
      &out, "  ingest_queue_capacity: " + std::to_string(d.instance.ingest.queue_capacity),
      "scans queued before commit, at most");
  AppendReferenceLine(&out, "  ingest_max_batch: " + std::to_string(d.instance.ingest.max_batch),
                      "scans per store transaction");
  AppendReferenceLine(
      &out, "  snapshot_interval_seconds: " + number(d.instance.snapshot_interval_seconds),
      "0: not by time");
  AppendReferenceLine(&out,
                      "  snapshot_every_scans: " + std::to_string(d.instance.snapshot_every_scans),
                      "0: not by count");
  AppendReferenceLine(&out, "  snapshots_kept: " + std::to_string(d.instance.snapshots_kept));
  AppendReferenceLine(&out, "  insecure: false",
                      "true: may listen beyond loopback without TLS + tokens");
  AppendReferenceLine(&out, "  max_streams: " + std::to_string(d.service.max_streams),
                      "PushScans streams at once; more: RESOURCE_EXHAUSTED");
  AppendReferenceLine(&out, "  stream_idle_seconds: " + number(d.service.stream_idle_seconds),
                      "a stream silent this long is cancelled; 0: never");
  AppendReferenceLine(&out,
                      "  max_training_sample: " + std::to_string(d.service.max_training_sample),
                      "StartTraining.sample_size, at most");
  AppendReferenceLine(
      &out, "  max_training_evaluations: " + std::to_string(d.service.max_training_evaluations),
      "StartTraining.max_evaluations, at most");
  AppendReferenceLine(&out, "  max_threads: " + std::to_string(d.max_threads),
                      "gRPC server threads (resource quota)");
  AppendReferenceLine(&out, "  max_message_bytes: " + std::to_string(d.max_message_bytes),
                      "largest request");
  AppendReferenceLine(&out, "  keepalive_seconds: " + number(d.keepalive_seconds),
                      "pings to idle clients");
  AppendReferenceLine(&out, "  keepalive_timeout_seconds: " + number(d.keepalive_timeout_seconds),
                      "unanswered ping: connection closed");
  AppendReferenceLine(&out, "  connection_idle_seconds: " + number(d.connection_idle_seconds),
                      "a connection without calls is closed");
  AppendReferenceLine(&out, "  metrics_threads: " + std::to_string(d.metrics_threads),
                      "HTTP workers of /metrics");
  AppendReferenceLine(&out,
                      "  metrics_read_timeout_seconds: " + number(d.metrics_read_timeout_seconds),
                      "a silent scraper is dropped");
  AppendReferenceLine(
      &out, "tls:", "PEM files; with cert_file and key_file the gRPC port speaks TLS only");
  AppendReferenceLine(&out, "  cert_file: \"\"");
  AppendReferenceLine(&out, "  key_file: \"\"");
  AppendReferenceLine(&out, "  client_ca_file: \"\"",
                      "set: clients need a certificate it signed (mutual TLS)");
  AppendReferenceLine(&out, "auth:");
  AppendReferenceLine(&out, "  tokens_file: \"\"",
                      "lines \"ROLE TOKEN\", ROLE read/write/admin; re-read on SIGHUP");
}

// The training: section: the defaults of StartTraining.
void AppendTrainingReference(const TrainingOptions& t, const SelfTrainingOptions& self,
                             std::string& out) {
  const auto number = Number;
  AppendReferenceLine(&out, "training:", "self-training, and the defaults of gpmapctl train");
  AppendReferenceLine(&out, "  sample_size: " + std::to_string(t.sample_size));
  AppendReferenceLine(&out, "  max_per_submap: " + std::to_string(t.max_per_submap));
  AppendReferenceLine(&out,
                      std::string("  optimizer: ") + OptimizerAlgorithmName(t.optimizer.algorithm),
                      "one of " + EnumChoices<OptimizerAlgorithm>(kOptimizerAlgorithmNames));
  AppendReferenceLine(&out, "  max_evaluations: " + std::to_string(t.optimizer.max_evaluations));
  AppendReferenceLine(&out, "  learn_kernel: true", "summed marginal likelihood (eq 2.52)");
  AppendReferenceLine(&out, "  learn_calibration: true", "alpha, beta by LOO-CV (eq 2.39)");
  AppendReferenceLine(&out, "  learn_noise: true");
  AppendReferenceLine(&out, "  learn_classes: true",
                      "with map.classes: the class kernel by eq 2.80");
  AppendReferenceLine(&out, "  class_sample: " + std::to_string(t.class_sample));
  AppendReferenceLine(&out, "  learn_length_scales: true",
                      "with map.non_stationary: each tile's field by eq 2.67");
  AppendReferenceLine(&out, "  max_alpha: " + number(t.max_alpha));
  AppendReferenceLine(&out, "  min_noise_variance: " + number(t.min_noise_variance));
  AppendReferenceLine(&out, "  log_range: " + number(t.log_range),
                      "kernel parameters stay within +-log_range of their start");
  AppendReferenceLine(&out, std::string("  self_training: ") + (self.enabled ? "true" : "false"),
                      "the map trains itself: once the data allow, then as it grows");
  AppendReferenceLine(&out, "  first_observations: " + std::to_string(self.first_observations),
                      "self-training: first once this many usable observations are in");
  AppendReferenceLine(&out, "  growth: " + number(self.growth),
                      "self-training: again each time the scans grow by this factor");
}

}  // namespace

std::string DaemonConfigReference() {
  const DaemonConfig d;
  std::string out;
  AppendServerReference(d, out);
  AppendTrainingReference(d.instance.training, d.instance.self_training, out);
  AppendReferenceLine(&out,
                      "map:", "used for a new map; a recovered map keeps its snapshot's options");
  out += MapConfigReference("  ", d.instance.map);
  return out;
}

}  // namespace gpmap::server
