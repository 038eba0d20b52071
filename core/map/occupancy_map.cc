// OccupancyMap: creation, insertion (scan -> sensor model -> candidates -> the leaves that hold
// them), hyperparameters, statistics and reset. Queries are in map_queries.cc, training in
// map_training.cc, snapshots in map_snapshot.cc; occupancy_map_internal.h shows how they share
// the state.
#include "gpmap/map/occupancy_map.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cassert>
#include <cmath>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/cleanup/cleanup.h"
#include "candidates.h"
#include "gpmap/gp/kernel_spec.h"
#include "occupancy_map_internal.h"

namespace gpmap {

using map_internal::CandidateBound;
using map_internal::LengthScaleOffsets;
using map_internal::MakeCandidates;
using map_internal::MapCounters;
using map_internal::MapModel;
using map_internal::MapState;
using map_internal::Tile;
using map_internal::TileIndex;

namespace {

bool Finite(double v) { return std::isfinite(v); }

// Log-space values beyond +-40 make lengths and variances of e^40 (or 1/e^40): kernels then
// overflow or divide by zero; no map needs them.
absl::Status CheckHyperparameters(const MapHyperparameters& hyperparameters, int expected,
                                  const LengthScaleOffsets* fields) {
  if (hyperparameters.gp.size() != expected) {
    return absl::InvalidArgumentError("expected " + std::to_string(expected) +
                                      " GP hyperparameters, got " +
                                      std::to_string(hyperparameters.gp.size()));
  }
  constexpr double kLogLimit = 40.0;
  if (!hyperparameters.gp.allFinite() || hyperparameters.gp.cwiseAbs().maxCoeff() > kLogLimit ||
      !Finite(hyperparameters.calibration.beta) || !(hyperparameters.calibration.alpha > 0.0) ||
      !Finite(hyperparameters.calibration.alpha)) {
    return absl::InvalidArgumentError(
        "hyperparameters must be finite, log-space values within +-40, and alpha positive");
  }
  if (hyperparameters.evidence_weight.has_value() &&
      !(*hyperparameters.evidence_weight >= 0.0 && *hyperparameters.evidence_weight <= 1.0)) {
    return absl::InvalidArgumentError("evidence_weight must be in [0, 1]");
  }
  if (fields != nullptr) {
    for (const auto& [tile, offsets] : *fields) {
      if (!offsets.allFinite())
        return absl::InvalidArgumentError("length-scale offsets must be finite");
    }
  }
  return absl::OkStatus();
}

// A new model: `current`'s kernel with `hyperparameters`, and a prototype per tile field.
absl::StatusOr<std::shared_ptr<const MapModel>> BuildModel(
    const OccupancyMapOptions& options, const MapModel& current,
    const MapHyperparameters& hyperparameters, const LengthScaleOffsets& fields) {
  auto model = std::make_shared<MapModel>();
  model->prototype = std::make_unique<GaussianProcess>(*current.prototype);
  if (absl::Status status = model->prototype->SetHyperparameters(hyperparameters.gp);
      !status.ok()) {
    return status;
  }
  model->calibration = hyperparameters.calibration;
  model->evidence_weight = hyperparameters.evidence_weight.value_or(current.evidence_weight);
  for (const auto& [tile, offsets] : fields) {
    const double side = options.tile_size;
    absl::StatusOr<std::unique_ptr<NonStationaryKernel>> kernel = MakeTileKernel(
        static_cast<const StationaryKernel&>(model->prototype->kernel()), options.non_stationary,
        tile.first * side, tile.second * side, side, offsets);
    if (!kernel.ok()) return kernel.status();
    model->fields.emplace(
        tile, MapModel::Field{offsets, std::make_unique<GaussianProcess>(
                                           std::move(*kernel), model->prototype->options())});
  }
  return model;
}

}  // namespace

namespace map_internal {

LengthScaleOffsets FieldOffsets(const MapModel& model) {
  LengthScaleOffsets offsets;
  for (const auto& [tile, field] : model.fields) offsets.emplace(tile, field.log_offsets);
  return offsets;
}

std::array<std::int64_t, MapCounters::kCount> MapCounters::Load() const {
  return {scans.load(),     scans_gated.load(), beams_used.load(),  invalid.load(),
          no_return.load(), candidates.load(),  refused_full.load()};
}

void MapCounters::Store(const std::array<std::int64_t, kCount>& values) {
  scans = values[0];
  scans_gated = values[1];
  beams_used = values[2];
  invalid = values[3];
  no_return = values[4];
  candidates = values[5];
  refused_full = values[6];
}

HeldOutCalibration::Pool HeldOutPool(const EvidenceOptions& evidence) {
  if (!evidence.enabled) return HeldOutCalibration::Pool::kNone;
  return evidence.fit_weight ? HeldOutCalibration::Pool::kFittedWeight
                             : HeldOutCalibration::Pool::kHeldWeight;
}

std::optional<double> FittedEvidenceWeight(const OptimizerSummary& fitted) {
  if (fitted.x.size() < 3) return std::nullopt;
  return fitted.x[2];
}

MapState::MapState(OccupancyMapOptions map_options, std::shared_ptr<const MapModel> model)
    : options(std::move(map_options)),
      index(options.tile_size, options.max_split_depth, options.submap, std::move(model),
            options.memory_budget),
      stateless_sensor(options.sensor),
      reservoir(options.training_reservoir_scans),
      held_out(options.held_out_calibration, HeldOutPool(options.evidence)) {}

absl::StatusOr<OfferSummary> MapState::Offer(const Observations& candidates,
                                             std::vector<TileKey> also_changed) {
  OfferSummary total;
  total.offered = candidates.size();
  counters.candidates += candidates.size();
  std::vector<TileIndex::Batch> batches = index.GroupByLeaf(candidates);
  // The leaves whose data this offer changed, journalled however it ends (an error keeps what
  // was accepted before it).
  std::vector<TileKey> changed = std::move(also_changed);
  absl::Cleanup record = [&] { journal.RecordLeaves(std::move(changed)); };
  while (!batches.empty()) {
    std::vector<OfferSummary> summaries(batches.size());
    std::vector<absl::Status> statuses(batches.size());
    std::vector<int> first_refused(batches.size());
    tbb::parallel_for(0, static_cast<int>(batches.size()), [&](int w) {
      Tile& tile = *batches[w].first;
      {
        absl::MutexLock lock(&tile.mutex);
        // A full leaf refuses without looking at its factor: no need to bring it back.
        if (tile.submap.size() < options.submap.max_observations) {
          statuses[w] = index.Use(tile);
          if (!statuses[w].ok()) return;
        }
        statuses[w] = tile.submap.Offer(batches[w].second, &summaries[w], &first_refused[w]);
        index.Account(tile);
      }
      index.EnforceBudget();  // as it goes: a scan over many cold leaves stays near the budget
    });
    for (size_t w = 0; w < batches.size(); ++w) {
      if (summaries[w].kept > 0) changed.push_back(batches[w].first->key);
    }
    for (size_t w = 0; w < batches.size(); ++w) {
      if (!statuses[w].ok()) return statuses[w];
      total.kept += summaries[w].kept;
    }
    // Full leaves split and the candidates they refused go to their children.
    Observations refused(2);
    for (size_t w = 0; w < batches.size(); ++w) {
      const Observations& batch = batches[w].second;
      if (first_refused[w] == batch.size()) continue;
      if (batches[w].first->key.level >= options.max_split_depth) {
        total.refused_full += batch.size() - first_refused[w];
        continue;
      }
      changed.push_back(batches[w].first->key);  // its data move to its children
      if (absl::Status status = index.SplitLeaf(batches[w].first); !status.ok()) return status;
      for (int i = first_refused[w]; i < batch.size(); ++i) refused.AddFrom(batch, i);
    }
    batches = refused.empty() ? std::vector<TileIndex::Batch>{} : index.GroupByLeaf(refused);
  }
  counters.refused_full += total.refused_full;
  // Once more with no leaf locked: the passes above skip the leaves other workers hold.
  index.EnforceBudget();
  return total;
}

absl::Status MapState::PublishCalibration(const ProbitCalibration& calibration,
                                          std::optional<double> evidence_weight) {
  const std::shared_ptr<const MapModel> current = index.model();
  const MapHyperparameters hyperparameters{current->prototype->GetHyperparameters(), calibration,
                                           evidence_weight};
  if (absl::Status status =
          CheckHyperparameters(hyperparameters, current->prototype->num_hyperparameters(), nullptr);
      !status.ok()) {
    return status;
  }
  absl::StatusOr<std::shared_ptr<const MapModel>> model =
      BuildModel(options, *current, hyperparameters, FieldOffsets(*current));
  if (!model.ok()) return model.status();
  index.Publish(*std::move(model));
  journal.RecordCalibration();
  return absl::OkStatus();
}

absl::Status MapState::RefitCalibration() {
  const std::shared_ptr<const MapModel> model = index.model();
  const std::optional<OptimizerSummary> fitted =
      held_out.Fit(model->calibration, model->evidence_weight);
  if (!fitted.has_value() || !fitted->IsSolutionUsable()) return absl::OkStatus();
  return PublishCalibration({fitted->x[0], fitted->x[1]}, FittedEvidenceWeight(*fitted));
}

absl::Status MapState::ApplyHyperparameters(const MapHyperparameters& hyperparameters,
                                            const LengthScaleOffsets* fields,
                                            bool revert_on_failure) {
  const std::shared_ptr<const MapModel> current = index.model();
  if (absl::Status status =
          CheckHyperparameters(hyperparameters, current->prototype->num_hyperparameters(), fields);
      !status.ok()) {
    return status;
  }
  if (fields == nullptr && hyperparameters.gp == current->prototype->GetHyperparameters()) {
    // The submaps stay as they are.
    return PublishCalibration(hyperparameters.calibration, hyperparameters.evidence_weight);
  }
  const LengthScaleOffsets previous_fields = FieldOffsets(*current);
  if (fields == nullptr) fields = &previous_fields;
  absl::StatusOr<std::shared_ptr<const MapModel>> model =
      BuildModel(options, *current, hyperparameters, *fields);
  if (!model.ok()) return model.status();
  index.Publish(*model);
  absl::Cleanup record = [this] { journal.RecordEverything(); };
  // Refit the submaps' observations under the new model a chunk of leaves at a time, outside
  // their locks (only the observations are copied; the old factor is not needed), and swap each
  // chunk in as it is done, so that the old and the new factors are never all in memory at
  // once. A submap whose factor was released is factorised too (that checks the new model
  // fits it) and released again.
  const std::vector<std::shared_ptr<Tile>> tiles = index.Leaves();
  constexpr int kChunk = 64;
  for (size_t first = 0; first < tiles.size(); first += kChunk) {
    const int count = static_cast<int>(std::min<size_t>(kChunk, tiles.size() - first));
    std::vector<std::unique_ptr<Submap>> refactored(count);
    std::vector<absl::Status> statuses(count);
    tbb::parallel_for(0, count, [&](int c) {
      const Tile& tile = *tiles[first + c];
      Observations observations(2);
      bool resident;
      {
        absl::ReaderMutexLock lock(&tile.mutex);
        observations = tile.submap.gp().observations();
        resident = tile.submap.resident();
      }
      refactored[c] = std::make_unique<Submap>((*model)->PrototypeFor(tile.key), options.submap);
      statuses[c] = refactored[c]->Load(observations);
      if (!resident) refactored[c]->ReleaseFactor();
    });
    for (const absl::Status& status : statuses) {
      if (status.ok()) continue;
      // Back to the previous model: the leaves swapped so far are refitted under it (it fitted
      // them before), the others never changed.
      if (revert_on_failure) {
        ApplyHyperparameters({current->prototype->GetHyperparameters(), current->calibration,
                              current->evidence_weight},
                             &previous_fields, /*revert_on_failure=*/false)
            .IgnoreError();
      }
      return status;
    }
    for (int c = 0; c < count; ++c) {
      Tile& tile = *tiles[first + c];
      absl::MutexLock lock(&tile.mutex);
      tile.submap = std::move(*refactored[c]);
      index.Account(tile);
    }
  }
  return absl::OkStatus();
}

}  // namespace map_internal

OccupancyMap::OccupancyMap(std::unique_ptr<MapState> state) : state_(std::move(state)) {}

OccupancyMap::~OccupancyMap() = default;

const OccupancyMapOptions& OccupancyMap::options() const { return state_->options; }

int OccupancyMap::num_classes() const { return state_->options.classes.num_classes; }

absl::StatusOr<std::unique_ptr<OccupancyMap>> OccupancyMap::Create(OccupancyMapOptions options) {
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  absl::StatusOr<std::unique_ptr<Kernel>> kernel = ParseKernelSpec(options.kernel, 2);
  if (!kernel.ok()) {
    return absl::InvalidArgumentError("kernel: " + std::string(kernel.status().message()));
  }
  if (options.non_stationary.enabled) {
    const auto* stationary = dynamic_cast<const StationaryKernel*>(kernel->get());
    if (stationary == nullptr ||
        stationary->length_scale().kind() != LengthScale::Kind::kIsotropic) {
      return absl::InvalidArgumentError(
          "non_stationary needs a single isotropic stationary kernel, e.g. "
          "matern3(ell=1.2,sf2=3), not " +
          options.kernel);
    }
  }
  GaussianProcessOptions gp_options;
  gp_options.noise_variance = options.noise_variance;
  gp_options.quadrature = options.quadrature;
  auto model = std::make_shared<MapModel>();
  model->prototype = std::make_unique<GaussianProcess>(std::move(*kernel), gp_options);
  model->calibration = options.calibration;
  model->evidence_weight = options.evidence.weight;
  std::unique_ptr<ClassLayer> class_layer;
  if (options.classes.num_classes > 0) {
    absl::StatusOr<std::unique_ptr<ClassLayer>> layer =
        ClassLayer::Create(options.classes, options.tile_size);
    if (!layer.ok()) return layer.status();
    class_layer = std::move(*layer);
  }
  std::unique_ptr<map_internal::EvidenceLayer> evidence;
  if (options.evidence.enabled) {
    evidence = std::make_unique<map_internal::EvidenceLayer>(options.evidence, options.tile_size,
                                                             options.max_candidates_per_scan);
  }
  auto state = std::make_unique<MapState>(std::move(options), std::move(model));
  state->class_layer = std::move(class_layer);
  state->evidence = std::move(evidence);
  return std::unique_ptr<OccupancyMap>(new OccupancyMap(std::move(state)));
}

absl::Status OccupancyMap::CheckScan(const LaserScan& scan) const {
  const OccupancyMapOptions& options = state_->options;
  if (absl::Status status = scan.Validate(); !status.ok()) return status;
  for (const auto& [axis, value] :
       {std::pair{"pose.x", scan.pose.x}, std::pair{"pose.y", scan.pose.y}}) {
    if (std::abs(value) > options.max_extent) {
      return absl::InvalidArgumentError(std::string(axis) + " = " + std::to_string(value) +
                                        " is outside the map's extent (at most " +
                                        std::to_string(options.max_extent) +
                                        " m from the origin, map.max_extent)");
    }
  }
  if (scan.ranges.size() > static_cast<size_t>(options.max_beams_per_scan)) {
    return absl::InvalidArgumentError(
        "ranges has " + std::to_string(scan.ranges.size()) + " readings; at most " +
        std::to_string(options.max_beams_per_scan) + " (map.max_beams_per_scan)");
  }
  if (const std::int64_t bound = CandidateBound(options, scan);
      bound > options.max_candidates_per_scan) {
    return absl::InvalidArgumentError(
        "ranges would make " + std::to_string(bound) + " observations; at most " +
        std::to_string(options.max_candidates_per_scan) +
        " per scan (map.max_candidates_per_scan; readings count up to map.sensor.max_range)");
  }
  for (int c : scan.beam_classes) {
    if (c == 0) continue;
    if (state_->class_layer == nullptr) {
      return absl::InvalidArgumentError(
          "the scan has beam classes but this map has none "
          "(map.classes.num_classes is 0)");
    }
    if (c > options.classes.num_classes) {
      return absl::InvalidArgumentError("beam class " + std::to_string(c) + " above the map's " +
                                        std::to_string(options.classes.num_classes) + " classes");
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<Eigen::MatrixXd> OccupancyMap::ClassProbabilities(
    const Eigen::Ref<const Eigen::Matrix2Xd>& points) const {
  if (state_->class_layer == nullptr) {
    return absl::FailedPreconditionError("this map has no classes (map.classes.num_classes is 0)");
  }
  return state_->class_layer->Query(points);
}

absl::StatusOr<CheckedScan> OccupancyMap::Check(LaserScan scan) const {
  if (absl::Status status = CheckScan(scan); !status.ok()) return status;
  return CheckedScan(std::move(scan), this);
}

absl::StatusOr<InsertSummary> OccupancyMap::Insert(const LaserScan& scan) {
  if (absl::Status status = CheckScan(scan); !status.ok()) return status;
  return InsertValid(scan);
}

absl::StatusOr<InsertSummary> OccupancyMap::Insert(const CheckedScan& checked) {
  assert(checked.checked_by_ == this);
  return InsertValid(checked.scan());
}

absl::StatusOr<InsertSummary> OccupancyMap::InsertValid(const LaserScan& scan) {
  MapState& state = *state_;
  absl::MutexLock writer(&state.writer_mutex);
  SensorModel* sensor = &state.stateless_sensor;
  if (state.options.sensor.min_travel > 0.0) {
    if (state.sensor_models.size() >= MapState::kMaxGatedSources &&
        state.sensor_models.count(scan.source_id) == 0) {
      state.sensor_models.clear();
    }
    sensor = &state.sensor_models.try_emplace(scan.source_id, state.options.sensor).first->second;
  }
  absl::StatusOr<ScanObservations> converted = sensor->ConvertValid(scan);
  if (!converted.ok()) return converted.status();
  InsertSummary summary;
  summary.beams_used = converted->beams_used;
  summary.hits = converted->hits;
  summary.no_return = converted->no_return;
  summary.invalid = converted->invalid;
  summary.skipped_by_stride = converted->skipped_by_stride;
  summary.gated = converted->gated;
  MapCounters& counters = state.counters;
  ++counters.scans;
  if (summary.gated) ++counters.scans_gated;
  counters.beams_used += summary.beams_used;
  counters.invalid += summary.invalid;
  counters.no_return += summary.no_return;
  const HeldOutCalibrationOptions& held_out = state.options.held_out_calibration;
  if (held_out.enabled) {
    // The map's prediction of this scan before it has seen it.
    const map_internal::HeldOutPoints points = map_internal::SampleHeldOutPoints(
        converted->observations, held_out.beam_stride, state.options.sensor.free_end_margin,
        static_cast<std::uint64_t>(counters.scans.load()));
    // In batches the full BCM accepts (any batch size for the other committees).
    const Eigen::Index n = points.labels.size();
    const Eigen::Index batch = state.options.max_full_fusion_points;
    Eigen::VectorXd mean(n), variance(n), evidence(state.evidence != nullptr ? n : 0);
    for (Eigen::Index first = 0; first < n; first += batch) {
      const Eigen::Index count = std::min(batch, n - first);
      absl::StatusOr<OccupancyQueryResult> predicted =
          Query(points.points.middleCols(first, count));
      if (!predicted.ok()) return predicted.status();
      mean.segment(first, count) = predicted->mean;
      variance.segment(first, count) = predicted->variance;
      if (evidence.size() > 0) evidence.segment(first, count) = predicted->evidence_probability;
    }
    state.held_out.Add(mean, variance, evidence, points);
  }
  state.reservoir.Add(converted->observations);
  std::vector<map_internal::TileKey> evidence_changed;
  if (state.evidence != nullptr && !summary.gated) {
    const Observations& observations = converted->observations;
    Eigen::Matrix2Xd hits(2, converted->hits);
    Eigen::Index n = 0;
    for (int i = 0; i < observations.size() && n < hits.cols(); ++i) {
      if (observations.target(i) > 0.0) hits.col(n++) = Eigen::Vector2d(observations.start(i));
    }
    evidence_changed =
        state.evidence->AddScan(Eigen::Vector2d(scan.pose.x, scan.pose.y), hits.leftCols(n));
  }
  absl::StatusOr<OfferSummary> offers = state.Offer(
      MakeCandidates(state.options, converted->observations), std::move(evidence_changed));
  if (!offers.ok()) return offers.status();
  summary.offers = *offers;
  if (held_out.enabled && counters.scans % held_out.refit_every_scans == 0) {
    if (absl::Status status = state.RefitCalibration(); !status.ok()) return status;
  }
  if (state.class_layer != nullptr && !converted->labelled_hit_classes.empty()) {
    const Eigen::Map<const Eigen::Matrix2Xd> points(
        converted->labelled_hit_xy.data(), 2,
        static_cast<Eigen::Index>(converted->labelled_hit_classes.size()));
    if (absl::Status status = state.class_layer->Add(points, converted->labelled_hit_classes);
        !status.ok()) {
      return status;
    }
  }
  return summary;
}

absl::StatusOr<OfferSummary> OccupancyMap::InsertObservations(const Observations& observations) {
  if (observations.dimension() != 2) {
    return absl::InvalidArgumentError("map observations must be 2D");
  }
  for (int i = 0; i < observations.size(); ++i) {
    const double* s = observations.start(i);
    const double* e = observations.end(i);
    if (!Finite(s[0]) || !Finite(s[1]) || !Finite(e[0]) || !Finite(e[1]) ||
        !Finite(observations.target(i))) {
      return absl::InvalidArgumentError("observation " + std::to_string(i) + " is not finite");
    }
    const double reach = state_->options.max_extent + state_->options.sensor.max_range;
    if (std::max({std::abs(s[0]), std::abs(s[1]), std::abs(e[0]), std::abs(e[1])}) > reach) {
      return absl::InvalidArgumentError("observation " + std::to_string(i) +
                                        " is outside the map's extent (map.max_extent)");
    }
  }
  absl::MutexLock writer(&state_->writer_mutex);
  state_->reservoir.Add(observations);
  return state_->Offer(MakeCandidates(state_->options, observations));
}

MapBounds OccupancyMap::Bounds() const {
  MapBounds bounds;
  for (const std::shared_ptr<Tile>& tile : state_->index.Leaves()) {
    absl::ReaderMutexLock lock(&tile->mutex);
    const Observations& o = tile->submap.gp().observations();
    for (int i = 0; i < o.size(); ++i) {
      for (const double* p : {o.start(i), o.end(i)}) {
        if (bounds.empty) {
          bounds = {false, p[0], p[1], p[0], p[1]};
        } else {
          bounds.min_x = std::min(bounds.min_x, p[0]);
          bounds.min_y = std::min(bounds.min_y, p[1]);
          bounds.max_x = std::max(bounds.max_x, p[0]);
          bounds.max_y = std::max(bounds.max_y, p[1]);
        }
      }
    }
  }
  return bounds;
}

std::vector<SubmapInfo> OccupancyMap::Submaps() const {
  std::vector<SubmapInfo> infos;
  for (const std::shared_ptr<Tile>& t : state_->index.Leaves()) {
    absl::ReaderMutexLock lock(&t->mutex);
    const double side = state_->index.SideAt(t->key.level);
    SubmapInfo info;
    info.level = t->key.level;
    info.tile_x = t->key.x;
    info.tile_y = t->key.y;
    info.min_x = t->key.x * side;
    info.min_y = t->key.y * side;
    info.max_x = info.min_x + side;
    info.max_y = info.min_y + side;
    info.observations = t->submap.size();
    infos.push_back(info);
  }
  return infos;
}

MapStatistics OccupancyMap::Statistics() const {
  MapStatistics stats;
  const MapCounters& counters = state_->counters;
  stats.scans = counters.scans;
  stats.scans_gated = counters.scans_gated;
  stats.beams_used = counters.beams_used;
  stats.invalid_readings = counters.invalid;
  stats.no_return_readings = counters.no_return;
  stats.candidates = counters.candidates;
  stats.refused_full = counters.refused_full;
  for (const std::shared_ptr<Tile>& tile : state_->index.Leaves()) {
    absl::ReaderMutexLock lock(&tile->mutex);
    stats.observations += tile->submap.size();
    ++stats.submaps;
  }
  if (state_->class_layer != nullptr) stats.labelled_hits = state_->class_layer->num_points();
  stats.held_out_records = state_->held_out.size();
  const std::shared_ptr<const MapModel> model = state_->index.model();
  stats.held_out_log_loss =
      state_->held_out.MeanLogLoss(model->calibration, model->evidence_weight);
  const map_internal::FactorStatistics factors = state_->index.factor_statistics();
  stats.resident_factors = factors.resident_factors;
  stats.resident_factor_bytes = factors.resident_bytes;
  stats.factor_evictions = factors.evictions;
  stats.factor_rebuilds = factors.rebuilds;
  if (state_->evidence != nullptr) {
    stats.evidence_cells = state_->evidence->cells();
    stats.evidence_bytes = state_->evidence->bytes();
    stats.evidence_refused_points = state_->evidence->refused_points();
  }
  return stats;
}

MapHyperparameters OccupancyMap::hyperparameters() const {
  std::shared_ptr<const MapModel> model = state_->index.model();
  return {
      model->prototype->GetHyperparameters(), model->calibration,
      state_->evidence != nullptr ? std::optional<double>(model->evidence_weight) : std::nullopt};
}

std::vector<std::string> OccupancyMap::HyperparameterNames() const {
  std::shared_ptr<const MapModel> model = state_->index.model();
  std::vector<std::string> names = model->prototype->kernel().ParameterNames();
  names.push_back("log_noise_variance");
  return names;
}

absl::Status OccupancyMap::SetHyperparameters(const MapHyperparameters& hyperparameters) {
  if (hyperparameters.evidence_weight.has_value() && state_->evidence == nullptr) {
    return absl::InvalidArgumentError(
        "evidence_weight: the map has no evidence layer (map.evidence.enabled is false)");
  }
  absl::MutexLock writer(&state_->writer_mutex);
  return state_->ApplyHyperparameters(hyperparameters);
}

void OccupancyMap::Reset() {
  MapState& state = *state_;
  absl::MutexLock writer(&state.writer_mutex);
  state.index.Clear();
  state.sensor_models.clear();
  state.reservoir.Clear();
  state.held_out.Clear();
  state.counters.Store({});
  if (state.class_layer != nullptr) state.class_layer->Reset();
  if (state.evidence != nullptr) state.evidence->Clear();
  state.journal.RecordEverything();
}

std::uint64_t OccupancyMap::version() const { return state_->journal.version(); }

MapChanges OccupancyMap::ChangesSince(std::uint64_t since) const {
  const map_internal::ChangeJournal::Since journalled = state_->journal.ChangesSince(since);
  MapChanges changes;
  changes.version = journalled.version;
  changes.everything = journalled.everything;
  changes.calibration = journalled.calibration;
  // A query asks every leaf that meets the square of half-side 1.5 committee_margin around its
  // point (tile_index.h), so a leaf's data reach that far beyond its square; a hair more keeps
  // points on the edge inside.
  // The evidence layer's tiles are those of its changed cells, and a point's p reads the cells
  // within one cell of it.
  const double evidence_reach =
      state_->evidence != nullptr ? state_->options.evidence.resolution : 0.0;
  const double reach = std::max(1.5 * state_->options.committee_margin, evidence_reach) + 1e-9;
  for (const map_internal::TileKey& key : journalled.leaves) {
    const double side = state_->index.SideAt(key.level);
    changes.regions.push_back({key.x * side - reach, key.y * side - reach,
                               (key.x + 1) * side + reach, (key.y + 1) * side + reach});
  }
  return changes;
}

std::uint64_t OccupancyMap::WaitForChange(std::uint64_t since, double timeout_seconds) const {
  return state_->journal.WaitForChange(since, absl::Seconds(std::max(0.0, timeout_seconds)));
}

}  // namespace gpmap
