// OccupancyMap: the continuous occupancy map of thesis chapter 4 — laser scans in, occupancy
// probability, latent mean and variance out, at any point or over any grid.
//
//   scan ─► SensorModel (one per source_id) ─► free beams (target -1) + hits (target +1)
//        ─► candidates: free beams as points every free_point_spacing (kPoints) or as line
//           observations cut at tile borders (kSegments)
//        ─► the leaf of a quadtree of square tiles (level 0 has side tile_size) that holds the
//           candidate: a Submap with incremental Cholesky and active sampling, at most
//           max_observations; a full leaf splits into four, down to max_split_depth
//   query ─► every leaf within committee_margin of the point (weight 1), and those up to
//           1.5 committee_margin away with a weight fading smoothly to 0
//        ─► per-submap mean/variance ─► BCM (slim by default, each expert's beta times its
//           weight) ─► probit p (eq 4.4) ─► class
//
// Leaves hold disjoint data, as the BCM assumes; the margin only decides which neighbours are
// asked, and an expert that knows nothing about a point fuses back to the prior exactly, so a
// wider margin changes the answer only where a neighbour's data are within a few length scales.
// Cost per scan depends on the leaves the scan touches and their (bounded) size, never on the
// size of the whole map.
//
// Free space (FreeSpaceModel): kSegments keeps each free beam piece as a line observation whose
// target is the MEAN of the latent function along it (observation.h), computed through the
// integral kernels; kPoints (the default) samples the free beam at free_point_spacing and keeps
// point observations with target -1. A segment pair costs ~3 us against ~5 ns for two points;
// kPoints ingests 15-80x faster and was as accurate or better wherever both were measured
// (tests/bench/README.md).
//
// Hyperparameters are shared by all submaps: the GP's (kernel parameters in log space, then log
// noise variance) and the probit calibration (alpha, beta). Defaults are the thesis's table 5.1
// until Train() or SetHyperparameters() changes them; every submap is then refactorised.
//
// Non-stationary maps (options.non_stationary, local_length_scales.h): Train() also learns, for
// every level-0 tile with enough observations in the training reservoir, a field of local
// length scales by eq 2.67;
// that tile's submaps (and its quadtree children) then use the Paciorek-Schervish kernel over
// the map's stationary kernel. Tiles without a field use the stationary kernel, which is what a
// zero field is. Needs a single isotropic stationary kernel, point free space and slim or
// robust fusion (the full BCM assumes one prior shared by all experts).
//
// Thread-safety: every method may be called from any thread. Mutations (Insert, Train's final
// step, SetHyperparameters, Reset) are serialised among themselves. Queries run concurrently
// with each other and with mutations: each submap has a reader/writer lock held only while one
// batch of candidates is offered to it (milliseconds) or one query block is predicted. During
// a hyperparameter change, a query may see some submaps refactorised and others not yet.
// Ownership: the map owns its submaps and sensor models; results are returned by value.
#ifndef GPMAP_MAP_OCCUPANCY_MAP_H_
#define GPMAP_MAP_OCCUPANCY_MAP_H_

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gpmap/gp/committee.h"
#include "gpmap/gp/gaussian_process.h"
#include "gpmap/gp/optimizer.h"
#include "gpmap/gp/probabilistic_least_squares.h"
#include "gpmap/io/grid_files.h"
#include "gpmap/io/laser_scan.h"
#include "gpmap/map/class_layer.h"
#include "gpmap/map/frontiers.h"
#include "gpmap/map/local_length_scales.h"
#include "gpmap/map/map_options.h"
#include "gpmap/map/sensor_model.h"
#include "gpmap/map/submap.h"

namespace gpmap {

enum class OccupancyClass : std::uint8_t { kFree = 0, kOccupied = 1, kUnknown = 2 };

struct MapHyperparameters {
  Eigen::VectorXd gp;  // kernel parameters (log space), then log noise variance
  ProbitCalibration calibration;
  // The weight of the evidence layer's p in every answer's pool (EvidenceOptions): in [0, 1],
  // fitted with alpha and beta (EvidenceOptions::fit_weight); nullopt for a map without the
  // layer. Given nullopt, SetHyperparameters keeps the map's.
  std::optional<double> evidence_weight;
};

// An axis-aligned box of the map frame.
struct MapRegion {
  double min_x = 0.0, min_y = 0.0, max_x = 0.0, max_y = 0.0;
};

// What changed in the map's answers after a version (OccupancyMap::ChangesSince): outside
// `regions` the latent mean and variance at every point are what they were at that version,
// and so is p unless `calibration` is set (alpha and beta changed, which moves p everywhere
// but neither mean nor variance). With `everything`, any answer may have changed (new kernel
// hyperparameters, a reset, or a version older than the journal keeps).
struct MapChanges {
  std::uint64_t version = 0;  // the map's version now
  bool everything = false;
  bool calibration = false;
  std::vector<MapRegion> regions;  // may overlap
};

// What one Insert() did.
struct InsertSummary {
  int beams_used = 0;
  int hits = 0;
  int no_return = 0;
  int invalid = 0;
  int skipped_by_stride = 0;
  bool gated = false;
  OfferSummary offers;  // candidates offered to submaps, kept, refused as full
};

struct MapStatistics {
  std::int64_t scans = 0;
  std::int64_t scans_gated = 0;
  std::int64_t beams_used = 0;
  std::int64_t invalid_readings = 0;
  std::int64_t no_return_readings = 0;
  std::int64_t candidates = 0;
  std::int64_t refused_full = 0;
  std::int64_t observations = 0;  // kept, over all submaps
  int submaps = 0;
  std::int64_t labelled_hits = 0;  // kept by the class layer
  // The held-out calibration (HeldOutCalibrationOptions): predictions of scans made before
  // they were inserted, and their mean negative log probability under the current alpha and
  // beta — how well the map's probabilities have predicted what it then saw.
  std::int64_t held_out_records = 0;
  double held_out_log_loss = 0.0;
  // The memory budget (OccupancyMapOptions::memory_budget): submaps whose Cholesky factor is in
  // memory and its bytes, factors released to stay within the budget, and released factors
  // rebuilt because their submap was used again.
  std::int64_t resident_factors = 0;
  std::int64_t resident_factor_bytes = 0;
  std::int64_t factor_evictions = 0;
  std::int64_t factor_rebuilds = 0;
  // The evidence layer (EvidenceOptions): its cells, allocated in blocks, their bytes, and the
  // points that reached squares its max_bytes did not allocate.
  std::int64_t evidence_cells = 0;
  std::int64_t evidence_bytes = 0;
  std::int64_t evidence_refused_points = 0;
};

struct OccupancyQueryResult {
  // With the evidence layer (OccupancyMapOptions::evidence), the pool of the GP's probit p and
  // evidence_probability; without it, the probit p.
  Eigen::VectorXd probability;
  // The evidence layer's p at each point; empty without the layer.
  Eigen::VectorXd evidence_probability;
  Eigen::VectorXd mean;      // latent mean (BCM-fused)
  Eigen::VectorXd variance;  // latent variance (BCM-fused)
  std::vector<OccupancyClass> classes;
  // With QueryOptions::gradients, column q holds (d/dx, d/dy) at point q; empty otherwise.
  Eigen::Matrix2Xd mean_gradient;
  Eigen::Matrix2Xd variance_gradient;
  Eigen::Matrix2Xd probability_gradient;
};

// What a query answers besides p, mean, variance and class.
struct QueryOptions {
  // The gradients of the latent mean, of its variance and of p with respect to x and y at
  // every point, analytic from the kernels through the committee and the probit.
  bool gradients = false;
};

// What QueryPaths() answers for one polyline.
struct PathQueryResult {
  // The largest p at the samples: every vertex and points at most `spacing` apart between.
  double max_probability = 0.0;
  // The first sample, in path order, whose p reaches the map's occupied_threshold; NaN, NaN
  // when none does.
  double first_occupied_x = 0.0, first_occupied_y = 0.0;
  // Per segment (vertex i to i + 1): the mean and variance of the latent function averaged
  // along the segment (the thesis's line observation used as a query: the submaps predict the
  // average of each piece of the segment inside a leaf's square through their integral
  // kernels, the committee fuses those; the variance treats the pieces as fully correlated, an
  // upper bound), and the probability that the segment is free on average,
  // 1 - probit(mean, variance). See core/map/map_paths.cc.
  std::vector<double> segment_mean, segment_variance, segment_free_probability;
};

// An axis-aligned grid: cell (i, j) has its centre at (min_x + (i + 0.5) resolution,
// min_y + (j + 0.5) resolution); results are row-major with row j = 0 at min_y.
struct GridSpec {
  double min_x = 0.0;
  double min_y = 0.0;
  double resolution = 0.1;
  int width = 0;
  int height = 0;

  // Covers [min_x, max_x] x [min_y, max_y] with cells of `resolution`.
  static GridSpec Covering(double min_x, double min_y, double max_x, double max_y,
                           double resolution);
  std::int64_t cells() const { return static_cast<std::int64_t>(width) * height; }
  // This grid's geometry for the grid-file writer (gpmap/io/grid_files.h), without values.
  GridValues Values() const;
};

// A level-0 tile's learned length-scale field: log-length offsets from the shared length scale
// at the support points of TileLengthScaleProcess() (row-major over the tile).
struct TileLengthScales {
  int tile_x = 0, tile_y = 0;
  Eigen::VectorXd log_offsets;
};

struct MapBounds {
  bool empty = true;
  double min_x = 0.0, min_y = 0.0, max_x = 0.0, max_y = 0.0;  // of the kept observations
};

struct SubmapInfo {
  int level = 0;               // quadtree level: the square's side is tile_size / 2^level
  int tile_x = 0, tile_y = 0;  // index of the square at its level
  double min_x = 0.0, min_y = 0.0, max_x = 0.0, max_y = 0.0;  // the tile's square
  int observations = 0;
};

struct TrainingSummary {
  MapHyperparameters before;
  MapHyperparameters after;
  std::vector<std::string> parameter_names;  // of the GP hyperparameters
  OptimizerSummary kernel;                   // empty unless learn_kernel
  OptimizerSummary calibration;              // empty unless learn_calibration
  // "held_out" (fitted to the map's held-out records) or "leave_one_out"; empty unless
  // learn_calibration.
  std::string calibration_source;
  OptimizerSummary classes;  // empty unless learn_classes ran (a class layer with hits)
  int sampled_labelled_hits = 0;
  int length_scale_tiles = 0;             // tiles whose field was learned
  double length_scale_improvement = 0.0;  // eq 2.67 cost decrease, summed over those tiles
  int sampled_observations = 0;
  int sampled_submaps = 0;
  double learning_seconds = 0.0;
  double refactor_seconds = 0.0;
};

// What the process loading a snapshot decides instead of the snapshot: its own resources.
struct SnapshotLoadOptions {
  std::optional<std::int64_t> memory_budget;  // replaces the stored map.memory_budget
};

namespace map_internal {
struct MapState;
}  // namespace map_internal

class OccupancyMap;

// A scan that passed OccupancyMap::Check() — what that map accepts — so that inserting it does
// not check again. Only Check() makes one; it belongs to the map that checked it.
class CheckedScan {
 public:
  const LaserScan& scan() const { return scan_; }

 private:
  friend class OccupancyMap;
  CheckedScan(LaserScan scan, const OccupancyMap* checked_by)
      : scan_(std::move(scan)), checked_by_(checked_by) {}
  LaserScan scan_;
  const OccupancyMap* checked_by_;
};

class OccupancyMap {
 public:
  // Errors: kInvalidArgument for invalid options or a kernel expression that does not parse.
  static absl::StatusOr<std::unique_ptr<OccupancyMap>> Create(OccupancyMapOptions options);
  ~OccupancyMap();
  OccupancyMap(const OccupancyMap&) = delete;
  OccupancyMap& operator=(const OccupancyMap&) = delete;

  // Converts the scan with the sensor model of its source_id and offers the observations to
  // the submaps; labelled hits go to the class layer. Errors: CheckScan()'s (the map is
  // unchanged); kFailedPrecondition if a factorisation failed (what was kept before stays).
  absl::StatusOr<InsertSummary> Insert(const LaserScan& scan);
  // The same for a scan this map has checked (inserting one another map checked is a
  // programmer error): the one check of a scan on its way in.
  absl::StatusOr<InsertSummary> Insert(const CheckedScan& scan);
  // CheckScan(), keeping the scan as checked. Errors: CheckScan()'s.
  absl::StatusOr<CheckedScan> Check(LaserScan scan) const;
  // What Insert() would refuse (kInvalidArgument, the message naming the field and the limit):
  // LaserScan::Validate(), a pose beyond max_extent, more than max_beams_per_scan readings or
  // max_candidates_per_scan candidates, beam classes above classes.num_classes, or any beam
  // class on a map without classes.
  absl::Status CheckScan(const LaserScan& scan) const;
  // P(class c | occupied) at each point, num_classes x m (NaN columns where no labelled hit is
  // near). Errors: kFailedPrecondition for a map without classes; ClassLayer::Query()'s.
  absl::StatusOr<Eigen::MatrixXd> ClassProbabilities(
      const Eigen::Ref<const Eigen::Matrix2Xd>& points) const;
  int num_classes() const;
  // Offers map-frame observations directly (2D; free beams as segments from the sensor) to the
  // submaps; the evidence layer counts scans only.
  absl::StatusOr<OfferSummary> InsertObservations(const Observations& observations);

  // Points beyond max_extent (+ sensor.max_range) hold no data and answer the prior.
  // Errors: kInvalidArgument for non-finite points, or more than max_full_fusion_points with
  // FusionKind::kFull; with gradients, kFailedPrecondition on a map whose fusion is full, that
  // is non-stationary, whose kernel has no input gradient or that holds segment observations.
  absl::StatusOr<OccupancyQueryResult> Query(const Eigen::Ref<const Eigen::Matrix2Xd>& points,
                                             const QueryOptions& query = {}) const;
  // Errors: kInvalidArgument for a non-positive resolution or size, or more than max_cells.
  absl::StatusOr<OccupancyQueryResult> QueryGrid(const GridSpec& grid,
                                                 std::int64_t max_cells = 100'000'000) const;
  // Path checks: for each polyline (2 x k vertices, k >= 1), PathQueryResult. Errors:
  // kInvalidArgument for non-finite vertices, an empty path, a spacing that is not positive and
  // finite, more than max_samples samples in all, or segments crossing more than
  // max_samples / 100 cells of the deepest quadtree level (naming the limit); kFailedPrecondition
  // on a map whose fusion is full or that is non-stationary (segment averages need a committee of
  // one prior).
  absl::StatusOr<std::vector<PathQueryResult>> QueryPaths(
      const std::vector<Eigen::Matrix2Xd>& paths, double spacing,
      std::int64_t max_samples = 1'000'000) const;
  // Frontiers (frontiers.h) of QueryGrid(grid) by the map's thresholds, those of at least
  // `min_cells` cells. Errors: QueryGrid()'s.
  absl::StatusOr<std::vector<Frontier>> QueryFrontiers(const GridSpec& grid, int min_cells = 1,
                                                       std::int64_t max_cells = 100'000'000) const;
  // p of a fused latent estimate: the probit, pooled with `evidence` (an
  // evidence_probability) when the map has an evidence layer.
  double Probability(double mean, double variance, double evidence = 0.5) const;
  // The same for many estimates at once, all under one model (sizes equal; `evidence` may be
  // empty: 0.5 each).
  Eigen::VectorXd Probability(const Eigen::Ref<const Eigen::VectorXd>& mean,
                              const Eigen::Ref<const Eigen::VectorXd>& variance,
                              const Eigen::Ref<const Eigen::VectorXd>& evidence) const;
  OccupancyClass Classify(double probability) const;

  // Non-stationary maps: the learned fields, in tile order, and the local length scale (of the
  // map's stationary kernel where no field is) at each point. Errors: kFailedPrecondition for a
  // stationary map.
  std::vector<TileLengthScales> LengthScaleFields() const;
  absl::StatusOr<Eigen::VectorXd> LocalLengthScales(
      const Eigen::Ref<const Eigen::Matrix2Xd>& points) const;

  MapBounds Bounds() const;
  std::vector<SubmapInfo> Submaps() const;

  // The map's version: it grows by one with every change of its answers (an insertion that
  // changed a submap, a new calibration, new hyperparameters, a reset) and never otherwise
  // (releasing and rebuilding factors under the memory budget changes no answer). It starts at
  // 0 with each map object, a loaded snapshot included.
  std::uint64_t version() const;
  // Where the answers may have changed after version `since` (the newest 16,384 changes are
  // kept; an older or a future `since` answers everything). A change is recorded once it is
  // complete: answers read after ChangesSince() returned version v reflect every change up to v.
  MapChanges ChangesSince(std::uint64_t since) const;
  // Blocks until version() > since or `timeout_seconds` passed; returns version().
  std::uint64_t WaitForChange(std::uint64_t since, double timeout_seconds) const;
  MapStatistics Statistics() const;

  MapHyperparameters hyperparameters() const;
  std::vector<std::string> HyperparameterNames() const;
  // Sets and refactorises every submap. Errors: kInvalidArgument for a wrong size or
  // non-finite values or log-space values beyond +-40; kFailedPrecondition if a submap cannot be
  // factorised (the map keeps its previous hyperparameters).
  absl::Status SetHyperparameters(const MapHyperparameters& hyperparameters);
  // Learns hyperparameters from a sample of the stored observations, then sets them. Inserts
  // may continue while it learns. Errors: kInvalidArgument for bad options, kFailedPrecondition
  // if the map holds no observations, kCancelled if options.cancelled said so (the map keeps
  // its hyperparameters).
  absl::StatusOr<TrainingSummary> Train(const TrainingOptions& options);
  // How many observations Train() with `options` would sample now: those of tiles of the
  // training data that hold both labels, at most max_per_submap each and sample_size in all.
  int TrainableObservations(const TrainingOptions& options) const;

  // Drops every observation and sensor model state; keeps the options and hyperparameters.
  void Reset();

  const OccupancyMapOptions& options() const;

  // Versioned binary snapshot of the map state (options, hyperparameters, counters, every kept
  // observation); factors are recomputed on load. Serialise -> Deserialise -> Serialise gives the
  // same bytes. See map_snapshot.cc for the format.
  std::string SerializeSnapshot() const;
  // Errors: kDataLoss for a truncated or corrupt snapshot (checksum), kUnimplemented for an
  // unknown version, and Create()'s errors.
  static absl::StatusOr<std::unique_ptr<OccupancyMap>> DeserializeSnapshot(
      std::string_view bytes, const SnapshotLoadOptions& load = {});
  // Writes to a temporary file beside `path`, fsyncs it and renames it over `path`.
  // Errors: kInternal naming the path and the system error.
  absl::Status SaveSnapshot(const std::string& path) const;
  static absl::StatusOr<std::unique_ptr<OccupancyMap>> LoadSnapshot(
      const std::string& path, const SnapshotLoadOptions& load = {});

 private:
  // Everything else: the tile index, the model, sensor models, the training reservoir,
  // counters, the class layer and their locks (core/map/occupancy_map_internal.h).
  explicit OccupancyMap(std::unique_ptr<map_internal::MapState> state);
  // Insert() of a scan that passed CheckScan().
  absl::StatusOr<InsertSummary> InsertValid(const LaserScan& scan);
  std::unique_ptr<map_internal::MapState> state_;
};

}  // namespace gpmap

#endif  // GPMAP_MAP_OCCUPANCY_MAP_H_
