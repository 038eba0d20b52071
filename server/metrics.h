// ServerMetrics: gpmapd's Prometheus metrics, served as text on http://ADDRESS/metrics.
//
//   gpmap_grpc_server_handled_total{grpc_method,grpc_code}    calls finished, by status code
//   gpmap_grpc_server_handling_seconds{grpc_method}           histogram of call durations
//   gpmap_scans_ingested_total{map}, gpmap_beams_ingested_total{map}, ...
//     each map's counters, read from its MapInstance at each scrape, one series per map
//     (label map="NAME"; see metrics.cc for the full list)
//   gpmap_maps, gpmap_active_scan_streams, gpmap_resident_memory_bytes, gpmap_ready
//     the daemon's own
//
// gRPC calls are recorded by a server interceptor (InterceptorFactory()), so every method —
// MapService's, health and reflection — is counted without code in the handlers.
//
// Ownership: owns its registry and HTTP exposer; the statistics callback must stay valid for
// the object's life. Thread-safety: everything may be called from any thread.
#ifndef GPMAP_SERVER_METRICS_H_
#define GPMAP_SERVER_METRICS_H_

#include <grpcpp/support/server_interceptor.h>

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "map_instance.h"

namespace prometheus {
class Exposer;
class Registry;
class Counter;
class Histogram;
template <typename T>
class Family;
}  // namespace prometheus

namespace gpmap::server {

// What a scrape reads: every map's statistics, by name, and the daemon's own figures.
struct DaemonStatistics {
  std::vector<std::pair<std::string, InstanceStatistics>> maps;
  std::int64_t active_streams = 0;         // PushScans streams open, over every map
  std::int64_t resident_memory_bytes = 0;  // of the process
};

class ServerMetrics {
 public:
  // `statistics` is called at each scrape; nullopt while the maps are not yet recovered.
  explicit ServerMetrics(std::function<std::optional<DaemonStatistics>()> statistics);
  ~ServerMetrics();
  ServerMetrics(const ServerMetrics&) = delete;
  ServerMetrics& operator=(const ServerMetrics&) = delete;

  // Serves /metrics on host:port (port 0 picks one) with `threads` HTTP workers; a client that
  // sends nothing for `read_timeout_seconds` is dropped, so one slow client cannot hold the
  // scrapes. Errors: kUnavailable if it cannot bind.
  absl::Status Expose(const std::string& address, int threads = 4,
                      double read_timeout_seconds = 5.0);
  // The bound port, or 0 if not exposed.
  int port() const;

  std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface> InterceptorFactory();
  // Records one finished call; `method` is gRPC's full name, "/package.Service/Method".
  void RecordCall(const std::string& method, grpc::StatusCode code, double seconds);

  // The text exposition format, as /metrics answers it.
  std::string Render() const;

 private:
  class StatisticsCollector;

  std::shared_ptr<prometheus::Registry> registry_;
  std::shared_ptr<StatisticsCollector> collector_;
  prometheus::Family<prometheus::Counter>* handled_;
  prometheus::Family<prometheus::Histogram>* handling_seconds_;
  std::unique_ptr<prometheus::Exposer> exposer_;
};

}  // namespace gpmap::server

#endif  // GPMAP_SERVER_METRICS_H_
