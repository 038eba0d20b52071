#include "metrics.h"

#include <prometheus/collectable.h>
#include <prometheus/counter.h>
#include <prometheus/exposer.h>
#include <prometheus/family.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>
#include <prometheus/text_serializer.h>

#include <chrono>
#include <exception>
#include <mutex>
#include <vector>

namespace gpmap::server {
namespace {

const char* CodeName(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK:
      return "OK";
    case grpc::StatusCode::CANCELLED:
      return "CANCELLED";
    case grpc::StatusCode::UNKNOWN:
      return "UNKNOWN";
    case grpc::StatusCode::INVALID_ARGUMENT:
      return "INVALID_ARGUMENT";
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return "DEADLINE_EXCEEDED";
    case grpc::StatusCode::NOT_FOUND:
      return "NOT_FOUND";
    case grpc::StatusCode::ALREADY_EXISTS:
      return "ALREADY_EXISTS";
    case grpc::StatusCode::PERMISSION_DENIED:
      return "PERMISSION_DENIED";
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return "RESOURCE_EXHAUSTED";
    case grpc::StatusCode::FAILED_PRECONDITION:
      return "FAILED_PRECONDITION";
    case grpc::StatusCode::ABORTED:
      return "ABORTED";
    case grpc::StatusCode::OUT_OF_RANGE:
      return "OUT_OF_RANGE";
    case grpc::StatusCode::UNIMPLEMENTED:
      return "UNIMPLEMENTED";
    case grpc::StatusCode::INTERNAL:
      return "INTERNAL";
    case grpc::StatusCode::UNAVAILABLE:
      return "UNAVAILABLE";
    case grpc::StatusCode::DATA_LOSS:
      return "DATA_LOSS";
    case grpc::StatusCode::UNAUTHENTICATED:
      return "UNAUTHENTICATED";
    default:
      return "UNKNOWN";
  }
}

// "/gpmap.v1.MapService/QueryPoints" -> "gpmap.v1.MapService/QueryPoints"
std::string MethodLabel(const std::string& method) {
  return !method.empty() && method[0] == '/' ? method.substr(1) : method;
}

class CallInterceptor final : public grpc::experimental::Interceptor {
 public:
  CallInterceptor(ServerMetrics* metrics, const char* method)
      : metrics_(metrics),
        method_(method ? method : ""),
        start_(std::chrono::steady_clock::now()) {}
  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(
            grpc::experimental::InterceptionHookPoints::PRE_SEND_STATUS)) {
      const double seconds =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
      metrics_->RecordCall(method_, methods->GetSendStatus().error_code(), seconds);
    }
    methods->Proceed();
  }

 private:
  ServerMetrics* metrics_;
  std::string method_;
  std::chrono::steady_clock::time_point start_;
};

class CallInterceptorFactory final : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  explicit CallInterceptorFactory(ServerMetrics* metrics) : metrics_(metrics) {}
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override {
    return new CallInterceptor(metrics_, info->method());
  }

 private:
  ServerMetrics* metrics_;
};

prometheus::MetricFamily Family(const char* name, const char* help, prometheus::MetricType type) {
  prometheus::MetricFamily family;
  family.name = name;
  family.help = help;
  family.type = type;
  return family;
}

void AddValue(prometheus::MetricFamily* family, double value,
              std::vector<prometheus::ClientMetric::Label> labels = {}) {
  prometheus::ClientMetric metric;
  metric.label = std::move(labels);
  if (family->type == prometheus::MetricType::Counter) {
    metric.counter.value = value;
  } else {
    metric.gauge.value = value;
  }
  family->metric.push_back(std::move(metric));
}

prometheus::MetricFamily Family(const char* name, const char* help, prometheus::MetricType type,
                                double value) {
  prometheus::MetricFamily family = Family(name, help, type);
  AddValue(&family, value);
  return family;
}

// One family with a series per map (label map="NAME"), the value read by `value`.
template <typename Read>
prometheus::MetricFamily PerMap(const char* name, const char* help, prometheus::MetricType type,
                                const DaemonStatistics& daemon, Read value) {
  prometheus::MetricFamily family = Family(name, help, type);
  for (const auto& [map, statistics] : daemon.maps)
    AddValue(&family, static_cast<double>(value(statistics)), {{"map", map}});
  return family;
}

}  // namespace

// Every map's counters, read at scrape time from the instances.
class ServerMetrics::StatisticsCollector final : public prometheus::Collectable {
 public:
  explicit StatisticsCollector(std::function<std::optional<DaemonStatistics>()> statistics)
      : statistics_(std::move(statistics)) {}
  std::vector<prometheus::MetricFamily> Collect() const override {
    using prometheus::MetricType;
    const std::optional<DaemonStatistics> daemon = statistics_();
    std::vector<prometheus::MetricFamily> families;
    families.push_back(Family("gpmap_ready", "1 once the maps are recovered and served",
                              MetricType::Gauge, daemon.has_value() ? 1.0 : 0.0));
    if (!daemon) return families;
    const DaemonStatistics& d = *daemon;
    const auto counter = MetricType::Counter;
    const auto gauge = MetricType::Gauge;
    using S = InstanceStatistics;
    families.push_back(Family("gpmap_maps", "Maps served", gauge, d.maps.size()));
    families.push_back(Family("gpmap_active_scan_streams", "PushScans streams open now", gauge,
                              static_cast<double>(d.active_streams)));
    families.push_back(Family("gpmap_resident_memory_bytes", "Resident memory of the process",
                              gauge, static_cast<double>(d.resident_memory_bytes)));
    families.push_back(PerMap("gpmap_scans_ingested_total", "Scans inserted into the map", counter,
                              d, [](const S& s) { return s.map.scans; }));
    families.push_back(PerMap("gpmap_scans_duplicate_total",
                              "Re-sent scans recognised and not inserted again", counter, d,
                              [](const S& s) { return s.ingest.duplicates; }));
    families.push_back(PerMap("gpmap_beams_ingested_total", "Laser beams used", counter, d,
                              [](const S& s) { return s.map.beams_used; }));
    families.push_back(PerMap("gpmap_invalid_readings_total",
                              "Readings that were NaN, infinite or too short", counter, d,
                              [](const S& s) { return s.map.invalid_readings; }));
    families.push_back(PerMap("gpmap_candidates_total", "Observations offered to submaps", counter,
                              d, [](const S& s) { return s.map.candidates; }));
    families.push_back(PerMap("gpmap_observations_kept", "Observations kept by active sampling",
                              gauge, d, [](const S& s) { return s.map.observations; }));
    families.push_back(PerMap("gpmap_refused_full_total",
                              "Candidates refused by full submaps at the deepest level", counter, d,
                              [](const S& s) { return s.map.refused_full; }));
    families.push_back(PerMap("gpmap_submaps", "Submaps (quadtree leaves)", gauge, d,
                              [](const S& s) { return s.map.submaps; }));
    families.push_back(PerMap("gpmap_held_out_records",
                              "Predictions of scans made before inserting them (kept)", gauge, d,
                              [](const S& s) { return s.map.held_out_records; }));
    families.push_back(PerMap("gpmap_held_out_log_loss",
                              "Their weighted mean negative log probability under alpha, beta",
                              gauge, d, [](const S& s) { return s.map.held_out_log_loss; }));
    families.push_back(PerMap("gpmap_resident_factors",
                              "Submaps whose Cholesky factor is in memory (map.memory_budget)",
                              gauge, d, [](const S& s) { return s.map.resident_factors; }));
    families.push_back(PerMap("gpmap_resident_factor_bytes", "Bytes of those factors", gauge, d,
                              [](const S& s) { return s.map.resident_factor_bytes; }));
    families.push_back(PerMap("gpmap_factor_evictions_total",
                              "Factors released to stay within the memory budget", counter, d,
                              [](const S& s) { return s.map.factor_evictions; }));
    families.push_back(PerMap("gpmap_factor_rebuilds_total",
                              "Released factors rebuilt because their submap was used", counter, d,
                              [](const S& s) { return s.map.factor_rebuilds; }));
    families.push_back(PerMap("gpmap_evidence_bytes", "Bytes of the evidence layer's cells", gauge,
                              d, [](const S& s) { return s.map.evidence_bytes; }));
    families.push_back(PerMap("gpmap_evidence_refused_points",
                              "Scan points that reached squares beyond map.evidence.max_bytes",
                              gauge, d, [](const S& s) { return s.map.evidence_refused_points; }));
    families.push_back(PerMap("gpmap_ingest_queue_depth", "Scans waiting to be committed", gauge, d,
                              [](const S& s) { return s.queue_depth; }));
    families.push_back(PerMap("gpmap_ingest_queue_capacity", "Capacity of the ingest queue", gauge,
                              d, [](const S& s) { return s.queue_capacity; }));
    families.push_back(PerMap("gpmap_ingest_beams_per_second",
                              "Beams ingested per second over the last minute", gauge, d,
                              [](const S& s) { return s.beams_per_second; }));
    families.push_back(PerMap("gpmap_store_failures_total",
                              "Batches the scan store could not commit", counter, d,
                              [](const S& s) { return s.ingest.store_failures; }));
    families.push_back(PerMap("gpmap_quarantined_scans",
                              "Stored scans the map could not take (skipped)", gauge, d,
                              [](const S& s) { return s.quarantined_scans; }));
    families.push_back(PerMap("gpmap_map_insert_failures_total",
                              "Committed scans this process could not insert (quarantined)",
                              counter, d, [](const S& s) { return s.ingest.map_failures; }));
    families.push_back(PerMap("gpmap_training_runs_total", "Training runs started", counter, d,
                              [](const S& s) { return s.trainings_started; }));
    families.push_back(PerMap("gpmap_training_runs_succeeded_total", "Training runs that succeeded",
                              counter, d, [](const S& s) { return s.trainings_succeeded; }));
    families.push_back(PerMap("gpmap_snapshots_total", "Snapshots written", counter, d,
                              [](const S& s) { return s.snapshots_written; }));
    families.push_back(PerMap("gpmap_snapshot_seconds_total", "Time spent writing snapshots",
                              counter, d, [](const S& s) { return s.snapshot_seconds_total; }));
    families.push_back(PerMap("gpmap_last_snapshot_timestamp_seconds",
                              "Unix time of the last snapshot (0: none)", gauge, d,
                              [](const S& s) { return s.last_snapshot_unix_seconds; }));
    families.push_back(PerMap("gpmap_recovered_scans", "Scans replayed from the store at start",
                              gauge, d, [](const S& s) { return s.recovered_scans; }));
    return families;
  }

 private:
  std::function<std::optional<DaemonStatistics>()> statistics_;
};

ServerMetrics::ServerMetrics(std::function<std::optional<DaemonStatistics>()> statistics)
    : registry_(std::make_shared<prometheus::Registry>()),
      collector_(std::make_shared<StatisticsCollector>(std::move(statistics))) {
  handled_ = &prometheus::BuildCounter()
                  .Name("gpmap_grpc_server_handled_total")
                  .Help("gRPC calls finished, by method and status code")
                  .Register(*registry_);
  handling_seconds_ = &prometheus::BuildHistogram()
                           .Name("gpmap_grpc_server_handling_seconds")
                           .Help("gRPC call durations, by method")
                           .Register(*registry_);
}

ServerMetrics::~ServerMetrics() = default;

absl::Status ServerMetrics::Expose(const std::string& address, int threads,
                                   double read_timeout_seconds) {
  // civetweb's options: request_timeout_ms bounds every network read and write.
  std::vector<std::string> options = {
      "listening_ports",    address,
      "num_threads",        std::to_string(threads),
      "request_timeout_ms", std::to_string(static_cast<long>(read_timeout_seconds * 1000.0)),
      "enable_keep_alive",  "no"};
  try {
    exposer_ = std::make_unique<prometheus::Exposer>(std::move(options));
  } catch (const std::exception& error) {
    return absl::UnavailableError("cannot serve metrics on " + address + ": " + error.what());
  }
  exposer_->RegisterCollectable(registry_);
  exposer_->RegisterCollectable(collector_);
  return absl::OkStatus();
}

int ServerMetrics::port() const {
  if (!exposer_) return 0;
  const std::vector<int> ports = exposer_->GetListeningPorts();
  return ports.empty() ? 0 : ports.front();
}

std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>
ServerMetrics::InterceptorFactory() {
  return std::make_unique<CallInterceptorFactory>(this);
}

void ServerMetrics::RecordCall(const std::string& method, grpc::StatusCode code, double seconds) {
  const std::string label = MethodLabel(method);
  handled_->Add({{"grpc_method", label}, {"grpc_code", CodeName(code)}}).Increment();
  static const prometheus::Histogram::BucketBoundaries kBuckets = {
      0.0001, 0.0003, 0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0};
  handling_seconds_->Add({{"grpc_method", label}}, kBuckets).Observe(seconds);
}

std::string ServerMetrics::Render() const {
  std::vector<prometheus::MetricFamily> families = registry_->Collect();
  for (prometheus::MetricFamily& family : collector_->Collect())
    families.push_back(std::move(family));
  return prometheus::TextSerializer().Serialize(families);
}

}  // namespace gpmap::server
