// MapClient: the C++ client of gpmapd (gpmap.v1.MapService over gRPC): every call with a
// deadline, idempotent calls retried with exponential backoff while the server is unavailable
// (starting, restarting, draining) or its ingest queue is full, grids assembled from their
// chunks, and ScanStreamWriter, a robot's scan stream that survives reconnects.
//
// Idempotent and therefore retried: PushScan (scans are keyed by (source_id, seq)), every
// query, GetTraining, Get/SetHyperparameters, GetStats, Snapshot, Health. Not retried:
// StartTraining and Reset (a retry could run them twice).
//
// Errors are the server's status (absl codes equal gRPC's); a server that cannot be reached
// gives kUnavailable or kDeadlineExceeded after the last attempt.
//
// Ownership: a MapClient owns its channel. Thread-safety: MapClient's methods may be called
// from any thread at once. A ScanStreamWriter is used from one thread (its own threads talk to
// the server).
#ifndef GPMAP_CLIENT_GPMAP_CLIENT_H_
#define GPMAP_CLIENT_GPMAP_CLIENT_H_

#include <grpcpp/grpcpp.h>

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gpmap/v1/map_service.grpc.pb.h"

namespace gpmap::client {

struct ClientOptions {
  double deadline_seconds = 30.0;  // per attempt of a unary call (and per grid stream)
  int max_attempts = 6;            // for idempotent calls, >= 1
  double initial_backoff_seconds = 0.1;
  double max_backoff_seconds = 5.0;
  // Channel credentials for MapClient(address, ...): null is plaintext; ChannelCredentialsFor()
  // makes TLS ones from PEM files.
  std::shared_ptr<grpc::ChannelCredentials> credentials = nullptr;
  // Sent as "authorization: Bearer TOKEN" with every call (streams too) when not empty.
  std::string token = "";
};

// PEM files of a TLS connection: the CA that signed the server's certificate, and for mutual
// TLS the client's certificate and key.
struct TlsFiles {
  std::string ca_file;
  std::string cert_file;  // with key_file, or neither
  std::string key_file;
};
// Errors: kInvalidArgument naming a file that cannot be read or a cert without its key.
absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> ChannelCredentialsFor(
    const TlsFiles& files);
// A token file's token: its first line that is neither blank nor a '#' comment, trimmed.
// Errors: kNotFound if it cannot be read, kInvalidArgument if it holds no token.
absl::StatusOr<std::string> ReadTokenFile(const std::string& path);

// A grid assembled from QueryGrid's chunks; cell (x, y) is at index y * width + x, y upwards.
struct Grid {
  v1::GridSpec spec;
  std::vector<float> probability;
  std::vector<float> mean;                  // if asked for
  std::vector<float> variance;              // if asked for
  std::vector<v1::OccupancyClass> classes;  // if asked for
};

struct ScanStreamOptions {
  // Scans written but not yet acknowledged, at most; Write() blocks beyond (flow control).
  int max_unacknowledged = 512;
  // A stream that fails (server restart, drain, full queue) is reopened after a backoff and
  // every unacknowledged scan is sent again; the server recognises those it already has.
  double initial_backoff_seconds = 0.1;
  double max_backoff_seconds = 5.0;
  // Give up with kUnavailable after this long without any acknowledgement while reconnecting.
  double give_up_seconds = 60.0;
};

class ScanStreamWriter;

class MapClient {
 public:
  // The channel connects lazily; Health() tells whether the server is there.
  MapClient(const std::string& address, ClientOptions options = {});
  // For tests and in-process use.
  MapClient(std::shared_ptr<grpc::Channel> channel, ClientOptions options = {});
  ~MapClient();

  // True if grpc.health.v1 says SERVING for `service` ("" = the whole server).
  absl::StatusOr<bool> Health(const std::string& service = "");
  absl::StatusOr<v1::PushScanResponse> PushScan(const v1::LaserScan& scan);
  absl::StatusOr<v1::QueryPointsResponse> QueryPoints(const v1::QueryPointsRequest& request);
  absl::StatusOr<v1::QueryPathsResponse> QueryPaths(const v1::QueryPathsRequest& request);
  absl::StatusOr<v1::QueryFrontiersResponse> QueryFrontiers(
      const v1::QueryFrontiersRequest& request);
  absl::StatusOr<Grid> QueryGrid(const v1::QueryGridRequest& request);
  absl::StatusOr<v1::GetBoundsResponse> GetBounds();
  absl::StatusOr<v1::ListSubmapsResponse> ListSubmaps();
  absl::StatusOr<v1::TrainingStatus> StartTraining(const v1::StartTrainingRequest& request);
  absl::StatusOr<v1::TrainingStatus> GetTraining(std::uint64_t training_id,
                                                 double wait_seconds = 0.0);
  // Polls until the run is no longer RUNNING or `timeout_seconds` passed (kDeadlineExceeded);
  // `progress` sees each status. The final status may be FAILED: check its state.
  absl::StatusOr<v1::TrainingStatus> WaitForTraining(
      std::uint64_t training_id, double timeout_seconds,
      const std::function<void(const v1::TrainingStatus&)>& progress = nullptr);
  absl::StatusOr<v1::Hyperparameters> GetHyperparameters();
  absl::StatusOr<v1::Hyperparameters> SetHyperparameters(
      const v1::Hyperparameters& hyperparameters);
  absl::StatusOr<v1::Stats> GetStats();
  absl::StatusOr<v1::SnapshotResponse> Snapshot();
  absl::Status Reset();

  // A scan stream for one robot; see ScanStreamWriter.
  std::unique_ptr<ScanStreamWriter> OpenScanStream(ScanStreamOptions options = {});

  // The generated stub, for calls this class does not wrap (tests send through it what a
  // buggy or hostile client would).
  v1::MapService::Stub& stub() { return *stub_; }

 private:
  enum class Retry { kIdempotent, kOnce };
  template <typename Stub, typename Request, typename Response>
  using UnaryMethod = grpc::Status (Stub::*)(grpc::ClientContext*, const Request&, Response*);
  // Runs `call` with a fresh context (deadline, token) per attempt; an idempotent call is
  // retried on UNAVAILABLE and RESOURCE_EXHAUSTED with jittered exponential backoff.
  template <typename Call>
  absl::Status WithRetries(Retry retry, double deadline_seconds, Call call);
  // The one way a unary call is made: `method` of `stub` (the map service's by default) with
  // WithRetries(); the response starts empty at each attempt.
  template <typename Stub, typename Request, typename Response>
  absl::StatusOr<Response> Unary(Stub& stub, UnaryMethod<Stub, Request, Response> method,
                                 const Request& request, Retry retry = Retry::kIdempotent,
                                 double extra_seconds = 0.0);

  const ClientOptions options_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::MapService::Stub> stub_;
};

// A robot's scan stream (PushScans). Scans of one stream come from one source_id with
// increasing seq. Write() queues a scan and returns at once unless max_unacknowledged scans
// wait for their acks; the stream reconnects by itself and resends what was not acknowledged.
class ScanStreamWriter {
 public:
  ~ScanStreamWriter();  // abandons what is not acknowledged (call Finish() to wait for it)
  ScanStreamWriter(const ScanStreamWriter&) = delete;
  ScanStreamWriter& operator=(const ScanStreamWriter&) = delete;

  // Errors: kInvalidArgument for a scan from another source or with a seq not above the
  // previous one; the stream's permanent error (a scan the server refused, or kUnavailable
  // after give_up_seconds without progress).
  absl::Status Write(v1::LaserScan scan);
  // Half-closes and waits until every scan is acknowledged (reconnecting as needed).
  absl::Status Finish();

  std::uint64_t written() const;
  std::uint64_t acknowledged() const;  // scans acknowledged as durable
  std::optional<std::uint64_t> durable_seq() const;
  std::uint64_t duplicates() const;  // acknowledged scans the server already had
  int reconnects() const;

 private:
  friend class MapClient;
  ScanStreamWriter(v1::MapService::Stub* stub, ScanStreamOptions options, std::string token);
  void Run();
  // One stream: sends pending scans and reads acks until it ends; returns its status.
  grpc::Status RunStream();

  v1::MapService::Stub* stub_;
  const ScanStreamOptions options_;
  const std::string token_;
  mutable std::mutex mutex_;
  std::condition_variable changed_;
  std::deque<v1::LaserScan> pending_;  // written, not yet acknowledged, in order
  size_t sent_ = 0;                    // of pending_, sent on the current stream
  std::string source_id_;
  std::optional<std::uint64_t> last_seq_;
  std::optional<std::uint64_t> durable_seq_;
  std::uint64_t written_ = 0, acknowledged_ = 0, duplicates_ = 0;
  std::uint64_t stream_duplicates_ = 0;  // the current stream's duplicates count so far
  int reconnects_ = 0;
  bool finishing_ = false;
  bool done_ = false;  // Run() ended
  bool abandon_ = false;
  absl::Status error_;
  grpc::ClientContext* context_ = nullptr;  // of the current stream, for cancelling
  std::thread thread_;
};

}  // namespace gpmap::client

#endif  // GPMAP_CLIENT_GPMAP_CLIENT_H_
