// What the service benchmarks of tests/bench share: gpmapd's MapService on a fresh data
// directory in this process, listening on 127.0.0.1:0; a robot's stream of scans through the
// client library; percentiles of latencies. Header-only.
//
// Thread-safety: a BenchmarkServer is built and destroyed by one thread; its service serves
// any; the free functions have no state.
#ifndef GPMAP_TESTS_BENCH_BENCHMARK_SERVER_H_
#define GPMAP_TESTS_BENCH_BENCHMARK_SERVER_H_

#include <grpcpp/grpcpp.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "gpmap_client.h"
#include "map_instance.h"
#include "map_service.h"

namespace gpmap::bench {

// A served map on a fresh data directory (named by `tag` and the pid), without periodic
// snapshots; `memory_budget` >= 0 replaces the map's default. Removed at destruction.
struct BenchmarkServer {
  explicit BenchmarkServer(const std::string& tag, std::int64_t memory_budget = -1) {
    directory = std::filesystem::temp_directory_path() /
                ("gpmap_benchmark_" + std::to_string(::getpid()) + "_" + tag);
    std::filesystem::remove_all(directory);
    server::MapInstanceOptions options;
    options.data_directory = directory.string();
    options.snapshot_interval_seconds = 0;
    options.snapshot_every_scans = 0;
    if (memory_budget >= 0) options.map.memory_budget = memory_budget;
    instance = std::move(*server::MapInstance::Open(options));
    service.Attach(instance.get());
    grpc::ServerBuilder builder;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
    builder.RegisterService(&service);
    grpc_server = builder.BuildAndStart();
  }
  // As gpmapd drains: new scans refused (open watches end), the server, then the map.
  ~BenchmarkServer() {
    instance->StopAccepting();
    grpc_server->Shutdown();
    instance->Shutdown();
    std::error_code ignored;
    std::filesystem::remove_all(directory, ignored);
  }
  std::string address() const { return "127.0.0.1:" + std::to_string(port); }

  std::filesystem::path directory;
  std::unique_ptr<server::MapInstance> instance;
  server::MapService service;
  int port = 0;
  std::unique_ptr<grpc::Server> grpc_server;
};

struct StreamResult {
  double seconds = 0.0;
  int reconnects = 0;
};

// Streams `scans` (one source) through a ScanStreamWriter until every one is acknowledged.
inline StreamResult StreamScans(client::MapClient& client,
                                const std::vector<v1::LaserScan>& scans) {
  const auto start = std::chrono::steady_clock::now();
  auto stream = client.OpenScanStream();
  for (const auto& scan : scans) {
    if (absl::Status status = stream->Write(scan); !status.ok()) {
      std::fprintf(stderr, "write failed: %s\n", std::string(status.message()).c_str());
      break;
    }
  }
  if (absl::Status status = stream->Finish(); !status.ok()) {
    std::fprintf(stderr, "stream failed: %s\n", std::string(status.message()).c_str());
  }
  return {std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(),
          stream->reconnects()};
}

// The q-quantile (q in [0, 1]) of `values`; 0 for none.
inline double Percentile(std::vector<double> values, double q) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  return values[std::min(values.size() - 1, static_cast<size_t>(q * values.size()))];
}

}  // namespace gpmap::bench

#endif  // GPMAP_TESTS_BENCH_BENCHMARK_SERVER_H_
