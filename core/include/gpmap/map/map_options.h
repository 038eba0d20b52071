// The options of an OccupancyMap (occupancy_map.h) and of its Train(): what a map is built
// from, with the thesis's values as defaults, and what one learning run does. Each has a
// Validate() that names the offending field.
//
// Thread-safety: plain values.
#ifndef GPMAP_MAP_MAP_OPTIONS_H_
#define GPMAP_MAP_MAP_OPTIONS_H_

#include <cstdint>
#include <functional>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gpmap/gp/committee.h"
#include "gpmap/gp/enum_names.h"
#include "gpmap/gp/gaussian_process.h"
#include "gpmap/gp/optimizer.h"
#include "gpmap/gp/probabilistic_least_squares.h"
#include "gpmap/map/class_layer.h"
#include "gpmap/map/local_length_scales.h"
#include "gpmap/map/sensor_model.h"
#include "gpmap/map/submap.h"

namespace gpmap {

// How a free beam enters the map (occupancy_map.h's file comment).
enum class FreeSpaceModel { kPoints, kSegments };
inline constexpr EnumName<FreeSpaceModel> kFreeSpaceModelNames[] = {
    {FreeSpaceModel::kPoints, "points"}, {FreeSpaceModel::kSegments, "segments"}};
const char* FreeSpaceModelName(FreeSpaceModel model);
// "points", "segments"; errors list the choices.
absl::StatusOr<FreeSpaceModel> ParseFreeSpaceModel(std::string_view name);
// The kernel of thesis table 5.1 in kernel_spec.h syntax.
inline constexpr std::string_view kThesisMappingKernelSpec =
    "matern3(ell=1.1524,sf2=2.3134)+matern3(ell=1.7172,sf2=1.4413)";

// The probit's alpha and beta fitted on held-out data (core/map/held_out_calibration.h): before
// a scan is inserted, the map predicts points of it — every `beam_stride`-th return (occupied)
// and one point along every `beam_stride`-th free beam (free), weighted so that a beam counts
// as the evaluation protocol's one free point per 2 m (docs/evaluation.md) — and keeps the last
// `capacity` of these predictions of data it had not seen. Every `refit_every_scans` scans,
// once both labels have `min_per_label` records, alpha and beta are refitted to them by
// maximum likelihood (alpha at most max_alpha) and published without refactorising anything;
// Train() uses them too. The records are kept in snapshots; with `enabled` false the
// configured (or trained, by LOO-CV) alpha and beta stay.
struct HeldOutCalibrationOptions {
  bool enabled = true;
  int beam_stride = 8;  // every n-th used beam of a scan is predicted
  int capacity = 32'768;
  int refit_every_scans = 50;
  int min_per_label = 200;
  double max_alpha = 20.0;

  absl::Status Validate() const;
};

// The evidence layer beside the GP (core/map/evidence_layer.h): Bayesian generalised kernel
// inference of every scan (Doherty et al.'s BGKOctoMap) on cells of `resolution` — each cell's
// Beta counts of the returns and free points within `length` of it, weighted by a sparse
// kernel — and every answer's p is the logarithmic opinion pool of the GP's p and the counts':
// sigmoid((1 - weight) logit p_gp + weight logit p_evidence). The GP keeps what active sampling
// chooses; the counts keep every beam. Measured on held-out beams, the pool ranks and
// calibrates better than either alone on every shared log (tests/bench/README.md). The latent
// mean and variance stay the GP's.
struct EvidenceOptions {
  bool enabled = true;
  double resolution = 0.1;    // metres: the cells
  double length = 0.2;        // metres: the sparse kernel's support
  double free_spacing = 0.5;  // metres between free points along a beam
  // Metres: a scan's points averaged per voxel of this side, as BGKOctoMap does; 0 (the
  // default): every return counts, and free points fade in (evidence_layer.h), which keeps p
  // continuous in the data and measured as well or better (tests/bench/README.md).
  double downsample = 0.0;
  double prior = 0.01;  // pseudo-counts of each label in every cell (BGKOctoMap: 0.001)
  // Of the counts in the pool; the GP's is 1 - weight. With fit_weight, where the map starts:
  // the held-out calibration then fits it with alpha and beta (in [0.05, 0.95]) to the scans
  // the map had not seen, as it does alpha and beta (MapHyperparameters::evidence_weight).
  double weight = 0.4;
  bool fit_weight = true;
  // Bytes of cells at most (8 KB per 3.2 m square reached): about 0.3 km^2 of seen space. Beyond
  // it, points add nothing to squares not yet reached (MapStatistics::evidence_refused_points).
  std::int64_t max_bytes = std::int64_t{256} << 20;

  absl::Status Validate() const;
};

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
  // Metres, at most tile_size / 2: a query asks every submap whose square is within this
  // distance of the point with full weight, and those up to 1.5 times as far with a weight
  // that falls smoothly to 0 (the committee changes continuously: no seams at tile borders).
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
  HeldOutCalibrationOptions held_out_calibration;
  EvidenceOptions evidence;
  // What one scan may be (CheckScan), so that whatever passes inserts in bounded time and
  // memory. Poses must lie within max_extent metres of the origin on both axes (a building,
  // a campus or a city; beams reach at most sensor.max_range further); a scan may hold at most
  // max_beams_per_scan readings (planar scanners have 100-4000) and make at most
  // max_candidates_per_scan candidates (hits plus free points or pieces of free beams).
  double max_extent = 1e6;
  int max_beams_per_scan = 16'384;
  int max_candidates_per_scan = 100'000;
  // Bytes of Cholesky factors the map keeps in memory; 0 for no budget. A submap always keeps
  // its observations (about 60 bytes each); its factor (8 n^2 bytes for n observations, most of
  // a map's memory) is kept only while the submap is in use: as inserts and queries go, the
  // factors of the least recently used submaps are released until they fit in the budget, and
  // a released factor is rebuilt from the same observations when its submap is used again
  // (O(n^3), about a millisecond for a full submap). Answers are the unbounded map's, to
  // rounding. The default suits a laptop; a submap of max_observations needs 0.7 MB.
  std::int64_t memory_budget = std::int64_t{128} << 20;

  absl::Status Validate() const;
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
  bool learn_kernel = true;  // maximise the summed marginal likelihood of the sampled submaps
  // Then alpha, beta: fitted to the map's held-out records (HeldOutCalibrationOptions) when it
  // has enough, else by LOO-CV (eq 2.39) on the same sample.
  bool learn_calibration = true;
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

}  // namespace gpmap

#endif  // GPMAP_MAP_MAP_OPTIONS_H_
