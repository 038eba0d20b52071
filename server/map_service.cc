#include "map_service.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <future>
#include <mutex>
#include <thread>

#include "conversions.h"
#include "push_scans_session.h"
#include "service_conversions.h"
#include "watch_session.h"

namespace gpmap::server {

namespace {

const grpc::Status kStarting(grpc::StatusCode::UNAVAILABLE,
                             "gpmapd is starting (recovering its map); retry shortly");

}  // namespace

// Resolves the request's map (held for the call) or answers UNAVAILABLE while the daemon
// starts, NOT_FOUND for a map it does not serve, INVALID_ARGUMENT for a malformed map_id.
#define GPMAP_MAP_OR_ERROR(name, map_id)                                                    \
  MapRegistry* const name##_registry = registry_.load();                                    \
  if (name##_registry == nullptr) return kStarting;                                         \
  absl::StatusOr<std::shared_ptr<MapInstance>> name##_held = name##_registry->Find(map_id); \
  if (!name##_held.ok()) return ToGrpcStatus(name##_held.status());                         \
  MapInstance* const name = name##_held->get()

MapService::MapService(MapServiceOptions options, const AccessControl* access)
    : options_(options), access_(access) {
  if (options_.stream_idle_seconds > 0.0) watchdog_ = std::thread([this] { WatchIdleStreams(); });
}

MapService::~MapService() {
  {
    std::lock_guard lock(streams_mutex_);
    stopping_ = true;
  }
  streams_changed_.notify_all();
  if (watchdog_.joinable()) watchdog_.join();
}

void MapService::Attach(MapInstance* instance) {
  owned_registry_ = std::make_unique<MapRegistry>(instance);
  registry_.store(owned_registry_.get());
}

void MapService::Attach(MapRegistry* registry) { registry_.store(registry); }

grpc::Status MapService::Allow(const grpc::ServerContext& context, Role needed,
                               std::string_view method) const {
  if (access_ == nullptr) return grpc::Status::OK;
  return access_->Check(context, needed, method);
}

std::uint64_t MapService::RegisterStream(grpc::ServerContext* context) {
  std::lock_guard lock(streams_mutex_);
  const std::uint64_t id = next_stream_++;
  streams_.emplace(id, OpenStream{context, std::chrono::steady_clock::now()});
  return id;
}

void MapService::TouchStream(std::uint64_t id) {
  std::lock_guard lock(streams_mutex_);
  auto it = streams_.find(id);
  if (it != streams_.end()) it->second.last_read = std::chrono::steady_clock::now();
}

void MapService::UnregisterStream(std::uint64_t id) {
  std::lock_guard lock(streams_mutex_);
  streams_.erase(id);
}

void MapService::WatchIdleStreams() {
  const auto idle = std::chrono::duration<double>(options_.stream_idle_seconds);
  const auto period =
      std::chrono::duration<double>(std::min(1.0, options_.stream_idle_seconds / 4.0));
  std::unique_lock lock(streams_mutex_);
  while (!stopping_) {
    streams_changed_.wait_for(lock, period, [&] { return stopping_; });
    const auto now = std::chrono::steady_clock::now();
    for (auto& [id, stream] : streams_) {
      if (now - stream.last_read > idle) {
        // Cancelling ends the stream's Read(); the handler then finishes and unregisters.
        stream.context->TryCancel();
        stream.last_read = now;
      }
    }
  }
}

absl::Status MapService::SubmitWithBackpressure(grpc::ServerContext* context, MapInstance* instance,
                                                const v1::LaserScan& scan,
                                                IngestPipeline::Done done, std::uint64_t* ticket) {
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::duration<double>(options_.queue_wait_seconds);
  for (;;) {
    absl::Status status = instance->Submit(scan, done, ticket);
    if (status.code() != absl::StatusCode::kResourceExhausted) return status;
    if (context->IsCancelled()) return absl::CancelledError("the call was cancelled");
    if (std::chrono::steady_clock::now() >= deadline) return status;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
}

grpc::Status MapService::PushScan(grpc::ServerContext* context, const v1::PushScanRequest* request,
                                  v1::PushScanResponse* response) {
  if (grpc::Status allowed = Allow(*context, Role::kWrite, "PushScan"); !allowed.ok())
    return allowed;
  GPMAP_MAP_OR_ERROR(instance, request->map_id());
  auto promise = std::make_shared<std::promise<std::pair<absl::Status, bool>>>();
  std::future<std::pair<absl::Status, bool>> committed = promise->get_future();
  std::uint64_t ticket = 0;
  absl::Status submitted = SubmitWithBackpressure(
      context, instance, request->scan(),
      [promise](const absl::Status& status, bool inserted) {
        promise->set_value({status, inserted});
      },
      &ticket);
  if (!submitted.ok()) return ToGrpcStatus(submitted);
  const auto [status, inserted] = committed.get();
  if (!status.ok()) return ToGrpcStatus(status);
  instance->WaitInserted(ticket);  // read-your-writes: a query now sees the scan
  response->set_inserted(inserted);
  response->set_map_version(instance->map().version());
  auto durable = instance->DurableSeq(request->scan().source_id());
  if (durable.ok() && durable->has_value()) response->set_durable_seq(**durable);
  return grpc::Status::OK;
}

grpc::Status MapService::PushScans(
    grpc::ServerContext* context,
    grpc::ServerReaderWriter<v1::PushScansAck, v1::PushScansRequest>* stream) {
  if (grpc::Status allowed = Allow(*context, Role::kWrite, "PushScans"); !allowed.ok())
    return allowed;
  if (registry_.load() == nullptr) return kStarting;
  if (active_streams_.fetch_add(1) >= options_.max_streams) {
    active_streams_.fetch_sub(1);
    return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                        "gpmapd already serves " + std::to_string(options_.max_streams) +
                            " PushScans streams (server.max_streams); retry later");
  }
  const std::uint64_t stream_id = RegisterStream(context);
  struct StreamSlot {
    MapService* service;
    std::uint64_t id;
    ~StreamSlot() {
      service->UnregisterStream(id);
      service->active_streams_.fetch_sub(1);
    }
  } slot{this, stream_id};
  // The first message names the stream's map (an empty stream is the default map's).
  std::optional<v1::PushScansRequest> first;
  if (v1::PushScansRequest request; stream->Read(&request)) first = std::move(request);
  absl::StatusOr<std::shared_ptr<MapInstance>> held =
      registry_.load()->Find(first.has_value() ? first->map_id() : "");
  if (!held.ok()) return ToGrpcStatus(held.status());
  MapInstance* const instance = held->get();
  PushScansSession session(
      stream, instance,
      [this, context, instance](const v1::LaserScan& scan, IngestPipeline::Done done,
                                std::uint64_t* ticket) {
        return SubmitWithBackpressure(context, instance, scan, std::move(done), ticket);
      },
      [this, stream_id] { TouchStream(stream_id); }, std::move(first));
  return session.Run();
}

grpc::Status MapService::QueryPoints(grpc::ServerContext* context,
                                     const v1::QueryPointsRequest* request,
                                     v1::QueryPointsResponse* response) {
  if (grpc::Status allowed = Allow(*context, Role::kRead, "QueryPoints"); !allowed.ok())
    return allowed;
  GPMAP_MAP_OR_ERROR(instance, request->map_id());
  if (request->points_size() > options_.max_query_points) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "at most " + std::to_string(options_.max_query_points) +
                            " points per query; got " + std::to_string(request->points_size()));
  }
  // Gradients triple the answer; a third of the points keeps it as small as a plain one.
  const int max_gradient_points = std::max(1, options_.max_query_points / 3);
  if (request->with_gradients() && request->points_size() > max_gradient_points) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "points: at most " + std::to_string(max_gradient_points) +
                            " per query with_gradients (a third of server.max_query_points); "
                            "got " +
                            std::to_string(request->points_size()));
  }
  Eigen::Matrix2Xd points(2, request->points_size());
  for (int i = 0; i < request->points_size(); ++i) {
    points.col(i) << request->points(i).x(), request->points(i).y();
  }
  absl::StatusOr<OccupancyQueryResult> result =
      instance->map().Query(points, {.gradients = request->with_gradients()});
  if (!result.ok()) return ToGrpcStatus(result.status());
  ToProto(*result, response);
  if (request->with_class_probabilities()) {
    absl::StatusOr<Eigen::MatrixXd> classes = instance->map().ClassProbabilities(points);
    if (!classes.ok()) return ToGrpcStatus(classes.status());
    response->set_num_classes(static_cast<std::uint32_t>(classes->rows()));
    response->mutable_class_probabilities()->Reserve(static_cast<int>(classes->size()));
    for (Eigen::Index i = 0; i < classes->size(); ++i) {
      response->add_class_probabilities(
          static_cast<float>(classes->data()[i]));  // column-major: point after point
    }
  }
  return grpc::Status::OK;
}

grpc::Status MapService::QueryGrid(grpc::ServerContext* context,
                                   const v1::QueryGridRequest* request,
                                   grpc::ServerWriter<v1::GridChunk>* writer) {
  if (grpc::Status allowed = Allow(*context, Role::kRead, "QueryGrid"); !allowed.ok())
    return allowed;
  GPMAP_MAP_OR_ERROR(instance, request->map_id());
  absl::StatusOr<GridSpec> grid = FromProto(request->grid(), options_.max_grid_cells);
  if (!grid.ok()) return ToGrpcStatus(grid.status());
  const int rows_per_chunk = std::max(1, options_.grid_chunk_cells / grid->width);
  for (int row = 0; row < grid->height; row += rows_per_chunk) {
    if (context->IsCancelled()) return grpc::Status(grpc::StatusCode::CANCELLED, "cancelled");
    GridSpec part = *grid;
    part.min_y = grid->min_y + row * grid->resolution;
    part.height = std::min(rows_per_chunk, grid->height - row);
    absl::StatusOr<OccupancyQueryResult> result = instance->map().QueryGrid(part);
    if (!result.ok()) return ToGrpcStatus(result.status());
    v1::GridChunk chunk;
    *chunk.mutable_grid() = request->grid();
    chunk.set_first_row(static_cast<std::uint32_t>(row));
    chunk.set_rows(static_cast<std::uint32_t>(part.height));
    AppendCells(*result, *request, &chunk);
    if (!writer->Write(chunk)) return grpc::Status(grpc::StatusCode::CANCELLED, "client went away");
  }
  return grpc::Status::OK;
}

grpc::Status MapService::QueryPaths(grpc::ServerContext* context,
                                    const v1::QueryPathsRequest* request,
                                    v1::QueryPathsResponse* response) {
  if (grpc::Status allowed = Allow(*context, Role::kRead, "QueryPaths"); !allowed.ok())
    return allowed;
  GPMAP_MAP_OR_ERROR(instance, request->map_id());
  const double spacing = request->spacing() == 0.0 ? 0.05 : request->spacing();
  if (!(spacing > 0.0) || !std::isfinite(spacing)) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "spacing must be positive and finite (or 0 for 0.05 m)");
  }
  // Every vertex is a sample: refuse a request with more vertices than samples allowed before
  // copying them.
  std::int64_t vertices = 0;
  for (const v1::Path& path : request->paths()) vertices += path.vertices_size();
  if (vertices > options_.max_path_samples) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "paths: " + std::to_string(vertices) + " vertices; at most " +
                            std::to_string(options_.max_path_samples) +
                            " samples per call (server.max_path_samples)");
  }
  std::vector<Eigen::Matrix2Xd> paths;
  paths.reserve(request->paths_size());
  for (const v1::Path& path : request->paths()) {
    Eigen::Matrix2Xd vertices_of(2, path.vertices_size());
    for (int i = 0; i < path.vertices_size(); ++i)
      vertices_of.col(i) << path.vertices(i).x(), path.vertices(i).y();
    paths.push_back(std::move(vertices_of));
  }
  absl::StatusOr<std::vector<PathQueryResult>> results =
      instance->map().QueryPaths(paths, spacing, options_.max_path_samples);
  if (!results.ok()) return ToGrpcStatus(results.status());
  for (const PathQueryResult& result : *results) {
    v1::PathAnswer* answer = response->add_paths();
    answer->set_max_probability(result.max_probability);
    if (!std::isnan(result.first_occupied_x)) {
      answer->set_reaches_occupied(true);
      answer->mutable_first_occupied()->set_x(result.first_occupied_x);
      answer->mutable_first_occupied()->set_y(result.first_occupied_y);
    }
    for (size_t k = 0; k < result.segment_mean.size(); ++k) {
      answer->add_segment_mean(result.segment_mean[k]);
      answer->add_segment_variance(result.segment_variance[k]);
      answer->add_segment_free_probability(result.segment_free_probability[k]);
    }
  }
  return grpc::Status::OK;
}

grpc::Status MapService::QueryFrontiers(grpc::ServerContext* context,
                                        const v1::QueryFrontiersRequest* request,
                                        v1::QueryFrontiersResponse* response) {
  if (grpc::Status allowed = Allow(*context, Role::kRead, "QueryFrontiers"); !allowed.ok())
    return allowed;
  GPMAP_MAP_OR_ERROR(instance, request->map_id());
  absl::StatusOr<GridSpec> grid = FromProto(request->grid(), options_.max_grid_cells);
  if (!grid.ok()) return ToGrpcStatus(grid.status());
  const int min_cells = static_cast<int>(std::min<std::uint32_t>(request->min_cells(), 1u << 30));
  absl::StatusOr<std::vector<Frontier>> frontiers =
      instance->map().QueryFrontiers(*grid, min_cells, options_.max_grid_cells);
  if (!frontiers.ok()) return ToGrpcStatus(frontiers.status());
  constexpr size_t kMaxFrontiers = 100'000;
  constexpr std::int64_t kMaxListedCells = 250'000;
  std::int64_t listed = 0;
  for (size_t f = 0; f < frontiers->size(); ++f) {
    if (f == kMaxFrontiers) {
      response->set_frontiers_truncated(true);
      break;
    }
    const Frontier& frontier = (*frontiers)[f];
    v1::FrontierAnswer* answer = response->add_frontiers();
    answer->mutable_centroid()->set_x(frontier.centroid_x);
    answer->mutable_centroid()->set_y(frontier.centroid_y);
    answer->set_cells(static_cast<std::uint32_t>(frontier.cells.size()));
    answer->set_information_gain(frontier.information_gain);
    if (!request->with_cells()) continue;
    if (listed + static_cast<std::int64_t>(frontier.cells.size()) > kMaxListedCells) {
      response->set_cells_truncated(true);
      continue;
    }
    listed += static_cast<std::int64_t>(frontier.cells.size());
    for (std::int64_t cell : frontier.cells)
      answer->add_cell_indices(static_cast<std::uint64_t>(cell));
  }
  return grpc::Status::OK;
}

grpc::Status MapService::WatchMap(grpc::ServerContext* context, const v1::WatchMapRequest* request,
                                  grpc::ServerWriter<v1::MapUpdate>* writer) {
  if (grpc::Status allowed = Allow(*context, Role::kRead, "WatchMap"); !allowed.ok())
    return allowed;
  GPMAP_MAP_OR_ERROR(instance, request->map_id());
  absl::StatusOr<GridSpec> grid = FromProto(request->grid(), options_.max_watch_cells);
  if (!grid.ok()) {
    return grpc::Status(
        grpc::StatusCode::INVALID_ARGUMENT,
        "grid: " + std::string(grid.status().message()) + " (server.max_watch_cells for a watch)");
  }
  const double interval = request->min_interval_seconds();
  if (!(interval >= 0.0) || !(interval <= 3600.0)) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "min_interval_seconds must be in [0, 3600]");
  }
  if (!(request->min_change() >= 0.0) || !(request->min_change() <= 1.0)) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "min_change must be in [0, 1]");
  }
  if (active_watches_.fetch_add(1) >= options_.max_watches) {
    active_watches_.fetch_sub(1);
    return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                        "gpmapd already serves " + std::to_string(options_.max_watches) +
                            " WatchMap calls (server.max_watches); retry later");
  }
  struct WatchSlot {
    std::atomic<int>* watches;
    ~WatchSlot() { watches->fetch_sub(1); }
  } slot{&active_watches_};
  WatchSessionOptions session_options;
  session_options.map_epoch = instance->epoch();
  session_options.chunk_cells = options_.grid_chunk_cells;
  WatchSession session(instance->map(), *grid, *request, session_options,
                       [instance] { return !instance->accepting(); });
  return session.Run(context, writer);
}

grpc::Status MapService::GetBounds(grpc::ServerContext* context,
                                   const v1::GetBoundsRequest* request,
                                   v1::GetBoundsResponse* response) {
  if (grpc::Status allowed = Allow(*context, Role::kRead, "GetBounds"); !allowed.ok())
    return allowed;
  GPMAP_MAP_OR_ERROR(instance, request->map_id());
  ToProto(instance->map().Bounds(), response);
  return grpc::Status::OK;
}

grpc::Status MapService::ListSubmaps(grpc::ServerContext* context,
                                     const v1::ListSubmapsRequest* request,
                                     v1::ListSubmapsResponse* response) {
  if (grpc::Status allowed = Allow(*context, Role::kRead, "ListSubmaps"); !allowed.ok())
    return allowed;
  GPMAP_MAP_OR_ERROR(instance, request->map_id());
  for (const SubmapInfo& info : instance->map().Submaps()) ToProto(info, response->add_submaps());
  return grpc::Status::OK;
}

grpc::Status MapService::GetHyperparameters(grpc::ServerContext* context,
                                            const v1::GetHyperparametersRequest* request,
                                            v1::Hyperparameters* response) {
  if (grpc::Status allowed = Allow(*context, Role::kRead, "GetHyperparameters"); !allowed.ok())
    return allowed;
  GPMAP_MAP_OR_ERROR(instance, request->map_id());
  ToProto(instance->map().hyperparameters(), instance->map().HyperparameterNames(), response);
  return grpc::Status::OK;
}

grpc::Status MapService::SetHyperparameters(grpc::ServerContext* context,
                                            const v1::SetHyperparametersRequest* request,
                                            v1::Hyperparameters* response) {
  if (grpc::Status allowed = Allow(*context, Role::kAdmin, "SetHyperparameters"); !allowed.ok())
    return allowed;
  GPMAP_MAP_OR_ERROR(instance, request->map_id());
  const OccupancyMap& map = instance->map();
  absl::StatusOr<MapHyperparameters> hyperparameters =
      FromProto(request->hyperparameters(), map.HyperparameterNames());
  if (!hyperparameters.ok()) return ToGrpcStatus(hyperparameters.status());
  if (absl::Status status = instance->SetHyperparameters(*hyperparameters); !status.ok()) {
    return ToGrpcStatus(status);
  }
  ToProto(map.hyperparameters(), map.HyperparameterNames(), response);
  return grpc::Status::OK;
}

grpc::Status MapService::StartTraining(grpc::ServerContext* context,
                                       const v1::StartTrainingRequest* request,
                                       v1::StartTrainingResponse* response) {
  if (grpc::Status allowed = Allow(*context, Role::kAdmin, "StartTraining"); !allowed.ok())
    return allowed;
  GPMAP_MAP_OR_ERROR(instance, request->map_id());
  absl::StatusOr<TrainingOptions> options =
      FromProto(*request, instance->options().training, options_.max_training_sample,
                options_.max_training_evaluations);
  if (!options.ok()) return ToGrpcStatus(options.status());
  absl::StatusOr<TrainingRun> run = instance->StartTraining(*std::move(options));
  if (!run.ok()) return ToGrpcStatus(run.status());
  ToProto(*run, response->mutable_status());
  return grpc::Status::OK;
}

grpc::Status MapService::GetTraining(grpc::ServerContext* context,
                                     const v1::GetTrainingRequest* request,
                                     v1::TrainingStatus* response) {
  if (grpc::Status allowed = Allow(*context, Role::kRead, "GetTraining"); !allowed.ok())
    return allowed;
  GPMAP_MAP_OR_ERROR(instance, request->map_id());
  if (!(request->wait_seconds() >= 0.0) || request->wait_seconds() > 3600.0) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "wait_seconds must be in [0, 3600]");
  }
  // Never wait past the caller's deadline: answer the status a little before it.
  double wait = request->wait_seconds();
  const auto deadline = context->deadline();
  if (deadline != std::chrono::system_clock::time_point::max()) {
    const double left =
        std::chrono::duration<double>(deadline - std::chrono::system_clock::now()).count() - 0.2;
    wait = std::max(0.0, std::min(wait, left));
  }
  absl::StatusOr<TrainingRun> run = instance->GetTraining(request->training_id(), wait);
  if (!run.ok()) return ToGrpcStatus(run.status());
  ToProto(*run, response);
  return grpc::Status::OK;
}

grpc::Status MapService::GetStats(grpc::ServerContext* context, const v1::GetStatsRequest* request,
                                  v1::Stats* response) {
  if (grpc::Status allowed = Allow(*context, Role::kRead, "GetStats"); !allowed.ok())
    return allowed;
  GPMAP_MAP_OR_ERROR(instance, request->map_id());
  InstanceStatistics stats = instance->Statistics();
  stats.active_streams = active_streams_.load();
  std::vector<ScanStore::QuarantinedScan> recent;
  if (stats.quarantined_scans > 0) {
    absl::StatusOr<std::vector<ScanStore::QuarantinedScan>> listed =
        instance->RecentQuarantined(10);
    if (listed.ok()) recent = *std::move(listed);
  }
  ToProto(stats, recent, response);
  return grpc::Status::OK;
}

grpc::Status MapService::Snapshot(grpc::ServerContext* context, const v1::SnapshotRequest* request,
                                  v1::SnapshotResponse* response) {
  if (grpc::Status allowed = Allow(*context, Role::kAdmin, "Snapshot"); !allowed.ok())
    return allowed;
  GPMAP_MAP_OR_ERROR(instance, request->map_id());
  absl::StatusOr<SnapshotInfo> snapshot = instance->Snapshot();
  if (!snapshot.ok()) return ToGrpcStatus(snapshot.status());
  response->set_path(snapshot->path);
  response->set_bytes(snapshot->bytes);
  response->set_seconds(snapshot->seconds);
  return grpc::Status::OK;
}

grpc::Status MapService::Reset(grpc::ServerContext* context, const v1::ResetRequest* request,
                               v1::ResetResponse*) {
  if (grpc::Status allowed = Allow(*context, Role::kAdmin, "Reset"); !allowed.ok()) return allowed;
  GPMAP_MAP_OR_ERROR(instance, request->map_id());
  if (!request->confirm()) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "reset drops every observation and stored scan; set confirm to do it");
  }
  return ToGrpcStatus(instance->Reset());
}

grpc::Status MapService::CreateMap(grpc::ServerContext* context,
                                   const v1::CreateMapRequest* request, v1::CreateMapResponse*) {
  if (grpc::Status allowed = Allow(*context, Role::kAdmin, "CreateMap"); !allowed.ok())
    return allowed;
  MapRegistry* const registry = registry_.load();
  if (registry == nullptr) return kStarting;
  return ToGrpcStatus(registry->Create(request->map_id(), options_.max_maps).status());
}

grpc::Status MapService::ListMaps(grpc::ServerContext* context, const v1::ListMapsRequest*,
                                  v1::ListMapsResponse* response) {
  if (grpc::Status allowed = Allow(*context, Role::kRead, "ListMaps"); !allowed.ok())
    return allowed;
  MapRegistry* const registry = registry_.load();
  if (registry == nullptr) return kStarting;
  for (const auto& [name, instance] : registry->List()) {
    const MapStatistics statistics = instance->map().Statistics();
    v1::MapInfo* info = response->add_maps();
    info->set_map_id(name);
    info->set_scans(static_cast<std::uint64_t>(statistics.scans));
    info->set_observations(static_cast<std::uint64_t>(statistics.observations));
    info->set_submaps(static_cast<std::uint32_t>(statistics.submaps));
  }
  return grpc::Status::OK;
}

grpc::Status MapService::DeleteMap(grpc::ServerContext* context,
                                   const v1::DeleteMapRequest* request, v1::DeleteMapResponse*) {
  if (grpc::Status allowed = Allow(*context, Role::kAdmin, "DeleteMap"); !allowed.ok())
    return allowed;
  MapRegistry* const registry = registry_.load();
  if (registry == nullptr) return kStarting;
  if (!request->confirm()) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "deleting drops every scan, snapshot and hyperparameter of the map; set "
                        "confirm to do it");
  }
  return ToGrpcStatus(registry->Delete(request->map_id()));
}

}  // namespace gpmap::server
