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

MapService::MapService(OccupancyMap* map, ScanStore* store, IngestPipeline* pipeline,
                       MapServiceOptions options)
    : map_(map), store_(store), pipeline_(pipeline), options_(options) {}

absl::Status MapService::SubmitWithBackpressure(grpc::ServerContext* context,
                                                const v1::LaserScan& scan,
                                                IngestPipeline::Done done) {
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::duration<double>(options_.queue_wait_seconds);
  for (;;) {
    absl::Status status = pipeline_->Submit(scan, done);
    if (status.code() != absl::StatusCode::kResourceExhausted) return status;
    if (context->IsCancelled()) return absl::CancelledError("the call was cancelled");
    if (std::chrono::steady_clock::now() >= deadline) return status;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
}

grpc::Status MapService::PushScan(grpc::ServerContext* context, const v1::PushScanRequest* request,
                                  v1::PushScanResponse* response) {
  auto promise = std::make_shared<std::promise<std::pair<absl::Status, bool>>>();
  std::future<std::pair<absl::Status, bool>> committed = promise->get_future();
  absl::Status submitted = SubmitWithBackpressure(
      context, request->scan(),
      [promise](const absl::Status& status, bool inserted) { promise->set_value({status, inserted}); });
  if (!submitted.ok()) return ToGrpcStatus(submitted);
  const auto [status, inserted] = committed.get();
  if (!status.ok()) return ToGrpcStatus(status);
  response->set_inserted(inserted);
  auto durable = store_->DurableSeq(request->scan().source_id());
  if (durable.ok() && durable->has_value()) response->set_durable_seq(**durable);
  return grpc::Status::OK;
}

grpc::Status MapService::PushScans(
    grpc::ServerContext* context,
    grpc::ServerReaderWriter<v1::PushScansAck, v1::PushScansRequest>* stream) {
  // Commits are reported by the pipeline's worker; acks are written from this thread.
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
  std::uint64_t acked_accepted = 0, acked_duplicates = 0;
  auto write_ack = [&](bool force) {
    v1::PushScansAck ack;
    {
      std::lock_guard lock(progress->mutex);
      if (!force && progress->accepted + progress->duplicates == acked_accepted + acked_duplicates) {
        return true;
      }
      if (!progress->has_durable) return true;
      ack.set_source_id(progress->source_id);
      ack.set_durable_seq(progress->durable_seq);
      ack.set_accepted(progress->accepted);
      ack.set_duplicates(progress->duplicates);
      acked_accepted = progress->accepted;
      acked_duplicates = progress->duplicates;
    }
    return stream->Write(ack);
  };
  v1::PushScansRequest request;
  while (stream->Read(&request)) {
    {
      std::lock_guard lock(progress->mutex);
      if (!progress->error.ok()) break;
      ++progress->outstanding;
    }
    const std::string source = request.scan().source_id();
    const std::uint64_t seq = request.scan().seq();
    absl::Status submitted = SubmitWithBackpressure(
        context, request.scan(), [progress, source, seq](const absl::Status& status, bool inserted) {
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
        });
    if (!submitted.ok()) {
      std::unique_lock lock(progress->mutex);
      --progress->outstanding;
      progress->changed.wait(lock, [&] { return progress->outstanding == 0; });
      lock.unlock();
      write_ack(false);
      return ToGrpcStatus(submitted);
    }
    if (!write_ack(false)) break;  // the client went away
  }
  // The client half-closed: wait for every scan of the stream to be committed, then ack.
  {
    std::unique_lock lock(progress->mutex);
    progress->changed.wait(lock, [&] { return progress->outstanding == 0; });
    if (!progress->error.ok()) {
      const absl::Status error = progress->error;
      lock.unlock();
      write_ack(true);
      return ToGrpcStatus(error);
    }
  }
  write_ack(true);
  return grpc::Status::OK;
}

grpc::Status MapService::QueryPoints(grpc::ServerContext*, const v1::QueryPointsRequest* request,
                                     v1::QueryPointsResponse* response) {
  if (request->points_size() > options_.max_query_points) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "at most " + std::to_string(options_.max_query_points) +
                            " points per query; got " + std::to_string(request->points_size()));
  }
  Eigen::Matrix2Xd points(2, request->points_size());
  for (int i = 0; i < request->points_size(); ++i) {
    points.col(i) << request->points(i).x(), request->points(i).y();
  }
  absl::StatusOr<OccupancyQueryResult> result = map_->Query(points);
  if (!result.ok()) return ToGrpcStatus(result.status());
  ToProto(*result, response);
  return grpc::Status::OK;
}

grpc::Status MapService::QueryGrid(grpc::ServerContext* context, const v1::QueryGridRequest* request,
                                   grpc::ServerWriter<v1::GridChunk>* writer) {
  absl::StatusOr<GridSpec> grid = FromProto(request->grid(), options_.max_grid_cells);
  if (!grid.ok()) return ToGrpcStatus(grid.status());
  const int rows_per_chunk = std::max(1, options_.grid_chunk_cells / grid->width);
  for (int row = 0; row < grid->height; row += rows_per_chunk) {
    if (context->IsCancelled()) return grpc::Status(grpc::StatusCode::CANCELLED, "cancelled");
    GridSpec part = *grid;
    part.min_y = grid->min_y + row * grid->resolution;
    part.height = std::min(rows_per_chunk, grid->height - row);
    absl::StatusOr<OccupancyQueryResult> result = map_->QueryGrid(part);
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

grpc::Status MapService::GetBounds(grpc::ServerContext*, const v1::GetBoundsRequest*,
                                   v1::GetBoundsResponse* response) {
  const MapBounds bounds = map_->Bounds();
  response->set_empty(bounds.empty);
  response->set_min_x(bounds.min_x);
  response->set_min_y(bounds.min_y);
  response->set_max_x(bounds.max_x);
  response->set_max_y(bounds.max_y);
  return grpc::Status::OK;
}

grpc::Status MapService::ListSubmaps(grpc::ServerContext*, const v1::ListSubmapsRequest*,
                                     v1::ListSubmapsResponse* response) {
  for (const SubmapInfo& info : map_->Submaps()) {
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

grpc::Status MapService::GetHyperparameters(grpc::ServerContext*, const v1::GetHyperparametersRequest*,
                                            v1::Hyperparameters* response) {
  ToProto(map_->hyperparameters(), map_->HyperparameterNames(), response);
  return grpc::Status::OK;
}

grpc::Status MapService::SetHyperparameters(grpc::ServerContext*,
                                            const v1::SetHyperparametersRequest* request,
                                            v1::Hyperparameters* response) {
  absl::StatusOr<MapHyperparameters> hyperparameters =
      FromProto(request->hyperparameters(), map_->HyperparameterNames());
  if (!hyperparameters.ok()) return ToGrpcStatus(hyperparameters.status());
  if (absl::Status status = map_->SetHyperparameters(*hyperparameters); !status.ok()) {
    return ToGrpcStatus(status);
  }
  ToProto(map_->hyperparameters(), map_->HyperparameterNames(), response);
  return grpc::Status::OK;
}

grpc::Status MapService::GetStats(grpc::ServerContext*, const v1::GetStatsRequest*,
                                  v1::Stats* response) {
  const MapStatistics stats = map_->Statistics();
  const IngestCounters counters = pipeline_->counters();
  response->set_scans(static_cast<std::uint64_t>(stats.scans));
  response->set_scans_duplicate(static_cast<std::uint64_t>(counters.duplicates));
  response->set_beams_used(static_cast<std::uint64_t>(stats.beams_used));
  response->set_invalid_readings(static_cast<std::uint64_t>(stats.invalid_readings));
  response->set_no_return_readings(static_cast<std::uint64_t>(stats.no_return_readings));
  response->set_candidates(static_cast<std::uint64_t>(stats.candidates));
  response->set_observations(static_cast<std::uint64_t>(stats.observations));
  response->set_refused_full(static_cast<std::uint64_t>(stats.refused_full));
  response->set_submaps(static_cast<std::uint32_t>(stats.submaps));
  response->set_ingest_queue_depth(static_cast<std::uint32_t>(pipeline_->depth()));
  return grpc::Status::OK;
}

}  // namespace gpmap::server
