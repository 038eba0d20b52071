// MapClient: the C++ client of gpmapd (gpmap.v1.MapService over gRPC): every call with a
// deadline, idempotent calls retried with exponential backoff while the server is unavailable
// (starting, restarting, draining) or its ingest queue is full, grids assembled from their
// chunks, ScanStreamWriter, a robot's scan stream that survives reconnects, and MapWatch, a
// watched grid kept up to date from WatchMap's updates across reconnects.
//
// Idempotent and therefore retried: PushScan (scans are keyed by (source_id, seq)), every
// query, GetTraining, Get/SetHyperparameters, GetStats, Snapshot, Health (a watch resumes
// from its last version). Not retried:
// StartTraining and Reset (a retry could run them twice).
//
// Errors are the server's status (absl codes equal gRPC's); a server that cannot be reached
// gives kUnavailable or kDeadlineExceeded after the last attempt.
//
// Ownership: a MapClient owns its channel. Thread-safety: MapClient's methods may be called
// from any thread at once. A ScanStreamWriter is used from one thread (its own threads talk to
// the server); so is a MapWatch, whose Cancel() alone may be called from any thread.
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
  // The map every call names when its request names none (CreateMap makes maps); empty: the
  // daemon's default map.
  std::string map_id = "";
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

// A watched grid as WatchMap's updates leave it: cell (i, j) at index i + j * width, row 0 at
// min_y; NaN until the first update fills it.
struct WatchedGrid {
  v1::GridSpec spec;
  std::string map_epoch;
  std::uint64_t version = 0;  // of the last complete update
  std::vector<double> probability;
  std::vector<double> variance;
  // The last complete update: how many cells it changed, and whether it was a full refresh.
  std::uint32_t updated_cells = 0;
  bool full_refresh = false;

  // Applies one MapUpdate chunk; true once it completed an update. Errors: kDataLoss for a
  // chunk of another grid or epoch mid-update, mismatched arrays or a cell out of range (the
  // grid keeps what it had applied).
  absl::StatusOr<bool> Apply(const v1::MapUpdate& chunk);

 private:
  bool in_update_ = false;
  std::uint64_t pending_version_ = 0;
  std::uint32_t pending_cells_ = 0;
};

struct WatchOptions {
  double min_interval_seconds = 0.0;  // WatchMapRequest.min_interval_seconds
  double min_change = 0.0;            // WatchMapRequest.min_change
  // A watch that fails (server restart, drain, too many watches) reconnects after a backoff
  // and resumes from its last version; it gives up with kUnavailable after this long without
  // an update.
  double initial_backoff_seconds = 0.1;
  double max_backoff_seconds = 5.0;
  double give_up_seconds = 60.0;
};

class MapWatch;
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
  // Maps of the daemon (not retried: CreateMap and DeleteMap are not idempotent).
  absl::Status CreateMap(const std::string& map_id);
  absl::StatusOr<v1::ListMapsResponse> ListMaps();
  absl::Status DeleteMap(const std::string& map_id);

  // A scan stream for one robot; see ScanStreamWriter.
  std::unique_ptr<ScanStreamWriter> OpenScanStream(ScanStreamOptions options = {});
  // A watch of `grid` (WatchMap); see MapWatch. Nothing is sent until its first Next().
  std::unique_ptr<MapWatch> Watch(const v1::GridSpec& grid, WatchOptions options = {});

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
  ScanStreamWriter(v1::MapService::Stub* stub, ScanStreamOptions options, std::string token,
                   std::string map_id);
  void Run();
  // One stream: sends pending scans and reads acks until it ends; returns its status.
  grpc::Status RunStream();

  v1::MapService::Stub* stub_;
  const ScanStreamOptions options_;
  const std::string token_;
  const std::string map_id_;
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

// A watched grid (WatchMap) kept up to date: Next() blocks until the next complete update has
// been applied and returns the grid. The watch reconnects by itself (UNAVAILABLE,
// RESOURCE_EXHAUSTED, a dropped connection) and resumes from the version it holds, so the grid
// stays the map's across daemon restarts and drains.
class MapWatch {
 public:
  ~MapWatch();  // Cancel()s
  MapWatch(const MapWatch&) = delete;
  MapWatch& operator=(const MapWatch&) = delete;

  // Errors: kCancelled after Cancel(); the server's permanent error (INVALID_ARGUMENT for a
  // grid beyond its limits, PERMISSION_DENIED, ...); kDataLoss for a malformed update;
  // kUnavailable after give_up_seconds without an update.
  absl::StatusOr<const WatchedGrid*> Next();
  // Ends a Next() in progress (and every later one) with kCancelled. Any thread.
  void Cancel();

  const WatchedGrid& grid() const { return grid_; }
  int reconnects() const { return reconnects_; }

 private:
  friend class MapClient;
  MapWatch(v1::MapService::Stub* stub, const v1::GridSpec& grid, WatchOptions options,
           std::string token, std::string map_id);

  v1::MapService::Stub* const stub_;
  const WatchOptions options_;
  const std::string token_;
  const std::string map_id_;
  WatchedGrid grid_;
  std::unique_ptr<grpc::ClientContext> context_;  // of the open call, if any
  std::unique_ptr<grpc::ClientReader<v1::MapUpdate>> reader_;
  int reconnects_ = 0;
  std::mutex mutex_;  // guards cancelled_ and the context pointer against Cancel()
  std::condition_variable cancelled_changed_;
  bool cancelled_ = false;
};

}  // namespace gpmap::client

#endif  // GPMAP_CLIENT_GPMAP_CLIENT_H_
