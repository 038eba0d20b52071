#include "service_conversions.h"

#include "conversions.h"

namespace gpmap::server {

void ToProto(const TrainingRun& run, v1::TrainingStatus* out) {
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

void ToProto(const InstanceStatistics& stats, const std::vector<ScanStore::QuarantinedScan>& recent,
             v1::Stats* out) {
  out->set_scans(static_cast<std::uint64_t>(stats.map.scans));
  out->set_scans_duplicate(static_cast<std::uint64_t>(stats.ingest.duplicates));
  out->set_beams_used(static_cast<std::uint64_t>(stats.map.beams_used));
  out->set_invalid_readings(static_cast<std::uint64_t>(stats.map.invalid_readings));
  out->set_no_return_readings(static_cast<std::uint64_t>(stats.map.no_return_readings));
  out->set_candidates(static_cast<std::uint64_t>(stats.map.candidates));
  out->set_observations(static_cast<std::uint64_t>(stats.map.observations));
  out->set_refused_full(static_cast<std::uint64_t>(stats.map.refused_full));
  out->set_labelled_hits(static_cast<std::uint64_t>(stats.map.labelled_hits));
  out->set_held_out_records(static_cast<std::uint64_t>(stats.map.held_out_records));
  out->set_held_out_log_loss(stats.map.held_out_log_loss);
  out->set_resident_factors(static_cast<std::uint64_t>(stats.map.resident_factors));
  out->set_resident_factor_bytes(static_cast<std::uint64_t>(stats.map.resident_factor_bytes));
  out->set_factor_evictions(static_cast<std::uint64_t>(stats.map.factor_evictions));
  out->set_factor_rebuilds(static_cast<std::uint64_t>(stats.map.factor_rebuilds));
  out->set_evidence_bytes(static_cast<std::uint64_t>(stats.map.evidence_bytes));
  out->set_evidence_refused_points(static_cast<std::uint64_t>(stats.map.evidence_refused_points));
  out->set_submaps(static_cast<std::uint32_t>(stats.map.submaps));
  out->set_ingest_queue_depth(static_cast<std::uint32_t>(stats.queue_depth));
  out->set_ingest_queue_capacity(static_cast<std::uint32_t>(stats.queue_capacity));
  out->set_ingest_beams_per_second(stats.beams_per_second);
  out->set_resident_memory_bytes(stats.resident_memory_bytes);
  out->set_trainings(stats.trainings_started);
  out->set_trainings_succeeded(stats.trainings_succeeded);
  out->set_last_snapshot_unix_seconds(stats.last_snapshot_unix_seconds);
  out->set_snapshots(stats.snapshots_written);
  out->set_recovered_scans(static_cast<std::uint64_t>(stats.recovered_scans));
  out->set_quarantined_scans(static_cast<std::uint64_t>(stats.quarantined_scans));
  out->set_map_insert_failures(static_cast<std::uint64_t>(stats.ingest.map_failures));
  out->set_active_streams(static_cast<std::uint32_t>(stats.active_streams));
  for (const ScanStore::QuarantinedScan& entry : recent) {
    v1::QuarantinedScan* scan = out->add_recent_quarantined();
    scan->set_source_id(entry.source_id);
    scan->set_seq(entry.seq);
    scan->set_reason(entry.reason);
    scan->set_unix_seconds(entry.unix_seconds);
  }
}

void ToProto(const MapBounds& bounds, v1::GetBoundsResponse* out) {
  out->set_empty(bounds.empty);
  out->set_min_x(bounds.min_x);
  out->set_min_y(bounds.min_y);
  out->set_max_x(bounds.max_x);
  out->set_max_y(bounds.max_y);
}

void ToProto(const SubmapInfo& info, v1::SubmapInfo* out) {
  out->set_level(static_cast<std::uint32_t>(info.level));
  out->set_tile_x(info.tile_x);
  out->set_tile_y(info.tile_y);
  out->set_min_x(info.min_x);
  out->set_min_y(info.min_y);
  out->set_max_x(info.max_x);
  out->set_max_y(info.max_y);
  out->set_observations(static_cast<std::uint32_t>(info.observations));
}

void AppendCells(const OccupancyQueryResult& result, const v1::QueryGridRequest& request,
                 v1::GridChunk* chunk) {
  const Eigen::Index cells = result.probability.size();
  chunk->mutable_probability()->Reserve(static_cast<int>(cells));
  for (Eigen::Index i = 0; i < cells; ++i) {
    chunk->add_probability(static_cast<float>(result.probability[i]));
    if (request.with_mean()) chunk->add_mean(static_cast<float>(result.mean[i]));
    if (request.with_variance()) chunk->add_variance(static_cast<float>(result.variance[i]));
    if (request.with_classes()) chunk->add_classes(ToProto(result.classes[i]));
  }
}

absl::StatusOr<TrainingOptions> FromProto(const v1::StartTrainingRequest& request_message,
                                          const TrainingOptions& defaults, int max_sample,
                                          int max_evaluations) {
  const v1::StartTrainingRequest* request = &request_message;
  TrainingOptions options = defaults;
  if (request->sample_size() > static_cast<std::uint32_t>(max_sample)) {
    return absl::InvalidArgumentError("sample_size: at most " + std::to_string(max_sample) +
                                      "; got " + std::to_string(request->sample_size()));
  }
  if (request->max_evaluations() > static_cast<std::uint32_t>(max_evaluations)) {
    return absl::InvalidArgumentError("max_evaluations: at most " +
                                      std::to_string(max_evaluations) + "; got " +
                                      std::to_string(request->max_evaluations()));
  }
  if (request->sample_size() > 0) options.sample_size = static_cast<int>(request->sample_size());
  if (!request->optimizer().empty()) {
    absl::StatusOr<OptimizerAlgorithm> algorithm = ParseOptimizerAlgorithm(request->optimizer());
    if (!algorithm.ok()) {
      return absl::InvalidArgumentError("optimizer: " + std::string(algorithm.status().message()));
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
  return options;
}

}  // namespace gpmap::server
