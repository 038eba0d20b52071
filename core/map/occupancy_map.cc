#include "gpmap/map/occupancy_map.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <numeric>
#include <optional>
#include <random>

#include "gpmap/gp/kernel_spec.h"
#include "gpmap/gp/learning.h"
#include "occupancy_map_internal.h"

namespace gpmap {

namespace {

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

bool Finite(double v) { return std::isfinite(v); }

// Both labels, the rarer at least 5 %: where the occupancy does not change, a constant explains
// the data and the marginal likelihood has nothing to learn from.
bool HoldsBothLabels(const Observations& observations) {
  int positives = 0;
  for (int i = 0; i < observations.size(); ++i) positives += observations.target(i) > 0.0 ? 1 : 0;
  return std::min(positives, observations.size() - positives) >= 0.05 * observations.size();
}

// `count` of the observations drawn without replacement, kept in their order.
Observations RandomSubset(const Observations& observations, int count, std::mt19937_64& random) {
  std::vector<int> indices(observations.size());
  std::iota(indices.begin(), indices.end(), 0);
  std::shuffle(indices.begin(), indices.end(), random);
  indices.resize(std::min(count, observations.size()));
  std::sort(indices.begin(), indices.end());
  return observations.Subset(indices);
}

}  // namespace

absl::Status OccupancyMapOptions::Validate() const {
  if (absl::Status status = sensor.Validate(); !status.ok()) return status;
  if (absl::Status status = classes.Validate(); !status.ok()) return status;
  if (absl::Status status = submap.Validate(); !status.ok()) return status;
  if (!(noise_variance > 0.0) || !Finite(noise_variance)) {
    return absl::InvalidArgumentError("noise_variance must be positive and finite");
  }
  if (!(calibration.alpha > 0.0) || !Finite(calibration.alpha) || !Finite(calibration.beta)) {
    return absl::InvalidArgumentError("calibration alpha must be positive, beta finite");
  }
  if (!(tile_size > 0.0) || !Finite(tile_size)) {
    return absl::InvalidArgumentError("tile_size must be positive and finite");
  }
  if (max_split_depth < 0 || max_split_depth > 10) {
    return absl::InvalidArgumentError("max_split_depth must be in [0, 10]");
  }
  if (!(committee_margin >= 0.0) || committee_margin > 0.5 * tile_size) {
    return absl::InvalidArgumentError("committee_margin must be in [0, tile_size / 2]");
  }
  if (!(free_point_spacing > 0.0) || !Finite(free_point_spacing)) {
    return absl::InvalidArgumentError("free_point_spacing must be positive and finite");
  }
  if (!(max_segment_length > 0.0) || !Finite(max_segment_length)) {
    return absl::InvalidArgumentError("max_segment_length must be positive and finite");
  }
  if (!(max_extent > 0.0) || !Finite(max_extent)) {
    return absl::InvalidArgumentError("max_extent must be positive and finite");
  }
  // Tile indices are ints at every level: the extent (and the beams beyond it) must fit.
  if ((max_extent + sensor.max_range) / std::ldexp(tile_size, -max_split_depth) > 1e9) {
    return absl::InvalidArgumentError(
        "max_extent is too large for tile_size and max_split_depth "
        "(more than 1e9 tiles across at the deepest level)");
  }
  if (max_beams_per_scan < 1) return absl::InvalidArgumentError("max_beams_per_scan must be >= 1");
  if (max_candidates_per_scan < 1) {
    return absl::InvalidArgumentError("max_candidates_per_scan must be >= 1");
  }
  if (training_reservoir_scans < 0) {
    return absl::InvalidArgumentError("training_reservoir_scans must be >= 0");
  }
  if (max_full_fusion_points < 1) {
    return absl::InvalidArgumentError("max_full_fusion_points must be >= 1");
  }
  if (!(free_threshold >= 0.0 && free_threshold < occupied_threshold &&
        occupied_threshold <= 1.0)) {
    return absl::InvalidArgumentError("thresholds must satisfy 0 <= free < occupied <= 1");
  }
  if (non_stationary.enabled) {
    if (absl::Status status = non_stationary.Validate(); !status.ok()) return status;
    if (free_space != FreeSpaceModel::kPoints) {
      return absl::InvalidArgumentError(
          "non_stationary needs free_space: points (the integral kernels "
          "of line observations are stationary only)");
    }
    if (fusion == FusionKind::kFull) {
      return absl::InvalidArgumentError(
          "non_stationary needs slim or robust fusion (the full BCM "
          "assumes one prior for all submaps)");
    }
  }
  return absl::OkStatus();
}

const char* FreeSpaceModelName(FreeSpaceModel model) {
  return model == FreeSpaceModel::kPoints ? "points" : "segments";
}

const char* FusionKindName(FusionKind kind) {
  switch (kind) {
    case FusionKind::kSlim:
      return "slim";
    case FusionKind::kRobust:
      return "robust";
    case FusionKind::kFull:
      return "full";
  }
  return "?";
}

bool ParseFreeSpaceModel(std::string_view name, FreeSpaceModel* model) {
  if (name == "points")
    *model = FreeSpaceModel::kPoints;
  else if (name == "segments")
    *model = FreeSpaceModel::kSegments;
  else
    return false;
  return true;
}

bool ParseFusionKind(std::string_view name, FusionKind* kind) {
  if (name == "slim")
    *kind = FusionKind::kSlim;
  else if (name == "robust")
    *kind = FusionKind::kRobust;
  else if (name == "full")
    *kind = FusionKind::kFull;
  else
    return false;
  return true;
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

absl::Status TrainingOptions::Validate() const {
  if (sample_size < 2) return absl::InvalidArgumentError("sample_size must be >= 2");
  if (max_per_submap < 2) return absl::InvalidArgumentError("max_per_submap must be >= 2");
  if (!(max_alpha > 1e-3) || !Finite(max_alpha)) {
    return absl::InvalidArgumentError("max_alpha must be finite and above 1e-3");
  }
  if (!(min_noise_variance > 0.0) || !(min_noise_variance < 1.0)) {
    return absl::InvalidArgumentError("min_noise_variance must be in (0, 1)");
  }
  if (!(log_range > 0.0) || !Finite(log_range)) {
    return absl::InvalidArgumentError("log_range must be positive and finite");
  }
  if (!learn_kernel && !learn_calibration && !learn_classes && !learn_length_scales) {
    return absl::InvalidArgumentError(
        "nothing to learn: enable learn_kernel, learn_calibration, learn_classes or "
        "learn_length_scales");
  }
  if (class_sample < 2) return absl::InvalidArgumentError("class_sample must be >= 2");
  return absl::OkStatus();
}

// ---------------------------------------------------------------------------------------------

OccupancyMap::OccupancyMap(OccupancyMapOptions options, std::unique_ptr<GaussianProcess> prototype)
    : options_(std::move(options)) {
  auto model = std::make_shared<Model>();
  model->prototype = std::move(prototype);
  model->calibration = options_.calibration;
  model_ = std::move(model);
}

OccupancyMap::~OccupancyMap() = default;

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
  auto prototype = std::make_unique<GaussianProcess>(std::move(*kernel), gp_options);
  std::unique_ptr<ClassLayer> class_layer;
  if (options.classes.num_classes > 0) {
    absl::StatusOr<std::unique_ptr<ClassLayer>> layer =
        ClassLayer::Create(options.classes, options.tile_size);
    if (!layer.ok()) return layer.status();
    class_layer = std::move(*layer);
  }
  auto map =
      std::unique_ptr<OccupancyMap>(new OccupancyMap(std::move(options), std::move(prototype)));
  map->class_layer_ = std::move(class_layer);
  return map;
}

double OccupancyMap::SideAt(int level) const { return std::ldexp(options_.tile_size, -level); }

OccupancyMap::TileKey OccupancyMap::KeyAt(int level, double x, double y) const {
  // Clamped: points far beyond max_extent (queries may ask anywhere) map to tiles that do not
  // exist instead of overflowing the index.
  const double side = SideAt(level);
  constexpr double kLimit = 1 << 30;
  auto index = [&](double v) {
    return static_cast<int>(std::clamp(std::floor(v / side), -kLimit, kLimit));
  };
  return {level, index(x), index(y)};
}

void OccupancyMap::CollectLeavesLocked(double min_x, double min_y, double max_x, double max_y,
                                       std::vector<Tile*>* leaves) const {
  // Depth first from the level-0 tiles that meet the box, into the children that meet it.
  auto visit = [&](auto&& self, const TileKey& key) -> void {
    auto it = tiles_.find(key);
    if (it == tiles_.end()) return;
    if (!it->second->split) {
      leaves->push_back(it->second.get());
      return;
    }
    const double side = SideAt(key.level + 1);
    for (int c = 0; c < 4; ++c) {
      const TileKey child{key.level + 1, 2 * key.x + c % 2, 2 * key.y + c / 2};
      if (child.x * side <= max_x && (child.x + 1) * side >= min_x && child.y * side <= max_y &&
          (child.y + 1) * side >= min_y) {
        self(self, child);
      }
    }
  };
  const TileKey low = KeyAt(0, min_x, min_y), high = KeyAt(0, max_x, max_y);
  for (int ty = low.y; ty <= high.y; ++ty) {
    for (int tx = low.x; tx <= high.x; ++tx) visit(visit, TileKey{0, tx, ty});
  }
}

OccupancyMap::Tile* OccupancyMap::FindLeafLocked(double x, double y) const {
  for (int level = 0; level <= options_.max_split_depth; ++level) {
    auto it = tiles_.find(KeyAt(level, x, y));
    if (it == tiles_.end()) return nullptr;
    if (!it->second->split) return it->second.get();
  }
  return nullptr;
}

std::shared_ptr<const OccupancyMap::Model> OccupancyMap::CurrentModel() const {
  std::shared_lock lock(index_mutex_);
  return model_;
}

std::vector<std::shared_ptr<OccupancyMap::Tile>> OccupancyMap::AllTiles() const {
  std::shared_lock lock(index_mutex_);
  std::vector<std::shared_ptr<Tile>> tiles;
  tiles.reserve(tiles_.size());
  for (const auto& [key, tile] : tiles_) {
    if (!tile->split) tiles.push_back(tile);
  }
  return tiles;
}

// ---------------------------------------------------------------------------------------------
// Ingestion

Observations OccupancyMap::MakeCandidates(const Observations& observations) const {
  Observations out(2);
  auto add_point = [&](double x, double y, double target, double noise) {
    const double p[2] = {x, y};
    out.AddPoint(p, target, noise);
  };
  const double tile = options_.tile_size;
  std::vector<double> cuts;
  for (int i = 0; i < observations.size(); ++i) {
    const double* a = observations.start(i);
    const double* b = observations.end(i);
    const double target = observations.target(i);
    const double noise = observations.noise_variance(i);
    const double dx = b[0] - a[0], dy = b[1] - a[1];
    const double length = std::hypot(dx, dy);
    if (!observations.is_segment(i) || length == 0.0) {
      add_point(a[0], a[1], target, noise);
      continue;
    }
    if (options_.free_space == FreeSpaceModel::kPoints) {
      // Points at (k + 1/2) spacing from the sensor, so a beam's points do not depend on tiles.
      const double spacing = options_.free_point_spacing;
      const int count = static_cast<int>(std::floor(length / spacing + 0.5));
      if (count == 0) {
        add_point(a[0] + 0.5 * dx, a[1] + 0.5 * dy, target, noise);
        continue;
      }
      for (int k = 0; k < count; ++k) {
        const double t = std::min((k + 0.5) * spacing, length) / length;
        add_point(a[0] + t * dx, a[1] + t * dy, target, noise);
      }
      continue;
    }
    // Segments: cut at every tile border the beam crosses, then split long pieces evenly.
    cuts.assign({0.0, 1.0});
    for (int axis = 0; axis < 2; ++axis) {
      const double from = a[axis], to = b[axis];
      if (from == to) continue;
      const double lo = std::min(from, to), hi = std::max(from, to);
      for (double border = std::ceil(lo / tile) * tile; border < hi; border += tile) {
        const double t = (border - from) / (to - from);
        if (t > 0.0 && t < 1.0) cuts.push_back(t);
      }
    }
    std::sort(cuts.begin(), cuts.end());
    for (size_t c = 0; c + 1 < cuts.size(); ++c) {
      const double t0 = cuts[c], t1 = cuts[c + 1];
      const double piece = (t1 - t0) * length;
      if (piece <= 1e-9) continue;
      const int parts =
          std::max(1, static_cast<int>(std::ceil(piece / options_.max_segment_length)));
      for (int k = 0; k < parts; ++k) {
        const double u0 = t0 + (t1 - t0) * k / parts, u1 = t0 + (t1 - t0) * (k + 1) / parts;
        const double s[2] = {a[0] + u0 * dx, a[1] + u0 * dy};
        const double e[2] = {a[0] + u1 * dx, a[1] + u1 * dy};
        out.AddSegment(s, e, target, noise);
      }
    }
  }
  return out;
}

std::vector<OccupancyMap::Batch> OccupancyMap::GroupByLeaf(const Observations& candidates) {
  std::vector<Batch> batches;
  std::unordered_map<const Tile*, int> index;
  std::unique_lock lock(index_mutex_);
  for (int i = 0; i < candidates.size(); ++i) {
    const double* a = candidates.start(i);
    const double* b = candidates.end(i);
    const double x = 0.5 * (a[0] + b[0]), y = 0.5 * (a[1] + b[1]);
    Tile* leaf = FindLeafLocked(x, y);
    std::shared_ptr<Tile> owner;
    if (leaf == nullptr) {
      const TileKey key = KeyAt(0, x, y);
      owner = std::make_shared<Tile>(key, Submap(model_->PrototypeFor(key), options_.submap));
      tiles_.emplace(key, owner);
      leaf = owner.get();
    }
    auto [entry, inserted] = index.try_emplace(leaf, static_cast<int>(batches.size()));
    if (inserted) {
      if (!owner) owner = tiles_.at(leaf->key);
      batches.emplace_back(std::move(owner), Observations(2));
    }
    batches[entry->second].second.AddFrom(candidates, i);
  }
  return batches;
}

absl::Status OccupancyMap::SplitLeaf(const std::shared_ptr<Tile>& leaf) {
  // The children are built beside the leaf, which stays valid (and unchanged) for queries that
  // already hold it; the index then points at the children.
  const TileKey key = leaf->key;
  const double side = SideAt(key.level + 1);
  std::shared_ptr<const Model> model = CurrentModel();
  std::array<Observations, 4> parts{Observations(2), Observations(2), Observations(2),
                                    Observations(2)};
  {
    std::shared_lock lock(leaf->mutex);
    const Observations& o = leaf->submap.gp().observations();
    for (int i = 0; i < o.size(); ++i) {
      const double x = 0.5 * (o.start(i)[0] + o.end(i)[0]);
      const double y = 0.5 * (o.start(i)[1] + o.end(i)[1]);
      const int cx = std::clamp(static_cast<int>(std::floor(x / side)) - 2 * key.x, 0, 1);
      const int cy = std::clamp(static_cast<int>(std::floor(y / side)) - 2 * key.y, 0, 1);
      parts[cy * 2 + cx].AddFrom(o, i);
    }
  }
  std::array<std::shared_ptr<Tile>, 4> children;
  std::array<absl::Status, 4> statuses;
  tbb::parallel_for(0, 4, [&](int c) {
    const TileKey child{key.level + 1, 2 * key.x + c % 2, 2 * key.y + c / 2};
    Submap submap(model->PrototypeFor(child), options_.submap);
    statuses[c] = submap.Load(parts[c]);
    children[c] = std::make_shared<Tile>(child, std::move(submap));
  });
  for (const absl::Status& status : statuses) {
    if (!status.ok()) return status;
  }
  // A marker without observations replaces the leaf in the index; the leaf itself is freed
  // when the last query holding it is done.
  auto marker = std::make_shared<Tile>(key, Submap(model->PrototypeFor(key), options_.submap));
  marker->split = true;
  std::unique_lock lock(index_mutex_);
  for (std::shared_ptr<Tile>& child : children) tiles_[child->key] = std::move(child);
  tiles_[key] = std::move(marker);
  return absl::OkStatus();
}

absl::StatusOr<OfferSummary> OccupancyMap::Offer(const Observations& candidates) {
  // Caller holds writer_mutex_.
  OfferSummary total;
  total.offered = candidates.size();
  candidates_ += candidates.size();
  std::vector<Batch> batches = GroupByLeaf(candidates);
  while (!batches.empty()) {
    std::vector<OfferSummary> summaries(batches.size());
    std::vector<absl::Status> statuses(batches.size());
    std::vector<int> first_refused(batches.size());
    tbb::parallel_for(0, static_cast<int>(batches.size()), [&](int w) {
      Tile& tile = *batches[w].first;
      std::unique_lock lock(tile.mutex);
      statuses[w] = tile.submap.Offer(batches[w].second, &summaries[w], &first_refused[w]);
    });
    for (size_t w = 0; w < batches.size(); ++w) {
      if (!statuses[w].ok()) return statuses[w];
      total.kept += summaries[w].kept;
    }
    // Full leaves split and the candidates they refused go to their children.
    Observations refused(2);
    for (size_t w = 0; w < batches.size(); ++w) {
      const Observations& batch = batches[w].second;
      if (first_refused[w] == batch.size()) continue;
      if (batches[w].first->key.level >= options_.max_split_depth) {
        total.refused_full += batch.size() - first_refused[w];
        continue;
      }
      if (absl::Status status = SplitLeaf(batches[w].first); !status.ok()) return status;
      for (int i = first_refused[w]; i < batch.size(); ++i) refused.AddFrom(batch, i);
    }
    batches = refused.empty() ? std::vector<Batch>{} : GroupByLeaf(refused);
  }
  refused_full_ += total.refused_full;
  return total;
}

void OccupancyMap::AddToReservoir(const Observations& scan_observations) {
  const int capacity = options_.training_reservoir_scans;
  if (capacity == 0 || scan_observations.empty()) return;
  std::lock_guard lock(reservoir_mutex_);
  ++reservoir_seen_;
  if (static_cast<int>(reservoir_.size()) < capacity) {
    reservoir_.push_back(scan_observations);
    return;
  }
  // Algorithm R with a splitmix64 generator (its state is one integer, kept in snapshots).
  std::uint64_t z = (reservoir_state_ += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  z ^= z >> 31;
  const std::uint64_t slot = z % static_cast<std::uint64_t>(reservoir_seen_);
  if (slot < static_cast<std::uint64_t>(capacity)) reservoir_[slot] = scan_observations;
}

std::int64_t OccupancyMap::CandidateBound(const LaserScan& scan) const {
  // An upper bound of what MakeCandidates() makes of the sensor model's observations.
  const SensorModelOptions& sensor = options_.sensor;
  const double range_limit = sensor.RangeLimit(scan);
  auto free_candidates = [&](double length) -> std::int64_t {
    if (!(length > 0.0)) return 0;
    if (options_.free_space == FreeSpaceModel::kPoints) {
      return std::max<std::int64_t>(
          1, static_cast<std::int64_t>(length / options_.free_point_spacing + 0.5));
    }
    // Pieces of at most max_segment_length, and a cut at each tile border crossed on each axis.
    return static_cast<std::int64_t>(length / options_.max_segment_length) + 1 +
           2 * (static_cast<std::int64_t>(length / options_.tile_size) + 1);
  };
  std::int64_t bound = 0;
  for (size_t i = 0; i < scan.ranges.size(); i += static_cast<size_t>(sensor.beam_stride)) {
    const double range = scan.ranges[i];
    if (!Finite(range) || range < scan.range_min) continue;
    if (range >= range_limit) {
      if (sensor.usable_range > 0.0)
        bound += free_candidates(std::min(sensor.usable_range, range_limit));
      continue;
    }
    bound += 1 + free_candidates(range - sensor.free_end_margin);
  }
  return bound;
}

absl::Status OccupancyMap::CheckScan(const LaserScan& scan) const {
  if (absl::Status status = scan.Validate(); !status.ok()) return status;
  for (const auto& [axis, value] :
       {std::pair{"pose.x", scan.pose.x}, std::pair{"pose.y", scan.pose.y}}) {
    if (std::abs(value) > options_.max_extent) {
      return absl::InvalidArgumentError(std::string(axis) + " = " + std::to_string(value) +
                                        " is outside the map's extent (at most " +
                                        std::to_string(options_.max_extent) +
                                        " m from the origin, map.max_extent)");
    }
  }
  if (scan.ranges.size() > static_cast<size_t>(options_.max_beams_per_scan)) {
    return absl::InvalidArgumentError(
        "ranges has " + std::to_string(scan.ranges.size()) + " readings; at most " +
        std::to_string(options_.max_beams_per_scan) + " (map.max_beams_per_scan)");
  }
  if (const std::int64_t bound = CandidateBound(scan); bound > options_.max_candidates_per_scan) {
    return absl::InvalidArgumentError(
        "ranges would make " + std::to_string(bound) + " observations; at most " +
        std::to_string(options_.max_candidates_per_scan) +
        " per scan (map.max_candidates_per_scan; readings count up to map.sensor.max_range)");
  }
  for (int c : scan.beam_classes) {
    if (c == 0) continue;
    if (class_layer_ == nullptr) {
      return absl::InvalidArgumentError(
          "the scan has beam classes but this map has none "
          "(map.classes.num_classes is 0)");
    }
    if (c > options_.classes.num_classes) {
      return absl::InvalidArgumentError("beam class " + std::to_string(c) + " above the map's " +
                                        std::to_string(options_.classes.num_classes) + " classes");
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<Eigen::MatrixXd> OccupancyMap::ClassProbabilities(
    const Eigen::Ref<const Eigen::Matrix2Xd>& points) const {
  if (class_layer_ == nullptr) {
    return absl::FailedPreconditionError("this map has no classes (map.classes.num_classes is 0)");
  }
  return class_layer_->Query(points);
}

absl::StatusOr<InsertSummary> OccupancyMap::Insert(const LaserScan& scan) {
  if (absl::Status status = CheckScan(scan); !status.ok()) return status;
  std::lock_guard writer(writer_mutex_);
  auto it = sensor_models_.try_emplace(scan.source_id, options_.sensor).first;
  absl::StatusOr<ScanObservations> converted = it->second.Convert(scan);
  if (!converted.ok()) return converted.status();
  InsertSummary summary;
  summary.beams_used = converted->beams_used;
  summary.hits = converted->hits;
  summary.no_return = converted->no_return;
  summary.invalid = converted->invalid;
  summary.skipped_by_stride = converted->skipped_by_stride;
  summary.gated = converted->gated;
  ++scans_;
  if (summary.gated) ++scans_gated_;
  beams_used_ += summary.beams_used;
  invalid_ += summary.invalid;
  no_return_ += summary.no_return;
  AddToReservoir(converted->observations);
  absl::StatusOr<OfferSummary> offers = Offer(MakeCandidates(converted->observations));
  if (!offers.ok()) return offers.status();
  summary.offers = *offers;
  if (class_layer_ != nullptr && !scan.beam_classes.empty()) {
    // Labelled hits: valid returns of labelled beams, where the beam ended.
    const double range_limit = options_.sensor.RangeLimit(scan);
    std::vector<double> xy;
    std::vector<int> labels;
    for (size_t i = 0; i < scan.ranges.size(); ++i) {
      const double r = scan.ranges[i];
      if (scan.beam_classes[i] == 0 || !Finite(r) || r < scan.range_min || r >= range_limit)
        continue;
      const double angle =
          scan.pose.theta + scan.angle_min + static_cast<double>(i) * scan.angle_increment;
      xy.push_back(scan.pose.x + r * std::cos(angle));
      xy.push_back(scan.pose.y + r * std::sin(angle));
      labels.push_back(scan.beam_classes[i] - 1);
    }
    const Eigen::Map<const Eigen::Matrix2Xd> points(xy.data(), 2,
                                                    static_cast<Eigen::Index>(labels.size()));
    if (absl::Status status = class_layer_->Add(points, labels); !status.ok()) return status;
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
    const double reach = options_.max_extent + options_.sensor.max_range;
    if (std::max({std::abs(s[0]), std::abs(s[1]), std::abs(e[0]), std::abs(e[1])}) > reach) {
      return absl::InvalidArgumentError("observation " + std::to_string(i) +
                                        " is outside the map's extent (map.max_extent)");
    }
  }
  std::lock_guard writer(writer_mutex_);
  AddToReservoir(observations);
  return Offer(MakeCandidates(observations));
}

// ---------------------------------------------------------------------------------------------
// Queries

double OccupancyMap::Probability(double mean, double variance) const {
  return ProbitProbability(mean, variance, CurrentModel()->calibration);
}

OccupancyClass OccupancyMap::Classify(double probability) const {
  if (probability >= options_.occupied_threshold) return OccupancyClass::kOccupied;
  if (probability <= options_.free_threshold) return OccupancyClass::kFree;
  return OccupancyClass::kUnknown;
}

absl::StatusOr<OccupancyQueryResult> OccupancyMap::Query(
    const Eigen::Ref<const Eigen::Matrix2Xd>& points) const {
  const int m = static_cast<int>(points.cols());
  if (!points.allFinite()) return absl::InvalidArgumentError("query points must be finite");
  const bool full = options_.fusion == FusionKind::kFull;
  if (full && m > options_.max_full_fusion_points) {
    return absl::InvalidArgumentError("full BCM fusion takes at most " +
                                      std::to_string(options_.max_full_fusion_points) +
                                      " points per query; split the batch or use slim");
  }
  // Which experts each point asks: its own tile and the neighbours within the margin.
  // Which experts each point asks: every leaf that meets the square of half-side
  // committee_margin around it (its own leaf first). Query q's experts take the slots
  // [offsets[q], offsets[q + 1]) of the fusion arrays.
  std::vector<std::shared_ptr<Tile>> experts;
  std::vector<std::vector<int>> expert_queries;  // per expert: query indices
  std::vector<std::vector<int>> expert_slots;    // per expert: the slot of each of them
  std::vector<int> offsets(m + 1, 0);
  std::shared_ptr<const Model> model;
  {
    std::shared_lock lock(index_mutex_);
    model = model_;
    std::unordered_map<const Tile*, int> expert_index;
    const double margin = options_.committee_margin;
    std::vector<Tile*> found;
    int slot = 0;
    for (int q = 0; q < m; ++q) {
      const double x = points(0, q), y = points(1, q);
      found.clear();
      CollectLeavesLocked(x - margin, y - margin, x + margin, y + margin, &found);
      offsets[q] = slot;
      for (Tile* tile : found) {
        auto [entry, inserted] = expert_index.try_emplace(tile, experts.size());
        if (inserted) {
          experts.push_back(tiles_.at(tile->key));
          expert_queries.emplace_back();
          expert_slots.emplace_back();
        }
        expert_queries[entry->second].push_back(q);
        expert_slots[entry->second].push_back(slot++);
      }
    }
    offsets[m] = slot;
  }
  Observations all(2);
  if (full) {
    for (int q = 0; q < m; ++q) all.AddPoint(points.col(q).data(), 0.0);
  }
  const Eigen::VectorXd prior_variance = [&] {
    Observations probe(2);
    const double origin[2] = {0.0, 0.0};
    probe.AddPoint(origin, 0.0);  // stationary kernels: the same prior variance everywhere
    return model->prototype->covariance().PriorVariances(full ? all : probe);
  }();
  auto prior_at = [&](int q) {
    return prior_variance.size() == 1 ? prior_variance[0] : prior_variance[q];
  };

  OccupancyQueryResult result;
  result.mean = Eigen::VectorXd::Zero(m);
  result.variance.resize(m);
  for (int q = 0; q < m; ++q) result.variance[q] = prior_at(q);

  if (full) {
    // Every expert that covers any point predicts all of them jointly.
    std::vector<Prediction> predictions(experts.size());
    tbb::parallel_for(0, static_cast<int>(experts.size()), [&](int e) {
      std::shared_lock lock(experts[e]->mutex);
      predictions[e] = experts[e]->submap.gp().Predict(all, /*full_covariance=*/true);
    });
    if (!experts.empty()) {
      Eigen::MatrixXd prior = model->prototype->covariance().Matrix(all);
      absl::StatusOr<Prediction> fused = FuseFull(predictions, prior);
      if (!fused.ok()) return fused.status();
      result.mean = fused->mean;
      result.variance = fused->variance;
    }
  } else {
    std::vector<double> means(offsets[m]), variances(offsets[m]);
    tbb::parallel_for(0, static_cast<int>(experts.size()), [&](int e) {
      const std::vector<int>& queries = expert_queries[e];
      Observations batch(2);
      for (int q : queries) batch.AddPoint(points.col(q).data(), 0.0);
      Prediction prediction;
      {
        std::shared_lock lock(experts[e]->mutex);
        prediction = experts[e]->submap.Predict(batch);
      }
      for (size_t i = 0; i < queries.size(); ++i) {
        const int at = expert_slots[e][i];
        means[at] = prediction.mean[i];
        variances[at] = prediction.variance[i];
      }
    });
    const CommitteeKind kind =
        options_.fusion == FusionKind::kRobust ? CommitteeKind::kRobust : CommitteeKind::kSlim;
    for (int q = 0; q < m; ++q) {
      const int count = offsets[q + 1] - offsets[q];
      if (count == 0) continue;
      const FusedEstimate estimate =
          FusePoint(&means[offsets[q]], &variances[offsets[q]], count, prior_at(q), kind);
      result.mean[q] = estimate.mean;
      result.variance[q] = estimate.variance;
    }
  }
  result.probability.resize(m);
  result.classes.resize(m);
  for (int q = 0; q < m; ++q) {
    result.probability[q] =
        ProbitProbability(result.mean[q], result.variance[q], model->calibration);
    result.classes[q] = Classify(result.probability[q]);
  }
  return result;
}

absl::StatusOr<OccupancyQueryResult> OccupancyMap::QueryGrid(const GridSpec& grid,
                                                             std::int64_t max_cells) const {
  if (!(grid.resolution > 0.0) || !Finite(grid.resolution) || !Finite(grid.min_x) ||
      !Finite(grid.min_y)) {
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
  const int rows_per_batch = options_.fusion == FusionKind::kFull
                                 ? std::max(1, options_.max_full_fusion_points / grid.width)
                                 : std::max(1, 1'000'000 / grid.width);
  if (options_.fusion == FusionKind::kFull && grid.width > options_.max_full_fusion_points) {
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
    result.mean.segment(offset, count) = part->mean;
    result.variance.segment(offset, count) = part->variance;
    std::copy(part->classes.begin(), part->classes.end(), result.classes.begin() + offset);
  }
  return result;
}

std::vector<TileLengthScales> OccupancyMap::LengthScaleFields() const {
  std::vector<TileLengthScales> out;
  for (const auto& [tile, field] : CurrentModel()->fields)
    out.push_back({tile.first, tile.second, field.log_offsets});
  return out;
}

absl::StatusOr<Eigen::VectorXd> OccupancyMap::LocalLengthScales(
    const Eigen::Ref<const Eigen::Matrix2Xd>& points) const {
  if (!options_.non_stationary.enabled) {
    return absl::FailedPreconditionError(
        "this map is stationary (map.non_stationary.enabled is false)");
  }
  if (!points.allFinite()) return absl::InvalidArgumentError("points must be finite");
  std::shared_ptr<const Model> model = CurrentModel();
  const auto& base = static_cast<const StationaryKernel&>(model->prototype->kernel());
  Eigen::VectorXd lengths(points.cols());
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    const TileKey key = KeyAt(0, points(0, i), points(1, i));
    auto it = model->fields.find({key.x, key.y});
    lengths[i] = it == model->fields.end()
                     ? base.length_scale().ShortestLength()
                     : static_cast<const NonStationaryKernel&>(it->second.prototype->kernel())
                           .LocalLength(points.col(i).data());
  }
  return lengths;
}

MapBounds OccupancyMap::Bounds() const {
  MapBounds bounds;
  for (const std::shared_ptr<Tile>& tile : AllTiles()) {
    std::shared_lock lock(tile->mutex);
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
  for (const std::shared_ptr<Tile>& t : AllTiles()) {
    std::shared_lock lock(t->mutex);
    const double side = SideAt(t->key.level);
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
  stats.scans = scans_;
  stats.scans_gated = scans_gated_;
  stats.beams_used = beams_used_;
  stats.invalid_readings = invalid_;
  stats.no_return_readings = no_return_;
  stats.candidates = candidates_;
  stats.refused_full = refused_full_;
  for (const std::shared_ptr<Tile>& tile : AllTiles()) {
    std::shared_lock lock(tile->mutex);
    stats.observations += tile->submap.size();
    ++stats.submaps;
  }
  if (class_layer_ != nullptr) stats.labelled_hits = class_layer_->num_points();
  return stats;
}

// ---------------------------------------------------------------------------------------------
// Hyperparameters

MapHyperparameters OccupancyMap::hyperparameters() const {
  std::shared_ptr<const Model> model = CurrentModel();
  return {model->prototype->GetHyperparameters(), model->calibration};
}

std::vector<std::string> OccupancyMap::HyperparameterNames() const {
  std::shared_ptr<const Model> model = CurrentModel();
  std::vector<std::string> names = model->prototype->kernel().ParameterNames();
  names.push_back("log_noise_variance");
  return names;
}

absl::Status OccupancyMap::ApplyHyperparameters(const MapHyperparameters& hyperparameters,
                                                const LengthScaleOffsets* fields) {
  // Caller holds writer_mutex_.
  std::shared_ptr<const Model> current = CurrentModel();
  if (hyperparameters.gp.size() != current->prototype->num_hyperparameters()) {
    return absl::InvalidArgumentError(
        "expected " + std::to_string(current->prototype->num_hyperparameters()) +
        " GP hyperparameters, got " + std::to_string(hyperparameters.gp.size()));
  }
  // Log-space values beyond +-40 make lengths and variances of e^40 (or 1/e^40): kernels
  // then overflow or divide by zero; no map needs them.
  constexpr double kLogLimit = 40.0;
  if (!hyperparameters.gp.allFinite() || hyperparameters.gp.cwiseAbs().maxCoeff() > kLogLimit ||
      !Finite(hyperparameters.calibration.beta) || !(hyperparameters.calibration.alpha > 0.0) ||
      !Finite(hyperparameters.calibration.alpha)) {
    return absl::InvalidArgumentError(
        "hyperparameters must be finite, log-space values within +-40, and alpha positive");
  }
  if (fields != nullptr) {
    for (const auto& [tile, offsets] : *fields) {
      if (!offsets.allFinite())
        return absl::InvalidArgumentError("length-scale offsets must be finite");
    }
  }
  auto model = std::make_shared<Model>();
  model->prototype = std::make_unique<GaussianProcess>(*current->prototype);
  if (absl::Status status = model->prototype->SetHyperparameters(hyperparameters.gp);
      !status.ok()) {
    return status;
  }
  model->calibration = hyperparameters.calibration;
  LengthScaleOffsets kept;
  if (fields == nullptr) {
    for (const auto& [tile, field] : current->fields) kept.emplace(tile, field.log_offsets);
    fields = &kept;
  }
  for (const auto& [tile, offsets] : *fields) {
    const double side = options_.tile_size;
    absl::StatusOr<std::unique_ptr<NonStationaryKernel>> kernel = MakeTileKernel(
        static_cast<const StationaryKernel&>(model->prototype->kernel()), options_.non_stationary,
        tile.first * side, tile.second * side, side, offsets);
    if (!kernel.ok()) return kernel.status();
    model->fields.emplace(
        tile, Model::Field{offsets, std::make_unique<GaussianProcess>(
                                        std::move(*kernel), model->prototype->options())});
  }
  // Refit each submap's observations under the new model outside the submaps' locks (only the
  // observations are copied; the old factor is not needed), then swap them in.
  const std::vector<std::shared_ptr<Tile>> tiles = AllTiles();
  std::vector<std::unique_ptr<Submap>> refactored(tiles.size());
  std::vector<absl::Status> statuses(tiles.size());
  tbb::parallel_for(0, static_cast<int>(tiles.size()), [&](int t) {
    Observations observations(2);
    {
      std::shared_lock lock(tiles[t]->mutex);
      observations = tiles[t]->submap.gp().observations();
    }
    refactored[t] = std::make_unique<Submap>(model->PrototypeFor(tiles[t]->key), options_.submap);
    statuses[t] = refactored[t]->Load(observations);
  });
  for (const absl::Status& status : statuses) {
    if (!status.ok()) return status;
  }
  {
    std::unique_lock lock(index_mutex_);
    model_ = std::move(model);
  }
  for (size_t t = 0; t < tiles.size(); ++t) {
    std::unique_lock lock(tiles[t]->mutex);
    tiles[t]->submap = std::move(*refactored[t]);
  }
  return absl::OkStatus();
}

absl::Status OccupancyMap::SetHyperparameters(const MapHyperparameters& hyperparameters) {
  std::lock_guard writer(writer_mutex_);
  return ApplyHyperparameters(hyperparameters);
}

namespace {

// Sum of the negative log marginal likelihoods of several GPs sharing hyperparameters.
// Wraps an objective for Train(): reports progress per evaluation and, once cancelled, answers
// a flat cost so that any optimiser stops at its next convergence test.
class TrainingObjective : public Objective {
 public:
  TrainingObjective(Objective* inner, const TrainingOptions* options, std::string_view stage)
      : inner_(inner), options_(options), stage_(stage) {}
  int dimension() const override { return inner_->dimension(); }
  double Evaluate(const Eigen::VectorXd& x, Eigen::VectorXd* gradient) override {
    if (cancelled_ || (options_->cancelled && options_->cancelled())) {
      cancelled_ = true;
      if (gradient) gradient->setZero(dimension());
      return 0.0;
    }
    const double cost = inner_->Evaluate(x, gradient);
    ++evaluations_;
    if (options_->progress) {
      options_->progress(stage_, std::min(1.0, static_cast<double>(evaluations_) /
                                                   options_->optimizer.max_evaluations));
    }
    return cost;
  }
  bool cancelled() const { return cancelled_; }

 private:
  Objective* inner_;
  const TrainingOptions* options_;
  std::string_view stage_;
  int evaluations_ = 0;
  bool cancelled_ = false;
};

class SummedMarginalLikelihood : public Objective {
 public:
  explicit SummedMarginalLikelihood(std::vector<GaussianProcess>* gps) : gps_(gps) {}
  int dimension() const override { return gps_->front().num_hyperparameters(); }
  double Evaluate(const Eigen::VectorXd& x, Eigen::VectorXd* gradient) override {
    std::vector<double> costs(gps_->size());
    std::vector<Eigen::VectorXd> gradients(gps_->size());
    tbb::parallel_for(0, static_cast<int>(gps_->size()), [&](int g) {
      MarginalLikelihoodObjective objective(&(*gps_)[g]);
      costs[g] = objective.Evaluate(x, gradient ? &gradients[g] : nullptr);
    });
    double cost = 0.0;
    if (gradient) gradient->setZero(dimension());
    for (size_t g = 0; g < costs.size(); ++g) {
      cost += costs[g];
      if (gradient) *gradient += gradients[g];
    }
    return cost;
  }

 private:
  std::vector<GaussianProcess>* gps_;
};

}  // namespace

std::map<OccupancyMap::TileKey, Observations> OccupancyMap::ReservoirByTile() const {
  std::vector<Observations> reservoir;
  {
    std::lock_guard lock(reservoir_mutex_);
    reservoir = reservoir_;
  }
  std::map<TileKey, Observations> by_tile;
  for (const Observations& scan : reservoir) {
    const Observations candidates = MakeCandidates(scan);
    for (int i = 0; i < candidates.size(); ++i) {
      const double x = 0.5 * (candidates.start(i)[0] + candidates.end(i)[0]);
      const double y = 0.5 * (candidates.start(i)[1] + candidates.end(i)[1]);
      by_tile.try_emplace(KeyAt(0, x, y), 2).first->second.AddFrom(candidates, i);
    }
  }
  return by_tile;
}

absl::StatusOr<OccupancyMap::LengthScaleOffsets> OccupancyMap::LearnLengthScales(
    const MapHyperparameters& learned, const TrainingOptions& options,
    TrainingSummary* summary) const {
  const NonStationaryMapOptions& field_options = options_.non_stationary;
  std::shared_ptr<const Model> model = CurrentModel();
  // The stationary base with the hyperparameters just learned.
  GaussianProcess base_gp(*model->prototype);
  if (absl::Status status = base_gp.SetHyperparameters(learned.gp); !status.ok()) return status;
  const auto& base = static_cast<const StationaryKernel&>(base_gp.kernel());
  const double base_log_length = std::log(base.length_scale().ShortestLength());
  // Per level-0 tile, the candidates of the training reservoir (a uniform sample of scans,
  // before active sampling) or, without a reservoir, the kept observations of its leaves. The
  // kept ones are what active sampling found informative, concentrated where occupancy changes:
  // fields learned from them were worse on held-out beams (tests/bench/README.md).
  std::map<TileKey, Observations> by_tile = ReservoirByTile();
  if (by_tile.empty()) {
    for (const std::shared_ptr<Tile>& tile : AllTiles()) {
      std::shared_lock lock(tile->mutex);
      const TileKey key{0, tile->key.x >> tile->key.level, tile->key.y >> tile->key.level};
      by_tile.try_emplace(key, 2).first->second.Append(tile->submap.gp().observations());
    }
  }
  LengthScaleOffsets fields;
  for (const auto& [key, field] : model->fields) fields.emplace(key, field.log_offsets);
  struct Job {
    std::pair<int, int> tile;
    Observations sample{2};
    Eigen::VectorXd start;
    OptimizerSummary result;
  };
  std::vector<Job> jobs;
  std::mt19937_64 random(options.seed + 17);
  const int m = field_options.support_per_side * field_options.support_per_side;
  for (auto& [tile, all] : by_tile) {
    const std::pair<int, int> key{tile.x, tile.y};
    if (all.size() < field_options.min_observations || !HoldsBothLabels(all)) continue;
    Job job;
    job.tile = key;
    job.sample = RandomSubset(all, field_options.max_observations, random);
    auto previous = fields.find(key);
    job.start = previous != fields.end() && previous->second.size() == m ? previous->second
                                                                         : Eigen::VectorXd::Zero(m);
    jobs.push_back(std::move(job));
  }
  // Tiles in parallel, in rounds so that progress and cancellation come from this thread.
  OptimizerOptions optimizer = options.optimizer;
  optimizer.max_evaluations = field_options.max_evaluations;
  optimizer.restarts = 0;
  optimizer.lower_bounds = Eigen::VectorXd::Constant(m, -field_options.max_log_offset);
  optimizer.upper_bounds = Eigen::VectorXd::Constant(m, field_options.max_log_offset);
  const double side = options_.tile_size;
  const double noise = base_gp.noise_variance();
  constexpr int kRound = 32;
  for (size_t begin = 0; begin < jobs.size(); begin += kRound) {
    if (options.cancelled && options.cancelled())
      return absl::CancelledError("training was cancelled");
    const int end = static_cast<int>(std::min(jobs.size(), begin + kRound));
    tbb::parallel_for(static_cast<int>(begin), end, [&](int j) {
      Job& job = jobs[j];
      TileLengthScaleObjective objective(
          base,
          TileLengthScaleProcess(field_options, job.tile.first * side, job.tile.second * side, side,
                                 base_log_length, {}),
          job.sample, noise);
      job.result = Minimize(objective, job.start, optimizer);
    });
    if (options.progress) options.progress("length_scales", static_cast<double>(end) / jobs.size());
  }
  for (const Job& job : jobs) {
    if (job.result.x.size() != m || !job.result.x.allFinite() ||
        !(job.result.final_cost <= job.result.initial_cost)) {
      continue;  // keep the tile's previous field (or none) when its optimisation failed
    }
    fields[job.tile] = job.result.x;
    ++summary->length_scale_tiles;
    summary->length_scale_improvement += job.result.initial_cost - job.result.final_cost;
  }
  return fields;
}

absl::StatusOr<TrainingSummary> OccupancyMap::Train(const TrainingOptions& options) {
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  auto report = [&](std::string_view stage, double fraction) {
    if (options.progress) options.progress(stage, fraction);
  };
  const absl::Status cancelled = absl::CancelledError("training was cancelled");
  auto is_cancelled = [&] { return options.cancelled && options.cancelled(); };
  const auto started = std::chrono::steady_clock::now();
  TrainingSummary summary;
  summary.before = hyperparameters();
  summary.parameter_names = HyperparameterNames();
  // Local groups of observations: the reservoir's candidates by level-0 tile, or the kept
  // observations of each submap.
  std::vector<std::pair<TileKey, Observations>> groups;  // with the level-0 tile of each
  for (auto& [key, group] : ReservoirByTile()) groups.emplace_back(key, std::move(group));
  if (groups.empty()) {
    for (const std::shared_ptr<Tile>& tile : AllTiles()) {
      std::shared_lock lock(tile->mutex);
      groups.emplace_back(
          TileKey{0, tile->key.x >> tile->key.level, tile->key.y >> tile->key.level},
          tile->submap.gp().observations());
    }
  }
  std::mt19937_64 random(options.seed);
  std::shuffle(groups.begin(), groups.end(), random);
  std::shared_ptr<const Model> model = CurrentModel();
  std::vector<GaussianProcess> gps;
  std::vector<TileKey> gp_tiles;
  for (const auto& [tile, all] : groups) {
    if (summary.sampled_observations >= options.sample_size) break;
    if (all.size() < 2 || !HoldsBothLabels(all)) continue;
    const int take = std::min(
        {all.size(), options.max_per_submap, options.sample_size - summary.sampled_observations});
    if (take < 2) break;
    const Observations sample = RandomSubset(all, take, random);
    gps.emplace_back(*model->prototype);
    gp_tiles.push_back(tile);
    summary.sampled_observations += take;
    ++summary.sampled_submaps;
    if (absl::Status status = gps.back().Fit(sample); !status.ok()) return status;
  }
  if (gps.empty()) {
    return absl::FailedPreconditionError(
        "nothing to train on: no tile of the training sample holds both free and occupied "
        "observations (insert scans first)");
  }
  report("sampled", 1.0);
  if (is_cancelled()) return cancelled;
  MapHyperparameters learned = summary.before;
  if (options.learn_kernel) {
    SummedMarginalLikelihood likelihood(&gps);
    TrainingObjective objective(&likelihood, &options, "kernel");
    OptimizerOptions optimizer = options.optimizer;
    const Eigen::VectorXd start = learned.gp;
    optimizer.lower_bounds = start.array() - options.log_range;
    optimizer.upper_bounds = start.array() + options.log_range;
    const int noise = static_cast<int>(start.size()) - 1;
    optimizer.lower_bounds[noise] =
        options.learn_noise ? std::log(options.min_noise_variance) : start[noise];
    optimizer.upper_bounds[noise] = options.learn_noise ? std::log(1.0) : start[noise];
    Eigen::VectorXd clamped =
        start.cwiseMax(optimizer.lower_bounds).cwiseMin(optimizer.upper_bounds);
    summary.kernel = Minimize(objective, clamped, optimizer);
    if (objective.cancelled()) return cancelled;
    if (!summary.kernel.success && summary.kernel.x.size() != start.size()) {
      return absl::InternalError("kernel learning failed: " + summary.kernel.termination);
    }
    learned.gp = summary.kernel.x;
    for (GaussianProcess& gp : gps) {
      if (absl::Status status = gp.SetHyperparameters(learned.gp); !status.ok()) return status;
    }
    report("kernel", 1.0);
  }
  std::optional<LengthScaleOffsets> fields;
  if (options.learn_length_scales && options_.non_stationary.enabled) {
    absl::StatusOr<LengthScaleOffsets> learned_fields =
        LearnLengthScales(learned, options, &summary);
    if (!learned_fields.ok()) return learned_fields.status();
    fields = std::move(*learned_fields);
    report("length_scales", 1.0);
    if (is_cancelled()) return cancelled;
    // The calibration is learned for the kernels the submaps will use: each sampled local GP
    // takes its tile's field.
    for (size_t g = 0; g < gps.size(); ++g) {
      auto field = fields->find({gp_tiles[g].x, gp_tiles[g].y});
      if (field == fields->end()) continue;
      absl::StatusOr<std::unique_ptr<NonStationaryKernel>> kernel =
          MakeTileKernel(static_cast<const StationaryKernel&>(gps[g].kernel()),
                         options_.non_stationary, gp_tiles[g].x * options_.tile_size,
                         gp_tiles[g].y * options_.tile_size, options_.tile_size, field->second);
      if (!kernel.ok()) return kernel.status();
      GaussianProcess local(std::move(*kernel), gps[g].options());
      if (absl::Status status = local.Fit(gps[g].observations()); !status.ok()) return status;
      gps[g] = std::move(local);
    }
  }
  if (options.learn_calibration) {
    // LOO-CV (eq 2.39) summed over the sampled local GPs, with the learned kernel.
    FunctionObjective leave_one_out(2, [&](const Eigen::VectorXd& x, Eigen::VectorXd* gradient) {
      const ProbitCalibration calibration{x[0], x[1]};
      double total = 0.0;
      if (gradient) gradient->setZero(2);
      for (const GaussianProcess& gp : gps) {
        Eigen::VectorXd g;
        total += LeaveOneOutLogProbability(gp, calibration, gradient ? &g : nullptr, true);
        if (gradient) *gradient += g;
      }
      if (gradient) *gradient = -*gradient;
      return -total;
    });
    OptimizerOptions optimizer = options.optimizer;
    optimizer.lower_bounds = Eigen::Vector2d(1e-3, -1e4);
    optimizer.upper_bounds = Eigen::Vector2d(options.max_alpha, 1e4);
    // From the neutral alpha = 1, beta = 0 (not from the current values) and alpha at most
    // max_alpha: the LOO objective has a basin at very large alpha (the thesis's 566.6 lies in
    // it) that scores alike on the training data but not on new scans (tests/bench/README.md).
    TrainingObjective objective(&leave_one_out, &options, "calibration");
    summary.calibration = Minimize(objective, Eigen::Vector2d(1.0, 0.0), optimizer);
    if (objective.cancelled()) return cancelled;
    if (summary.calibration.x.size() == 2) {
      learned.calibration = {summary.calibration.x[0], summary.calibration.x[1]};
    }
    report("calibration", 1.0);
  }
  if (options.learn_classes && class_layer_ != nullptr) {
    // Eq 2.80 on a sample of the labelled hits; the layer's cached GPs are refitted lazily.
    absl::StatusOr<MulticlassGaussianProcess> sample =
        class_layer_->SampleForLearning(options.class_sample, options.seed);
    if (sample.ok()) {
      summary.sampled_labelled_hits = sample->num_observations();
      MulticlassLikelihoodObjective likelihood(&*sample);
      TrainingObjective objective(&likelihood, &options, "classes");
      OptimizerOptions optimizer = options.optimizer;
      const Eigen::VectorXd start = sample->hyperparameters();
      optimizer.lower_bounds = start.array() - options.log_range;
      optimizer.upper_bounds = start.array() + options.log_range;
      absl::StatusOr<OptimizerSummary> learned_classes =
          LearnHyperparameters(&*sample, optimizer, &objective);
      if (!learned_classes.ok()) return learned_classes.status();
      summary.classes = *std::move(learned_classes);
      if (objective.cancelled()) return cancelled;
      if (summary.classes.x.size() == start.size()) {
        if (absl::Status status = class_layer_->SetHyperparameters(summary.classes.x); !status.ok())
          return status;
      }
      report("classes", 1.0);
    } else if (sample.status().code() != absl::StatusCode::kFailedPrecondition) {
      return sample.status();
    }
  }
  summary.learning_seconds = Seconds(started);
  if (is_cancelled()) return cancelled;
  const auto refactor_started = std::chrono::steady_clock::now();
  {
    std::lock_guard writer(writer_mutex_);
    if (absl::Status status = ApplyHyperparameters(learned, fields ? &*fields : nullptr);
        !status.ok()) {
      return status;
    }
  }
  summary.refactor_seconds = Seconds(refactor_started);
  summary.after = hyperparameters();
  report("refactor", 1.0);
  return summary;
}

void OccupancyMap::Reset() {
  std::lock_guard writer(writer_mutex_);
  {
    std::unique_lock lock(index_mutex_);
    tiles_.clear();
  }
  sensor_models_.clear();
  {
    std::lock_guard reservoir(reservoir_mutex_);
    reservoir_.clear();
    reservoir_seen_ = 0;
  }
  scans_ = scans_gated_ = beams_used_ = invalid_ = no_return_ = candidates_ = refused_full_ = 0;
  if (class_layer_ != nullptr) class_layer_->Reset();
}

}  // namespace gpmap
