#include "candidates.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace gpmap::map_internal {
namespace {

// Points at (k + 1/2) spacing from the sensor, so a beam's points do not depend on tiles.
void AddFreePoints(const OccupancyMapOptions& options, const double* a, const double* b,
                   double target, double noise, Observations* out) {
  const double dx = b[0] - a[0], dy = b[1] - a[1];
  const double length = std::hypot(dx, dy);
  auto add_point = [&](double x, double y) {
    const double p[2] = {x, y};
    out->AddPoint(p, target, noise);
  };
  const double spacing = options.free_point_spacing;
  const int count = static_cast<int>(std::floor(length / spacing + 0.5));
  if (count == 0) {
    add_point(a[0] + 0.5 * dx, a[1] + 0.5 * dy);
    return;
  }
  for (int k = 0; k < count; ++k) {
    const double t = std::min((k + 0.5) * spacing, length) / length;
    add_point(a[0] + t * dx, a[1] + t * dy);
  }
}

// Cut at every tile border the beam crosses, then split long pieces evenly.
void AddFreeSegments(const OccupancyMapOptions& options, const double* a, const double* b,
                     double target, double noise, std::vector<double>* cuts, Observations* out) {
  const double tile = options.tile_size;
  const double dx = b[0] - a[0], dy = b[1] - a[1];
  const double length = std::hypot(dx, dy);
  cuts->assign({0.0, 1.0});
  for (int axis = 0; axis < 2; ++axis) {
    const double from = a[axis], to = b[axis];
    if (from == to) continue;
    const double lo = std::min(from, to), hi = std::max(from, to);
    for (double border = std::ceil(lo / tile) * tile; border < hi; border += tile) {
      const double t = (border - from) / (to - from);
      if (t > 0.0 && t < 1.0) cuts->push_back(t);
    }
  }
  std::sort(cuts->begin(), cuts->end());
  for (size_t c = 0; c + 1 < cuts->size(); ++c) {
    const double t0 = (*cuts)[c], t1 = (*cuts)[c + 1];
    const double piece = (t1 - t0) * length;
    if (piece <= 1e-9) continue;
    const int parts = std::max(1, static_cast<int>(std::ceil(piece / options.max_segment_length)));
    for (int k = 0; k < parts; ++k) {
      const double u0 = t0 + (t1 - t0) * k / parts, u1 = t0 + (t1 - t0) * (k + 1) / parts;
      const double s[2] = {a[0] + u0 * dx, a[1] + u0 * dy};
      const double e[2] = {a[0] + u1 * dx, a[1] + u1 * dy};
      out->AddSegment(s, e, target, noise);
    }
  }
}

}  // namespace

Observations MakeCandidates(const OccupancyMapOptions& options, const Observations& observations) {
  Observations out(2);
  std::vector<double> cuts;
  for (int i = 0; i < observations.size(); ++i) {
    const double* a = observations.start(i);
    const double* b = observations.end(i);
    const double target = observations.target(i);
    const double noise = observations.noise_variance(i);
    if (!observations.is_segment(i) || std::hypot(b[0] - a[0], b[1] - a[1]) == 0.0) {
      out.AddPoint(a, target, noise);
    } else if (options.free_space == FreeSpaceModel::kPoints) {
      AddFreePoints(options, a, b, target, noise, &out);
    } else {
      AddFreeSegments(options, a, b, target, noise, &cuts, &out);
    }
  }
  return out;
}

std::int64_t CandidateBound(const OccupancyMapOptions& options, const LaserScan& scan) {
  // An upper bound of what MakeCandidates() makes of the sensor model's observations.
  const SensorModelOptions& sensor = options.sensor;
  const double range_limit = sensor.RangeLimit(scan);
  auto free_candidates = [&](double length) -> std::int64_t {
    if (!(length > 0.0)) return 0;
    if (options.free_space == FreeSpaceModel::kPoints) {
      return std::max<std::int64_t>(
          1, static_cast<std::int64_t>(length / options.free_point_spacing + 0.5));
    }
    // Pieces of at most max_segment_length, and a cut at each tile border crossed on each axis.
    return static_cast<std::int64_t>(length / options.max_segment_length) + 1 +
           2 * (static_cast<std::int64_t>(length / options.tile_size) + 1);
  };
  std::int64_t bound = 0;
  for (size_t i = 0; i < scan.ranges.size(); i += static_cast<size_t>(sensor.beam_stride)) {
    const double range = scan.ranges[i];
    if (!std::isfinite(range) || range < scan.range_min) continue;
    if (range >= range_limit) {
      if (sensor.usable_range > 0.0)
        bound += free_candidates(std::min(sensor.usable_range, range_limit));
      continue;
    }
    bound += 1 + free_candidates(range - sensor.free_end_margin);
  }
  return bound;
}

}  // namespace gpmap::map_internal
