#include "map_service.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <future>
#include <mutex>
#include <thread>

#include "conversions.h"

namespace gpmap::server {

namespace {

const grpc::Status kStarting(grpc::StatusCode::UNAVAILABLE,
                             "gpmapd is starting (recovering its map); retry shortly");

void WriteTrainingStatus(const TrainingRun& run, v1::TrainingStatus* out) {
  out->set_training_id(run.id);
  switch (run.state) {
    case TrainingState::kRunning:
      out->set_state(v1::TRAINING_STATE_RUNNING);
      break;
    case TrainingState::kSucceeded:
      out->set_state(v1::TRAINING_STATE_SUCCEEDED);
      break;
    case TrainingState::kFailed:
      out->set_state(v1::TRAINING_STATE_FAILED);
      break;
  }
  out->set_stage(run.stage);
  out->set_progress(run.progress);
  out->set_error(run.error);
  ToProto(run.before, run.parameter_names, out->mutable_before());
  if (run.state == TrainingState::kSucceeded)
    ToProto(run.after, run.parameter_names, out->mutable_after());
  for (const std::string& name : run.at_bounds) out->add_at_bounds(name);
  out->set_seconds(run.seconds);
  out->set_length_scale_tiles(static_cast<std::uint32_t>(run.length_scale_tiles));
}

}  // namespace

// Resolves the instance or answers UNAVAILABLE while the daemon starts.
#define GPMAP_INSTANCE_OR_UNAVAILABLE(name)   \
  MapInstance* const name = instance_.load(); \
  if (name == nullptr) return kStarting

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

void MapService::Attach(MapInstance* instance) { instance_.store(instance); }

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

absl::Status MapService::SubmitWithBackpressure(grpc::ServerContext* context,
                                                const v1::LaserScan& scan,
                                                IngestPipeline::Done done, std::uint64_t* ticket) {
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::duration<double>(options_.queue_wait_seconds);
  for (;;) {
    absl::Status status = instance_.load()->pipeline().Submit(scan, done, ticket);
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
  GPMAP_INSTANCE_OR_UNAVAILABLE(instance);
  auto promise = std::make_shared<std::promise<std::pair<absl::Status, bool>>>();
  std::future<std::pair<absl::Status, bool>> committed = promise->get_future();
  std::uint64_t ticket = 0;
  absl::Status submitted = SubmitWithBackpressure(
      context, request->scan(),
      [promise](const absl::Status& status, bool inserted) {
        promise->set_value({status, inserted});
      },
      &ticket);
  if (!submitted.ok()) return ToGrpcStatus(submitted);
  const auto [status, inserted] = committed.get();
  if (!status.ok()) return ToGrpcStatus(status);
  instance->pipeline().WaitInserted(ticket);  // read-your-writes: a query now sees the scan
  response->set_inserted(inserted);
  auto durable = instance->store().DurableSeq(request->scan().source_id());
  if (durable.ok() && durable->has_value()) response->set_durable_seq(**durable);
  return grpc::Status::OK;
}

grpc::Status MapService::PushScans(
    grpc::ServerContext* context,
    grpc::ServerReaderWriter<v1::PushScansAck, v1::PushScansRequest>* stream) {
  if (grpc::Status allowed = Allow(*context, Role::kWrite, "PushScans"); !allowed.ok())
    return allowed;
  GPMAP_INSTANCE_OR_UNAVAILABLE(instance);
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
  // This thread reads scans and submits them; the pipeline's worker reports commits; an ack
  // thread writes an ack whenever commits advanced (acks coalesce while a write is in flight),
  // so acks flow even while the client waits for them before sending more.
  struct Progress {
    std::mutex mutex;
    std::condition_variable changed;
    std::uint64_t outstanding = 0, accepted = 0, duplicates = 0;
    std::string source_id;
    std::uint64_t durable_seq = 0;
    bool has_durable = false;
    absl::Status error;
  };
  auto progress = std::make_shared<Progress>();
  std::uint64_t acked = 0;  // accepted + duplicates in the last ack written
  bool stop_acks = false;
  // Builds the ack under the lock; false if there is nothing new (unless forced).
  auto make_ack = [&](bool force, v1::PushScansAck* ack) {
    if (!progress->has_durable) return false;
    const std::uint64_t total = progress->accepted + progress->duplicates;
    if (!force && total == acked) return false;
    ack->set_source_id(progress->source_id);
    ack->set_durable_seq(progress->durable_seq);
    ack->set_accepted(progress->accepted);
    ack->set_duplicates(progress->duplicates);
    acked = total;
    return true;
  };
  std::thread acker([&] {
    std::unique_lock lock(progress->mutex);
    for (;;) {
      progress->changed.wait(
          lock, [&] { return stop_acks || progress->accepted + progress->duplicates != acked; });
      if (stop_acks) return;
      v1::PushScansAck ack;
      if (!make_ack(false, &ack)) continue;
      lock.unlock();
      const bool written = stream->Write(ack);
      lock.lock();
      if (!written) return;  // the client went away; Read() will tell the reading side
    }
  });
  // Stops the ack thread, then writes the final ack from this thread.
  auto finish = [&](const absl::Status& status, std::uint64_t insert_ticket) {
    {
      std::unique_lock lock(progress->mutex);
      progress->changed.wait(lock, [&] { return progress->outstanding == 0; });
    }
    if (insert_ticket > 0) instance->pipeline().WaitInserted(insert_ticket);
    {
      std::lock_guard lock(progress->mutex);
      stop_acks = true;
    }
    progress->changed.notify_all();
    acker.join();
    v1::PushScansAck ack;
    bool have_ack;
    absl::Status result = status;
    {
      std::lock_guard lock(progress->mutex);
      have_ack = make_ack(true, &ack);
      if (result.ok()) result = progress->error;
    }
    if (have_ack) stream->Write(ack);
    return ToGrpcStatus(result);
  };

  v1::PushScansRequest request;
  std::uint64_t last_ticket = 0;
  std::string stream_source;  // the one source_id this stream carries
  while (stream->Read(&request)) {
    TouchStream(stream_id);
    if (stream_source.empty()) stream_source = request.scan().source_id();
    if (request.scan().source_id() != stream_source) {
      auto shown = [](const std::string& source) {
        return source.substr(0, 64);
      };  // names are short
      return finish(absl::InvalidArgumentError(
                        "scan.source_id: this PushScans stream carries the source \"" +
                        shown(stream_source) + "\" and got a scan of \"" +
                        shown(request.scan().source_id()) + "\"; open one stream per source"),
                    last_ticket);
    }
    {
      std::lock_guard lock(progress->mutex);
      if (!progress->error.ok()) break;
      ++progress->outstanding;
    }
    const std::string source = request.scan().source_id();
    const std::uint64_t seq = request.scan().seq();
    absl::Status submitted = SubmitWithBackpressure(
        context, request.scan(),
        [progress, source, seq](const absl::Status& status, bool inserted) {
          std::lock_guard lock(progress->mutex);
          --progress->outstanding;
          if (!status.ok()) {
            progress->error = status;
          } else {
            (inserted ? progress->accepted : progress->duplicates) += 1;
            // Scans of a stream commit in order, so the newest committed seq of its source
            // bounds everything the stream sent before it.
            if (!progress->has_durable || progress->source_id != source) {
              progress->source_id = source;
              progress->durable_seq = seq;
            } else {
              progress->durable_seq = std::max(progress->durable_seq, seq);
            }
            progress->has_durable = true;
          }
          progress->changed.notify_all();
        },
        &last_ticket);
    if (!submitted.ok()) {
      {
        std::lock_guard lock(progress->mutex);
        --progress->outstanding;
      }
      return finish(submitted, 0);
    }
  }
  // The client half-closed (or went away): every scan of the stream committed and in the map
  // (so that the caller's next query sees them), then the last ack.
  return finish(absl::OkStatus(), last_ticket);
}

grpc::Status MapService::QueryPoints(grpc::ServerContext* context,
                                     const v1::QueryPointsRequest* request,
                                     v1::QueryPointsResponse* response) {
  if (grpc::Status allowed = Allow(*context, Role::kRead, "QueryPoints"); !allowed.ok())
    return allowed;
  GPMAP_INSTANCE_OR_UNAVAILABLE(instance);
  if (request->points_size() > options_.max_query_points) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "at most " + std::to_string(options_.max_query_points) +
                            " points per query; got " + std::to_string(request->points_size()));
  }
  Eigen::Matrix2Xd points(2, request->points_size());
  for (int i = 0; i < request->points_size(); ++i) {
    points.col(i) << request->points(i).x(), request->points(i).y();
  }
  absl::StatusOr<OccupancyQueryResult> result = instance->map().Query(points);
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
  GPMAP_INSTANCE_OR_UNAVAILABLE(instance);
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
    const Eigen::Index cells = part.cells();
    chunk.mutable_probability()->Reserve(static_cast<int>(cells));
    for (Eigen::Index i = 0; i < cells; ++i) {
      chunk.add_probability(static_cast<float>(result->probability[i]));
      if (request->with_mean()) chunk.add_mean(static_cast<float>(result->mean[i]));
      if (request->with_variance()) chunk.add_variance(static_cast<float>(result->variance[i]));
      if (request->with_classes()) chunk.add_classes(ToProto(result->classes[i]));
    }
    if (!writer->Write(chunk)) return grpc::Status(grpc::StatusCode::CANCELLED, "client went away");
  }
  return grpc::Status::OK;
}

grpc::Status MapService::GetBounds(grpc::ServerContext* context, const v1::GetBoundsRequest*,
                                   v1::GetBoundsResponse* response) {
  if (grpc::Status allowed = Allow(*context, Role::kRead, "GetBounds"); !allowed.ok())
    return allowed;
  GPMAP_INSTANCE_OR_UNAVAILABLE(instance);
  const MapBounds bounds = instance->map().Bounds();
  response->set_empty(bounds.empty);
  response->set_min_x(bounds.min_x);
  response->set_min_y(bounds.min_y);
  response->set_max_x(bounds.max_x);
  response->set_max_y(bounds.max_y);
  return grpc::Status::OK;
}

grpc::Status MapService::ListSubmaps(grpc::ServerContext* context, const v1::ListSubmapsRequest*,
                                     v1::ListSubmapsResponse* response) {
  if (grpc::Status allowed = Allow(*context, Role::kRead, "ListSubmaps"); !allowed.ok())
    return allowed;
  GPMAP_INSTANCE_OR_UNAVAILABLE(instance);
  for (const SubmapInfo& info : instance->map().Submaps()) {
    v1::SubmapInfo* out = response->add_submaps();
    out->set_level(static_cast<std::uint32_t>(info.level));
    out->set_tile_x(info.tile_x);
    out->set_tile_y(info.tile_y);
    out->set_min_x(info.min_x);
    out->set_min_y(info.min_y);
    out->set_max_x(info.max_x);
    out->set_max_y(info.max_y);
    out->set_observations(static_cast<std::uint32_t>(info.observations));
  }
  return grpc::Status::OK;
}

grpc::Status MapService::GetHyperparameters(grpc::ServerContext* context,
                                            const v1::GetHyperparametersRequest*,
                                            v1::Hyperparameters* response) {
  if (grpc::Status allowed = Allow(*context, Role::kRead, "GetHyperparameters"); !allowed.ok())
    return allowed;
  GPMAP_INSTANCE_OR_UNAVAILABLE(instance);
  ToProto(instance->map().hyperparameters(), instance->map().HyperparameterNames(), response);
  return grpc::Status::OK;
}

grpc::Status MapService::SetHyperparameters(grpc::ServerContext* context,
                                            const v1::SetHyperparametersRequest* request,
                                            v1::Hyperparameters* response) {
  if (grpc::Status allowed = Allow(*context, Role::kAdmin, "SetHyperparameters"); !allowed.ok())
    return allowed;
  GPMAP_INSTANCE_OR_UNAVAILABLE(instance);
  OccupancyMap& map = instance->map();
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
  GPMAP_INSTANCE_OR_UNAVAILABLE(instance);
  TrainingOptions options = instance->options().training;
  if (request->sample_size() > static_cast<std::uint32_t>(options_.max_training_sample)) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "sample_size: at most " + std::to_string(options_.max_training_sample) +
                            "; got " + std::to_string(request->sample_size()));
  }
  if (request->max_evaluations() > static_cast<std::uint32_t>(options_.max_training_evaluations)) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "max_evaluations: at most " +
                            std::to_string(options_.max_training_evaluations) + "; got " +
                            std::to_string(request->max_evaluations()));
  }
  if (request->sample_size() > 0) options.sample_size = static_cast<int>(request->sample_size());
  if (!request->optimizer().empty()) {
    absl::StatusOr<OptimizerAlgorithm> algorithm = ParseOptimizerAlgorithm(request->optimizer());
    if (!algorithm.ok()) {
      return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                          "optimizer: " + std::string(algorithm.status().message()));
    }
    options.optimizer.algorithm = *algorithm;
  }
  if (request->has_learn_kernel()) options.learn_kernel = request->learn_kernel();
  if (request->has_learn_calibration()) options.learn_calibration = request->learn_calibration();
  if (request->has_learn_noise()) options.learn_noise = request->learn_noise();
  if (request->has_learn_classes()) options.learn_classes = request->learn_classes();
  if (request->has_learn_length_scales())
    options.learn_length_scales = request->learn_length_scales();
  if (request->max_evaluations() > 0) {
    options.optimizer.max_evaluations = static_cast<int>(request->max_evaluations());
  }
  absl::StatusOr<TrainingRun> run = instance->StartTraining(std::move(options));
  if (!run.ok()) return ToGrpcStatus(run.status());
  WriteTrainingStatus(*run, response->mutable_status());
  return grpc::Status::OK;
}

grpc::Status MapService::GetTraining(grpc::ServerContext* context,
                                     const v1::GetTrainingRequest* request,
                                     v1::TrainingStatus* response) {
  if (grpc::Status allowed = Allow(*context, Role::kRead, "GetTraining"); !allowed.ok())
    return allowed;
  GPMAP_INSTANCE_OR_UNAVAILABLE(instance);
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
  absl::StatusOr<TrainingRun> run = instance->training().Get(request->training_id(), wait);
  if (!run.ok()) return ToGrpcStatus(run.status());
  WriteTrainingStatus(*run, response);
  return grpc::Status::OK;
}

grpc::Status MapService::GetStats(grpc::ServerContext* context, const v1::GetStatsRequest*,
                                  v1::Stats* response) {
  if (grpc::Status allowed = Allow(*context, Role::kRead, "GetStats"); !allowed.ok())
    return allowed;
  GPMAP_INSTANCE_OR_UNAVAILABLE(instance);
  const InstanceStatistics stats = instance->Statistics();
  response->set_scans(static_cast<std::uint64_t>(stats.map.scans));
  response->set_scans_duplicate(static_cast<std::uint64_t>(stats.ingest.duplicates));
  response->set_beams_used(static_cast<std::uint64_t>(stats.map.beams_used));
  response->set_invalid_readings(static_cast<std::uint64_t>(stats.map.invalid_readings));
  response->set_no_return_readings(static_cast<std::uint64_t>(stats.map.no_return_readings));
  response->set_candidates(static_cast<std::uint64_t>(stats.map.candidates));
  response->set_observations(static_cast<std::uint64_t>(stats.map.observations));
  response->set_refused_full(static_cast<std::uint64_t>(stats.map.refused_full));
  response->set_labelled_hits(static_cast<std::uint64_t>(stats.map.labelled_hits));
  response->set_submaps(static_cast<std::uint32_t>(stats.map.submaps));
  response->set_ingest_queue_depth(static_cast<std::uint32_t>(stats.queue_depth));
  response->set_ingest_queue_capacity(static_cast<std::uint32_t>(stats.queue_capacity));
  response->set_ingest_beams_per_second(stats.beams_per_second);
  response->set_resident_memory_bytes(stats.resident_memory_bytes);
  response->set_trainings(stats.trainings_started);
  response->set_trainings_succeeded(stats.trainings_succeeded);
  response->set_last_snapshot_unix_seconds(stats.last_snapshot_unix_seconds);
  response->set_snapshots(stats.snapshots_written);
  response->set_recovered_scans(static_cast<std::uint64_t>(stats.recovered_scans));
  response->set_quarantined_scans(static_cast<std::uint64_t>(stats.quarantined_scans));
  response->set_map_insert_failures(static_cast<std::uint64_t>(stats.ingest.map_failures));
  response->set_active_streams(static_cast<std::uint32_t>(active_streams_.load()));
  if (stats.quarantined_scans > 0) {
    absl::StatusOr<std::vector<ScanStore::QuarantinedScan>> recent =
        instance->store().ListQuarantined(10);
    if (recent.ok()) {
      for (const ScanStore::QuarantinedScan& entry : *recent) {
        v1::QuarantinedScan* out = response->add_recent_quarantined();
        out->set_source_id(entry.source_id);
        out->set_seq(entry.seq);
        out->set_reason(entry.reason);
        out->set_unix_seconds(entry.unix_seconds);
      }
    }
  }
  return grpc::Status::OK;
}

grpc::Status MapService::Snapshot(grpc::ServerContext* context, const v1::SnapshotRequest*,
                                  v1::SnapshotResponse* response) {
  if (grpc::Status allowed = Allow(*context, Role::kAdmin, "Snapshot"); !allowed.ok())
    return allowed;
  GPMAP_INSTANCE_OR_UNAVAILABLE(instance);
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
  GPMAP_INSTANCE_OR_UNAVAILABLE(instance);
  if (!request->confirm()) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "reset drops every observation and stored scan; set confirm to do it");
  }
  return ToGrpcStatus(instance->Reset());
}

}  // namespace gpmap::server
