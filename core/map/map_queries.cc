// OccupancyMap's queries: the experts of each point (every leaf within committee_margin), their
// predictions, the committee (slim or robust per point, or the full BCM jointly), then the
// probit of eq 4.4 and the class. See occupancy_map_internal.h for the other parts.
#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "gpmap/map/occupancy_map.h"
#include "occupancy_map_internal.h"

namespace gpmap {
namespace {

using map_internal::MapModel;
using map_internal::PredictWith;
using map_internal::QueryExperts;
using map_internal::Tile;
using map_internal::TileIndex;

// The latent prior variance at each query point; one value for all of them unless the full
// BCM needs the prior at every point (stationary kernels have the same everywhere).
Eigen::VectorXd PriorVariances(const MapModel& model, const Observations& all, bool per_point) {
  if (per_point) return model.prototype->covariance().PriorVariances(all);
  Observations probe(2);
  const double origin[2] = {0.0, 0.0};
  probe.AddPoint(origin, 0.0);
  return model.prototype->covariance().PriorVariances(probe);
}

// Every expert that covers any point predicts all of them jointly; the full BCM fuses them.
absl::Status FuseJointly(TileIndex& index, const QueryExperts& experts, const Observations& all,
                         OccupancyQueryResult* result) {
  if (experts.tiles.empty()) return absl::OkStatus();
  std::vector<Prediction> predictions(experts.tiles.size());
  tbb::parallel_for(0, static_cast<int>(experts.tiles.size()), [&](int e) {
    predictions[e] = PredictWith(
        index, *experts.tiles[e], *experts.model,
        [&](const Submap& submap) { return submap.gp().Predict(all, /*full_covariance=*/true); });
  });
  const Eigen::MatrixXd prior = experts.model->prototype->covariance().Matrix(all);
  absl::StatusOr<Prediction> fused = FuseFull(predictions, prior);
  if (!fused.ok()) return fused.status();
  result->mean = fused->mean;
  result->variance = fused->variance;
  return absl::OkStatus();
}

// Each expert predicts its own points (variances only); each point fuses its experts.
void FusePerPoint(TileIndex& index, const QueryExperts& experts,
                  const Eigen::Ref<const Eigen::Matrix2Xd>& points,
                  const Eigen::VectorXd& prior_variance, FusionKind kind,
                  OccupancyQueryResult* result) {
  const int m = static_cast<int>(points.cols());
  std::vector<double> means(experts.offsets[m]), variances(experts.offsets[m]);
  tbb::parallel_for(0, static_cast<int>(experts.tiles.size()), [&](int e) {
    const std::vector<int>& queries = experts.queries[e];
    Observations batch(2);
    for (int q : queries) batch.AddPoint(points.col(q).data(), 0.0);
    const Prediction prediction =
        PredictWith(index, *experts.tiles[e], *experts.model,
                    [&](const Submap& submap) { return submap.Predict(batch); });
    for (size_t i = 0; i < queries.size(); ++i) {
      const int at = experts.slots[e][i];
      means[at] = prediction.mean[i];
      variances[at] = prediction.variance[i];
    }
  });
  for (int q = 0; q < m; ++q) {
    const int first = experts.offsets[q], count = experts.offsets[q + 1] - first;
    if (count == 0) continue;
    const double prior = prior_variance.size() == 1 ? prior_variance[0] : prior_variance[q];
    const FusedEstimate estimate = FusePoint(&means[first], &variances[first], count, prior, kind,
                                             0.0, &experts.weights[first]);
    result->mean[q] = estimate.mean;
    result->variance[q] = estimate.variance;
  }
}

// FusePerPoint() with the gradients: each expert predicts its points with the gradients of its
// mean and variance, and each point fuses them with those of its committee weights.
absl::Status FusePerPointWithGradients(TileIndex& index, const QueryExperts& experts,
                                       const Eigen::Ref<const Eigen::Matrix2Xd>& points,
                                       double prior_variance, FusionKind kind,
                                       OccupancyQueryResult* result) {
  const int m = static_cast<int>(points.cols());
  const int slots = experts.offsets[m];
  std::vector<double> means(slots), variances(slots), mean_gradients(2 * slots),
      variance_gradients(2 * slots);
  std::vector<absl::Status> statuses(experts.tiles.size());
  tbb::parallel_for(0, static_cast<int>(experts.tiles.size()), [&](int e) {
    const std::vector<int>& queries = experts.queries[e];
    Observations batch(2);
    for (int q : queries) batch.AddPoint(points.col(q).data(), 0.0);
    Eigen::MatrixXd mean_gradient, variance_gradient;
    const Prediction prediction =
        PredictWith(index, *experts.tiles[e], *experts.model, [&](const Submap& submap) {
          absl::StatusOr<Prediction> predicted =
              submap.gp().PredictWithGradients(batch, &mean_gradient, &variance_gradient);
          if (predicted.ok()) return *std::move(predicted);
          statuses[e] = predicted.status();
          return Prediction{};
        });
    if (!statuses[e].ok()) return;
    for (size_t i = 0; i < queries.size(); ++i) {
      const int at = experts.slots[e][i];
      means[at] = prediction.mean[i];
      variances[at] = prediction.variance[i];
      for (int k = 0; k < 2; ++k) {
        mean_gradients[2 * at + k] = mean_gradient(k, i);
        variance_gradients[2 * at + k] = variance_gradient(k, i);
      }
    }
  });
  for (const absl::Status& status : statuses) {
    if (!status.ok()) return status;
  }
  for (int q = 0; q < m; ++q) {
    const int first = experts.offsets[q], count = experts.offsets[q + 1] - first;
    const FusedEstimate estimate = FusePointWithGradient(
        means.data() + first, variances.data() + first, mean_gradients.data() + 2 * first,
        variance_gradients.data() + 2 * first, count, 2, prior_variance, kind,
        experts.weights.data() + first, experts.weight_gradients.data() + 2 * first,
        result->mean_gradient.col(q).data(), result->variance_gradient.col(q).data());
    result->mean[q] = estimate.mean;
    result->variance[q] = estimate.variance;
  }
  return absl::OkStatus();
}

}  // namespace

double OccupancyMap::Probability(double mean, double variance, double evidence) const {
  return Probability(Eigen::VectorXd::Constant(1, mean), Eigen::VectorXd::Constant(1, variance),
                     Eigen::VectorXd::Constant(1, evidence))[0];
}

Eigen::VectorXd OccupancyMap::Probability(const Eigen::Ref<const Eigen::VectorXd>& mean,
                                          const Eigen::Ref<const Eigen::VectorXd>& variance,
                                          const Eigen::Ref<const Eigen::VectorXd>& evidence) const {
  const std::shared_ptr<const MapModel> model = state_->index.model();
  Eigen::VectorXd p(mean.size());
  for (Eigen::Index i = 0; i < mean.size(); ++i) {
    p[i] = ProbitProbability(mean[i], variance[i], model->calibration);
    if (state_->evidence != nullptr) {
      p[i] = map_internal::PoolProbabilities(p[i], evidence.size() > 0 ? evidence[i] : 0.5,
                                             model->evidence_weight);
    }
  }
  return p;
}

OccupancyClass OccupancyMap::Classify(double probability) const {
  const OccupancyMapOptions& options = state_->options;
  if (probability >= options.occupied_threshold) return OccupancyClass::kOccupied;
  if (probability <= options.free_threshold) return OccupancyClass::kFree;
  return OccupancyClass::kUnknown;
}

absl::StatusOr<OccupancyQueryResult> OccupancyMap::Query(
    const Eigen::Ref<const Eigen::Matrix2Xd>& points, const QueryOptions& query) const {
  const OccupancyMapOptions& options = state_->options;
  const int m = static_cast<int>(points.cols());
  if (!points.allFinite()) return absl::InvalidArgumentError("query points must be finite");
  const bool full = options.fusion == FusionKind::kFull;
  if (full && m > options.max_full_fusion_points) {
    return absl::InvalidArgumentError("full BCM fusion takes at most " +
                                      std::to_string(options.max_full_fusion_points) +
                                      " points per query; split the batch or use slim");
  }
  if (query.gradients && full) {
    return absl::FailedPreconditionError(
        "gradients need map.fusion slim or robust (the full BCM fuses points jointly)");
  }
  if (query.gradients && options.non_stationary.enabled) {
    return absl::FailedPreconditionError(
        "gradients are not available on a non-stationary map (map.non_stationary.enabled)");
  }
  const QueryExperts experts =
      state_->index.CollectExperts(points, options.committee_margin, query.gradients);
  if (query.gradients && !experts.model->prototype->kernel().HasInputGradient()) {
    return absl::FailedPreconditionError("the map's kernel " +
                                         experts.model->prototype->kernel().Describe() +
                                         " has no gradient with respect to its inputs");
  }
  Observations all(2);
  if (full) {
    for (int q = 0; q < m; ++q) all.AddPoint(points.col(q).data(), 0.0);
  }
  const Eigen::VectorXd prior_variance = PriorVariances(*experts.model, all, full);
  OccupancyQueryResult result;
  result.mean = Eigen::VectorXd::Zero(m);
  result.variance.resize(m);
  for (int q = 0; q < m; ++q) {
    result.variance[q] = prior_variance.size() == 1 ? prior_variance[0] : prior_variance[q];
  }
  if (full) {
    if (absl::Status status = FuseJointly(state_->index, experts, all, &result); !status.ok())
      return status;
  } else if (query.gradients) {
    result.mean_gradient.setZero(2, m);
    result.variance_gradient.setZero(2, m);
    if (absl::Status status = FusePerPointWithGradients(state_->index, experts, points,
                                                        prior_variance[0], options.fusion, &result);
        !status.ok()) {
      return status;
    }
  } else {
    FusePerPoint(state_->index, experts, points, prior_variance, options.fusion, &result);
  }
  state_->index.EnforceBudget();
  result.probability.resize(m);
  result.classes.resize(m);
  for (int q = 0; q < m; ++q) {
    result.probability[q] =
        ProbitProbability(result.mean[q], result.variance[q], experts.model->calibration);
    result.classes[q] = Classify(result.probability[q]);
  }
  if (query.gradients) {
    result.probability_gradient.resize(2, m);
    for (int q = 0; q < m; ++q) {
      for (int k = 0; k < 2; ++k) {
        result.probability_gradient(k, q) = ProbitProbabilityDerivative(
            result.mean[q], result.variance[q], result.mean_gradient(k, q),
            result.variance_gradient(k, q), experts.model->calibration);
      }
    }
  }
  if (state_->evidence != nullptr) {
    // The pool of the probit and the evidence layer's p; its gradient by the chain rule.
    Eigen::Matrix2Xd evidence_gradient;
    state_->evidence->Probability(points, &result.evidence_probability,
                                  query.gradients ? &evidence_gradient : nullptr);
    const double weight = experts.model->evidence_weight;
    for (int q = 0; q < m; ++q) {
      std::array<double, 3> derivative;
      const double pooled =
          map_internal::PoolProbabilities(result.probability[q], result.evidence_probability[q],
                                          weight, query.gradients ? &derivative : nullptr);
      if (query.gradients) {
        result.probability_gradient.col(q) = derivative[0] * result.probability_gradient.col(q) +
                                             derivative[1] * evidence_gradient.col(q);
      }
      result.probability[q] = pooled;
      result.classes[q] = Classify(pooled);
    }
  }
  return result;
}

GridSpec GridSpec::Covering(double min_x, double min_y, double max_x, double max_y,
                            double resolution) {
  GridSpec grid;
  grid.min_x = min_x;
  grid.min_y = min_y;
  grid.resolution = resolution;
  grid.width = std::max(1, static_cast<int>(std::ceil((max_x - min_x) / resolution - 1e-9)));
  grid.height = std::max(1, static_cast<int>(std::ceil((max_y - min_y) / resolution - 1e-9)));
  return grid;
}

GridValues GridSpec::Values() const {
  GridValues values;
  values.width = width;
  values.height = height;
  values.min_x = min_x;
  values.min_y = min_y;
  values.resolution = resolution;
  return values;
}

absl::StatusOr<OccupancyQueryResult> OccupancyMap::QueryGrid(const GridSpec& grid,
                                                             std::int64_t max_cells) const {
  if (!(grid.resolution > 0.0) || !std::isfinite(grid.resolution) || !std::isfinite(grid.min_x) ||
      !std::isfinite(grid.min_y)) {
    return absl::InvalidArgumentError("grid resolution must be positive and the origin finite");
  }
  if (grid.width < 1 || grid.height < 1) {
    return absl::InvalidArgumentError("grid width and height must be >= 1");
  }
  if (grid.cells() > max_cells) {
    return absl::InvalidArgumentError("grid has " + std::to_string(grid.cells()) +
                                      " cells, more than the limit of " +
                                      std::to_string(max_cells));
  }
  // Batches of whole rows: at most max_full_fusion_points cells for the full BCM, about a
  // million otherwise (bounded temporaries however large the grid).
  const int rows_per_batch = state_->options.fusion == FusionKind::kFull
                                 ? std::max(1, state_->options.max_full_fusion_points / grid.width)
                                 : std::max(1, 1'000'000 / grid.width);
  if (state_->options.fusion == FusionKind::kFull &&
      grid.width > state_->options.max_full_fusion_points) {
    return absl::InvalidArgumentError("grid rows are wider than max_full_fusion_points");
  }
  OccupancyQueryResult result;
  const std::int64_t cells = grid.cells();
  result.probability.resize(cells);
  result.mean.resize(cells);
  result.variance.resize(cells);
  result.classes.resize(cells);
  for (int row = 0; row < grid.height; row += rows_per_batch) {
    const int rows = std::min(rows_per_batch, grid.height - row);
    Eigen::Matrix2Xd points(2, static_cast<Eigen::Index>(rows) * grid.width);
    for (int j = 0; j < rows; ++j) {
      for (int i = 0; i < grid.width; ++i) {
        points(0, j * grid.width + i) = grid.min_x + (i + 0.5) * grid.resolution;
        points(1, j * grid.width + i) = grid.min_y + (row + j + 0.5) * grid.resolution;
      }
    }
    absl::StatusOr<OccupancyQueryResult> part = Query(points);
    if (!part.ok()) return part.status();
    const std::int64_t offset = static_cast<std::int64_t>(row) * grid.width;
    const Eigen::Index count = points.cols();
    result.probability.segment(offset, count) = part->probability;
    if (part->evidence_probability.size() > 0) {
      if (result.evidence_probability.size() == 0) result.evidence_probability.resize(cells);
      result.evidence_probability.segment(offset, count) = part->evidence_probability;
    }
    result.mean.segment(offset, count) = part->mean;
    result.variance.segment(offset, count) = part->variance;
    std::copy(part->classes.begin(), part->classes.end(), result.classes.begin() + offset);
  }
  return result;
}

absl::StatusOr<std::vector<Frontier>> OccupancyMap::QueryFrontiers(const GridSpec& grid,
                                                                   int min_cells,
                                                                   std::int64_t max_cells) const {
  absl::StatusOr<OccupancyQueryResult> values = QueryGrid(grid, max_cells);
  if (!values.ok()) return values.status();
  std::vector<Frontier> frontiers = FindFrontiers(
      values->probability, grid.width, grid.height, grid.min_x, grid.min_y, grid.resolution,
      state_->options.free_threshold, state_->options.occupied_threshold);
  std::erase_if(frontiers, [min_cells](const Frontier& f) {
    return static_cast<std::int64_t>(f.cells.size()) < min_cells;
  });
  return frontiers;
}

std::vector<TileLengthScales> OccupancyMap::LengthScaleFields() const {
  std::vector<TileLengthScales> out;
  for (const auto& [tile, field] : state_->index.model()->fields)
    out.push_back({tile.first, tile.second, field.log_offsets});
  return out;
}

absl::StatusOr<Eigen::VectorXd> OccupancyMap::LocalLengthScales(
    const Eigen::Ref<const Eigen::Matrix2Xd>& points) const {
  if (!state_->options.non_stationary.enabled) {
    return absl::FailedPreconditionError(
        "this map is stationary (map.non_stationary.enabled is false)");
  }
  if (!points.allFinite()) return absl::InvalidArgumentError("points must be finite");
  std::shared_ptr<const MapModel> model = state_->index.model();
  const auto& base = static_cast<const StationaryKernel&>(model->prototype->kernel());
  Eigen::VectorXd lengths(points.cols());
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    const map_internal::TileKey key = state_->index.KeyAt(0, points(0, i), points(1, i));
    auto it = model->fields.find({key.x, key.y});
    lengths[i] = it == model->fields.end()
                     ? base.length_scale().ShortestLength()
                     : static_cast<const NonStationaryKernel&>(it->second.prototype->kernel())
                           .LocalLength(points.col(i).data());
  }
  return lengths;
}

}  // namespace gpmap
