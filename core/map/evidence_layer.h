// Internal to the map module: the evidence layer — Bayesian generalised kernel inference
// (Doherty, Wang and Englot's BGKOctoMap) of every scan on a grid of cells, which the map pools
// with its GP's probability (EvidenceOptions in map_options.h).
//
//   scan ─► its returns (label 1), and for each, free points along its beam every
//           `free_spacing` metres and one `free_spacing` short of the return, and the sensor's
//           position (label 0). With `downsample` > 0 every point counts once and the points
//           are averaged per voxel of that side, as BGKOctoMap does; with 0 (the default) a
//           free point d short of its return counts min(1, d / free_spacing) and the sensor
//           once per scan, so that a range that differs by rounding changes p by rounding
//        ─► every point x adds k(|c - x|) y to A and k(|c - x|) (1 - y) to B of each cell
//           centre c within `length` (Melkumyan and Ramos's sparse kernel, 0 from `length`)
//   query ─► A and B interpolated bilinearly between the four nearest cell centres, plus the
//           prior ─► p = A / (A + B) (0.5 where no point reached), and its gradient
//
// Every scan's evidence counts here, where the GP keeps what active sampling chose; measured
// against the GP alone and against BGKOctoMap on held-out beams in tests/bench/README.md.
// Cells live in blocks of 32 x 32 (8 KB), allocated when a point first reaches them, at most
// `max_bytes` of them: beyond it a point adds nothing to cells of blocks not yet allocated
// (counted in refused_points()), so that scans of new places cannot grow memory without bound.
//
// Thread-safety: AddScan, Clear and Deserialize take the layer's lock as writers, queries as
// readers; the map serialises its mutations anyway. Ownership: owns its cells.
#ifndef GPMAP_MAP_EVIDENCE_LAYER_H_
#define GPMAP_MAP_EVIDENCE_LAYER_H_

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "gpmap/map/map_options.h"
#include "tile_index.h"

namespace gpmap::map_internal {

// The sparse kernel at distance d with support `length` and scale sf2 (0 from d = length on).
double SparseKernel(double distance, double length, double sf2 = 1.0);
// SparseKernel(distance, length) with sf2 1 from its Chebyshev interpolant on [0, length]
// (20 terms: within 1e-14 of the closed form, tested), without the sine and cosine; what
// AddScan evaluates for every cell near every point of every scan.
double InterpolatedSparseKernel(double distance, double length);

// The logarithmic opinion pool of two probabilities: sigmoid((1 - w) logit q_gp + w logit
// q_evidence), each opinion squeezed into [1e-4, 1 - 1e-4] first, q = 1e-4 + (1 - 2e-4) p
// (finite for p = 0 or 1, and smooth in p, as the calibration's fit needs). With `derivative`,
// also d pool / d p_gp, d pool / d p_evidence and d pool / d w.
double PoolProbabilities(double gp, double evidence, double weight,
                         std::array<double, 3>* derivative = nullptr);

class EvidenceLayer {
 public:
  static constexpr int kBlock = 32;  // cells per block side
  // Cell indices stay below this on both axes (block indices are 32-bit): scans do, by
  // OccupancyMapOptions::Validate; a query point beyond it answers the prior.
  static constexpr double kMaxCell = 0x1p35;

  // `tile_size`: the map's level-0 tiles, by which AddScan reports what changed;
  // `max_points_per_scan`: free points a scan may make beyond it are not added (bounded work).
  EvidenceLayer(EvidenceOptions options, double tile_size, int max_points_per_scan);

  const EvidenceOptions& options() const { return options_; }

  // Adds one scan seen from `origin`, with `hits` (2 x n) its returns. Returns the level-0
  // tiles that hold a cell whose counts changed, sorted; a query point within one cell of
  // such a cell lies inside its tile's square grown by a cell.
  std::vector<TileKey> AddScan(const Eigen::Vector2d& origin,
                               const Eigen::Ref<const Eigen::Matrix2Xd>& hits)
      ABSL_LOCKS_EXCLUDED(mutex_);

  // p at each point (size m); with `gradient`, d p / d x and d p / d y (2 x m).
  void Probability(const Eigen::Ref<const Eigen::Matrix2Xd>& points, Eigen::VectorXd* p,
                   Eigen::Matrix2Xd* gradient = nullptr) const ABSL_LOCKS_EXCLUDED(mutex_);

  void Clear() ABSL_LOCKS_EXCLUDED(mutex_);
  std::int64_t cells() const ABSL_LOCKS_EXCLUDED(mutex_);  // allocated, in whole blocks
  std::int64_t bytes() const ABSL_LOCKS_EXCLUDED(mutex_);
  // Points that reached a cell of a block the max_bytes bound did not allocate.
  std::int64_t refused_points() const ABSL_LOCKS_EXCLUDED(mutex_);

  // Appends the blocks (u32 count, then per block in key order: i32 x, i32 y and kBlock^2
  // pairs of f32 A, B without the prior); Deserialize reads them back.
  void Serialize(std::string* out) const ABSL_LOCKS_EXCLUDED(mutex_);
  // Errors: kDataLoss for a truncated or malformed payload (the layer is then empty).
  absl::Status Deserialize(std::string_view* in) ABSL_LOCKS_EXCLUDED(mutex_);

 private:
  struct Block {
    std::array<float, kBlock * kBlock> a{}, b{};
  };
  using BlockKey = std::pair<std::int32_t, std::int32_t>;

  // The last block a lookup found (or found missing), so that neighbouring cells — a query
  // point's four, consecutive points of a grid — look the block up once.
  struct BlockCache {
    bool valid = false;
    BlockKey key{0, 0};
    const Block* block = nullptr;  // null: no such block
  };
  // The counts (without the prior) of cell (i, j); zero for a cell no point reached.
  std::pair<double, double> Counts(std::int64_t i, std::int64_t j, BlockCache* cache) const
      ABSL_SHARED_LOCKS_REQUIRED(mutex_);

  const EvidenceOptions options_;
  const double tile_size_;
  const int max_points_per_scan_;
  mutable absl::Mutex mutex_;
  std::map<BlockKey, std::unique_ptr<Block>> blocks_ ABSL_GUARDED_BY(mutex_);
  std::int64_t refused_points_ ABSL_GUARDED_BY(mutex_) = 0;
};

}  // namespace gpmap::map_internal

#endif  // GPMAP_MAP_EVIDENCE_LAYER_H_
