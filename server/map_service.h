// MapService: the gpmap.v1.MapService gRPC service (proto/gpmap/v1) over a MapInstance. Scans
// go through the instance's pipeline (acknowledged once committed); queries go straight to the
// map, concurrently with ingestion and training; training runs in the background.
//
// The service is registered before the daemon has recovered its map: until Attach(), every
// call answers UNAVAILABLE ("starting").
//
// Every call first passes the AccessControl (the role each method needs is listed in
// access_control.h). Limits, each in the config: at most max_streams PushScans streams at once
// (RESOURCE_EXHAUSTED beyond), as many WatchMap calls as max_watches, each of at most
// max_watch_cells cells (WatchSession), a stream that sends nothing for stream_idle_seconds is
// cancelled, one source_id per stream, and the per-request caps below.
//
// Ownership: borrows the instance and the access control, which must outlive the server that
// serves this service. Thread-safety: gRPC calls the methods from its thread pool; everything
// they touch is thread-safe; Attach() may be called from any thread, once.
#ifndef GPMAP_SERVER_MAP_SERVICE_H_
#define GPMAP_SERVER_MAP_SERVICE_H_

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <thread>

#include "access_control.h"
#include "gpmap/v1/map_service.grpc.pb.h"
#include "map_instance.h"
#include "map_registry.h"
#include "map_service_options.h"

namespace gpmap::server {

class MapService final : public v1::MapService::Service {
 public:
  // `access` null: every call is allowed.
  explicit MapService(MapServiceOptions options = {}, const AccessControl* access = nullptr);
  ~MapService() override;
  // The maps to serve: one instance (the default map; CreateMap then answers
  // FAILED_PRECONDITION), or a registry of several.
  void Attach(MapInstance* instance);
  void Attach(MapRegistry* registry);
  int active_streams() const { return active_streams_.load(); }

  grpc::Status PushScans(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<v1::PushScansAck, v1::PushScansRequest>* stream) override;
  grpc::Status PushScan(grpc::ServerContext* context, const v1::PushScanRequest* request,
                        v1::PushScanResponse* response) override;
  grpc::Status QueryPoints(grpc::ServerContext* context, const v1::QueryPointsRequest* request,
                           v1::QueryPointsResponse* response) override;
  grpc::Status QueryGrid(grpc::ServerContext* context, const v1::QueryGridRequest* request,
                         grpc::ServerWriter<v1::GridChunk>* writer) override;
  grpc::Status QueryPaths(grpc::ServerContext* context, const v1::QueryPathsRequest* request,
                          v1::QueryPathsResponse* response) override;
  grpc::Status QueryFrontiers(grpc::ServerContext* context,
                              const v1::QueryFrontiersRequest* request,
                              v1::QueryFrontiersResponse* response) override;
  grpc::Status WatchMap(grpc::ServerContext* context, const v1::WatchMapRequest* request,
                        grpc::ServerWriter<v1::MapUpdate>* writer) override;
  grpc::Status GetBounds(grpc::ServerContext* context, const v1::GetBoundsRequest* request,
                         v1::GetBoundsResponse* response) override;
  grpc::Status ListSubmaps(grpc::ServerContext* context, const v1::ListSubmapsRequest* request,
                           v1::ListSubmapsResponse* response) override;
  grpc::Status GetHyperparameters(grpc::ServerContext* context,
                                  const v1::GetHyperparametersRequest* request,
                                  v1::Hyperparameters* response) override;
  grpc::Status SetHyperparameters(grpc::ServerContext* context,
                                  const v1::SetHyperparametersRequest* request,
                                  v1::Hyperparameters* response) override;
  grpc::Status StartTraining(grpc::ServerContext* context, const v1::StartTrainingRequest* request,
                             v1::StartTrainingResponse* response) override;
  grpc::Status GetTraining(grpc::ServerContext* context, const v1::GetTrainingRequest* request,
                           v1::TrainingStatus* response) override;
  grpc::Status GetStats(grpc::ServerContext* context, const v1::GetStatsRequest* request,
                        v1::Stats* response) override;
  grpc::Status Snapshot(grpc::ServerContext* context, const v1::SnapshotRequest* request,
                        v1::SnapshotResponse* response) override;
  grpc::Status Reset(grpc::ServerContext* context, const v1::ResetRequest* request,
                     v1::ResetResponse* response) override;
  grpc::Status CreateMap(grpc::ServerContext* context, const v1::CreateMapRequest* request,
                         v1::CreateMapResponse* response) override;
  grpc::Status ListMaps(grpc::ServerContext* context, const v1::ListMapsRequest* request,
                        v1::ListMapsResponse* response) override;
  grpc::Status DeleteMap(grpc::ServerContext* context, const v1::DeleteMapRequest* request,
                         v1::DeleteMapResponse* response) override;

 private:
  // Submits, waiting for queue room up to queue_wait_seconds (or the call's cancellation).
  absl::Status SubmitWithBackpressure(grpc::ServerContext* context, MapInstance* instance,
                                      const v1::LaserScan& scan, IngestPipeline::Done done,
                                      std::uint64_t* ticket);

  grpc::Status Allow(const grpc::ServerContext& context, Role needed,
                     std::string_view method) const;
  // The idle-stream watchdog: streams register their context and touch it after every read.
  std::uint64_t RegisterStream(grpc::ServerContext* context);
  void TouchStream(std::uint64_t id);
  void UnregisterStream(std::uint64_t id);
  void WatchIdleStreams();

  const MapServiceOptions options_;
  const AccessControl* const access_;
  std::atomic<MapRegistry*> registry_{nullptr};
  std::unique_ptr<MapRegistry> owned_registry_;  // Attach(MapInstance*)'s
  std::atomic<int> active_streams_{0};
  std::atomic<int> active_watches_{0};
  struct OpenStream {
    grpc::ServerContext* context;
    std::chrono::steady_clock::time_point last_read;
  };
  std::mutex streams_mutex_;
  std::condition_variable streams_changed_;
  std::map<std::uint64_t, OpenStream> streams_;  // under streams_mutex_
  std::uint64_t next_stream_ = 1;
  bool stopping_ = false;
  std::thread watchdog_;
};

}  // namespace gpmap::server

#endif  // GPMAP_SERVER_MAP_SERVICE_H_
