// OccupancyMap: the continuous occupancy map of thesis chapter 4 — laser scans in, occupancy
// probability, latent mean and variance out, at any point or over any grid.
//
//   scan ─► SensorModel (one per source_id) ─► free beams (target -1) + hits (target +1)
//        ─► candidates: free beams as points every free_point_spacing (kPoints) or as line
//           observations cut at tile borders (kSegments)
//        ─► the leaf of a quadtree of square tiles (level 0 has side tile_size) that holds the
//           candidate: a Submap with incremental Cholesky and active sampling, at most
//           max_observations; a full leaf splits into four, down to max_split_depth
//   query ─► every leaf that meets the square of half-side committee_margin around the point
//        ─► per-submap mean/variance ─► BCM (slim by default) ─► probit p (eq 4.4) ─► class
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
#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <shared_mutex>
#include <string>
#include <string_view>
#include <unordered_map>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gpmap/gp/committee.h"
#include "gpmap/gp/gaussian_process.h"
#include "gpmap/gp/optimizer.h"
#include "gpmap/gp/probabilistic_least_squares.h"
#include "gpmap/io/laser_scan.h"
#include "gpmap/map/class_layer.h"
#include "gpmap/map/local_length_scales.h"
#include "gpmap/map/sensor_model.h"
#include "gpmap/map/submap.h"

namespace gpmap {

enum class FreeSpaceModel { kPoints, kSegments };
enum class FusionKind { kSlim, kRobust, kFull };
enum class OccupancyClass : std::uint8_t { kFree = 0, kOccupied = 1, kUnknown = 2 };

// The kernel of thesis table 5.1 in kernel_spec.h syntax.
inline constexpr std::string_view kThesisMappingKernelSpec =
    "matern3(ell=1.1524,sf2=2.3134)+matern3(ell=1.7172,sf2=1.4413)";

struct OccupancyMapOptions {
  SensorModelOptions sensor;
  // Kernel expression (kernel_spec.h) over 2D; the thesis's table 5.1 by default.
  std::string kernel{kThesisMappingKernelSpec};
  double noise_variance = 0.01;
  // Thesis section 5.3: alpha = 566.604, beta = -111.811.
  ProbitCalibration calibration{566.604, -111.811};
  double tile_size = 2.0;  // metres: side of a level-0 tile
  // A submap that is full splits into four (a quadtree), at most this many times; at the
  // deepest level it refuses further observations (counted in MapStatistics::refused_full).
  int max_split_depth = 3;
  // Metres, at most tile_size / 2: a query asks every submap whose square meets the square of
  // this half-side around it.
  double committee_margin = 0.125;
  FreeSpaceModel free_space = FreeSpaceModel::kPoints;
  double free_point_spacing = 0.5;  // kPoints: metres between free points along a beam
  double max_segment_length = 1.0;  // kSegments: longer pieces are split evenly
  SubmapOptions submap;
  FusionKind fusion = FusionKind::kSlim;
  int max_full_fusion_points = 2048;  // kFull fuses joint covariances: batches at most this big
  // Classes: occupied if p >= occupied_threshold, free if p <= free_threshold, else unknown.
  // The thesis used 0.9 / 0.1 on simulated data and 0.7 / 0.3 on real data.
  double occupied_threshold = 0.7;
  double free_threshold = 0.3;
  QuadratureOptions quadrature;
  // Train() learns from the observations of a uniform random sample (reservoir sampling) of
  // this many inserted scans, before active sampling filtered them; 0 makes it sample the kept
  // observations of the submaps instead.
  int training_reservoir_scans = 200;
  // What occupies a point, from beams with a class label (LaserScan::beam_classes): off unless
  // classes.num_classes >= 2. See class_layer.h.
  ClassLayerOptions classes;
  // Local length scales per level-0 tile (see the file comment); off by default.
  NonStationaryMapOptions non_stationary;
  // What one scan may be (CheckScan), so that whatever passes inserts in bounded time and
  // memory. Poses must lie within max_extent metres of the origin on both axes (a building,
  // a campus or a city; beams reach at most sensor.max_range further); a scan may hold at most
  // max_beams_per_scan readings (planar scanners have 100-4000) and make at most
  // max_candidates_per_scan candidates (hits plus free points or pieces of free beams).
  double max_extent = 1e6;
  int max_beams_per_scan = 16'384;
  int max_candidates_per_scan = 100'000;

  absl::Status Validate() const;
};

const char* FreeSpaceModelName(FreeSpaceModel model);
const char* FusionKindName(FusionKind kind);
bool ParseFreeSpaceModel(std::string_view name, FreeSpaceModel* model);  // "points", "segments"
bool ParseFusionKind(std::string_view name, FusionKind* kind);           // "slim", "robust", "full"

struct MapHyperparameters {
  Eigen::VectorXd gp;  // kernel parameters (log space), then log noise variance
  ProbitCalibration calibration;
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
};

struct OccupancyQueryResult {
  Eigen::VectorXd probability;
  Eigen::VectorXd mean;      // latent mean (BCM-fused)
  Eigen::VectorXd variance;  // latent variance (BCM-fused)
  std::vector<OccupancyClass> classes;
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

struct TrainingOptions {
  // Observations sampled for learning: the candidates of the training reservoir (see
  // OccupancyMapOptions::training_reservoir_scans) grouped by level-0 tile, whole tiles at
  // random, at most max_per_submap from each, drawn at random inside a tile. Only tiles that
  // hold both labels (at least 5 % of the rarer one) are used: where the occupancy does not
  // change, a constant explains the data and the marginal likelihood drives the noise to zero.
  // Each tile is one local GP of the summed marginal likelihood, as the map's submaps are.
  int sample_size = 3000;
  int max_per_submap = 250;
  bool learn_kernel = true;       // maximise the summed marginal likelihood of the sampled submaps
  bool learn_calibration = true;  // then alpha, beta by LOO-CV (eq 2.39) on the same sample
  // Upper bound on alpha. Large alpha turns eq 2.37 into Phi((mu + beta/alpha) / sigma), which
  // trusts the latent variance as the whole uncertainty; that variance only counts
  // observations, not people walking by or pose error. LOO on the training data sometimes
  // prefers that basin; new scans punish it (tests/bench/README.md).
  double max_alpha = 20.0;
  // Learn the noise variance too. The noise bounds how much one observation can change the
  // GP's belief about itself (KL <= 1/2 log(1 + sf2 / noise) + a mean term), so it decides
  // what active sampling keeps: learned values (0.01-0.06 on the shared datasets) need a
  // threshold below the thesis's 2 (see SubmapOptions::kl_threshold).
  bool learn_noise = true;
  // With a class layer (OccupancyMapOptions::classes): its per-class kernel parameters by
  // eq 2.80 on a uniform sample of at most class_sample labelled hits, each parameter within
  // +-log_range of its start.
  bool learn_classes = true;
  int class_sample = 600;
  // With options.non_stationary.enabled: after the kernel and before the calibration, the
  // length-scale field of every level-0 tile by eq 2.67 on a sample of its reservoir
  // candidates (its kept observations without a reservoir; NonStationaryMapOptions bounds the
  // work), with sf2 and the noise as just learned, each from the tile's current field. The
  // calibration is then learned with those fields.
  bool learn_length_scales = true;
  // Every log-space kernel hyperparameter stays within +-log_range of its start; a learned
  // noise variance within [min_noise_variance, 1]. The floor keeps active sampling selective: a
  // tiny noise makes every observation look informative, and the map keeps everything.
  double min_noise_variance = 0.01;
  double log_range = 4.0;
  OptimizerOptions optimizer;  // bounds are set from log_range; algorithm etc. from here
  std::uint64_t seed = 1;
  // Called with a stage name and its fraction done, from the training thread: "sampled",
  // "kernel" and "calibration" (fraction = objective evaluations / max_evaluations while
  // running, 1 at the end), "length_scales" (fraction of tiles done), "refactor".
  std::function<void(std::string_view stage, double fraction)> progress;
  // Polled between objective evaluations; once it returns true, the optimisers are steered to
  // stop (a flat objective) and Train() returns kCancelled without changing the map.
  std::function<bool()> cancelled;

  absl::Status Validate() const;
};

struct TrainingSummary {
  MapHyperparameters before;
  MapHyperparameters after;
  std::vector<std::string> parameter_names;  // of the GP hyperparameters
  OptimizerSummary kernel;                   // empty unless learn_kernel
  OptimizerSummary calibration;              // empty unless learn_calibration
  OptimizerSummary classes;  // empty unless learn_classes ran (a class layer with hits)
  int sampled_labelled_hits = 0;
  int length_scale_tiles = 0;             // tiles whose field was learned
  double length_scale_improvement = 0.0;  // eq 2.67 cost decrease, summed over those tiles
  int sampled_observations = 0;
  int sampled_submaps = 0;
  double learning_seconds = 0.0;
  double refactor_seconds = 0.0;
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
  // What Insert() would refuse (kInvalidArgument, the message naming the field and the limit):
  // LaserScan::Validate(), a pose beyond max_extent, more than max_beams_per_scan readings or
  // max_candidates_per_scan candidates, beam classes above classes.num_classes, or any beam
  // class on a map without classes.
  absl::Status CheckScan(const LaserScan& scan) const;
  // P(class c | occupied) at each point, num_classes x m (NaN columns where no labelled hit is
  // near). Errors: kFailedPrecondition for a map without classes; ClassLayer::Query()'s.
  absl::StatusOr<Eigen::MatrixXd> ClassProbabilities(
      const Eigen::Ref<const Eigen::Matrix2Xd>& points) const;
  int num_classes() const { return options_.classes.num_classes; }
  // Offers map-frame observations directly (2D; free beams as segments from the sensor).
  absl::StatusOr<OfferSummary> InsertObservations(const Observations& observations);

  // Points beyond max_extent (+ sensor.max_range) hold no data and answer the prior.
  // Errors: kInvalidArgument for non-finite points, or more than max_full_fusion_points with
  // FusionKind::kFull.
  absl::StatusOr<OccupancyQueryResult> Query(
      const Eigen::Ref<const Eigen::Matrix2Xd>& points) const;
  // Errors: kInvalidArgument for a non-positive resolution or size, or more than max_cells.
  absl::StatusOr<OccupancyQueryResult> QueryGrid(const GridSpec& grid,
                                                 std::int64_t max_cells = 100'000'000) const;
  // Probit and class of a fused latent estimate.
  double Probability(double mean, double variance) const;
  OccupancyClass Classify(double probability) const;

  // Non-stationary maps: the learned fields, in tile order, and the local length scale (of the
  // map's stationary kernel where no field is) at each point. Errors: kFailedPrecondition for a
  // stationary map.
  std::vector<TileLengthScales> LengthScaleFields() const;
  absl::StatusOr<Eigen::VectorXd> LocalLengthScales(
      const Eigen::Ref<const Eigen::Matrix2Xd>& points) const;

  MapBounds Bounds() const;
  std::vector<SubmapInfo> Submaps() const;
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

  // Drops every observation and sensor model state; keeps the options and hyperparameters.
  void Reset();

  const OccupancyMapOptions& options() const { return options_; }

  // Versioned binary snapshot of the map state (options, hyperparameters, counters, every kept
  // observation); factors are recomputed on load. Serialise -> Deserialise -> Serialise gives the
  // same bytes. See map_snapshot.cc for the format.
  std::string SerializeSnapshot() const;
  // Errors: kDataLoss for a truncated or corrupt snapshot (checksum), kUnimplemented for an
  // unknown version, and Create()'s errors.
  static absl::StatusOr<std::unique_ptr<OccupancyMap>> DeserializeSnapshot(std::string_view bytes);
  // Writes to a temporary file beside `path`, fsyncs it and renames it over `path`.
  // Errors: kInternal naming the path and the system error.
  absl::Status SaveSnapshot(const std::string& path) const;
  static absl::StatusOr<std::unique_ptr<OccupancyMap>> LoadSnapshot(const std::string& path);

 private:
  // A quadtree cell: level 0 has side tile_size, level l side tile_size / 2^l.
  struct TileKey {
    int level = 0, x = 0, y = 0;
    auto operator<=>(const TileKey&) const = default;
  };
  struct Tile;
  struct Model;  // kernel + calibration, immutable once published
  using Batch = std::pair<std::shared_ptr<Tile>, Observations>;

  explicit OccupancyMap(OccupancyMapOptions options, std::unique_ptr<GaussianProcess> prototype);
  TileKey KeyAt(int level, double x, double y) const;
  // At least as many candidates as Insert() would make of the scan (CheckScan's limit).
  std::int64_t CandidateBound(const LaserScan& scan) const;
  double SideAt(int level) const;
  // The leaf holding (x, y), or null if its level-0 tile does not exist. Caller holds
  // index_mutex_.
  Tile* FindLeafLocked(double x, double y) const;
  // Appends the leaves that meet the box (closed). Caller holds index_mutex_.
  void CollectLeavesLocked(double min_x, double min_y, double max_x, double max_y,
                           std::vector<Tile*>* leaves) const;
  // Map-frame observations as candidates: free beams cut at level-0 tile borders (kSegments)
  // or sampled as points (kPoints); each candidate lies in one level-0 tile.
  Observations MakeCandidates(const Observations& observations) const;
  // Groups candidates by the leaf that holds them (by midpoint), creating level-0 tiles.
  std::vector<Batch> GroupByLeaf(const Observations& candidates);
  // Replaces a full leaf by its four children, which share its observations by position.
  absl::Status SplitLeaf(const std::shared_ptr<Tile>& leaf);
  absl::StatusOr<OfferSummary> Offer(const Observations& candidates);
  // The leaves (submaps holding observations), in key order.
  std::vector<std::shared_ptr<Tile>> AllTiles() const;
  std::shared_ptr<const Model> CurrentModel() const;
  // Level-0 tile (x, y) -> log-length offsets.
  using LengthScaleOffsets = std::map<std::pair<int, int>, Eigen::VectorXd>;
  // Publishes a new model and refactorises every submap with it; `fields` null keeps the
  // current length-scale fields. Caller holds writer_mutex_.
  absl::Status ApplyHyperparameters(const MapHyperparameters& hyperparameters,
                                    const LengthScaleOffsets* fields = nullptr);
  // The training reservoir's scans as candidates, grouped by level-0 tile.
  std::map<TileKey, Observations> ReservoirByTile() const;
  // Eq 2.67 per level-0 tile (TrainingOptions::learn_length_scales).
  absl::StatusOr<LengthScaleOffsets> LearnLengthScales(const MapHyperparameters& learned,
                                                       const TrainingOptions& options,
                                                       TrainingSummary* summary) const;

  const OccupancyMapOptions options_;
  mutable std::mutex writer_mutex_;        // serialises mutations
  mutable std::shared_mutex index_mutex_;  // guards tiles_ and model_ (held briefly)
  std::map<TileKey, std::shared_ptr<Tile>> tiles_;
  std::shared_ptr<const Model> model_;
  std::unordered_map<std::string, SensorModel> sensor_models_;  // under writer_mutex_
  // The training reservoir: observations of a uniform sample of inserted scans.
  void AddToReservoir(const Observations& scan_observations);
  mutable std::mutex reservoir_mutex_;
  std::vector<Observations> reservoir_;
  std::int64_t reservoir_seen_ = 0;
  std::uint64_t reservoir_state_ = 0x9e3779b97f4a7c15ULL;  // splitmix64 state

  std::atomic<std::int64_t> scans_{0}, scans_gated_{0}, beams_used_{0}, invalid_{0}, no_return_{0},
      candidates_{0}, refused_full_{0};
  std::unique_ptr<ClassLayer> class_layer_;  // null without classes; thread-safe itself
};

}  // namespace gpmap

#endif  // GPMAP_MAP_OCCUPANCY_MAP_H_
