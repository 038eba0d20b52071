// OccupancyMap::QueryPaths(): what a planner asks of a path. p at samples along each polyline
// (its largest value and where it first reaches the occupied threshold), and for each segment
// the latent function's average along it. The segment is cut where it crosses the grid of the
// deepest quadtree level, so that each piece lies in one leaf's square; every submap near a
// piece predicts the piece's average as a line observation (observation_covariance.h: the
// point-segment covariance is the kernel's mean over the segment), and the committee fuses
// those against the prior variance of that average, with the weights a point query gives at
// the piece's nearest approach to each submap. The segment's mean is the length-weighted mean
// of its pieces' (exact: the average is linear); its standard deviation likewise, which treats
// the pieces as fully correlated, an upper bound on the variance (exact for one piece). Where
// one submap answers, the average equals the mean of the point answers along the segment
// (tested against quadrature).
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "gpmap/map/occupancy_map.h"
#include "occupancy_map_internal.h"

namespace gpmap {

using map_internal::PredictWith;
using map_internal::QueryExperts;

namespace {

// The averages' integrals, finer than the map's own (which suit observations): quadrature
// throughout, 24 nodes per length scale. The tabulated Matern line integrals and the default
// 6 nodes are good to ~1e-8 of the prior variance, but K^-1 y of a smooth map multiplies that
// error by its size; the path test asks for 1e-6 of the quadrature of point means.
// What a piece of segment counts against max_samples.
constexpr double kPieceCost = 100.0;

QuadratureOptions PathQuadrature() {
  QuadratureOptions quadrature;
  quadrature.nodes_per_length_scale = 12.0;
  quadrature.min_order = 8;
  quadrature.max_order = 1024;
  quadrature.use_closed_forms = false;
  return quadrature;
}

}  // namespace

absl::StatusOr<std::vector<PathQueryResult>> OccupancyMap::QueryPaths(
    const std::vector<Eigen::Matrix2Xd>& paths, double spacing, std::int64_t max_samples) const {
  const OccupancyMapOptions& options = state_->options;
  if (!(spacing > 0.0) || !std::isfinite(spacing))
    return absl::InvalidArgumentError("spacing must be positive and finite");
  if (options.fusion == FusionKind::kFull) {
    return absl::FailedPreconditionError(
        "path checks need map.fusion slim or robust (the full BCM fuses points jointly)");
  }
  if (options.non_stationary.enabled) {
    return absl::FailedPreconditionError(
        "path checks are not available on a non-stationary map (map.non_stationary.enabled)");
  }
  // Samples: every vertex, and ceil(length / spacing) - 1 points between each pair. Pieces:
  // each segment's crossings of the deepest level's grid lines, plus one.
  const double cell = std::ldexp(options.tile_size, -options.max_split_depth);
  double total = 0.0, crossings = 0.0;
  int segments = 0;
  for (size_t p = 0; p < paths.size(); ++p) {
    const Eigen::Matrix2Xd& path = paths[p];
    if (path.cols() == 0) {
      return absl::InvalidArgumentError("path " + std::to_string(p) + " has no vertex");
    }
    if (!path.allFinite()) {
      return absl::InvalidArgumentError("path " + std::to_string(p) +
                                        " has a vertex that is not finite");
    }
    total += 1.0;
    for (Eigen::Index k = 0; k + 1 < path.cols(); ++k) {
      total += std::max(1.0, std::ceil((path.col(k + 1) - path.col(k)).norm() / spacing));
      crossings += 1.0 + (path.col(k + 1) - path.col(k)).cwiseAbs().sum() / cell + 2.0;
      ++segments;
    }
  }
  if (total > static_cast<double>(max_samples)) {
    return absl::InvalidArgumentError(
        "the paths make " + std::to_string(static_cast<std::int64_t>(std::min(total, 9e18))) +
        " samples at this spacing; at most " + std::to_string(max_samples) +
        " (raise spacing or split the request)");
  }
  // A piece costs line integrals against every observation near it, some hundred times a
  // sample's prediction: at most a hundredth of max_samples of them.
  if (crossings > static_cast<double>(max_samples) / kPieceCost) {
    return absl::InvalidArgumentError(
        "the paths' segments cross about " +
        std::to_string(static_cast<std::int64_t>(std::min(crossings, 9e18))) +
        " cells of the map; at most " +
        std::to_string(static_cast<std::int64_t>(static_cast<double>(max_samples) / kPieceCost)) +
        " (a hundredth of the sample limit; split the request)");
  }
  // p at the samples, all paths in one query.
  Eigen::Matrix2Xd samples(2, static_cast<Eigen::Index>(total));
  std::vector<Eigen::Index> first_sample(paths.size() + 1, 0);
  Eigen::Index at = 0;
  for (size_t p = 0; p < paths.size(); ++p) {
    const Eigen::Matrix2Xd& path = paths[p];
    first_sample[p] = at;
    samples.col(at++) = path.col(0);
    for (Eigen::Index k = 0; k + 1 < path.cols(); ++k) {
      const Eigen::Vector2d a = path.col(k), b = path.col(k + 1);
      const int steps = static_cast<int>(std::max(1.0, std::ceil((b - a).norm() / spacing)));
      for (int i = 1; i <= steps; ++i) {
        samples.col(at++) = i == steps ? b : Eigen::Vector2d(a + (b - a) * (double(i) / steps));
      }
    }
  }
  first_sample[paths.size()] = at;
  absl::StatusOr<OccupancyQueryResult> sampled = Query(samples);
  if (!sampled.ok()) return sampled.status();

  // The segments' averages, from pieces: each segment cut where it crosses the grid of the
  // deepest quadtree level, so that a piece lies in one leaf's square (or in none).
  std::vector<double> piece_columns;  // x0, y0, x1, y1 per piece
  std::vector<double> piece_weights;  // the piece's share of its segment's length
  std::vector<int> first_piece(segments + 1, 0);
  int s = 0;
  for (const Eigen::Matrix2Xd& path : paths) {
    for (Eigen::Index k = 0; k + 1 < path.cols(); ++k, ++s) {
      first_piece[s] = static_cast<int>(piece_weights.size());
      const Eigen::Vector2d a = path.col(k), b = path.col(k + 1);
      if (a == b) {  // a repeated vertex: one piece, a point
        piece_columns.insert(piece_columns.end(), {a.x(), a.y(), a.x(), a.y()});
        piece_weights.push_back(1.0);
        continue;
      }
      std::vector<double> cuts = {0.0, 1.0};
      for (int axis = 0; axis < 2; ++axis) {
        const double from = std::min(a[axis], b[axis]), to = std::max(a[axis], b[axis]);
        if (to == from) continue;
        // Counted, not stepped in doubles: far from the origin adding 1 to a line index can
        // leave it unchanged.
        const double first_line = std::floor(from / cell) + 1.0;
        const auto lines = static_cast<std::int64_t>((to - from) / cell) + 2;
        for (std::int64_t i = 0; i < lines; ++i) {
          const double line = (first_line + static_cast<double>(i)) * cell;
          if (!(line < to)) break;
          if (line > from)
            cuts.push_back(std::clamp((line - a[axis]) / (b[axis] - a[axis]), 0.0, 1.0));
        }
      }
      std::sort(cuts.begin(), cuts.end());
      for (size_t c = 0; c + 1 < cuts.size(); ++c) {
        if (cuts[c + 1] <= cuts[c]) continue;  // a corner crossed on both axes at once
        const Eigen::Vector2d from = a + (b - a) * cuts[c], to = a + (b - a) * cuts[c + 1];
        piece_columns.insert(piece_columns.end(), {from.x(), from.y(), to.x(), to.y()});
        piece_weights.push_back(cuts[c + 1] - cuts[c]);
      }
    }
  }
  first_piece[segments] = static_cast<int>(piece_weights.size());
  const int pieces = static_cast<int>(piece_weights.size());
  const Eigen::Map<const Eigen::Matrix4Xd> ends(piece_columns.data(), 4, pieces);
  auto as_observations = [&](const std::vector<int>& indices) {
    Observations o(2);
    for (int q : indices) {
      const double a[2] = {ends(0, q), ends(1, q)}, b[2] = {ends(2, q), ends(3, q)};
      if (a[0] == b[0] && a[1] == b[1]) {
        o.AddPoint(a, 0.0);  // a repeated vertex: its average is its value
      } else {
        o.AddSegment(a, b, 0.0);
      }
    }
    return o;
  };
  const QueryExperts experts = state_->index.CollectSegmentExperts(ends, options.committee_margin);
  const QuadratureOptions quadrature = PathQuadrature();
  std::vector<double> means(experts.offsets[pieces]), variances(experts.offsets[pieces]);
  tbb::parallel_for(0, static_cast<int>(experts.tiles.size()), [&](int e) {
    const Observations batch = as_observations(experts.queries[e]);
    const Prediction prediction =
        PredictWith(state_->index, *experts.tiles[e], *experts.model,
                    [&](const Submap& submap) { return submap.gp().Predict(batch, quadrature); });
    for (size_t i = 0; i < experts.queries[e].size(); ++i) {
      means[experts.slots[e][i]] = prediction.mean[i];
      variances[experts.slots[e][i]] = prediction.variance[i];
    }
  });
  state_->index.EnforceBudget();
  std::vector<int> all(pieces);
  for (int q = 0; q < pieces; ++q) all[q] = q;
  const Eigen::VectorXd prior =
      ObservationCovariance(experts.model->prototype->kernel(), quadrature)
          .PriorVariances(as_observations(all));
  // Each piece's committee, then the segment: its mean is the length-weighted mean of its
  // pieces' (exactly, the average being linear); its standard deviation likewise, which takes
  // the pieces' averages as fully correlated: exact for one piece, an upper bound otherwise
  // (the committee does not know how two pieces' averages covary).
  std::vector<double> segment_mean(segments, 0.0), segment_deviation(segments, 0.0);
  for (int q = 0; q < segments; ++q) {
    for (int piece = first_piece[q]; piece < first_piece[q + 1]; ++piece) {
      const int first = experts.offsets[piece], count = experts.offsets[piece + 1] - first;
      const FusedEstimate fused =
          FusePoint(means.data() + first, variances.data() + first, count, prior[piece],
                    options.fusion, 0.0, experts.weights.data() + first);
      segment_mean[q] += piece_weights[piece] * fused.mean;
      segment_deviation[q] += piece_weights[piece] * std::sqrt(fused.variance);
    }
  }

  std::vector<PathQueryResult> results(paths.size());
  s = 0;
  for (size_t p = 0; p < paths.size(); ++p) {
    PathQueryResult& result = results[p];
    result.first_occupied_x = result.first_occupied_y = std::numeric_limits<double>::quiet_NaN();
    bool reached = false;
    for (Eigen::Index i = first_sample[p]; i < first_sample[p + 1]; ++i) {
      const double probability = sampled->probability[i];
      result.max_probability = std::max(result.max_probability, probability);
      if (!reached && probability >= options.occupied_threshold) {
        reached = true;
        result.first_occupied_x = samples(0, i);
        result.first_occupied_y = samples(1, i);
      }
    }
    for (Eigen::Index k = 0; k + 1 < paths[p].cols(); ++k, ++s) {
      const double mean = segment_mean[s], variance = segment_deviation[s] * segment_deviation[s];
      result.segment_mean.push_back(mean);
      result.segment_variance.push_back(variance);
      result.segment_free_probability.push_back(
          1.0 - ProbitProbability(mean, variance, experts.model->calibration));
    }
  }
  return results;
}

}  // namespace gpmap
